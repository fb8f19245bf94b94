//! The master against the virtual drive, in process (no socket, no privileges): bring-up to
//! OP + operation enabled, cyclic exchange checked against hand-derived motion, and every
//! fault the policy handles, each ending in the stated safe state with a readable reason.
#![cfg(test)]

use ethercat_drive::cia402::{ModeOfOperation, PowerState};
use ethercat_drive::error::{AlState, Error};
use ethercat_drive::master::{Master, MasterConfig, Transport};
use std::sync::mpsc;
use std::time::Duration;
use virtual_drive::inprocess::{Faults, Injected};
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, DriveHandle, Fault, VirtualDrive, inprocess};

const J_KGM2: f64 = 1e-3;

fn bus(drive_cfg: DriveConfig, master_cfg: MasterConfig) -> Result<(Master, DriveHandle), Error> {
    bus_with_faults(drive_cfg, master_cfg, Faults::default()).map(|(m, d, _)| (m, d))
}

/// The in-process bus with `faults` on the replies; the receiver gets what the plan did once
/// the bus ends.
fn bus_with_faults(
    drive_cfg: DriveConfig,
    master_cfg: MasterConfig,
    faults: Faults,
) -> Result<(Master, DriveHandle, mpsc::Receiver<Injected>), Error> {
    let plant = Box::new(InertiaPlant::new(J_KGM2, 4.0));
    let drive = DriveHandle::new(VirtualDrive::new(drive_cfg, plant).unwrap());
    let d = drive.clone();
    let (done_tx, done_rx) = mpsc::channel();
    // The bus thread is the drive here, which on a cable never waits for a busy host's
    // scheduler: it runs at SCHED_FIFO when permitted (root), so only the faults planned
    // are faults (a thread of an oversubscribed host can wait tens of ms for a CPU).
    let transport = Transport::custom(move |tx, replies| {
        let (_, _, injected) =
            inprocess::run_replies(tx, replies, &[d], faults).map_err(|e| e.to_string())?;
        let _ = done_tx.send(injected);
        Ok(())
    })
    .with_fifo_priority(20);
    Master::start(master_cfg, transport).map(|m| (m, drive, done_rx))
}

