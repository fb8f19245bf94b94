//! `--model FILE` and `model.file` end to end through the `fourbar` binary: the imported thesis
//! robot gives the hand-derived model's results (both agree to round-off), a mechanism
//! the hand model cannot describe (the slider-crank) runs and learns, and a bad file is refused
//! with its line and reason (exit code 2).
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;
use std::process::{Command, Output};

fn example(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
        .display()
        .to_string()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("fourbar-model-flag-{}", std::process::id()))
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

fn ok(args: &[&str]) -> Output {
    let out = fourbar(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Column `name` of a CSV text, parsed.
fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

/// `simulate` with `extra` flags for a few iterations; the metrics CSV.
fn simulate(dir: &str, extra: &[&str]) -> String {
    let dir = temp_dir(dir);
    let csv = dir.join("metrics.csv");
    let mut args = vec![
        "simulate",
        "--iterations",
        "3",
        "--no-log",
        "--quiet",
        "--metrics-csv",
        csv.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&args);
    std::fs::read_to_string(&csv).unwrap()
}

fn assert_close_rel(a: &[f64], b: &[f64], rel: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= rel * y.abs(),
            "{what}[{i}]: {x} vs {y} (rel {})",
            (x - y).abs() / y.abs()
        );
    }
}

#[test]
fn simulate_with_the_thesis_urdf_gives_the_hand_models_metrics() {
    // With the thesis's plant effects off and on: friction and rotor inertia must land on the
    // imported plant as on the hand one, the +0.001 kg·m² offset on its input link.
    let effects = [
        "--viscous-nms-per-rad",
        "0.002",
        "--coulomb-nm",
        "0.005",
        "--rotor-inertia-kgm2",
        "1e-6",
    ];
    for (name, flags) in [("plain", &[][..]), ("effects", &effects[..])] {
        let hand = simulate(&format!("hand-{name}"), flags);
        let file = example("fourbar.urdf");
        let mut with_model = vec!["--model", file.as_str()];
        with_model.extend_from_slice(flags);
        let imported = simulate(&format!("urdf-{name}"), &with_model);
        for col in ["rms_rad", "max_abs_rad", "max_abs_tau_link_nm"] {
            let (a, b) = (column(&imported, col), column(&hand, col));
            assert_close_rel(&a, &b, 1e-9, &format!("{name} {col}"));
        }
        // And the run learned (not two identical failures): RMS falls.
        let rms = column(&hand, "rms_rad");
        assert!(rms[2] < 0.5 * rms[0], "{rms:?}");
    }
}

#[test]
fn model_file_in_the_configuration_is_relative_to_it_and_the_flag_overrides_it() {
    let dir = temp_dir("config-key");
    std::fs::copy(example("fourbar.xml"), dir.join("robot.xml")).unwrap();
    let cfg = dir.join("with-model.toml");
    std::fs::write(&cfg, "[model]\nfile = \"robot.xml\"\n").unwrap();
    let cfg = cfg.to_str().unwrap();
    // The printed effective configuration names the resolved file.
    let printed = String::from_utf8(ok(&["config", "--config", cfg]).stdout).unwrap();
    let resolved = dir.join("robot.xml");
    assert!(
        printed.contains(&format!("file = \"{}\"", resolved.display())),
        "{printed}"
    );
    let hand = simulate("cfg-hand", &[]);
    let from_cfg = simulate("cfg-model", &["--config", cfg]);
    assert_close_rel(
        &column(&from_cfg, "rms_rad"),
        &column(&hand, "rms_rad"),
        1e-9,
        "model.file",
    );
    // --model replaces the configuration's file: a slider-crank gives other numbers.
    let slider = example("slider_crank.urdf");
    let overridden = simulate("cfg-flag", &["--config", cfg, "--model", &slider]);
    assert_ne!(
        column(&overridden, "rms_rad")[0],
        column(&hand, "rms_rad")[0]
    );
    // The default configuration documents the key, commented out.
    let default = String::from_utf8(ok(&["config"]).stdout).unwrap();
    assert!(default.contains("[model]\n"), "{default}");
    assert!(default.contains("# file = \"fourbar.urdf\""), "{default}");
}

#[test]
fn inverse_dynamics_with_the_thesis_mjcf_equals_the_hand_models_csv() {
    let hand = String::from_utf8(ok(&["inverse-dynamics"]).stdout).unwrap();
    let file = example("fourbar.xml");
    let imported = String::from_utf8(ok(&["inverse-dynamics", "--model", &file]).stdout).unwrap();
    assert_eq!(hand.lines().next(), imported.lines().next(), "same header");
    for col in ["t", "theta1", "theta1d", "theta1dd"] {
        assert_eq!(column(&imported, col), column(&hand, col), "{col}");
    }
    for col in ["tau_link", "tau_motor"] {
        let (a, b) = (column(&imported, col), column(&hand, col));
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9, "{col}: max difference {worst} N·m");
    }
    // θ2 (relative to link 1) and θ3 (absolute) from the imported model's link angles, the
    // same angles up to whole turns.
    for col in ["theta2", "theta3"] {
        let (a, b) = (column(&imported, col), column(&hand, col));
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            let d = (x - y).rem_euclid(std::f64::consts::TAU);
            let d = d.min(std::f64::consts::TAU - d);
            assert!(d < 1e-9, "{col}[{i}]: {x} vs {y}");
        }
    }
}

