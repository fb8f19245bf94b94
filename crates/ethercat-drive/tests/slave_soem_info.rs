//! Interoperability of SDO Information: SOEM (through `pysoem`, its `od` reads the object
//! list, object and entry descriptions) over real frames on a veth pair. Needs root, `ip`
//! and `pysoem`; otherwise the test prints why it is skipped and passes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod slave_common;
use ethercat_drive::slave::testing::InertiaPlant;
use ethercat_drive::slave::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};
use slave_common::net::{Veth, serve_in_namespace, sh, veth_skip_reason};
use std::process::Command;

#[test]
fn soem_reads_the_object_dictionary() {
    if let Some(why) = veth_skip_reason() {
        eprintln!("SKIPPED slave_soem_info: {why}");
        return;
    }
    if !sh(&["python3", "-c", "import pysoem"]) {
        eprintln!("SKIPPED slave_soem_info: python3 with pysoem is missing (pip install pysoem)");
        return;
    }
    let veth = Veth::new("i").expect("create veth pair and namespace");
    let config = DriveConfig {
        clock: PlantClock::RealTime { max_step_s: 1e-3 },
        ..DriveConfig::default()
    };
    let drive = DriveHandle::new(
        VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))).unwrap(),
    );
    let server = serve_in_namespace(&veth, drive.clone());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/slave_soem_info.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&veth.master_end)
        .output()
        .expect("run python3");
    drive.stop();
    let _ = server.join();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout.lines().last().unwrap_or_default();
    // Objects as SOEM decoded them: name, object code (7 VAR, 8 ARRAY, 9 RECORD), data type,
    // entries [name, data type, bit length, access] (pysoem lists entries for arrays and
    // records only).
    for want in [
        r#""6041": {"name": "Statusword", "code": 7, "type": 6, "entries": []}"#,
        r#""6071": {"name": "Target torque", "code": 7, "type": 3, "entries": []}"#,
        r#""1018": {"name": "Identity object", "code": 9, "type": 35, "entries": [["Number of entries", 5, 8, 7], ["Vendor ID", 7, 32, 7], ["Product code", 7, 32, 7], ["Revision number", 7, 32, 7], ["Serial number", 7, 32, 7]]}"#,
        r#""1c12": {"name": "Sync manager 2 PDO assignment", "code": 8, "type": 6"#,
        r#""1000": {"name": "Device type""#,
        r#""6077": {"name": "Torque actual value""#,
    ] {
        assert!(line.contains(want), "{want}\nnot in\n{line}");
    }
    eprintln!("SOEM object dictionary: {line}");
}
