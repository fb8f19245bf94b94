//! `fourbar validate-model` end to end: exit status, summary and CSV of the real binary.
#![allow(missing_docs)]
#![cfg(test)]

use std::process::Command;

fn fourbar() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fourbar"))
}

fn example(name: &str) -> String {
    format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn thesis_files_pass_with_exit_code_0() {
    for file in ["fourbar.urdf", "fourbar.xml"] {
        let out = fourbar()
            .args(["validate-model", &example(file)])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("PASS"), "{stdout}");
        assert!(stdout.contains("3001 samples"), "{stdout}");
    }
}

#[test]
fn csv_goes_to_stdout_with_the_summary_on_stderr() {
    let out = fourbar()
        .args(["validate-model", &example("fourbar.urdf"), "--csv", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let csv = String::from_utf8(out.stdout).unwrap();
    assert_eq!(csv.lines().count(), 3002);
    assert!(csv.starts_with("t_s,theta1_rad,"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("PASS"));
}

#[test]
fn a_different_mechanism_fails_with_exit_code_1() {
    let out = fourbar()
        .args(["validate-model", &example("slider_crank.urdf")])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("VALIDATION FAILED"), "{stderr}");
}

#[test]
fn a_bad_file_fails_with_exit_code_2_and_its_line() {
    let text = std::fs::read_to_string(example("fourbar.urdf"))
        .unwrap()
        .replace(
            r#"<joint name="joint2" type="continuous">"#,
            r#"<joint name="joint2" type="spring">"#,
        );
    let path = std::env::temp_dir().join(format!("fourbar-bad-{}.urdf", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out = fourbar()
        .args(["validate-model", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(":87:3: <joint name=\"joint2\">: unknown joint type \"spring\""),
        "{stderr}"
    );
}
