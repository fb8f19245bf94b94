//! `fourbar trajectory --exciting`, `fourbar simulate` on a hidden plant, `fourbar identify`
//! on its log, and the written robot read back by `simulate --config`; the bad inputs of
//! `identify` as one line and exit code 2.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("fourbar-identify-cli-{}", std::process::id()))
        .join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn fourbar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = fourbar(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `simulate` on `config` text in `dir` and returns the log's path.
fn simulate(dir: &Path, config: &str) -> PathBuf {
    let cfg = dir.join("run.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = ok(&["simulate", "--config", cfg.to_str().unwrap()]);
    let line = out
        .lines()
        .find_map(|l| l.strip_prefix("log: "))
        .unwrap_or_else(|| panic!("no log line in {out}"));
    PathBuf::from(line.split(" (").next().unwrap())
}

const HIDDEN_PLANT: &str = "
[controller.model_error]
link1_inertia_offset_kgm2 = 0.0

[simulation]
iterations = 2

[simulation.plant.robot]
m1_kg = 0.0968
m2_kg = 0.1494
m3_kg = 0.1518
i2_kgm2 = 3.704e-4
rotor_inertia_kgm2 = 2e-6
viscous_nms_per_rad = 0.004
coulomb_nm = 0.008
";

#[test]
fn exciting_trajectory_identify_and_the_robot_file_read_back() {
    let dir = temp_dir("roundtrip");
    let trajectory = ok(&["trajectory", "--exciting"]);
    assert!(trajectory.contains("shape = \"exciting\""), "{trajectory}");
    let log = simulate(
        &dir,
        &format!(
            "{HIDDEN_PLANT}\n[log]\ndirectory = \"{}\"\nsample_every_iterations = 1\n\n{trajectory}",
            dir.display()
        ),
    );
    let robot = dir.join("robot.toml");
    let out = ok(&[
        "identify",
        log.to_str().unwrap(),
        "--output",
        robot.to_str().unwrap(),
    ]);
    assert!(out.contains("condition number"), "{out}");
    assert!(!out.contains("warning"), "{out}");
    // The written robot runs as a configuration as it is.
    let text = std::fs::read_to_string(&robot).unwrap();
    assert!(text.contains("[robot]"), "{text}");
    let again = dir.join("again.toml");
    std::fs::write(
        &again,
        format!("{text}\n[simulation]\niterations = 1\n\n[log]\nenabled = false\n"),
    )
    .unwrap();
    ok(&["simulate", "--config", again.to_str().unwrap()]);
}

fn refused(args: &[&str]) -> String {
    let out = fourbar(args);
    assert_eq!(out.status.code(), Some(2), "{args:?}");
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    err
}

#[test]
fn a_log_without_samples_is_refused_in_one_line() {
    let dir = temp_dir("no-samples");
    let log = simulate(
        &dir,
        &format!(
            "[simulation]\niterations = 1\n\n[log]\ndirectory = \"{}\"\nper_sample = false\n",
            dir.display()
        ),
    );
    let err = refused(&["identify", log.to_str().unwrap()]);
    assert!(err.contains("no per-sample records"), "{err}");
}

#[test]
fn a_motion_that_excites_nothing_is_refused_in_one_line() {
    let dir = temp_dir("rest");
    let log = simulate(
        &dir,
        &format!(
            "[trajectory]\nshape = \"exciting\"\n\n[simulation]\niterations = 1\n\n[log]\ndirectory = \"{}\"\n",
            dir.display()
        ),
    );
    let err = refused(&["identify", log.to_str().unwrap()]);
    assert!(err.contains("does not excite"), "{err}");
}

#[test]
fn a_missing_log_is_refused_in_one_line() {
    let err = refused(&["identify", "/nonexistent/run.mcap"]);
    assert!(err.contains("/nonexistent/run.mcap"), "{err}");
}
