//! The `fourbar` binary's commands end to end: `config` round trip, `inverse-dynamics` CSV,
//! `simulate` table, metrics CSV and log, `reproduce` table.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("fourbar-cli-commands-{}", std::process::id()))
        .join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn fourbar(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn config_prints_commented_toml_that_reads_back() {
    let out = fourbar(&["config"]);
    let text = String::from_utf8(out.stdout).unwrap();
    for section in [
        "[robot]",
        "[trajectory]",
        "[controller]",
        "[ilc]",
        "[simulation]",
        "[log]",
    ] {
        assert!(text.contains(section), "missing {section}");
    }
    // Every key line is preceded by a comment.
    let lines: Vec<&str> = text.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        if l.contains(" = ") && !l.starts_with('#') {
            assert!(lines[i - 1].starts_with('#'), "no comment before {l}");
        }
    }
    assert!(text.contains("d1_m = 0.06858"));
    assert!(text.contains("link1_inertia_offset_kgm2 = 0.001"));
    let dir = temp_dir("config");
    let p = dir.join("default.toml");
    std::fs::write(&p, &text).unwrap();
    let again = fourbar(&["config", "--config", p.to_str().unwrap()]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text);
}

#[test]
fn inverse_dynamics_csv_has_the_header_and_the_thesis_peak() {
    let dir = temp_dir("invdyn");
    let p = dir.join("id.csv");
    let out = fourbar(&["inverse-dynamics", "--output", p.to_str().unwrap()]);
    let summary = String::from_utf8(out.stdout).unwrap();
    assert!(summary.contains("peak |tau_link|"), "{summary}");
    let csv = std::fs::read_to_string(&p).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t,theta1,theta1d,theta1dd,theta2,theta3,tau_link,tau_motor")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // One 3-s cycle at 1 ms, both ends included.
    assert_eq!(rows.len(), 3001);
    assert!((rows[3000][0] - 3.0).abs() < 1e-12);
    let peak_motor = rows.iter().map(|r| r[7].abs()).fold(0.0, f64::max);
    // Thesis 5.1.1 / Fig 5.4: "the maximum absolute value of the required torque is less than
    // 0.04 N.m", compared with the motor's 128 mN·m, so motor side (docs/model.md); not zero either.
    assert!(peak_motor < 0.04 && peak_motor > 0.01, "peak {peak_motor}");
    for r in &rows {
        assert!((r[7] - r[6] / 4.0).abs() <= 1e-15 * r[6].abs().max(1.0));
    }
    // At rest (first dwell) no torque is needed.
    assert_eq!(rows[10][6], 0.0);
}

#[test]
fn inverse_dynamics_to_stdout_puts_the_peaks_on_stderr() {
    let out = fourbar(&["inverse-dynamics", "--period-s", "0.01", "--output", "-"]);
    let stdout = String::from_utf8(out.stdout).unwrap();
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stdout.lines().count(), 1 + 301);
    assert!(stderr.contains("peak |tau_motor|"), "{stderr}");
    assert!(!stdout.contains("peak"));
}

#[test]
fn simulate_prints_the_table_writes_metrics_and_a_log() {
    let dir = temp_dir("simulate");
    let csv = dir.join("m.csv");
    let logs = dir.join("runs");
    let out = fourbar(&[
        "simulate",
        "--iterations",
        "5",
        "--quiet",
        "--metrics-csv",
        csv.to_str().unwrap(),
        "--log-dir",
        logs.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8(out.stdout).unwrap();
    let table: Vec<&str> = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with(char::is_numeric))
        .collect();
    // Iterations 1, 2, 5 of the 1, 2, 5, 10, ... list.
    assert_eq!(table.len(), 3, "{stdout}");
    assert!(table[0].trim_start().starts_with("1 "));
    assert!(table[2].trim_start().starts_with("5 "));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("iteration,rms_rad,max_abs_rad")
    );
    let rms: Vec<f64> = lines
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(rms.len(), 5);
    assert!(rms[4] < 0.2 * rms[0], "{rms:?}");
    let log_line = stdout.lines().find(|l| l.starts_with("log: ")).unwrap();
    let path = log_line
        .trim_start_matches("log: ")
        .split(" (")
        .next()
        .unwrap();
    assert!(path.ends_with(".mcap"), "{log_line}");
    let log = fourbar::log::read::read_log(
        std::path::Path::new(path),
        &fourbar::log::read::ReadOptions::metrics_only(),
    )
    .unwrap();
    assert_eq!(log.iterations.len(), 5);
    assert!((log.iterations[0].rms_rad - rms[0]).abs() <= 1e-12 * rms[0]);
    assert!(log.config_toml.unwrap().contains("[simulation]"));
}

#[test]
fn reproduce_prints_one_row_per_thesis_case_and_writes_the_file() {
    let dir = temp_dir("reproduce");
    let p = dir.join("table.md");
    let out = fourbar(&[
        "reproduce",
        "--iterations",
        "2",
        "--output",
        p.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8(out.stdout).unwrap();
    let md = std::fs::read_to_string(&p).unwrap();
    assert!(stdout.contains(&md));
    let (thesis, beyond) = md.split_once("Beyond the thesis").unwrap();
    let rows = |t: &'static str, text: &str| -> Vec<String> {
        text.lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with(t))
            .map(str::to_owned)
            .collect()
    };
    let cells = |l: &str| l.matches('|').count();
    let thesis_rows = rows("| case", thesis);
    assert_eq!(thesis_rows.len(), 5, "{md}");
    assert!(thesis_rows[0].contains("CT alone, exact model"));
    assert!(thesis_rows[4].contains("PD-type kp = kd = 0.2"));
    // Every row has the same number of cells as its header (no stray `|` in a cell).
    let header = thesis.lines().find(|l| l.starts_with("| case")).unwrap();
    assert!(
        thesis_rows.iter().all(|r| cells(r) == cells(header)),
        "{md}"
    );
    // Four laws, three controller models each.
    let beyond_rows = rows("| law", beyond);
    assert_eq!(beyond_rows.len(), 12, "{md}");
    let header = beyond.lines().find(|l| l.starts_with("| law")).unwrap();
    assert!(
        beyond_rows.iter().all(|r| cells(r) == cells(header)),
        "{md}"
    );
    assert!(beyond_rows[0].starts_with("| thesis P (kp 0.05) | I1 + 0.001"));
    assert!(beyond_rows[11].starts_with("| norm-optimal | inertia +50 %"));
    let only = fourbar(&["reproduce", "--iterations", "1", "--thesis-only"]);
    let only = String::from_utf8(only.stdout).unwrap();
    assert!(only.contains("| CT alone, exact model") && !only.contains("Beyond the thesis"));
    assert!(md.contains("SerialPosition") && md.contains("Rk8") && md.contains("Continuous"));
}

#[test]
fn example_configurations_are_valid() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples");
    for name in [
        "thesis.toml",
        "plant-effects.toml",
        "exact-model.toml",
        "inertia-minus-50.toml",
    ] {
        let p = root.join(name);
        fourbar(&["config", "--config", p.to_str().unwrap()]);
    }
    // The thesis example is the commented default, byte for byte.
    let text = std::fs::read_to_string(root.join("thesis.toml")).unwrap();
    let out = fourbar(&["config"]);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), text);
}