#[test]
fn inverse_dynamics_of_the_slider_crank_gives_rod_angle_and_slider_travel() {
    // Offset slider-crank of examples/slider_crank.urdf: crank r = 50 mm, rod L = 150 mm,
    // slider on y = e = 10 mm; at crank angle θ the rod's absolute angle ψ satisfies
    // r sin θ + L sin ψ' = e with ψ' the rod direction from the crank pin towards the slider,
    // and the slider is at x = r cos θ + sqrt(L² − (e − r sin θ)²), travel x − x0.
    let file = example("slider_crank.urdf");
    let csv = String::from_utf8(ok(&["inverse-dynamics", "--model", &file]).stdout).unwrap();
    let (r, l, e) = (0.05_f64, 0.15_f64, 0.01_f64);
    let x0 = r + (l * l - e * e).sqrt();
    let theta1 = column(&csv, "theta1");
    let travel = column(&csv, "theta3");
    let rel = column(&csv, "theta2");
    for (i, th) in theta1.iter().enumerate() {
        let x = r * th.cos() + (l * l - (e - r * th.sin()).powi(2)).sqrt();
        assert!(
            (travel[i] - (x - x0)).abs() < 1e-9,
            "travel at θ1 = {th}: {}",
            travel[i]
        );
        // Direction of the rod from the crank pin to the slider, relative to the crank.
        let psi = (e - r * th.sin()).atan2(x - r * th.cos());
        let d = (rel[i] - (psi - th)).rem_euclid(std::f64::consts::TAU);
        assert!(
            d.min(std::f64::consts::TAU - d) < 1e-9,
            "rod at θ1 = {th}: {}",
            rel[i]
        );
    }
    assert!(column(&csv, "tau_link").iter().all(|t| t.is_finite()));
}

#[test]
fn the_slider_crank_runs_and_learns() {
    let file = example("slider_crank.urdf");
    let csv = simulate("slider", &["--model", &file]);
    let rms = column(&csv, "rms_rad");
    assert_eq!(rms.len(), 3);
    assert!(rms.iter().all(|r| r.is_finite() && *r > 0.0), "{rms:?}");
    assert!(rms[2] < 0.5 * rms[0], "RMS does not fall: {rms:?}");
}

/// `analyze --json` with `extra` flags, parsed.
fn analyze(extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["analyze", "--json", "--stride", "50"];
    args.extend_from_slice(extra);
    serde_json::from_slice(&ok(&args).stdout).unwrap()
}

#[test]
fn analyze_linearises_the_model_file() {
    let hand = analyze(&[]);
    let urdf = analyze(&["--model", &example("fourbar.urdf")]);
    let slider = analyze(&["--model", &example("slider_crank.urdf")]);
    let num = |v: &serde_json::Value, path: &[&str]| -> f64 {
        let mut x = v;
        for k in path {
            x = &x[*k];
        }
        x.as_f64().unwrap_or_else(|| panic!("{path:?} in {v}"))
    };
    // The imported thesis robot is the hand model to round-off, so its predictions match.
    for path in [
        &["first_rms_rad"][..],
        &["first_max_abs_rad"][..],
        &["lifted", "spectral_radius"][..],
        &["lifted", "norm2"][..],
        &["frequency", "max_gain_worst"][..],
    ] {
        let (a, b) = (num(&hand, path), num(&urdf, path));
        assert!(
            (a - b).abs() <= 1e-8 * a.abs(),
            "{path:?}: hand {a}, URDF {b}"
        );
    }
    // A different mechanism gives a different nominal cycle: the file is what is analysed.
    let (a, c) = (
        num(&hand, &["first_rms_rad"]),
        num(&slider, &["first_rms_rad"]),
    );
    assert!((a - c).abs() > 1e-3 * a, "hand {a}, slider-crank {c}");
}

#[test]
fn a_bad_model_file_exits_2_with_file_line_element_and_reason() {
    let dir = temp_dir("bad");
    let text = std::fs::read_to_string(example("fourbar.urdf"))
        .unwrap()
        .replace(
            "\"joint3\" type=\"continuous\"",
            "\"joint3\" type=\"hinge\"",
        );
    let bad = dir.join("bad.urdf");
    std::fs::write(&bad, text).unwrap();
    let bad = bad.to_str().unwrap();
    for cmd in [
        &[
            "simulate",
            "--iterations",
            "1",
            "--no-log",
            "--quiet",
            "--model",
            bad,
        ][..],
        &["inverse-dynamics", "--model", bad][..],
        &["analyze", "--model", bad][..],
    ] {
        let out = fourbar(cmd);
        assert_eq!(out.status.code(), Some(2), "{cmd:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{cmd:?}: one line, got {err}");
        assert!(
            lines[0].contains(&format!(
                "{bad}:95:3: <joint name=\"joint3\">: unknown joint type \"hinge\""
            )),
            "{cmd:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // A missing file, too.
    let out = fourbar(&["inverse-dynamics", "--model", "/nonexistent/robot.urdf"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("/nonexistent/robot.urdf: cannot read the file"),
        "{err}"
    );
}
