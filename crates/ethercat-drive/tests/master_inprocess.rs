//! The master against the virtual drive, in process (no socket, no privileges): bring-up to
//! OP + operation enabled, cyclic exchange checked against hand-derived motion, and every
//! fault the policy handles, each ending in the stated safe state with a readable reason.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ethercat_drive::cia402::{ModeOfOperation, PowerState};
use ethercat_drive::error::{AlState, Error};
use ethercat_drive::master::{Master, MasterConfig, Transport};
use ethercat_drive::slave::testing::InertiaPlant;
use ethercat_drive::slave::{DriveConfig, DriveHandle, Fault, VirtualDrive, inprocess};

const J_KGM2: f64 = 1e-3;

fn bus(drive_cfg: DriveConfig, master_cfg: MasterConfig) -> Result<(Master, DriveHandle), Error> {
    let plant = Box::new(InertiaPlant::new(J_KGM2, 4.0));
    let drive = DriveHandle::new(VirtualDrive::new(drive_cfg, plant).unwrap());
    let d = drive.clone();
    let transport = Transport::custom(move |tx, rx| {
        inprocess::run(tx, rx, &[d])
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    Master::start(master_cfg, transport).map(|m| (m, drive))
}

fn fast_config() -> MasterConfig {
    MasterConfig {
        // In process the plant runs in lock-step with the frames: no need to wait a period.
        cycle_period_s: 1e-4,
        state_timeout_s: 2.0,
        ..MasterConfig::default()
    }
}

#[test]
fn reaches_op_and_operation_enabled_in_cst() {
    let (master, drive) = bus(DriveConfig::default(), fast_config()).unwrap();
    let fb = master.last_feedback();
    assert_eq!(fb.state, PowerState::OperationEnabled);
    assert_eq!(fb.inputs.mode_display, ModeOfOperation::CyclicSyncTorque);
    // Without distributed clocks no frame reads a DC time.
    assert!(fb.dc.is_none());
    assert_eq!(master.info().rated_torque_mnm, Some(128));
    let st = drive.status().unwrap();
    assert_eq!(st.al_state, AlState::Op);
    assert_eq!(st.power_state, PowerState::OperationEnabled);
    // The PDO assignment was written subindex by subindex and read back by the drive.
    let r = drive.with(|d| d.read_object(0x1C12, 1)).unwrap().unwrap();
    assert_eq!(r, 0x1602u16.to_le_bytes());
    let r = drive.with(|d| d.read_object(0x1C13, 2)).unwrap().unwrap();
    assert_eq!(r, 0x1A11u16.to_le_bytes());
    let report = master.stop(None);
    assert!(report.reason.is_none());
    assert!(report.disabled, "{report}");
    assert_eq!(report.final_al_state, Some(AlState::Init), "{report}");
    assert!(report.transport_ended, "{report}");
    let st = drive.status().unwrap();
    assert_eq!(st.power_state, PowerState::SwitchOnDisabled);
    assert_eq!(st.al_state, AlState::Init);
}

/// Constant link torque on a pure inertia: θ(t) = ½ (τ/J) t², checked through the counts.
#[test]
fn constant_torque_moves_the_inertia_as_derived_by_hand() {
    let (mut master, _drive) = bus(DriveConfig::default(), fast_config()).unwrap();
    let u = *master.units();
    // 0.0512 N·m at the link = 0.0128 N·m at the motor = exactly 100 ‰ of 128 mN·m.
    let tau = 0.0512;
    let dt = 1e-3; // the virtual drive's lock-step period (DriveConfig::default)
    let steps = 200;
    let mut fb = master.last_feedback();
    for _ in 0..=steps {
        fb = master.cycle(tau).unwrap();
        assert_eq!(fb.command.per_mille, 100);
    }
    // The reply to frame k carries the state after k−1 torque steps (one-sample bus delay):
    // after `steps + 1` frames, `steps` steps of τ have acted.
    let t = steps as f64 * dt;
    let theta = 0.5 * tau / J_KGM2 * t * t;
    assert!(
        (fb.theta_rad - theta).abs() <= u.position_quantum_rad(),
        "θ {} vs {theta}",
        fb.theta_rad
    );
    let omega = tau / J_KGM2 * t;
    assert!((fb.theta_rad_s - omega).abs() <= 2.0 * u.position_quantum_rad() / 1.0);
    assert!((fb.torque_actual_link_nm - tau).abs() < 1e-12);
    let report = master.stop(None);
    assert!(report.safe() && report.disabled, "{report}");
}

#[test]
fn torque_limit_is_enforced_by_the_master() {
    let cfg = MasterConfig {
        torque_limit_per_mille: 250,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    // 1 N·m link = 1953 ‰ requested; clipped to 250 ‰ (0.128 N·m link).
    let fb = master.cycle(1.0).unwrap();
    assert_eq!(fb.command.per_mille, 250);
    assert!(fb.command.saturated);
    // The drive's own limit 0x6072 was set to the same value.
    let r = drive.with(|d| d.read_object(0x6072, 0)).unwrap().unwrap();
    assert_eq!(r, 250u16.to_le_bytes());
    assert_eq!(master.counters().torque_limited, 1);
    let nan = master.cycle(f64::NAN).unwrap_err();
    assert_eq!(nan.to_string(), "link torque is not finite");
    let report = master.stop(Some(nan));
    assert!(report.safe(), "{report}");
}

#[test]
fn dropped_frames_within_tolerance_are_counted_and_ridden_out() {
    let cfg = MasterConfig {
        max_consecutive_bad_cycles: 5,
        cycle_timeout_s: 0.005,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    master.cycle(0.0).unwrap();
    drive.inject(Fault::DropFrames { frames: 3 }).unwrap();
    let mut stale = 0;
    for _ in 0..10 {
        let fb = master.cycle(0.0).unwrap();
        stale += usize::from(!fb.fresh);
    }
    assert_eq!(stale, 3);
    let c = master.counters();
    assert_eq!(
        (c.lost_frames, c.wkc_errors, c.max_consecutive_bad),
        (3, 0, 3)
    );
    let report = master.stop(None);
    assert!(report.reason.is_none() && report.disabled, "{report}");
    assert!(report.to_string().contains("lost frames: 3"), "{report}");
}

#[test]
fn dropped_frames_beyond_tolerance_stop_with_a_readable_reason() {
    let cfg = MasterConfig {
        max_consecutive_bad_cycles: 2,
        cycle_timeout_s: 0.005,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    drive.inject(Fault::DropReplies { frames: 3 }).unwrap();
    assert!(master.cycle(0.0).is_ok());
    assert!(master.cycle(0.0).is_ok());
    let err = master.cycle(0.0).unwrap_err();
    let text = err.to_string();
    assert!(
        text.starts_with("3 consecutive bad process-data cycles (tolerated: 2); last: no answer"),
        "{text}"
    );
    // The stop sequence then runs on a healthy link again.
    let report = master.stop(Some(err));
    assert!(report.quick_stopped && report.disabled, "{report}");
    assert_eq!(report.final_al_state, Some(AlState::Init));
    assert_eq!(
        drive.status().unwrap().power_state,
        PowerState::SwitchOnDisabled
    );
}

#[test]
fn wrong_working_counter_is_detected_tolerated_then_fatal() {
    let cfg = MasterConfig {
        max_consecutive_bad_cycles: 3,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    drive
        .inject(Fault::CorruptWorkingCounter { frames: 2 })
        .unwrap();
    for _ in 0..5 {
        master.cycle(0.0).unwrap();
    }
    assert_eq!(master.counters().wkc_errors, 2);
    drive
        .inject(Fault::CorruptWorkingCounter { frames: 100 })
        .unwrap();
    let err = loop {
        if let Err(e) = master.cycle(0.0) {
            break e;
        }
    };
    assert_eq!(
        err.to_string(),
        "4 consecutive bad process-data cycles (tolerated: 3); last: working counter 0, expected 3"
    );
    drive
        .inject(Fault::CorruptWorkingCounter { frames: 0 })
        .unwrap();
    let report = master.stop(Some(err));
    assert!(report.disabled, "{report}");
}

#[test]
fn drive_fault_is_decoded_and_reset_on_stop() {
    let (mut master, drive) = bus(DriveConfig::default(), fast_config()).unwrap();
    master.cycle(0.01).unwrap();
    drive.inject(Fault::Drive { error_code: 0x2310 }).unwrap();
    let err = loop {
        if let Err(e) = master.cycle(0.01) {
            break e;
        }
    };
    assert!(
        err.to_string()
            .starts_with("drive error 0x2310: continuous over-current (statusword 0x"),
        "{err}"
    );
    let report = master.stop(Some(err));
    // The stop sequence sends the fault-reset edge, then "disable voltage".
    assert!(report.disabled, "{report}");
    assert_eq!(report.final_power_state, PowerState::SwitchOnDisabled);
    let st = drive.status().unwrap();
    assert_eq!(st.power_state, PowerState::SwitchOnDisabled);
    assert_eq!(st.tau_link_nm, 0.0);
}

#[test]
fn watchdog_expiry_stops_with_the_al_status_code() {
    let (mut master, drive) = bus(DriveConfig::default(), fast_config()).unwrap();
    master.cycle(0.01).unwrap();
    // The master stalls for longer than the SM watchdog (100 ms by default).
    std::thread::sleep(std::time::Duration::from_millis(300));
    let err = master.cycle(0.01).unwrap_err();
    assert_eq!(
        err.to_string(),
        "drive in AL state SAFE-OP, expected OP; AL status code 0x001b: sync manager watchdog"
    );
    let st = drive.status().unwrap();
    assert!(!st.power_state.torque_possible(), "{:?}", st.power_state);
    let report = master.stop(Some(err));
    assert!(report.safe(), "{report}");
    assert_eq!(report.final_al_state, Some(AlState::Init), "{report}");
}

#[test]
fn link_loss_stops_and_the_drive_watchdog_takes_torque_off() {
    let cfg = MasterConfig {
        max_consecutive_bad_cycles: 3,
        cycle_timeout_s: 0.005,
        stop_timeout_s: 0.3,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    master.cycle(0.01).unwrap();
    drive.inject(Fault::LinkDown).unwrap();
    let err = loop {
        if let Err(e) = master.cycle(0.01) {
            break e;
        }
    };
    assert!(
        err.to_string()
            .starts_with("4 consecutive bad process-data cycles (tolerated: 3); last: no answer"),
        "{err}"
    );
    let report = master.stop(Some(err));
    // The master cannot confirm anything over a dead link, and says so.
    assert_eq!(report.final_al_state, None, "{report}");
    assert!(!report.stop_errors.is_empty(), "{report}");
    // The drive's own SM watchdog takes the power stage off.
    // (In process the drive's clock advances when it is ticked; the bus thread that did so
    // has ended with the master.)
    std::thread::sleep(std::time::Duration::from_millis(250));
    drive.tick().unwrap();
    let st = drive.status().unwrap();
    assert_ne!(st.al_state, AlState::Op);
    assert!(!st.power_state.torque_possible(), "{:?}", st.power_state);
    drive.inject(Fault::LinkUp).unwrap();
    drive.stop();
}

#[test]
fn distributed_clocks_bring_up_and_cycle() {
    let cfg = MasterConfig {
        distributed_clocks: true,
        // SYNC0 at the drive's 1 ms cycle (it refuses a SYNC0 faster than it can follow).
        cycle_period_s: 1e-3,
        ..fast_config()
    };
    let plant = Box::new(InertiaPlant::new(J_KGM2, 4.0));
    let drive = DriveHandle::new(VirtualDrive::new(DriveConfig::default(), plant).unwrap());
    let d = drive.clone();
    let transport = Transport::custom(move |tx, rx| {
        inprocess::run(tx, rx, &[d])
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    let mut master = match Master::start(cfg, transport) {
        Ok(m) => m,
        Err(e) => panic!("{e}; drive: {:?}", drive.status().unwrap()),
    };
    assert!(master.info().distributed_clocks);
    let mut last_time = 0;
    for _ in 0..20 {
        let fb = master.cycle(0.0).unwrap();
        assert!(fb.fresh);
        // Each frame read the drive's DC system time: advancing, and where it fell in the
        // 1-ms SYNC0 period with the wait to the next pulse (no shift) making up the rest.
        let dc = fb
            .dc
            .expect("DC mode reports the frame's place on the drive's clock");
        assert!(dc.system_time_ns > last_time);
        last_time = dc.system_time_ns;
        assert!(dc.sync0_offset_ns < 1_000_000);
        assert_eq!(dc.sync0_offset_ns + dc.next_cycle_in_ns, 1_000_000);
    }
    let report = master.stop(None);
    assert!(report.disabled, "{report}");
}

#[test]
fn refused_sync0_cycle_is_reported_with_the_al_status_code() {
    let cfg = MasterConfig {
        distributed_clocks: true,
        // 100 µs SYNC0 is below what the virtual drive accepts.
        cycle_period_s: 1e-4,
        state_timeout_s: 0.5,
        ..fast_config()
    };
    let err = bus(DriveConfig::default(), cfg).unwrap_err();
    assert_eq!(
        err.to_string(),
        "drive in AL state PRE-OP, expected SAFE-OP; AL status code 0x0036: DC SYNC0 cycle time"
    );
}
