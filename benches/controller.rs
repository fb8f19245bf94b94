//! The controller step of `fourbar simulate` / `fourbar run` and the whole thesis scenario
//! (budgets: controller step median ≤ 150 ns, scenario ≤ 0.1 s; scripts/bench checks them).
//! Each bench runs in wall-clock time (groups `controller`, `scenario`) and in the thread's
//! CPU time (`controller (CPU time)`, `scenario (CPU time)`).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::hint::black_box;

use common::group;
use criterion::measurement::Measurement;
use criterion::{Criterion, criterion_group, criterion_main};
use fourbar::config::Config;
use fourbar::controller;
use fourbar::runner::{RunOptions, controller_model, plant_model, run};
use fourbar_core::{Integrator, Plant};

fn controller_step<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    let cfg = Config::default();
    let mut ctrl = controller::build(controller_model(&cfg).unwrap(), &cfg).unwrap();
    let n = ctrl.samples_per_cycle();
    // Measurements along the cycle: the desired state plus a small tracking error.
    let meas: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let d = ctrl.desired(i);
            let e = 1e-3 * (i as f64 * 0.01).sin();
            (d.pos_rad + e, d.vel_rad_s - 10.0 * e)
        })
        .collect();
    let mut i = 0usize;
    c.benchmark_group(group("controller", cpu)).bench_function(
        "one Controller::step: reference table, ILC correction (serial-full), PID computed torque on the perturbed model, saturation, error record, integral",
        |b| {
            b.iter(|| {
                i += 1;
                if i == n {
                    i = 0;
                }
                let (th, thd) = meas[i];
                black_box(ctrl.step(black_box(i), black_box(th), black_box(thd)).unwrap())
            });
        },
    );
}

fn norm_optimal_step<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    // The norm-optimal law in its current-cycle feedback form: after one cycle's update the
    // step also forms v_t − k_t·(x_now − x_last) from the measured state and stores the
    // correction it applies.
    let mut cfg = Config::default();
    cfg.ilc.law = fourbar::config::LawKind::NormOptimal;
    cfg.ilc.injection = fourbar::config::Injection::SerialPosition;
    assert!(cfg.ilc.norm_optimal_feedback);
    let mut ctrl = controller::build(controller_model(&cfg).unwrap(), &cfg).unwrap();
    let n = ctrl.samples_per_cycle();
    let meas: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let d = ctrl.desired(i);
            #[allow(clippy::cast_precision_loss)]
            let e = 1e-3 * (i as f64 * 0.01).sin();
            (d.pos_rad + e, d.vel_rad_s - 10.0 * e)
        })
        .collect();
    // One cycle and its update, so the gains are in place and the feedback form runs.
    for (i, &(th, thd)) in meas.iter().enumerate() {
        ctrl.step(i, th, thd).unwrap();
    }
    ctrl.end_cycle().unwrap();
    let before = ctrl.learner().correction(1);
    let mut i = 0usize;
    c.benchmark_group(group("controller", cpu)).bench_function(
        "one Controller::step, norm-optimal law (feedback form): the step above with serial-position injection plus v_t - k_t·(x_now - x_last) and the correction's store",
        |b| {
            b.iter(|| {
                i += 1;
                if i == n {
                    i = 0;
                }
                let (th, thd) = meas[i];
                black_box(ctrl.step(black_box(i), black_box(th), black_box(thd)).unwrap())
            });
        },
    );
    // The feedback form did change the correction (the bench measured the law, not a no-op).
    assert_ne!(ctrl.learner().correction(1), before);
}

fn closed_loop_sample<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    // The scenario's inner loop without the runner's bookkeeping: the controller on the
    // plant's state, the plant stepped under its torque, the state fed back to the next
    // sample (so this is the latency of one sample, which is what the scenario adds up).
    let cfg = Config::default();
    let mut ctrl = controller::build(controller_model(&cfg).unwrap(), &cfg).unwrap();
    let n = ctrl.samples_per_cycle();
    let mut plant = Plant::new(
        plant_model(&cfg).unwrap(),
        ctrl.desired(0).pos_rad,
        Integrator::Rk4,
    );
    let mut i = 0usize;
    c.benchmark_group(group("controller", cpu)).bench_function(
        "one closed-loop sample: Controller::step on the plant state, then Plant::step (RK4, 1 ms) under its torque",
        |b| {
            b.iter(|| {
                let out = ctrl.step(i, plant.theta1_rad, plant.theta1d_rad_s).unwrap();
                plant.step(black_box(out.tau_link_nm), 1e-3).unwrap();
                i += 1;
                if i == n {
                    i = 0;
                }
            });
        },
    );
    // Computed torque keeps the plant on the cycle (tracking error of a few mrad).
    assert!((plant.theta1_rad - ctrl.desired(i).pos_rad).abs() < 0.05);
}

fn scenario<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    // The thesis scenario as `cargo run --release` runs it, less the progress bar and log:
    // Table 2.1 plant, controller model +0.001 kg·m² on link 1, PID CT Tr = 0.25 s, the
    // default learning law, 200 iterations of the 3-s cycle, RK4 at 1 ms, sampled timing.
    let cfg = Config::default();
    assert_eq!(cfg.simulation.iterations, 200);
    let options = RunOptions::default();
    let check = run(&cfg, &options, &mut ()).unwrap();
    assert_eq!(check.completed_iterations, 200);
    assert!(check.last.unwrap().rms_rad < 1e-2 * check.first.unwrap().rms_rad);
    c.benchmark_group(group("scenario", cpu)).bench_function(
        "thesis scenario: 200 iterations × 3000 samples, controller step + RK4 plant step at 1 ms, ILC update per cycle",
        |b| b.iter(|| black_box(run(&cfg, &options, &mut ()).unwrap())),
    );
}

fn step_wall(c: &mut Criterion) {
    controller_step(c, false);
    norm_optimal_step(c, false);
    closed_loop_sample(c, false);
}
fn step_cpu(c: &mut Criterion<common::ThreadCpuTime>) {
    controller_step(c, true);
    norm_optimal_step(c, true);
    closed_loop_sample(c, true);
}
fn scenario_wall(c: &mut Criterion) {
    scenario(c, false);
}
fn scenario_cpu(c: &mut Criterion<common::ThreadCpuTime>) {
    scenario(c, true);
}

criterion_group! {
    name = step;
    config = common::fast();
    targets = step_wall
}
criterion_group! {
    name = step_cpu_time;
    config = common::fast_cpu();
    targets = step_cpu
}
criterion_group! {
    name = whole;
    config = common::slow();
    targets = scenario_wall
}
criterion_group! {
    name = whole_cpu_time;
    config = common::slow_cpu();
    targets = scenario_cpu
}
criterion_main!(step, step_cpu_time, whole, whole_cpu_time);
