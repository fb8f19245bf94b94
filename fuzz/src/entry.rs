//! What each fuzz target feeds its bytes to. Every function must return normally for any
//! input: a panic, an abort, a hang or unbounded memory is a bug in the code under test.
//!
//! Shared by the cargo-fuzz targets (fuzz/fuzz_targets) and the stable regression replay in
//! the main workspace (tests/fuzz_regressions.rs), so both run exactly the same code.

use ethercat_drive::master::MasterConfig;
use ethercat_drive::pdo::{CstInputs, CstOutputs};
use ethercat_drive::units::DriveUnits;
use std::path::Path;
use virtual_drive::testing::{InertiaPlant, bring_to_op_cst};
use virtual_drive::{DriveConfig, PlantClock, VirtualDrive};

/// Ethernet header every fuzzed EtherCAT payload is sent behind: broadcast destination,
/// ethercrab's source address, EtherType 0x88A4 (the drive ignores any other EtherType).
pub const ETHERNET_HEADER: [u8; 14] = [
    0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x88, 0xA4,
];

/// Largest EtherCAT payload of one standard Ethernet frame.
pub const MAX_PAYLOAD: usize = 1500;

/// The input format of [`drive_frames`]: a mode byte, then frames, each as a u16 LE length,
/// a time-step byte and that many payload bytes (after the Ethernet header).
pub fn encode_frames(mode: u8, frames: &[(u8, Vec<u8>)]) -> Vec<u8> {
    let mut out = vec![mode];
    for (dt, payload) in frames {
        out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
        out.push(*dt);
        out.extend_from_slice(payload);
    }
    out
}

/// Mode bits of [`drive_frames`].
pub mod mode {
    /// 32-byte mailboxes (else 128).
    pub const SMALL_MAILBOX: u8 = 0x01;
    /// Distributed clocks implemented.
    pub const DC: u8 = 0x02;
    /// 4-byte SII reads (else 8).
    pub const SII_4_BYTES: u8 = 0x04;
    /// Start in OP with the CST mapping (else a freshly powered drive in INIT).
    pub const START_IN_OP: u8 = 0x08;
    /// Real-time plant clock (else lock-step).
    pub const REAL_TIME: u8 = 0x10;
}

/// Frames a peer on the segment sends to the virtual drive, in order, with time passing
/// between them (the step byte b means b² µs, up to 65 ms: enough to reach the SM watchdog).
pub fn drive_frames(data: &[u8]) {
    let Some((&m, mut rest)) = data.split_first() else {
        return;
    };
    let config = DriveConfig {
        mailbox_bytes: if m & mode::SMALL_MAILBOX != 0 {
            32
        } else {
            128
        },
        distributed_clocks: m & mode::DC != 0,
        sii_read_8_bytes: m & mode::SII_4_BYTES == 0,
        clock: if m & mode::REAL_TIME != 0 {
            PlantClock::RealTime { max_step_s: 1e-3 }
        } else {
            PlantClock::Lockstep { dt_s: 1e-3 }
        },
        ..DriveConfig::default()
    };
    let Ok(mut drive) = VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))) else {
        return;
    };
    let mut now: u64 = 1_000_000;
    if m & mode::START_IN_OP != 0 && bring_to_op_cst(&mut drive, now).is_err() {
        // The bring-up of a fresh drive refused: a bug, whatever the input.
        #[allow(clippy::panic)]
        {
            panic!("bring-up to OP failed on a fresh drive");
        }
    }
    now += 10_000_000;
    let mut frame = Vec::with_capacity(ETHERNET_HEADER.len() + MAX_PAYLOAD);
    while rest.len() >= 3 {
        let len = usize::from(u16::from_le_bytes([rest[0], rest[1]])).min(MAX_PAYLOAD);
        let dt = u64::from(rest[2]);
        rest = &rest[3..];
        let take = len.min(rest.len());
        frame.clear();
        frame.extend_from_slice(&ETHERNET_HEADER);
        frame.extend_from_slice(&rest[..take]);
        rest = &rest[take..];
        now += dt * dt * 1000;
        let _ = drive.process_frame(&mut frame, now);
    }
    drive.tick(now + 1_000_000_000);
    let _ = drive.status();
}

