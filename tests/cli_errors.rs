//! Bad input to the `fourbar` binary: every case exits with code 2 and prints exactly one line
//! that names the file (or flag), the field and the reason, and never a panic or backtrace.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;
use std::process::Command;

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-cli-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs the binary, asserts exit 2 and a single-line error, returns that line.
fn fails(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "args {args:?}: stderr {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!stderr.contains("backtrace"), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got {stderr:?}");
    lines[0].to_owned()
}

fn fails_with_file(name: &str, text: &str, sub: &[&str]) -> (String, String) {
    let p = temp_file(name, text);
    let ps = p.to_str().unwrap().to_owned();
    let mut args: Vec<&str> = sub.to_vec();
    args.extend(["--config", ps.as_str()]);
    (fails(&args), ps)
}

#[test]
fn unknown_key_names_file_position_and_field() {
    let (line, file) = fails_with_file(
        "unknown.toml",
        "[simulation]\niterations = 3\nperiodd_s = 0.001\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains(&format!("{file}:3:1:")), "{line}");
    assert!(line.contains("simulation.periodd_s"), "{line}");
    assert!(line.contains("unknown field"), "{line}");
}

#[test]
fn wrong_type_names_the_field() {
    let (line, file) = fails_with_file(
        "type.toml",
        "[controller]\nresponse_time_s = \"fast\"\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains(&format!("{file}:2:")), "{line}");
    assert!(line.contains("controller.response_time_s"), "{line}");
}

#[test]
fn impossible_geometry_is_refused() {
    // A crank longer than the other three links together: the chain never closes.
    let (line, file) = fails_with_file(
        "geometry.toml",
        "[robot]\nd1_m = 1.0\n",
        &["inverse-dynamics"],
    );
    assert!(line.contains(&file), "{line}");
    assert!(line.contains("robot."), "{line}");
    assert!(line.contains("close"), "{line}");
}

#[test]
fn negative_period_in_a_file_and_on_the_command_line() {
    let (line, file) = fails_with_file(
        "period.toml",
        "[simulation]\nperiod_s = -0.001\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains(&format!("{file}:2:1:")), "{line}");
    assert!(line.contains("simulation.period_s"), "{line}");
    assert!(line.contains("-0.001"), "{line}");

    let line = fails(&["inverse-dynamics", "--period-s", "-0.001"]);
    assert!(line.contains("--period-s"), "{line}");
    assert!(line.contains("> 0"), "{line}");

    let line = fails(&["simulate", "--no-log", "--period-s", "-0.001"]);
    assert!(line.contains("command line"), "{line}");
    assert!(line.contains("simulation.period_s"), "{line}");
}

#[test]
fn unknown_law_names_the_field_and_the_choices() {
    let (line, _) = fails_with_file(
        "law.toml",
        "[ilc]\nlaw = \"pdq\"\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains("ilc.law"), "{line}");
    assert!(line.contains("pdq"), "{line}");
    // On the command line clap reports it (its own format, still exit 2).
    let out = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(["simulate", "--law", "pdq"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pdq"));
}

#[test]
fn negative_learning_gain_is_refused() {
    let (line, _) = fails_with_file("gain.toml", "[ilc]\nkp = -0.5\n", &["simulate", "--no-log"]);
    assert!(line.contains("ilc.kp"), "{line}");
    assert!(line.contains(">= 0"), "{line}");
}

#[test]
fn gain_of_a_term_the_law_lacks_is_refused() {
    let (line, _) = fails_with_file(
        "lacks.toml",
        "[ilc]\nlaw = \"p\"\nkd = 0.2\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains("ilc.kd"), "{line}");
    assert!(line.contains("pd"), "{line}");
}

#[test]
fn cycle_that_is_not_whole_samples_is_refused() {
    let (line, _) = fails_with_file(
        "fit.toml",
        "[simulation]\nperiod_s = 0.0007\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains("simulation.period_s"), "{line}");
    assert!(line.contains("whole number"), "{line}");
}

#[test]
fn cycle_longer_than_the_learning_buffers_is_refused() {
    // 4·5 + 2·0.5 = 21 s at 1 kHz: 21 000 samples > 16 384.
    let (line, _) = fails_with_file(
        "long.toml",
        "[trajectory]\ndwell_s = 5.0\n",
        &["simulate", "--no-log"],
    );
    assert!(line.contains("trajectory"), "{line}");
    assert!(line.contains("16384"), "{line}");
}

#[test]
fn thesis_cycle_at_4_khz_fits_the_learning_buffers() {
    // 3 s at 0.25 ms: 12 000 samples, within the 16 384 the buffers hold; and it learns.
    let dir = std::env::temp_dir().join(format!("fourbar-4khz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("metrics.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args([
            "simulate",
            "--period-s",
            "0.00025",
            "--iterations",
            "3",
            "--no-log",
            "--quiet",
        ])
        .arg("--metrics-csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let rms: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(rms.len(), 3, "{text}");
    assert!(rms[2] < 0.5 * rms[0], "{rms:?}");
}

#[test]
fn missing_file_is_a_clear_error() {
    let line = fails(&["config", "--config", "/nonexistent/fourbar.toml"]);
    assert!(line.contains("/nonexistent/fourbar.toml"), "{line}");
    assert!(line.contains("cannot read"), "{line}");
}

#[test]
fn virtual_clock_drift_needs_the_virtual_drive_and_a_sane_value() {
    let err = fails(&["run", "--drive", "sim", "--virtual-clock-drift-ppm", "50"]);
    assert!(
        err.contains("--virtual-clock-drift-ppm") && err.contains("--drive virtual"),
        "{err}"
    );
    let err = fails(&[
        "run",
        "--drive",
        "virtual",
        "--virtual-clock-drift-ppm",
        "-20000",
    ]);
    assert!(err.contains("clock_drift_ppm = -20000"), "{err}");
}
