//! Interoperability of SDO Information over real frames on a veth pair, with two independent
//! masters: SOEM (through `pysoem`, whose `od` reads the object list, object and entry
//! descriptions) and KickCAT (its Python wheel `kickcat`, the master that asks for SDO
//! Information). Needs root, `ip` and the Python package; otherwise a test prints why it is
//! skipped and passes.
#![cfg(test)]

mod slave_common;
use slave_common::net::{Veth, serve_in_namespace, sh, veth_skip_reason};
use std::process::Command;
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};

/// Runs `script IFACE` against a fresh drive on a veth pair; its last stdout line, or why the
/// test cannot run here.
fn run_master(tag: &str, module: &str, script: &str) -> Result<String, String> {
    if let Some(why) = veth_skip_reason() {
        return Err(why.to_string());
    }
    if !sh(&["python3", "-c", &format!("import {module}")]) {
        return Err(format!(
            "python3 with {module} is missing (pip install {module})"
        ));
    }
    // One master at a time: SOEM and KickCAT each run with a real-time drive thread and a
    // real-time master beside it; both pairs together on a 2-core machine make each other's
    // frames miss the masters' few-ms timeouts, which is not what these tests look at.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let veth = Veth::new(tag).expect("create veth pair and namespace");
    let config = DriveConfig {
        clock: PlantClock::RealTime { max_step_s: 1e-3 },
        ..DriveConfig::default()
    };
    let drive = DriveHandle::new(
        VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))).unwrap(),
    );
    let server = serve_in_namespace(&veth, drive.clone());
    // As for SOEM in slave_soem.rs: the masters' frame timeouts are a few ms, so the Python
    // process gets a real-time priority where the machine allows it.
    let mut cmd = if sh(&["chrt", "--help"]) {
        let mut c = Command::new("chrt");
        c.args(["-f", "20", "python3"]);
        c
    } else {
        Command::new("python3")
    };
    let out = cmd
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
    Ok(stdout.lines().last().unwrap_or_default().to_string())
}

#[test]
fn soem_reads_the_object_dictionary() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/slave_soem_info.py");
    let line = match run_master("i", "pysoem", script) {
        Ok(l) => l,
        Err(why) => {
            eprintln!("SKIPPED soem_reads_the_object_dictionary: {why}");
            return;
        }
    };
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

#[test]
fn kickcat_reads_object_and_entry_descriptions() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/slave_kickcat_info.py");
    let line = match run_master("k", "kickcat", script) {
        Ok(l) => l,
        Err(why) => {
            eprintln!("SKIPPED kickcat_reads_object_and_entry_descriptions: {why}");
            return;
        }
    };
    eprintln!("KickCAT descriptions: {line}");
    // KickCAT's own decoding of our responses (its description strings).
    for want in [
        r#""1018": ["Identity object""#,
        "data type:    Identity",
        "object code:  RECORD",
        "max subindex: 4",
        r#""6041:0": ["Statusword""#,
        "object access:read(PreOP,SafeOP,OP), TxPDO",
        r#""6071:0": ["Target torque""#,
        "object access:read(PreOP,SafeOP,OP), write(PreOP,SafeOP,OP), RxPDO",
        "data type:    integer 16",
        r#""1018:1": ["Vendor ID""#,
    ] {
        assert!(line.contains(want), "{want} not in {line}");
    }
}
