//! A full disk while `fourbar simulate` logs: on a 2 MiB and a 20 MiB tmpfs the run stops soon
//! after the failed write with exit code 1 and one error line saying "No space left on device",
//! and the file keeps the last complete end written before the failure: it opens with `fourbar
//! report`, this crate's reader and (when `python3` with `mcap` is on PATH) the Python `mcap`
//! library's seeking and non-seeking readers.
//!
//! Needs root (to mount the tmpfs); otherwise it prints SKIPPED and why.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use fourbar::log::read::{ReadOptions, read_log};

/// A tmpfs of the given size, unmounted (and its directory removed) on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(size: &str) -> Result<Self, String> {
        let dir =
            std::env::temp_dir().join(format!("fourbar-log-full-{}-{size}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output()
            .map_err(|e| format!("mount: {e}"))?;
        if !out.status.success() {
            std::fs::remove_dir(&dir).ok();
            return Err(format!(
                "cannot mount a tmpfs (root needed): {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Self(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

fn python_counts(path: &Path) -> Option<String> {
    let script = r#"
import sys
from mcap.reader import make_reader, NonSeekingReader
with open(sys.argv[1], "rb") as f:
    seek = sum(1 for _ in make_reader(f).iter_messages())
with open(sys.argv[1], "rb") as f:
    stream = sum(1 for _ in NonSeekingReader(f).iter_messages())
print(seek, stream)
"#;
    let has = Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !has {
        eprintln!("SKIPPED the Python mcap readers: python3 with `mcap` is not on PATH");
        return None;
    }
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "Python mcap cannot read {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8(out.stdout).unwrap().trim().to_string())
}

/// Runs `simulate` logging into a tmpfs of `size`; returns the iterations the file holds.
fn fill(size: &str) -> Option<usize> {
    let fs = match Tmpfs::mount(size) {
        Ok(fs) => fs,
        Err(why) => {
            eprintln!("SKIPPED log_disk_full ({size}): {why}");
            return None;
        }
    };
    // 2000 iterations with samples make about 60 MB of log: more than either tmpfs holds.
    let out = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(["simulate", "--iterations", "2000", "-q", "--log-dir"])
        .arg(&fs.0)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{size}: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(errors.len(), 1, "{size}: one error line: {stderr}");
    assert!(
        errors[0].starts_with("error: ")
            && errors[0].contains("No space left on device")
            && errors[0].contains(fs.0.to_str().unwrap()),
        "{size}: {}",
        errors[0]
    );
    let files: Vec<PathBuf> = std::fs::read_dir(&fs.0)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(
        files.len(),
        1,
        "{size}: one file, no temporary left: {files:?}"
    );
    let path = &files[0];

    let log =
        read_log(path, &ReadOptions::metrics_only()).unwrap_or_else(|e| panic!("{size}: {e}"));
    assert_eq!(
        log.truncated, None,
        "{size}: the last complete end is in place"
    );
    assert!(!log.finished);
    let report = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .arg("report")
        .arg(path)
        .output()
        .unwrap();
    assert!(
        report.status.success(),
        "{size}: {}",
        String::from_utf8_lossy(&report.stderr)
    );
    assert!(String::from_utf8_lossy(&report.stdout).contains("NOT finished"));
    if let Some(counts) = python_counts(path) {
        let total: u64 = log.message_counts.values().sum();
        assert_eq!(counts, format!("{total} {total}"), "{size}");
    }
    Some(log.iterations.len())
}

#[test]
fn a_full_disk_stops_the_run_and_keeps_the_last_complete_end() {
    // 2 MiB: full within the first flushes; 20 MiB: after many good ends had been written.
    let small = fill("2m");
    let large = fill("20m");
    if let (Some(small), Some(large)) = (small, large) {
        eprintln!("iterations on disk: 2 MiB {small}, 20 MiB {large}");
        assert!(
            large > small && large >= 100,
            "20 MiB holds {large} iterations, 2 MiB {small}"
        );
    }
}
