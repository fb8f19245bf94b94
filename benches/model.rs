//! Model evaluation and computed-torque step timings (budgets: model evaluation ≤ 60 ns,
//! imported model ≤ 2 µs; scripts/bench checks them).
//!
//! Each bench cycles through 1024 states of the thesis cycle (benches/common). Every bench
//! runs twice: in wall-clock time (group `model`, `ct`) and in the thread's CPU time (group
//! `model (CPU time)`, …), which the load of a shared machine inflates much less.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::hint::black_box;

use common::{STATES, cycle_states, group};
use criterion::measurement::Measurement;
use criterion::{Criterion, criterion_group, criterion_main};
use fourbar_core::control::{ComputedTorque, PidGains};
use fourbar_core::params::RobotParams;
use fourbar_core::trajectory::{IlcCycle, Setpoint, Trajectory};
use fourbar_core::{FourBarModel, Integrator, Model, Plant};

fn model<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    let states = cycle_states();
    let m = FourBarModel::thesis();
    let imported = prototype::load(common::fourbar_urdf()).unwrap();
    // Same robot, same answer (the prototype crate tests 1e-12 relative); a wrong model
    // would make the timing meaningless.
    for &(th, thd, _) in states.iter().step_by(97) {
        let (a, h) = (
            imported.reduced(th, thd).unwrap(),
            m.reduced(th, thd).unwrap(),
        );
        assert!((a.mass_kgm2 - h.mass_kgm2).abs() <= 1e-9 * h.mass_kgm2);
        assert!((a.bias_nm - h.bias_nm).abs() <= 1e-9 * h.bias_nm.abs().max(1e-9));
    }

    let mut g = c.benchmark_group(group("model", cpu));
    let mut j = 0usize;
    g.bench_function(
        "one FourBarModel::reduced: closed-form kinematics, ratios, M̄, F̄, friction",
        |b| {
            b.iter(|| {
                j = (j + 1) & (STATES - 1);
                let (th, thd, _) = states[j];
                black_box(m.reduced(black_box(th), black_box(thd)).unwrap())
            });
        },
    );
    // The same evaluation with each result fed into the next angle (by 1e-18 of M̄: the angle
    // does not change, but every evaluation waits for the one before), as in a closed loop:
    // this times the evaluation's latency, where the bench above lets evaluations overlap.
    let mut j = 0usize;
    let mut carry = 0.0f64;
    g.bench_function(
        "latency of one FourBarModel::reduced: its M̄ fed into the next angle",
        |b| {
            b.iter(|| {
                j = (j + 1) & (STATES - 1);
                let (th, thd, _) = states[j];
                let r = m.reduced(th + carry, black_box(thd)).unwrap();
                carry = 1e-18 * r.mass_kgm2;
            });
        },
    );
    let mut j = 0usize;
    g.bench_function(
        "one imported PlanarModel::reduced of examples/fourbar.urdf: Newton positions, S, S', M̄, F̄",
        |b| {
            b.iter(|| {
                j = (j + 1) & (STATES - 1);
                let (th, thd, _) = states[j];
                black_box(imported.reduced(black_box(th), black_box(thd)).unwrap())
            });
        },
    );
    g.finish();
}

fn computed_torque<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    let states = cycle_states();
    let cycle = IlcCycle::THESIS;
    let refs: Vec<Setpoint> = (0..STATES)
        .map(|j| cycle.sample(cycle.period_s() * j as f64 / STATES as f64))
        .collect();
    // The thesis controller: perturbed model (+0.001 kg·m² on link 1), PID with Tr = 0.25 s.
    let perturbed =
        FourBarModel::new(RobotParams::THESIS.with_link1_inertia_offset(0.001)).unwrap();
    let ct = ComputedTorque::new(perturbed, PidGains::pid_from_response_time(0.25));
    let mut j = 0usize;
    c.benchmark_group(group("ct", cpu)).bench_function(
        "one ComputedTorque::evaluate: PID on the error, perturbed model at the measured state, τ = M̄u + F̄",
        |b| {
            b.iter(|| {
                j = (j + 1) & (STATES - 1);
                let (th, thd, _) = states[j];
                black_box(
                    ct.evaluate(black_box(&refs[j]), black_box(th), black_box(thd), 0.0)
                        .unwrap(),
                )
            });
        },
    );
}

fn plant_step<T: Measurement>(c: &mut Criterion<T>, cpu: bool) {
    // The simulated robot under a damped spring whose set point jumps between 1 and 3 rad
    // every 2 s, the state fed back from one step to the next: this times the step's latency,
    // which is what a simulation waits for (the benches above time independent evaluations,
    // which overlap). The plant keeps moving over the reachable range, never at rest.
    let m = FourBarModel::thesis();
    let mut plant = Plant::new(m, 1.0, Integrator::Rk4);
    let (kp, kd) = (0.05, 0.004);
    let mut k = 0u32;
    c.benchmark_group(group("plant", cpu)).bench_function(
        "one Plant::step, RK4 at 1 ms (fused: one sincos, four stages), state fed back",
        |b| {
            b.iter(|| {
                k = k.wrapping_add(1);
                let target = if (k / 2000) % 2 == 0 { 1.0 } else { 3.0 };
                let tau = kp * (target - plant.theta1_rad) - kd * plant.theta1d_rad_s;
                plant.step(black_box(tau), 1e-3).unwrap();
            });
        },
    );
    assert!(plant.theta1_rad.is_finite() && (0.0..4.0).contains(&plant.theta1_rad));
    assert!(plant.theta1d_rad_s.abs() < 20.0);
}

fn wall(c: &mut Criterion) {
    model(c, false);
    computed_torque(c, false);
    plant_step(c, false);
}

fn cpu(c: &mut Criterion<common::ThreadCpuTime>) {
    model(c, true);
    computed_torque(c, true);
    plant_step(c, true);
}

criterion_group! {
    name = wall_clock;
    config = common::fast();
    targets = wall
}
criterion_group! {
    name = cpu_time;
    config = common::fast_cpu();
    targets = cpu
}
criterion_main!(wall_clock, cpu_time);
