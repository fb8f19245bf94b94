//! `fourbar report` on logs it must not take at face value, and on valid logs written by
//! another MCAP writer: a damaged log is exit code 2 (what precedes the damage still printed,
//! with the warning), an LZ4-compressed log is read, a log claiming an unknown `log_format` is
//! refused with one line.
#![allow(missing_docs)]
#![cfg(test)]

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Output};

use fourbar::log::read::{ReadOptions, parse_log, read_log};
use fourbar::log::{IterationRecord, Logger, RunInfo, WatchdogEvent};

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-log-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn report(path: &std::path::Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .arg("report")
        .arg(path)
        .output()
        .unwrap()
}

fn iteration(n: u32) -> IterationRecord {
    IterationRecord {
        t_s: f64::from(n),
        iteration: n,
        rms_rad: 0.5 / f64::from(n),
        max_abs_rad: 1.0 / f64::from(n),
        rms_ratio: 1.0 / f64::from(n),
        max_ratio: 1.0 / f64::from(n),
        watchdog_event: WatchdogEvent::None,
    }
}

/// A run log in our layout written by the mcap crate directly (not by our logger), with the
/// given compression and `log_format`.
fn foreign_log(name: &str, compression: Option<mcap::Compression>, format: &str) -> PathBuf {
    let path = temp_path(name);
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .create(file)
        .unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("log_format".to_string(), format.to_string());
    meta.insert("command".to_string(), "simulate".to_string());
    meta.insert("fourbar_version".to_string(), "0.1.0".to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: "fourbar.run".into(),
        metadata: meta,
    })
    .unwrap();
    let schema = w
        .add_schema(
            "fourbar.IterationRecord",
            "jsonschema",
            fourbar::log::records::json_schema::<fourbar::log::IterationRecord>().as_bytes(),
        )
        .unwrap();
    let channel = w
        .add_channel(schema, "/fourbar/iteration", "json", &BTreeMap::new())
        .unwrap();
    for n in 1..=3_u32 {
        let data = serde_json::to_vec(&iteration(n)).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: n,
                log_time: u64::from(n) * 1_000_000_000,
                publish_time: u64::from(n) * 1_000_000_000,
            },
            &data,
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);
    path
}

#[test]
fn an_lz4_log_is_read() {
    let path = foreign_log("lz4.mcap", Some(mcap::Compression::Lz4), "1");
    // It really is LZ4: the chunk records name their compression.
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.windows(3).any(|w| w == b"lz4"));
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert_eq!(log.truncated, None);
    assert_eq!(log.iterations, (1..=3).map(iteration).collect::<Vec<_>>());
    let out = report(&path);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("/fourbar/iteration 3"), "{stdout}");
    assert!(stdout.contains("5.0000e-01"), "{stdout}");
}

#[test]
fn an_unknown_log_format_is_refused() {
    for (name, format) in [("f999.mcap", "999"), ("f0.mcap", "0"), ("fx.mcap", "1x")] {
        let path = foreign_log(name, None, format);
        let out = report(&path);
        assert_eq!(out.status.code(), Some(2), "log_format {format}");
        assert!(
            out.stdout.is_empty(),
            "nothing printed for log_format {format}"
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{stderr}");
        assert!(
            lines[0].starts_with("error: ")
                && lines[0].contains(path.to_str().unwrap())
                && lines[0].contains(&format!("log format \"{format}\""))
                && lines[0].contains("reads format \"1\""),
            "{}",
            lines[0]
        );
    }
    // The same file with the format this version writes reads.
    let path = foreign_log("f1.mcap", None, "1");
    assert!(report(&path).status.success());
}

/// A finished log from our logger with a few iterations, at `name` (one per test: tests run in
/// parallel, and one must not read the file while another rewrites it).
fn good_log(name: &str) -> (PathBuf, Vec<u8>) {
    let path = temp_path(name);
    let (logger, mut tx) = Logger::create(
        &path,
        "[simulation]\niterations = 20\n",
        &RunInfo::new("test"),
    )
    .unwrap();
    for n in 1..=20 {
        assert!(tx.send_wait(iteration(n)));
    }
    logger.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

/// Every flipped byte of a finished log is noticed: the reader refuses the file or reports it
/// damaged (the chunk, data-section and summary crcs cover every byte but the leading magic).
#[test]
fn every_flipped_byte_is_noticed() {
    let (path, bytes) = good_log("flip-every-byte.mcap");
    let full = parse_log(&path, &bytes, &ReadOptions::default()).unwrap();
    assert_eq!(full.truncated, None);
    let mut refused = 0;
    let mut damaged = 0;
    for pos in 8..bytes.len() {
        let mut b = bytes.clone();
        b[pos] ^= 0x10;
        match parse_log(&path, &b, &ReadOptions::default()) {
            Err(_) => refused += 1,
            Ok(log) => {
                assert!(
                    log.truncated.is_some(),
                    "a flip at {pos} of {} went unnoticed",
                    b.len()
                );
                assert_eq!(log.iterations[..], full.iterations[..log.iterations.len()]);
                damaged += 1;
            }
        }
    }
    eprintln!(
        "{} flips: {refused} refused, {damaged} read as damaged",
        bytes.len() - 8
    );
}

#[test]
fn report_on_a_damaged_log_prints_what_it_can_and_exits_2() {
    let (_, bytes) = good_log("damaged-report.mcap");
    // Flip a byte in the summary section (after the data end): every iteration still reads.
    let data_end = bytes.len() - 200;
    let mut b = bytes.clone();
    b[data_end] ^= 0x10;
    let path = temp_path("flipped.mcap");
    std::fs::write(&path, &b).unwrap();
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(log.truncated.is_some());
    let out = report(&path);
    assert_eq!(out.status.code(), Some(2));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("warning: the file is damaged"), "{stdout}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains("damaged log"),
        "{}",
        lines[0]
    );
    // A log cut short (a copy interrupted) is damaged too.
    let path = temp_path("cut.mcap");
    std::fs::write(&path, &bytes[..bytes.len() - 20]).unwrap();
    assert_eq!(report(&path).status.code(), Some(2));
}

#[test]
fn report_refuses_devices_and_directories_with_one_line() {
    // /dev/zero and /dev/urandom would be read until memory runs out; a directory is no log.
    for path in ["/dev/zero", "/dev/urandom", "/tmp"] {
        let out = report(std::path::Path::new(path));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{path}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{path}: {stderr}");
        assert!(stderr.contains("not a regular file"), "{path}: {stderr}");
    }
    // The same refusal reaches library callers (and so Python's read_log).
    let e = read_log("/dev/zero", &ReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
}
