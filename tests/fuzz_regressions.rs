//! Replays every stored fuzz input through the fuzz targets' own entry functions, on the
//! stable toolchain: fuzz/regressions/<target>/* (inputs that once crashed, kept so they
//! stay fixed) and fuzz/seeds/<target>/* (the real frames and files the corpora grow
//! from). `scripts/fuzz` runs the fuzzers themselves.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../fuzz/src/entry.rs"]
#[allow(dead_code)]
mod entry;

use std::path::Path;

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
        run(&data);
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
