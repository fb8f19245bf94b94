//! `validate-model` through its entry point (`fourbar_cli::cli::validate_model_cmd::run`):
//! passes on the thesis files, fails loudly (exit code 1, clear message) on a model that
//! differs, exit code 2 on a bad file or option.
#![allow(missing_docs)]
#![cfg(test)]

use std::path::PathBuf;

use fourbar_cli::cli::validate_model_cmd::{CliError, ValidateModelArgs, run};

fn example(name: &str) -> String {
    format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("prototype-validate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn args(file: PathBuf) -> ValidateModelArgs {
    ValidateModelArgs {
        file,
        tolerance_nm: 1e-9,
        period_s: 1e-3,
        csv: None,
    }
}

fn perturbed(from: &str, to: &str, name: &str) -> PathBuf {
    let text = std::fs::read_to_string(example("fourbar.urdf")).unwrap();
    assert_eq!(text.matches(from).count(), 1);
    let path = temp(name);
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

#[test]
fn thesis_files_pass_and_write_the_csv() {
    for file in ["fourbar.urdf", "fourbar.xml"] {
        let csv = temp(&format!("{file}.csv"));
        let a = ValidateModelArgs {
            csv: Some(csv.clone()),
            ..args(example(file).into())
        };
        let report = run(&a).unwrap();
        assert!(report.passed());
        assert!(report.max_abs_difference_nm < 1e-9);
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some(
                "t_s,theta1_rad,theta1d_rad_s,theta1dd_rad_s2,tau_imported_nm,tau_hand_nm,difference_nm"
            )
        );
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 3001);
        for r in &rows {
            assert_eq!(r.len(), 7);
            assert_eq!(r[6], r[4] - r[5]);
            assert!(r[6].abs() < 1e-9);
        }
        // The move 0 → π happens between 0.5 s and 1 s: torque there, none in the dwells.
        assert!(rows[750][5].abs() > 1e-3);
        assert_eq!(rows[250][5], 0.0);
    }
}

#[test]
fn a_different_model_fails_loudly() {
    // m2 off by 4 %: the torques differ by far more than 1e-9 N·m.
    let path = perturbed(
        r#"<mass value="0.166"/>"#,
        r#"<mass value="0.1726"/>"#,
        "heavy.urdf",
    );
    let e = run(&args(path)).unwrap_err();
    assert_eq!(e.exit_code(), 1);
    let msg = e.to_string();
    assert!(msg.starts_with("VALIDATION FAILED"), "{msg}");
    match e {
        CliError::Mismatch(r) => {
            assert!(
                r.max_abs_difference_nm > 1e-4,
                "{}",
                r.max_abs_difference_nm
            );
            assert!(r.ratios_agree());
        }
        e => panic!("{e:?}"),
    }
    // The same file passes a tolerance above its difference.
    let loose = ValidateModelArgs {
        tolerance_nm: 1.0,
        ..args(temp("heavy.urdf"))
    };
    assert!(run(&loose).is_ok());
}

#[test]
fn a_different_transmission_ratio_fails() {
    let path = perturbed(
        "<mechanicalReduction>4<",
        "<mechanicalReduction>5<",
        "ratio.urdf",
    );
    let e = run(&args(path)).unwrap_err();
    assert_eq!(e.exit_code(), 1);
    assert!(e.to_string().contains("transmission ratio 5"), "{e}");
}

#[test]
fn another_mechanism_is_not_the_thesis_robot() {
    let e = run(&args(example("slider_crank.urdf").into())).unwrap_err();
    assert_eq!(e.exit_code(), 1);
}

#[test]
fn bad_input_exits_with_2() {
    let path = perturbed(
        r#"<joint name="joint3" type="continuous">"#,
        r#"<joint name="joint3" type="spherical">"#,
        "bad.urdf",
    );
    let e = run(&args(path.clone())).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains(&path.display().to_string()));
    assert!(e.to_string().contains("unknown joint type \"spherical\""));
    let neg = ValidateModelArgs {
        tolerance_nm: -1.0,
        ..args(example("fourbar.urdf").into())
    };
    assert_eq!(run(&neg).unwrap_err().exit_code(), 2);
}
