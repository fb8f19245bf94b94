//! Fuzz target: see `fourbar_fuzz::entry::ethercat_config_toml`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::ethercat_config_toml(data));
