//! `fourbar sweep`: the CSV it writes (a header, one row per run in run index order, a failed
//! run as a row) and the one-line errors, exit code 2, for a spec or an output it refuses.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;
use std::process::{Command, Output};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("fourbar-sweep-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fourbar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .args(args)
        .output()
        .unwrap()
}

const SPEC: &str = r#"
[base.simulation]
iterations = 20
[base.ilc.watchdog]
enabled = false
[grid]
"ilc.kp" = [0.2, 50.0]
"controller.model_error.inertia_scale" = [0.8, 1.0, 1.25]
"#;

#[test]
fn writes_one_row_per_run_in_index_order() {
    let spec = dir().join("grid.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let csv = dir().join("grid.csv");
    let out = fourbar(&[
        "sweep",
        spec.to_str().unwrap(),
        "--output",
        csv.to_str().unwrap(),
        "--threads",
        "2",
        "--iterations",
        "5",
        "--quiet",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[..4],
        [
            "run",
            "ilc.kp",
            "controller.model_error.inertia_scale",
            "completed_iterations"
        ]
    );
    assert_eq!(*header.last().unwrap(), "error");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string());
        assert_eq!(r[1], if i < 3 { "0.2" } else { "50.0" });
        assert_eq!(r[2], ["0.8", "1.0", "1.25"][i % 3]);
        let ok = r[col("error")].is_empty();
        // --iterations overrides the base's 20.
        if ok {
            assert_eq!(r[col("completed_iterations")], "5");
        }
        assert_eq!(
            r[col("diverged")],
            if i < 3 { "false" } else { "true" },
            "{r:?}"
        );
    }
    // The huge gain fails in the simulation: a row with its reason, not a failed sweep.
    assert!(
        rows[3..]
            .iter()
            .any(|r| r[col("error")].contains("simulation failed")),
        "{rows:?}"
    );
    assert!(stderr.contains("of 6 runs failed"), "{stderr}");
}

fn refused(spec_text: &str, output: &str) -> String {
    let spec = dir().join("bad.toml");
    std::fs::write(&spec, spec_text).unwrap();
    let out = fourbar(&["sweep", spec.to_str().unwrap(), "--output", output]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    lines[0].to_owned()
}

#[test]
fn a_bad_spec_or_output_is_one_line_and_exit_2() {
    let csv = dir().join("never.csv");
    let csv = csv.to_str().unwrap();
    let msg = refused("[grid]\n\"ilc.kpp\" = [0.1]\n", csv);
    assert!(
        msg.contains("bad.toml") && msg.contains("`ilc.kpp`"),
        "{msg}"
    );
    let msg = refused("[grid]\n\"ilc.law\" = [\"nope\"]\n", csv);
    assert!(msg.contains("`ilc.law`") && msg.contains("nope"), "{msg}");
    let msg = refused("[grid\n", csv);
    assert!(msg.contains("bad.toml:1"), "{msg}");
    assert!(
        !std::path::Path::new(csv).exists(),
        "nothing written for a refused spec"
    );
    let parquet = dir().join("x.parquet");
    let msg = refused(SPEC, parquet.to_str().unwrap());
    assert!(msg.contains("python -m fourbar.sweep"), "{msg}");
    let msg = refused(SPEC, "rows.txt");
    assert!(msg.contains(".csv"), "{msg}");
}
