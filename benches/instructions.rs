//! Instruction counts under callgrind, which unlike wall-clock times do not drift with the
//! machine's load. Not a criterion bench: a plain binary that sets up one routine and calls
//! it N times; scripts/bench runs it under `valgrind --tool=callgrind` for two N and reports
//! (Ir(N₂) − Ir(N₁)) / (N₂ − N₁), so set-up, start-up and exit cancel out.
//!
//! `cargo bench --bench instructions -- ROUTINE N` with ROUTINE one of `model`
//! (`FourBarModel::reduced`), `imported` (`PlanarModel::reduced` of examples/fourbar.urdf),
//! `ct` (`ComputedTorque::evaluate`), `controller` (`Controller::step`) and `scenario` (N
//! iterations of the thesis scenario, 3000 samples each). Without a routine (as
//! `cargo bench` runs every bench binary) it prints this usage and exits successfully.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::hint::black_box;
use std::process::ExitCode;

use common::{STATES, cycle_states};
use fourbar::config::Config;
use fourbar::runner::{RunOptions, controller_model};
use fourbar_core::control::{ComputedTorque, PidGains};
use fourbar_core::params::RobotParams;
use fourbar_core::trajectory::{IlcCycle, Trajectory};
use fourbar_core::{FourBarModel, Model};

const USAGE: &str = "usage: instructions {model|imported|ct|controller|scenario} N  \
                     (run under callgrind by scripts/bench)";

/// Calls `f` for `n` states of the cycle; not inlined so a profile shows it as one frame.
#[inline(never)]
fn repeat(n: usize, mut f: impl FnMut(usize)) {
    for k in 0..n {
        f(black_box(k));
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let (routine, n) = match args.as_slice() {
        [r, n] => match n.parse::<usize>() {
            Ok(n) => (r.as_str(), n),
            Err(_) => {
                eprintln!("{USAGE}");
                return ExitCode::from(2);
            }
        },
        [] => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        _ => {
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    let states = cycle_states();
    match routine {
        "model" => {
            let m = FourBarModel::thesis();
            repeat(n, |k| {
                let (th, thd, _) = states[k & (STATES - 1)];
                black_box(m.reduced(th, thd).unwrap());
            });
        }
        "imported" => {
            let m = prototype::load(common::fourbar_urdf()).unwrap();
            repeat(n, |k| {
                let (th, thd, _) = states[k & (STATES - 1)];
                black_box(m.reduced(th, thd).unwrap());
            });
        }
        "ct" => {
            let cycle = IlcCycle::THESIS;
            let refs: Vec<_> = (0..STATES)
                .map(|j| cycle.sample(cycle.period_s() * j as f64 / STATES as f64))
                .collect();
            let model =
                FourBarModel::new(RobotParams::THESIS.with_link1_inertia_offset(0.001)).unwrap();
            let ct = ComputedTorque::new(model, PidGains::pid_from_response_time(0.25));
            repeat(n, |k| {
                let j = k & (STATES - 1);
                let (th, thd, _) = states[j];
                black_box(ct.evaluate(&refs[j], th, thd, 0.0).unwrap());
            });
        }
        "controller" => {
            let cfg = Config::default();
            let mut ctrl =
                fourbar::controller::build(controller_model(&cfg).unwrap(), &cfg).unwrap();
            let samples = ctrl.samples_per_cycle();
            let mut i = 0usize;
            repeat(n, |k| {
                let (th, thd, _) = states[k & (STATES - 1)];
                black_box(ctrl.step(i, th, thd).unwrap());
                i += 1;
                if i == samples {
                    i = 0;
                }
            });
        }
        "scenario" => {
            // N iterations (cycles of 3000 samples) of the thesis scenario.
            let mut cfg = Config::default();
            cfg.simulation.iterations = u32::try_from(n).unwrap();
            let r = fourbar::runner::run(&cfg, &RunOptions::default(), &mut ()).unwrap();
            assert_eq!(r.completed_iterations, n);
            black_box(r);
        }
        other => {
            eprintln!("unknown routine {other:?}; {USAGE}");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}
