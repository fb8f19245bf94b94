//! Fuzz target: see `fourbar_fuzz::entry::model_import`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::model_import(data));
