//! Crash safety of the run log, in a child process: SIGKILL loses at most about one second and
//! leaves a readable file; SIGINT ends the run with a complete file.
//!
//! The child is the `fourbar` binary's hidden `__log-selftest` subcommand, which logs the paced
//! 1 kHz load of `fourbar::log::selftest`.
#![allow(missing_docs)]
#![cfg(test)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fourbar::log::read::{ReadOptions, read_log};
use fourbar::log::selftest;

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-log-crash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Starts the child and waits until it reports that the log exists; returns when that was.
fn start_child(path: &Path) -> (Child, Instant) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(["__log-selftest", "--seconds", "30", "--path"])
        .arg(path)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    loop {
        let line = lines
            .next()
            .expect("child ended before logging")
            .expect("child stdout");
        if line.starts_with("logging to ") {
            break;
        }
    }
    // Keep draining the child's output so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (child, Instant::now())
}

/// Checks that the samples read back are exactly the selftest's, contiguous from sample 0.
fn check_samples(log: &fourbar::log::read::RunLog) {
    for (k, s) in log.samples.iter().enumerate() {
        // Recomputed here from the documented formulas, not via selftest::sample.
        let x = k as f64;
        assert_eq!(s.t_s, x / 1000.0, "sample {k}");
        assert_eq!(s.sample as usize, k % 1000);
        assert_eq!(s.iteration as usize, k / 1000 + 1);
        assert_eq!(s.error_rad, x * 1e-6);
        assert_eq!(s.measured_rad, -x * 1e-3);
        assert_eq!(s.saturated, k % 2 == 1);
    }
    for (n, it) in log.iterations.iter().enumerate() {
        let n = n as u32 + 1;
        assert_eq!(it.iteration, n);
        assert_eq!(it.rms_rad, 1.0 / f64::from(n));
    }
}

#[test]
fn sigkill_loses_at_most_about_a_second() {
    let path = temp_path("killed.mcap");
    let (mut child, started) = start_child(&path);
    std::thread::sleep(Duration::from_millis(2500));
    child.kill().unwrap(); // SIGKILL
    let killed_at = started.elapsed().as_secs_f64();
    child.wait().unwrap();

    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(!log.finished, "a killed run has no summary");
    assert_eq!(
        log.truncated.as_deref(),
        None,
        "the provisional end makes the file complete"
    );
    assert_eq!(log.config_toml.as_deref(), Some(selftest::CONFIG_TOML));
    check_samples(&log);
    let last_t = log.samples.last().map_or(0.0, |s| s.t_s);
    // The load runs at 1 kHz of wall time from just before "logging to": the flush period is
    // 0.5 s, so the last sample on disk is at most ~0.5 s (plus scheduling) before the kill.
    // Allow 1.2 s of loss for a loaded CI machine; the brief's bound is "about one second".
    assert!(
        last_t >= killed_at - 1.2,
        "last sample on disk at {last_t:.3} s, killed at {killed_at:.3} s"
    );
    assert!(
        last_t <= killed_at + 0.05,
        "cannot have more than was produced"
    );
    // Iteration 1 ends at t = 1 s, well before the oldest sample the bound above allows.
    assert!(!log.iterations.is_empty(), "no iteration record on disk");
    assert_eq!(log.dropped(), Some(0));

    // The strict reader of the mcap crate accepts the file as it is.
    let bytes = std::fs::read(&path).unwrap();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
        .len();
    assert!(n > log.samples.len());
}

#[test]
fn sigint_finishes_the_file() {
    let path = temp_path("interrupted.mcap");
    let (mut child, _) = start_child(&path);
    std::thread::sleep(Duration::from_millis(1200));
    let pid = child.id().to_string();
    let status = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(status.success());
    let exit = child.wait().unwrap();
    assert!(
        exit.success(),
        "the child ends normally on SIGINT: {exit:?}"
    );

    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(log.finished, "SIGINT ends with a clean finish");
    assert_eq!(log.truncated, None);
    check_samples(&log);
    assert!(log.samples.len() >= 500, "{} samples", log.samples.len());
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section");
    assert!(!summary.chunk_indexes.is_empty());
}
