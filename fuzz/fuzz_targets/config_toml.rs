//! Fuzz target: see `fourbar_fuzz::entry::config_toml`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::config_toml(data));