fn f64_at(data: &[u8], i: usize) -> f64 {
    let mut b = [0u8; 8];
    for (k, x) in b.iter_mut().enumerate() {
        *x = data.get(i * 8 + k).copied().unwrap_or(0);
    }
    f64::from_le_bytes(b)
}

/// The master's side of process data: a 14-byte input image as a drive (or anything on the
/// wire) returns it, the output image, and the unit conversions the master applies to them
/// with units from the EtherCAT configuration (validated first, as the master does).
pub fn master_inputs(data: &[u8]) {
    let inputs = CstInputs::unpack(data);
    let _ = CstOutputs::unpack(data.get(CstInputs::LEN..).unwrap_or(&[]));
    let tail = data.get(CstInputs::LEN + CstOutputs::LEN..).unwrap_or(&[]);
    let flags = tail.first().copied().unwrap_or(0);
    let tail = tail.get(1..).unwrap_or(&[]);
    let units = DriveUnits {
        transmission_ratio: f64_at(tail, 0),
        counts_per_motor_turn: f64_at(tail, 1),
        torque_basis_mnm: f64_at(tail, 2),
        zero_offset_counts: f64_at(tail, 3).to_bits() as i32,
        inverted: flags & 1 != 0,
    };
    let units = if units.validate().is_ok() {
        units
    } else {
        DriveUnits::default()
    };
    if let Ok(i) = inputs {
        let _ = i.statusword.state();
        let _ = units.counts_to_link_rad(i.position_counts);
        let _ = units.counts_per_s_to_link_rad_s(i.velocity_counts_per_s);
        let _ = units.per_mille_to_link_nm(i.torque_actual_per_mille);
    }
    let tau = f64_at(tail, 4);
    let limit = u16::from_le_bytes([flags, tail.get(40).copied().unwrap_or(0)]);
    let _ = units.link_nm_to_command(tau, limit);
    let _ = units.link_rad_to_counts(tau);
    let _ = units.link_rad_s_to_counts_per_s(tau);
}

/// URDF or MJCF text, imported as `fourbar validate-model FILE` does (format detected from
/// the root element).
pub fn model_import(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(model) = prototype::load_str(text, "fuzz-input") {
        // What validate-model does next: evaluate the imported model.
        let _ = model.evaluate(0.0, 0.0);
        let _ = model.evaluate(1.0, -2.0);
    }
}

/// The main configuration file (`--config`): parse, then the checks every command runs.
pub fn config_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = fourbar::Config::from_toml_str(text, "fuzz-input") {
        let _ = cfg.validate();
    }
}

/// The EtherCAT configuration file (`--ethercat-config`): parse, then the master's checks.
pub fn ethercat_config_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = toml::from_str::<MasterConfig>(text) {
        let _ = cfg.validate();
    }
}

/// An MCAP run log as `fourbar report` and Python `read_log` read it: every record decoded,
/// then the report printed (into memory).
pub fn mcap_read(data: &[u8]) {
    let options = fourbar::log::read::ReadOptions::default();
    if let Ok(log) = fourbar::log::read::parse_log(Path::new("fuzz-input.mcap"), data, &options) {
        let report = fourbar::log::report::Report { log };
        let mut out = Vec::new();
        let _ = report.print(&mut out, true);
    }
}

/// A target's entry function.
pub type Target = fn(&[u8]);

/// Every target by name, for the replay of stored inputs.
pub const TARGETS: [(&str, Target); 6] = [
    ("drive_frames", drive_frames),
    ("master_inputs", master_inputs),
    ("model_import", model_import),
    ("config_toml", config_toml),
    ("ethercat_config_toml", ethercat_config_toml),
    ("mcap_read", mcap_read),
];
