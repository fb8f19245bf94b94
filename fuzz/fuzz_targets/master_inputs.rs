//! Fuzz target: see `fourbar_fuzz::entry::master_inputs`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::master_inputs(data));
