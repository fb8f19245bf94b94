//! The identified model closing the loop over EtherCAT (SIL): the virtual drive's plant has
//! hidden parameters (as in tests/identify.rs), the master runs the real-time loop over a veth
//! pair, once with Table 2.1 as the controller's model and once with the robot identified from
//! a simulated exciting run. Needs root and `ip`; otherwise the test prints why it is skipped.
#![allow(missing_docs)]
#![cfg(test)]

#[path = "common/identify.rs"]
mod identify_common;
#[path = "../crates/virtual-drive/tests/slave_common/net.rs"]
mod net;
#[path = "common/replay.rs"]
mod replay;
use identify_common::{Samples, hidden_plant_config};

use ethercat_drive::master::{Master, MasterConfig, Transport};
use fourbar::config::Config;
use fourbar::fourbar_core::RobotParams;
use fourbar::fourbar_core::trajectory::CycleShape;
use fourbar::identify::{self, Options, exciting};
use fourbar::runner::{self, RunOptions};
use fourbar_cli::rt::{EthercatDrive, RtOptions, SimDrive, controller_for, run_loop};
use fourbar_core::Plant;
use replay::{Recording, Replaying, run_offline};
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};

/// The robot identified from three simulated cycles of the exciting trajectory.
fn identified_robot() -> RobotParams {
    let mut cfg = hidden_plant_config();
    cfg.simulation.iterations = 3;
    let tr = cfg.trajectory;
    let limits = exciting::Limits {
        period_s: tr.period_s(),
        theta0_rad: tr.theta0_rad,
        theta_min_rad: tr.theta0_rad - core::f64::consts::FRAC_PI_2,
        theta_max_rad: tr.theta0_rad + core::f64::consts::FRAC_PI_2,
        torque_limit_link_nm: 0.512,
    };
    cfg.trajectory.shape = CycleShape::Exciting;
    cfg.trajectory.exciting = exciting::optimise(&cfg.robot, &limits, 1).unwrap().series;
    let mut sink = Samples::default();
    runner::run(&cfg, &RunOptions::default(), &mut sink).unwrap();
    identify::identify(&sink.0, &cfg, &Options::default())
        .unwrap()
        .robot
}

/// First-cycle RMS error over veth and in the simulation of the same drive with the veth
/// run's late replies (see `common/replay.rs`), the drive's position quantum, and the slack
/// of the comparison.
fn over_veth(cfg: &Config, tag: &str) -> (f64, f64, f64, f64) {
    let ctrl = controller_for(cfg).unwrap();
    let model = runner::plant_model(cfg).unwrap();
    let drive = DriveHandle::new(
        VirtualDrive::new(
            DriveConfig {
                clock: PlantClock::Lockstep {
                    dt_s: cfg.simulation.period_s,
                },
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
    let veth = net::Veth::new(tag).expect("create the veth pair and namespace");
    let server = net::serve_in_namespace(&veth, drive.clone());
    let master = Master::start(
        MasterConfig::default(),
        Transport::raw_socket(&veth.master_end),
    )
    .expect("bring-up over veth");
    let q = master.units().position_quantum_rad();
    let mut d = Recording::new(EthercatDrive::new(master));
    let ec = run_loop(cfg, ctrl, &mut d, &RtOptions::default(), None, None).unwrap();
    drive.stop();
    let _ = server.join();
    drop(veth);
    assert!(ec.stop_reason.is_none(), "{ec}");
    let report = d.inner.report().unwrap();
    assert_eq!(report.counters.lost_frames, 0, "{report}");
    let mut sim = Replaying::new(SimDrive::new(cfg, None).unwrap(), &d);
    let pure = run_offline(cfg, &mut sim);
    // A reply overtaken by a newer one means two frames reached the drive swapped, which the
    // replay cannot know (rare): the comparison then allows 25 % (see tests/rt_veth.rs).
    let slack = if report.counters.reordered == 0 {
        0.0
    } else {
        0.25
    };
    (
        ec.iterations[0].rms_rad,
        pure.iterations[0].rms_rad,
        q,
        slack,
    )
}

#[test]
fn the_identified_model_cuts_the_error_over_ethercat() {
    if let Some(why) = net::veth_skip_reason() {
        eprintln!("SKIPPED identify_veth: {why}");
        return;
    }
    let robot = identified_robot();
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(1 << 20)
            .spawn_scoped(s, move || {
                let mut table = hidden_plant_config();
                table.simulation.iterations = 1;
                let mut ident = table.clone();
                ident.robot = robot;
                let (veth_table, pure_table, q, slack_table) = over_veth(&table, "ia");
                let (veth_ident, pure_ident, _, slack_ident) = over_veth(&ident, "ib");
                eprintln!(
                    "identify_veth: first-cycle RMS over veth: Table 2.1 {veth_table:.3e} rad \
                     (simulation {pure_table:.3e}), identified {veth_ident:.3e} rad (simulation \
                     {pure_ident:.3e}); quantum {q:.3e} rad"
                );
                let floor = q / 12f64.sqrt();
                for (v, p, slack) in [
                    (veth_table, pure_table, slack_table),
                    (veth_ident, pure_ident, slack_ident),
                ] {
                    assert!(
                        (v - p).abs() <= floor + slack * p,
                        "veth {v:e} vs simulation {p:e}"
                    );
                }
                assert!(
                    veth_ident * 10.0 <= veth_table,
                    "{veth_ident:e} vs {veth_table:e}"
                );
            })
            .unwrap()
            .join()
            .unwrap();
    });
}
