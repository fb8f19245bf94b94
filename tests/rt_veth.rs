//! `fourbar run` over real Ethernet frames: the master's raw socket (ethercrab io_uring) on one
//! end of a veth pair, the virtual drive (AF_PACKET) on the other end inside a network
//! namespace the test makes and removes. Real-time loop at 1 kHz, ILC iterations, tracking
//! compared with the pure simulation within quantisation. Needs root and `ip`; otherwise the
//! test prints why it is skipped.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../crates/ethercat-drive/tests/slave_common/net.rs"]
mod net;

use ethercat_drive::master::{Master, MasterConfig, Transport};
use ethercat_drive::slave::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};
use fourbar::config::Config;
use fourbar::rt::{EthercatDrive, RtOptions, SimDrive, controller_for, run_loop};
use fourbar_core::Plant;

#[test]
fn ilc_run_over_veth_matches_the_simulation() {
    on_veth(false);
}

/// The same with distributed clocks and a drive whose clock runs 500 ppm fast: the loop runs
/// on the drive's SYNC0 over real frames, and the learning is the same.
#[test]
fn dc_ilc_run_over_veth_follows_the_drive_clock() {
    on_veth(true);
}

fn on_veth(dc: bool) {
    if let Some(why) = net::veth_skip_reason() {
        eprintln!("SKIPPED rt_veth: {why}");
        return;
    }
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(64 << 20)
            .spawn_scoped(s, move || run(dc))
            .unwrap()
            .join()
            .unwrap();
    });
}

fn run(dc: bool) {
    let mut cfg = Config::default();
    // FOURBAR_VETH_ITERATIONS=20 runs 20 full thesis cycles (60 s at 1 kHz) for the timing
    // figures; by default two shortened cycles (1.2 s each) keep the test near 3 s.
    let long: Option<u32> = std::env::var("FOURBAR_VETH_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok());
    cfg.simulation.iterations = long.unwrap_or(2);
    if long.is_none() {
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.4;
    }
    let priority: Option<i32> = std::env::var("FOURBAR_VETH_PRIORITY")
        .ok()
        .and_then(|v| v.parse().ok());
    let model = fourbar::runner::plant_model(&cfg).unwrap();
    let drive = DriveHandle::new(
        VirtualDrive::new(
            DriveConfig {
                clock: PlantClock::Lockstep {
                    dt_s: cfg.simulation.period_s,
                },
                clock_drift_ppm: if dc { 500.0 } else { 0.0 },
                ..DriveConfig::default()
            },
            Box::new(Plant::new(
                model,
                cfg.trajectory.theta0_rad,
                cfg.simulation.integrator,
            )),
        )
        .unwrap(),
    );
    let veth =
        net::Veth::new(if dc { "rd" } else { "r" }).expect("create the veth pair and namespace");
    let server = net::serve_in_namespace(&veth, drive.clone());
    let master_cfg = MasterConfig {
        // Slack for a loaded CI machine: a late frame is waited for, not lost.
        cycle_timeout_s: 0.05,
        distributed_clocks: dc,
        ..MasterConfig::default()
    };
    let mut transport = Transport::raw_socket(&veth.master_end);
    if let Some(p) = priority {
        transport = transport.with_fifo_priority(p);
    }
    let master = Master::start(master_cfg, transport).expect("bring-up over veth");
    let q = master.units().position_quantum_rad();
    let mut d = EthercatDrive::new(master);
    let opts = RtOptions {
        fifo_priority: priority,
        ..RtOptions::default()
    };
    let ec = run_loop(
        &cfg,
        controller_for(&cfg).unwrap(),
        &mut d,
        &opts,
        None,
        None,
    )
    .unwrap();
    drive.stop();
    let _ = server.join();
    drop(veth);
    eprintln!("rt_veth: {ec}");
    assert!(ec.stop_reason.is_none(), "{ec}");
    assert!(ec.drive_safe, "{ec}");
    let report = d.report().unwrap();
    assert_eq!(
        report.final_al_state,
        Some(ethercat_drive::error::AlState::Init)
    );
    // The plant steps once per frame: the same run as in process, so the same comparison.
    let mut sim = SimDrive::new(&cfg, None).unwrap();
    let fast = RtOptions {
        realtime: false,
        ..RtOptions::default()
    };
    let pure = run_loop(
        &cfg,
        controller_for(&cfg).unwrap(),
        &mut sim,
        &fast,
        None,
        None,
    )
    .unwrap();
    assert_eq!(ec.iterations.len(), cfg.simulation.iterations as usize);
    // Every answered frame read the drive's clock, and its place in the SYNC0 period.
    match ec.sync0_offset {
        Some(o) if dc => {
            assert_eq!(o.cycles, ec.cycles - ec.stale_cycles, "{ec}");
            assert!(o.max_ns < 1_000_000, "{ec}");
        }
        None if !dc => {}
        other => panic!("DC {dc}, SYNC0 offsets {other:?}"),
    }
    for (e, p) in ec.iterations.iter().zip(&pure.iterations) {
        assert!(
            (e.rms_rad - p.rms_rad).abs() <= q / 12f64.sqrt(),
            "iteration {}: veth {} vs pure {}",
            e.iteration,
            e.rms_rad,
            p.rms_rad
        );
    }
    // Over a veth pair no frame is lost; a loaded machine can delay one (counted as late).
    assert_eq!(report.counters.lost_frames, 0, "{report}");
    assert_eq!(report.counters.wkc_errors, 0, "{report}");
}
