//! SIGKILL in the middle of flushes: hundreds of logging children killed at random instants,
//! every file must open with `fourbar report`, with this crate's reader (samples contiguous from
//! 0), and with the Python `mcap` library's seeking and non-seeking readers (the same messages
//! as ours).
//!
//! The children are the `fourbar` binary's hidden `__log-selftest`, flushing every 40 ms and
//! writing each flush page by page and step by step with a pause before each piece
//! (`--slow-writes-us`): the kernel may stop a real write at any page boundary when a fatal
//! signal arrives, and the pauses make random kills land there often instead of once in
//! thousands. The test counts how many kills hit a flush in progress (the file is longer than
//! the complete file a streaming reader sees) and requires a good share of them.
//!
//! `FOURBAR_KILL_RUNS` sets the number of kills (default 160). The Python check needs `python3`
//! with `mcap` on PATH (`scripts/test` provides it); without it that part prints SKIPPED.
#![allow(missing_docs)]
#![cfg(test)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use fourbar::log::read::{ReadOptions, read_log};
use fourbar::log::selftest;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-log-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Starts a child logging to `path`, waits until the file exists, sleeps `after`, kills it.
fn kill_one(path: &Path, after: Duration) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args([
            "__log-selftest",
            "--seconds",
            "30",
            "--flush-ms",
            "40",
            "--slow-writes-us",
            "8000",
            "--path",
        ])
        .arg(path)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("child ended before logging").unwrap();
    assert!(first.starts_with("logging to "), "{first}");
    std::thread::sleep(after);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
}

/// Whether the file was caught in the middle of a flush: the complete file a streaming reader
/// sees (records from after the leading magic up to the first data-end record, then the footer
/// and the magic) is shorter than the file, or its data-end record holds more than zeros (the
/// old end or the next records, not yet taken in). Written from the MCAP spec, independently of
/// the logger's code.
fn caught_mid_flush(bytes: &[u8]) -> bool {
    let mut pos = MAGIC.len();
    loop {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap());
        let end = pos + 9 + usize::try_from(len).unwrap();
        if op == 0x0F {
            assert_eq!(bytes[end], 0x02, "footer after the data end");
            assert_eq!(&bytes[end + 29..end + 37], MAGIC);
            return end + 37 != bytes.len() || bytes[pos + 9..end].iter().any(|&b| b != 0);
        }
        pos = end;
    }
}

/// Sample `k` must be the selftest's (recomputed here from the documented formulas).
fn check_samples(log: &fourbar::log::read::RunLog) {
    for (k, s) in log.samples.iter().enumerate() {
        let x = k as f64;
        assert_eq!(s.t_s, x / 1000.0, "sample {k}");
        assert_eq!(s.error_rad, x * 1e-6);
        assert_eq!(s.measured_rad, -x * 1e-3);
    }
    for (n, it) in log.iterations.iter().enumerate() {
        assert_eq!(it.iteration, n as u32 + 1);
    }
}

/// Reads every file with the Python `mcap` library's seeking reader (`make_reader`, which
/// finds the footer at the end) and its non-seeking reader; one line per file: the two message
/// counts, or the exception.
const PY_CHECK: &str = r#"
import sys
from mcap.reader import make_reader, NonSeekingReader
for p in sys.argv[1:]:
    try:
        with open(p, "rb") as f:
            seek = sum(1 for _ in make_reader(f).iter_messages())
        with open(p, "rb") as f:
            stream = sum(1 for _ in NonSeekingReader(f).iter_messages())
        print(seek, stream)
    except Exception as e:
        print("FAIL", type(e).__name__, e)
"#;

fn python_has_mcap() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn kills_in_the_middle_of_flushes_leave_files_every_reader_opens() {
    let runs: usize = std::env::var("FOURBAR_KILL_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(160);
    let dir = temp_dir();
    // Kill instants: a fixed pseudo-random sequence over 20..400 ms after the file exists,
    // i.e. over about ten flush cycles, never in step with them.
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let jobs: Vec<(PathBuf, Duration)> = (0..runs)
        .map(|i| {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let ms = 20 + (seed >> 33) % 380;
            (dir.join(format!("k{i}.mcap")), Duration::from_millis(ms))
        })
        .collect();
    let queue = Mutex::new(jobs.clone());
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                while let Some((path, after)) = {
                    let mut q = queue.lock().unwrap();
                    q.pop()
                } {
                    kill_one(&path, after);
                }
            });
        }
    });

    let mut totals = Vec::with_capacity(runs);
    let mut mid_flush = 0;
    for (path, _) in &jobs {
        let bytes = std::fs::read(path).unwrap();
        if caught_mid_flush(&bytes) {
            mid_flush += 1;
        }
        let log = read_log(path, &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(log.truncated, None, "{}", path.display());
        assert!(!log.finished);
        assert_eq!(log.config_toml.as_deref(), Some(selftest::CONFIG_TOML));
        check_samples(&log);
        totals.push(log.message_counts.values().sum::<u64>());
        let report = Command::new(env!("CARGO_BIN_EXE_fourbar"))
            .arg("report")
            .arg(path)
            .output()
            .unwrap();
        assert!(
            report.status.success(),
            "report {}: {}",
            path.display(),
            String::from_utf8_lossy(&report.stderr)
        );
    }
    eprintln!("{runs} kills, {mid_flush} in the middle of a flush");
    // With the pauses most of the time is spent inside flushes.
    assert!(
        mid_flush * 4 >= runs,
        "only {mid_flush} of {runs} kills hit a flush in progress: the test no longer tests it"
    );

    if python_has_mcap() {
        let out = Command::new("python3")
            .args(["-c", PY_CHECK])
            .args(jobs.iter().map(|(p, _)| p))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), runs);
        for ((line, total), (path, _)) in lines.iter().zip(&totals).zip(&jobs) {
            // Python counts the logger's status messages too, as message_counts does.
            assert_eq!(
                *line,
                format!("{total} {total}"),
                "{} (seeking, non-seeking; ours {total})",
                path.display()
            );
        }
    } else {
        eprintln!("SKIPPED the Python mcap readers: python3 with `mcap` is not on PATH");
    }
    std::fs::remove_dir_all(&dir).ok();
}
