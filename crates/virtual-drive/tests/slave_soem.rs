//! Interoperability: SOEM (the widely used C master, through the `pysoem` package) finds the
//! virtual drive over real Ethernet frames on a veth pair, maps its PDOs, brings it to OP
//! and runs CST. The drive's end of the pair lives in a network namespace the test makes
//! (and removes). Needs root, `ip` and `pysoem`; otherwise the test prints why it is
//! skipped and passes.
#![cfg(test)]

mod slave_common;
use slave_common::net::{Veth, serve_in_namespace, sh, veth_skip_reason};
use std::process::Command;
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};

/// Why the test cannot run here, if it cannot.
fn skip_reason() -> Option<&'static str> {
    if let Some(why) = veth_skip_reason() {
        return Some(why);
    }
    if !sh(&["python3", "-c", "import pysoem"]) {
        return Some("python3 with pysoem is missing (pip install pysoem)");
    }
    None
}

/// One SOEM session against a fresh drive; `Err` carries everything needed to diagnose it.
fn soem_session(veth: &Veth, base: &DriveConfig) -> Result<(String, u64), String> {
    let dc = base.distributed_clocks;
    let config = DriveConfig {
        // SOEM runs at its own pace; the drive runs on its own clock.
        clock: PlantClock::RealTime { max_step_s: 1e-3 },
        ..base.clone()
    };
    let drive = DriveHandle::new(
        VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))).unwrap(),
    );
    let server = serve_in_namespace(veth, drive.clone());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/slave_soem.py");
    let mut cmd = if sh(&["chrt", "--help"]) {
        // Same reason as the server thread: SOEM's 2 ms reply timeouts.
        let mut c = Command::new("chrt");
        c.args(["-f", "20", "python3"]);
        c
    } else {
        Command::new("python3")
    };
    cmd.arg(script).arg(&veth.master_end);
    if dc {
        cmd.arg("dc");
    }
    let out = cmd.output().map_err(|e| format!("run python3: {e}"))?;
    drive.stop();
    let answered = server.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        return Err(format!(
            "SOEM run failed: {stdout}\n{stderr}\nserver: {answered:?}\ndrive: {:?}",
            drive.status()
        ));
    }
    let line = stdout.lines().last().unwrap_or_default().to_string();
    Ok((line, answered?))
}

fn run_soem(tag: &str, config: &DriveConfig) {
    if let Some(why) = skip_reason() {
        eprintln!("SKIPPED slave_soem: {why}");
        return;
    }
    let veth = Veth::new(tag).expect("create veth pair and namespace");
    // SOEM gives most replies 2 ms; on a heavily loaded CI box a reply can miss that. One
    // retry with a fresh drive; a real incompatibility fails both times.
    let (line, answered) = match soem_session(&veth, config) {
        Ok(r) => r,
        Err(first) => {
            eprintln!("slave_soem: first attempt failed, retrying once:\n{first}");
            soem_session(&veth, config).unwrap_or_else(|e| panic!("{e}"))
        }
    };
    assert!(answered > 500, "frames answered: {answered}");
    // The JSON line, checked field by field.
    for want in [
        "\"slaves\": 1",
        "\"man\": 154",
        "\"id\": 15729666",
        "\"name\": \"fourbar virtual servo\"",
        "\"outputs\": 6",
        "\"inputs\": 14",
        "\"device_type\": 131474",
        "\"rated_torque\": 128",
        "\"device_name\": \"fourbar virtual servo\"",
        "\"abort\": 100794368",
        "\"op\": true",
        "\"expected_wkc\": 3",
        "\"mode\": 10",
        "\"torque\": 400",
        "\"init\": true",
    ] {
        assert!(line.contains(want), "{want} not in {line}");
    }
    eprintln!("SOEM summary: {line}, frames answered {answered}");
}

#[test]
fn soem_brings_virtual_drive_to_op_over_veth() {
    run_soem(
        "n",
        &DriveConfig {
            distributed_clocks: false,
            ..DriveConfig::default()
        },
    );
}

#[test]
fn soem_with_distributed_clocks() {
    run_soem("d", &DriveConfig::default());
}

/// 32-byte mailboxes (every SDO of the bring-up through them, the 21-byte device name in
/// segments) and 4-byte SII reads.
#[test]
fn soem_with_small_mailbox_and_4_byte_sii_reads() {
    run_soem(
        "s",
        &DriveConfig {
            mailbox_bytes: 32,
            sii_read_8_bytes: false,
            ..DriveConfig::default()
        },
    );
}
