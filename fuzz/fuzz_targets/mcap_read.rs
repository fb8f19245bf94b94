//! Fuzz target: see `fourbar_fuzz::entry::mcap_read`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::mcap_read(data));