fn fast_config() -> MasterConfig {
    MasterConfig {
        // In process the plant runs in lock-step with the frames: no need to wait a period,
        // but each cycle waits for its own reply.
        cycle_period_s: 1e-4,
        wait_for_reply: true,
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
    // The drive drops the next 3 frames, whatever they are: one may be the master's
    // periodic AL state read, which is not a process-data cycle.
    assert!((2..=3).contains(&stale), "{stale}");
    let c = master.counters();
    assert_eq!(
        (
            c.lost_frames,
            c.wkc_errors,
            u64::from(c.max_consecutive_bad)
        ),
        (stale as u64, 0, stale as u64)
    );
    let report = master.stop(None);
    assert!(report.reason.is_none() && report.disabled, "{report}");
    assert!(
        report
            .to_string()
            .contains(&format!("lost frames: {stale}")),
        "{report}"
    );
}

#[test]
fn dropped_frames_beyond_tolerance_stop_with_a_readable_reason() {
    let cfg = MasterConfig {
        max_consecutive_bad_cycles: 2,
        cycle_timeout_s: 0.005,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    // 5 frames: at least 3 of them process data (the master's AL state reads are 10 ms
    // apart, a lost cycle takes 5 ms here).
    drive.inject(Fault::DropReplies { frames: 5 }).unwrap();
    assert!(master.cycle(0.0).is_ok());
    assert!(master.cycle(0.0).is_ok());
    let err = (0..3)
        .find_map(|_| master.cycle(0.0).err())
        .expect("the third lost frame in a row stops");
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

/// Frames lost during the stop sequence count as in the cyclic exchange, frame by frame: lost
/// replies, each a whole 5-ms deadline, do not make the link "dead" while fewer than the
/// tolerance — the sequence goes on and confirms the stop.
#[test]
fn frames_lost_in_the_stop_sequence_are_ridden_out() {
    let cfg = MasterConfig {
        cycle_timeout_s: 0.005,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    master.cycle(0.0).unwrap();
    // 3 frames: at least 2 of them the stop sequence's process data (one may be the master's
    // periodic AL state read).
    drive.inject(Fault::DropReplies { frames: 3 }).unwrap();
    let report = master.stop(None);
    assert!(report.drive_answered, "{report}");
    assert!(report.quick_stopped && report.disabled, "{report}");
    assert_eq!(report.final_al_state, Some(AlState::Init), "{report}");
    assert!((2..=3).contains(&report.counters.lost_frames), "{report}");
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
    // Each wrong working counter makes the master read the AL state, a frame the fault
    // corrupts too: 4 frames are 2 cycles.
    drive
        .inject(Fault::CorruptWorkingCounter { frames: 4 })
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
    let transport = Transport::custom(move |tx, replies| {
        inprocess::run_replies(tx, replies, &[d], Faults::default())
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

/// Real-time settings: the defaults at 1 kHz, each cycle at its period.
fn realtime_config() -> MasterConfig {
    MasterConfig {
        state_timeout_s: 2.0,
        ..MasterConfig::default()
    }
}

/// Runs `cycles` cycles at the period (sleeping to each deadline); the first error ends it.
fn run_cycles(master: &mut Master, cycles: usize) -> Result<usize, (usize, Error)> {
    let period = Duration::from_secs_f64(master.config().cycle_period_s);
    let mut next = std::time::Instant::now();
    let mut stale = 0;
    for k in 0..cycles {
        next += period;
        let fb = master.cycle(0.0).map_err(|e| (k, e))?;
        stale += usize::from(!fb.fresh);
        if let Some(d) = next.checked_duration_since(std::time::Instant::now()) {
            std::thread::sleep(d);
        }
    }
    Ok(stale)
}

/// Replies 3 ms ± 2 ms late at 1 kHz (several frames in flight, often overtaking each
/// other): within the default deadline, so nothing is lost; the cycles never wait for them,
/// and a reply older than one already used is discarded, not used.
#[test]
fn delayed_replies_within_the_deadline_cost_nothing_but_age() {
    let faults = Faults {
        delay_s: 0.003,
        jitter_s: 0.002,
        ..Faults::default()
    };
    let (mut master, _drive, injected) =
        bus_with_faults(DriveConfig::default(), realtime_config(), faults).unwrap();
    let t0 = std::time::Instant::now();
    let stale = run_cycles(&mut master, 1000).unwrap();
    let elapsed = t0.elapsed();
    let c = master.counters();
    let report = master.stop(None);
    let injected = injected.recv().unwrap();
    assert!(report.disabled, "{report}");
    assert_eq!((c.lost_frames, c.wkc_errors), (0, 0), "{report}");
    assert_eq!(c.frames.late, 0, "{report}");
    // Replies overtook each other: the older ones were counted and discarded.
    assert!(c.reordered > 0, "{report}");
    assert!(injected.frames >= 1000, "{injected:?}");
    // The cycles kept their period: no cycle waited for a 1–5 ms reply. (A loaded machine can
    // oversleep; the bound only rules out waiting ~3 ms per cycle.)
    assert!(elapsed < Duration::from_millis(2500), "{elapsed:?}");
    // Some cycles got no newer reply than the last one: stale, not bad.
    assert!(stale > 0 && stale < 1000, "{stale}");
}

/// Every reply past the deadline: each is a bad cycle, the run stops after the tolerated
/// number, and the late replies are counted, never dropped silently.
#[test]
fn replies_past_the_deadline_are_bad_cycles_and_counted_late() {
    let cfg = MasterConfig {
        cycle_timeout_s: 0.01,
        ..realtime_config()
    };
    // From the 300th process-data reply on (bring-up has fewer), every reply takes 20 ms.
    let faults = Faults {
        delay_s: 0.02,
        from_frame: 300,
        ..Faults::default()
    };
    let (mut master, _drive, _) = bus_with_faults(DriveConfig::default(), cfg, faults).unwrap();
    let before = master.counters().cycles;
    let (k, err) = run_cycles(&mut master, 1000).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("11 consecutive bad process-data cycles (tolerated: 10); last: no answer"),
        "{err}"
    );
    // The first late frame is given up 10 ms after it was sent, the 11th 10 ms later.
    let first_late = usize::try_from(300 - before).unwrap();
    assert!(
        (first_late + 10..=first_late + 40).contains(&k),
        "{k}, {first_late}"
    );
    let report = master.stop(Some(err));
    assert!(report.counters.frames.late >= 10, "{report}");
    // Nothing the drive sent came back in time, so nothing confirmed the stop — unless this
    // thread itself was off the CPU past a deadline and found a reply already there.
    if !report.drive_answered {
        assert!(
            report.to_string().contains("SM watchdog (100 ms"),
            "{report}"
        );
    }
}

/// Loss 1 %, duplicates 1 %, reordering 1 %, corruption 0.5 % at 1 kHz with the defaults:
/// the run goes on, and every bad frame is accounted for by kind.
#[test]
fn lossy_bus_is_ridden_out_and_every_bad_frame_counted() {
    let faults = Faults {
        loss: 0.01,
        duplicate: 0.01,
        reorder: 0.01,
        corrupt: 0.005,
        seed: 7,
        ..Faults::default()
    };
    let (mut master, _drive, injected) =
        bus_with_faults(DriveConfig::default(), realtime_config(), faults).unwrap();
    run_cycles(&mut master, 3000).unwrap();
    // Let the last frames reach their deadline.
    std::thread::sleep(Duration::from_millis(30));
    run_cycles(&mut master, 1).unwrap();
    let report = master.stop(None);
    let injected = injected.recv().unwrap();
    let c = report.counters;
    assert!(report.disabled, "{report}");
    assert!(
        injected.lost > 10 && injected.duplicated > 10,
        "{injected:?}"
    );
    assert!(
        injected.corrupted > 3 && injected.reordered > 10,
        "{injected:?}"
    );
    // A lost reply is a frame given up. A corrupted one is given up too (header unreadable,
    // or its index now names another frame), or read with a wrong working counter (length
    // changed), or — a flipped bit nobody checks — taken as a good reply. A reply the loaded
    // host delayed past the deadline is given up too, and counted late when it comes.
    assert!(c.lost_frames >= injected.lost, "{report}\n{injected:?}");
    assert!(
        c.lost_frames + c.wkc_errors <= injected.lost + injected.corrupted + c.frames.late,
        "{report}\n{injected:?}"
    );
    // The second copy of a doubled reply finds its frame answered; a corrupted index can
    // also name an answered frame.
    assert!(
        c.frames.duplicates >= injected.duplicated,
        "{report}\n{injected:?}"
    );
    assert!(
        (c.frames.duplicates - injected.duplicated) + c.frames.malformed + c.frames.foreign
            <= injected.corrupted,
        "{report}\n{injected:?}"
    );
    assert!(c.frames.late <= c.lost_frames, "{report}");
    assert!(c.max_consecutive_bad <= 10, "{report}");
}

/// 50 ms without any reply: survived with a tolerance above 50 cycles, and with the default
/// tolerance it ends in the stop sequence, which the drive then confirms.
#[test]
fn blackout_of_50_ms_is_survived_under_the_tolerance_and_stops_beyond_it() {
    // Process-data replies 300..350 lost (bring-up needs fewer than 100).
    let faults = Faults {
        from_frame: 100,
        blackout: Some((200, 250)),
        ..Faults::default()
    };
    let tolerant = MasterConfig {
        max_consecutive_bad_cycles: 60,
        ..realtime_config()
    };
    let (mut master, _drive, _) =
        bus_with_faults(DriveConfig::default(), tolerant, faults).unwrap();
    let stale = run_cycles(&mut master, 700).unwrap();
    let report = master.stop(None);
    assert!(report.disabled && report.drive_answered, "{report}");
    assert_eq!(report.counters.lost_frames, 50, "{report}");
    assert!(stale >= 50, "{stale}");

    let (mut master, drive, _) =
        bus_with_faults(DriveConfig::default(), realtime_config(), faults).unwrap();
    let before = usize::try_from(master.counters().cycles).unwrap();
    let (k, err) = run_cycles(&mut master, 700).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("11 consecutive bad process-data cycles (tolerated: 10)"),
        "{err}"
    );
    // The 11th lost frame is given up a deadline (100 ms) after it was sent: after the
    // blackout.
    assert!(
        (300 + 10 - before..=300 + 140 - before).contains(&k),
        "{k}, {before}"
    );
    let report = master.stop(Some(err));
    // The blackout is over by the time the stop sequence runs: quick stop, disable, INIT.
    assert!(report.quick_stopped && report.disabled, "{report}");
    assert_eq!(report.final_al_state, Some(AlState::Init), "{report}");
    assert_eq!(
        drive.status().unwrap().power_state,
        PowerState::SwitchOnDisabled
    );
}

/// In a run of bad cycles the drive gets the last command sent before it began, not the
/// controller's new ones (computed from stale feedback); a good cycle ends the hold.
#[test]
fn bad_cycles_hold_the_last_command() {
    let cfg = MasterConfig {
        cycle_timeout_s: 0.005,
        ..fast_config()
    };
    let (mut master, drive) = bus(DriveConfig::default(), cfg).unwrap();
    let first = master.cycle(0.0128).unwrap();
    assert!(first.fresh);
    // The reply to the next frame is lost (its command reaches the drive).
    drive.inject(Fault::DropReplies { frames: 1 }).unwrap();
    let lost = master.cycle(0.0256).unwrap();
    assert!(!lost.fresh);
    assert_eq!(lost.command.per_mille, 50);
    // The bad run is known now: the controller's 0.0512 N·m is not sent, 50 ‰ is held.
    let held = master.cycle(0.0512).unwrap();
    assert_eq!(held.command.per_mille, 50, "{held:?}");
    assert!(held.fresh);
    // That cycle was good again: the next command goes out.
    let next = master.cycle(0.0512).unwrap();
    assert_eq!(next.command.per_mille, 100);
    let report = master.stop(None);
    assert_eq!(report.counters.lost_frames, 1, "{report}");
}
