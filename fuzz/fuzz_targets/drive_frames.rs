//! Fuzz target: see `fourbar_fuzz::entry::drive_frames`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fourbar_fuzz::entry::drive_frames(data));
