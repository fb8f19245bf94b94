//! Replays every stored fuzz input through the fuzz targets' own entry functions, on the
//! stable toolchain: fuzz/regressions/<target>/* (inputs that once crashed, kept so they
//! stay fixed) and fuzz/seeds/<target>/* (the real frames and files the corpora grow
//! from). `scripts/fuzz` runs the fuzzers themselves.
#![cfg(test)]

#[path = "../fuzz/src/entry.rs"]
#[allow(dead_code)]
mod entry;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

/// The system allocator, recording the largest single request of each thread (tests run in
/// parallel): an input that makes the code ask for gigabytes is a failure even where the
/// kernel would overcommit it.
struct Largest;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
}

fn largest_since_reset(reset: bool) -> usize {
    LARGEST.with(|l| {
        let v = l.get();
        if reset {
            l.set(0);
        }
        v
    })
}

// SAFETY: forwards to the system allocator unchanged.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

/// Largest single allocation an input of at most 128 KiB may cause.
const MAX_ALLOCATION: usize = 64 << 20;

/// Runs `target` on every file under fuzz/`kind`/`target`; returns how many ran.
fn replay(kind: &str, target: &str, run: fn(&[u8])) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz")
        .join(kind)
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let mut paths: Vec<_> = entries.map(|e| e.unwrap().path()).collect();
    paths.sort();
    for p in &paths {
        let data = std::fs::read(p).unwrap();
        // Named first, so a crash says which input did it.
        eprintln!("{target}: {}", p.display());
        largest_since_reset(true);
        run(&data);
        let largest = largest_since_reset(true);
        assert!(
            largest <= MAX_ALLOCATION,
            "{target} asked for {largest} bytes at once on {}",
            p.display()
        );
    }
    paths.len()
}

#[test]
fn every_seed_runs_through_its_target() {
    for (name, run) in entry::TARGETS {
        let n = replay("seeds", name, run);
        assert!(n > 0, "no seeds for {name}");
    }
}

#[test]
fn every_stored_crash_input_stays_fixed() {
    for (name, run) in entry::TARGETS {
        replay("regressions", name, run);
    }
}

/// The MCAP reader found by fuzzing: a metadata record whose name claims 4 GiB. Refused
/// with the claimed length named, before anything is allocated for it.
#[test]
fn a_forged_string_length_in_a_log_is_refused() {
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.push(0x0C); // metadata
    bytes.extend_from_slice(&8u64.to_le_bytes());
    bytes.extend_from_slice(&u32::MAX.to_le_bytes()); // name length
    bytes.extend_from_slice(b"abcd");
    largest_since_reset(true);
    let err = fourbar::log::read::parse_log(
        Path::new("forged.mcap"),
        &bytes,
        &fourbar::log::read::ReadOptions::default(),
    )
    .unwrap_err();
    assert!(largest_since_reset(false) <= MAX_ALLOCATION);
    assert!(err.to_string().contains("4294967295"), "{err}");
}
