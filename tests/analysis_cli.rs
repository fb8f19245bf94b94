//! `fourbar analyze` as a command: text and JSON reports, flags shared with `simulate`, and a
//! bad value giving one error line and exit code 2.
#![allow(missing_docs)]
#![cfg(test)]

use std::process::Command;

fn config_file(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-analysis-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, "[trajectory]\ndwell_s = 0.2\nmove_s = 0.3\n").unwrap();
    path
}

fn analyze(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .arg("analyze")
        .args(args)
        .output()
        .unwrap()
}

const FAST: [&str; 8] = [
    "--iterations",
    "3",
    "--stride",
    "200",
    "--norm-iterations",
    "5",
    "--radius-iterations",
    "8",
];

#[test]
fn json_report_describes_the_flags_and_matches_the_runner() {
    let cfg = config_file("short.toml");
    let mut args = vec!["--config", cfg.to_str().unwrap(), "--json", "--kp", "0.5"];
    args.extend([
        "--law",
        "p",
        "--injection",
        "serial_position",
        "--q-cutoff-hz",
        "0",
    ]);
    args.extend(FAST);
    let out = analyze(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples"], 1400);
    assert_eq!(v["prediction"]["iterations"].as_array().unwrap().len(), 3);
    let rows = v["frequency"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 701, "DFT bins 0..=N/2");
    assert!(v["description"].as_str().unwrap().contains("kp 0.5"));
    // The nominal cycle is the runner's first iteration.
    let mut c = fourbar::config::Config::from_file(&cfg).unwrap();
    c.simulation.iterations = 1;
    c.log.enabled = false;
    let r = fourbar::runner::run(&c, &fourbar::runner::RunOptions::default(), &mut ()).unwrap();
    let rms = v["first_rms_rad"].as_f64().unwrap();
    assert!((rms / r.metrics[0].rms_rad - 1.0).abs() < 1e-9, "{rms}");
    // Growth above about 7 Hz for this unfiltered P-type law.
    assert!(v["frequency"]["max_gain_mean"].as_f64().unwrap() > 1.0);
}

#[test]
fn text_report_and_bad_input() {
    let cfg = config_file("short2.toml");
    let mut args = vec!["--config", cfg.to_str().unwrap()];
    args.extend(FAST);
    let out = analyze(&args);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "verdict:",
        "max |Q(1-L*T)|",
        "spectral radius",
        "||Q(I-LP)||_2",
        "iteration",
    ] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
    let out = analyze(&["--period-s", "-0.001"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("period_s"), "{err}");
}
