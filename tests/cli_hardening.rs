//! Hostile input to the `fourbar` binary: devices and huge files as inputs, a stdout that cannot
//! be written, sizes that would exhaust memory or time, signals, values that make a result
//! meaningless. Each is refused with one line and the documented exit code, never a panic.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fourbar"));
    c.env("RUST_BACKTRACE", "1");
    c
}

fn temp_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-cli-hardening-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn temp_file(name: &str, text: &str) -> String {
    let p = temp_dir().join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

fn example(name: &str) -> String {
    format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Asserts the exit code and exactly one line on stderr, without a panic; returns the line.
fn one_line(out: &Output, code: i32, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "{what}: stderr {stderr}");
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{what}: expected one line, got {stderr:?}");
    lines[0].to_owned()
}

/// Runs with these arguments (the description line that `simulate` prints first is skipped by
/// passing `skip_first`), asserts the code and one error line, returns it.
fn fails(args: &[&str], code: i32) -> String {
    let out = bin().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "{args:?}: stderr {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{args:?}: {stderr:?}");
    errors[0].to_owned()
}

#[test]
fn a_stdout_that_cannot_be_written_is_an_error_of_every_command() {
    let urdf = example("fourbar.urdf");
    let cases: Vec<Vec<&str>> = vec![
        vec!["config"],
        vec!["--help"],
        vec!["--version"],
        vec!["simulate", "--help"],
        vec!["simulate", "-q", "--no-log", "--iterations", "1"],
        vec![
            "analyze",
            "--iterations",
            "2",
            "--stride",
            "300",
            "--norm-iterations",
            "3",
            "--radius-iterations",
            "8",
        ],
        vec!["validate-model", &urdf],
        vec!["inverse-dynamics"],
    ];
    for args in cases {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let out = bin()
            .args(&args)
            .stdout(Stdio::from(full))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
        assert_eq!(errors.len(), 1, "{args:?}: {stderr}");
        assert!(
            errors[0].contains("stdout") && errors[0].contains("No space left on device"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn devices_directories_and_huge_files_are_refused_as_inputs() {
    let big = temp_dir().join("big.toml");
    // Sparse: 17 MiB on paper, nothing on disk.
    std::fs::File::create(&big)
        .unwrap()
        .set_len(17 << 20)
        .unwrap();
    let big = big.to_str().unwrap().to_owned();
    let dir = temp_dir().to_str().unwrap().to_owned();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["config", "--config", "/dev/zero"], "character device"),
        (
            vec!["simulate", "--config", "/dev/urandom"],
            "character device",
        ),
        (vec!["validate-model", "/dev/zero"], "character device"),
        (
            vec!["simulate", "--model", "/dev/zero", "-q"],
            "character device",
        ),
        (vec!["config", "--config", &dir], "directory"),
        (
            vec!["config", "--config", &big],
            "too large (17825792 bytes",
        ),
        (vec!["validate-model", &big], "too large"),
        (
            vec![
                "run",
                "--drive",
                "sim",
                "--no-realtime",
                "--ethercat-config",
                "/dev/zero",
            ],
            "character device",
        ),
    ];
    for (args, why) in cases {
        let out = bin().args(&args).output().unwrap();
        let line = one_line(&out, 2, &format!("{args:?}"));
        assert!(line.contains(why), "{args:?}: {line}");
    }
}

#[test]
fn sizes_that_would_take_unbounded_memory_or_time_are_refused() {
    let cases: &[(&[&str], &str)] = &[
        (&["inverse-dynamics", "--period-s", "1e-9"], "at most 16384"),
        (
            &[
                "validate-model",
                &example("fourbar.urdf"),
                "--period-s",
                "1e-9",
            ],
            "at most 16384",
        ),
        (
            &["simulate", "-q", "--no-log", "--substeps", "4294967295"],
            "simulation.substeps",
        ),
        (&["analyze", "--iterations", "1000000000"], "at most 100000"),
    ];
    for (args, why) in cases {
        let line = fails(args, 2);
        assert!(line.contains(why), "{args:?}: {line}");
    }
}

#[test]
fn huge_mechanism_files_are_refused_with_one_line() {
    let mut mjcf = String::from("<mujoco><worldbody>");
    for i in 0..10_000 {
        mjcf.push_str(&format!("<body name=\"b{i}\">"));
    }
    mjcf.push_str(&"</body>".repeat(10_000));
    mjcf.push_str("</worldbody></mujoco>");
    let p = temp_file("deep.xml", &mjcf);
    let line = one_line(
        &bin().args(["validate-model", &p]).output().unwrap(),
        2,
        "deep MJCF",
    );
    assert!(line.contains("nested more than 200 levels"), "{line}");

    let mut urdf = String::from("<robot name=\"r\"><link name=\"l0\"/>");
    for i in 1..=10_001 {
        urdf.push_str(&format!(
            "<link name=\"l{i}\"/><joint name=\"j{i}\" type=\"fixed\"><parent link=\"l{}\"/>\
             <child link=\"l{i}\"/></joint>",
            i - 1
        ));
    }
    urdf.push_str("</robot>");
    let p = temp_file("many.urdf", &urdf);
    let line = one_line(
        &bin().args(["validate-model", &p]).output().unwrap(),
        2,
        "many links",
    );
    assert!(line.contains("10002 links; at most 10000"), "{line}");
}

/// Starts `fourbar ARGS`, sends `signal` after `after`, returns the output.
fn signalled(args: &[&str], signal: i32, after: Duration) -> Output {
    let child = bin()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    let pid = i32::try_from(child.id()).unwrap();
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
    child.wait_with_output().unwrap()
}

#[test]
fn a_billion_iterations_run_in_flat_memory_until_ctrl_c() {
    // Reserving the metrics of 10^9 iterations up front aborted at once; now the run starts,
    // and SIGINT ends it with the table of what it completed.
    let out = signalled(
        &["simulate", "-q", "--no-log", "--iterations", "1000000000"],
        libc::SIGINT,
        Duration::from_millis(1500),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("cancelled after"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("iteration"), "{stdout}");
}

#[test]
fn sigterm_exits_143_and_ctrl_c_is_seen_within_a_cycle() {
    let out = signalled(
        &["simulate", "-q", "--no-log", "--iterations", "1000000000"],
        libc::SIGTERM,
        Duration::from_millis(1000),
    );
    assert_eq!(
        out.status.code(),
        Some(143),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // One cycle at 10 000 substeps takes far longer than the second before the signal (about
    // 17 s in a debug build): "0 completed iterations" shows the signal was seen inside it.
    let out = signalled(
        &[
            "simulate",
            "-q",
            "--no-log",
            "--iterations",
            "1",
            "--substeps",
            "10000",
        ],
        libc::SIGINT,
        Duration::from_millis(1000),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(
        stderr.contains("cancelled after 0 completed iterations"),
        "{stderr}"
    );
}

#[test]
fn ctrl_c_stops_a_long_analysis() {
    // 100 000 power iterations take minutes; the signal ends the analysis instead.
    let out = signalled(
        &["analyze", "--radius-iterations", "100000"],
        libc::SIGINT,
        Duration::from_millis(1500),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(out.stdout.is_empty());
}

#[test]
fn analysis_options_that_make_an_estimate_meaningless_are_refused() {
    for flag in ["--norm-iterations", "--radius-iterations", "--stride"] {
        let line = fails(&["analyze", flag, "0"], 2);
        assert!(line.contains(flag), "{line}");
    }
    // A stride of a whole cycle or more evaluates a single point.
    let line = fails(&["analyze", "--stride", "3000"], 2);
    assert!(
        line.contains("--stride") && line.contains("3000 samples"),
        "{line}"
    );
}

#[test]
fn an_estimate_that_has_not_converged_is_not_reported_as_a_result() {
    let out = bin()
        .args([
            "analyze",
            "--iterations",
            "2",
            "--stride",
            "300",
            "--norm-iterations",
            "2",
            "--radius-iterations",
            "8",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let verdict = text.lines().find(|l| l.starts_with("verdict")).unwrap();
    assert!(verdict.contains("monotonicity unknown"), "{verdict}");
    assert!(
        !verdict.contains("monotonic in the correction"),
        "{verdict}"
    );
    assert!(
        text.contains("NOT CONVERGED, raise --norm-iterations"),
        "{text}"
    );
    assert!(text.contains("NOT CONVERGED (last change"), "{text}");
}

#[test]
fn run_flags_out_of_range_are_refused() {
    let run = [
        "run",
        "--drive",
        "sim",
        "--no-realtime",
        "--iterations",
        "1",
    ];
    for p in ["200", "0", "-5"] {
        let mut args = run.to_vec();
        args.extend(["--priority", p]);
        let out = bin().args(&args).output().unwrap();
        let line = one_line(&out, 2, p);
        assert!(line.contains("1..=99"), "{line}");
    }
    let mut args = run.to_vec();
    args.extend(["--cpu", "99999"]);
    let line = one_line(&bin().args(&args).output().unwrap(), 2, "cpu");
    assert!(
        line.contains("CPU 99999") && line.contains("CPUs: 0"),
        "{line}"
    );
    let mut args = run.to_vec();
    args.extend(["--iface", "eth0"]);
    let line = one_line(&bin().args(&args).output().unwrap(), 2, "iface");
    assert!(
        line.contains("--iface") && line.contains("ethercat"),
        "{line}"
    );

    // A mistyped interface is bad input found before anything starts: one line, no log.
    let log = std::env::temp_dir().join(format!("fourbar-iface-{}.mcap", std::process::id()));
    let out = bin()
        .args([
            "run",
            "--drive",
            "ethercat",
            "--iface",
            "nosuchif0",
            "--iterations",
            "1",
        ])
        .args(["--log", log.to_str().unwrap()])
        .output()
        .unwrap();
    let line = one_line(&out, 2, "missing interface");
    assert!(
        line.contains("nosuchif0") && line.contains("no network interface"),
        "{line}"
    );
    assert!(!log.exists(), "a log was left: {log:?}");

    let ec = temp_file("ec.toml", "[units]\nbogus_key = 1\n");
    let mut args = run.to_vec();
    args.extend(["--ethercat-config", &ec]);
    let line = one_line(&bin().args(&args).output().unwrap(), 2, "ec");
    assert!(
        line.contains(&format!("{ec}:2:1")) && line.contains("units.bogus_key"),
        "{line}"
    );
}

#[test]
fn long_values_are_cut_in_messages() {
    let long = format!("[ilc]\nlaw = \"{}\"\n", "x".repeat(10_000_000));
    let p = temp_file("long.toml", &long);
    let line = one_line(
        &bin().args(["config", "--config", &p]).output().unwrap(),
        2,
        "long",
    );
    assert!(line.len() < 400, "{} bytes", line.len());
    assert!(line.contains("10000003 characters"), "{line}");
    let line = fails(&["simulate", "--ct-kp", "-1e308"], 2);
    assert!(line.contains("-1e308") && line.len() < 200, "{line}");
}

#[test]
fn meaningless_values_are_refused_before_running() {
    let cases: &[(&[&str], &str)] = &[
        (&["--period-s", "1.5"], "Nyquist frequency 0.3333 Hz"),
        (
            &["--response-time-s", "1e-300"],
            "controller.response_time_s",
        ),
        (&["--lead-samples", "4000000000"], "ilc.lead_samples"),
        (
            &["--law", "none", "--kp", "0.5"],
            "--kp: law \"none\" has no kp",
        ),
        (&["--law", "p", "--kd", "0.5"], "law \"p\" has no kd"),
    ];
    for (flags, why) in cases {
        let mut args = vec!["simulate", "-q", "--no-log"];
        args.extend_from_slice(flags);
        let line = fails(&args, 2);
        assert!(line.contains(why), "{args:?}: {line}");
    }
}

#[test]
fn output_paths_are_checked_before_computing() {
    let dir = temp_dir().to_str().unwrap().to_owned();
    for args in [
        vec!["simulate", "-q", "--no-log", "--metrics-csv", &dir],
        vec!["reproduce", "--output", &dir],
    ] {
        let out = bin().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("is a directory"), "{stderr}");
        // Nothing was computed: no table on stdout.
        assert!(
            out.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let file = temp_file("afile", "");
    let line = fails(
        &["simulate", "-q", "--log-dir", &file, "--iterations", "1"],
        1,
    );
    assert!(line.contains("not a directory"), "{line}");
}
