//! The reduced dynamics against the independent 9-coordinate formulation (tests/common), and
//! the identities every correct reduced model satisfies.
#![cfg(test)]

mod common;

use core::f64::consts::PI;

use common::{angles_at_zero_up, inverse_dynamics, solve_angles};
use fourbar_core::{Branch, FourBarModel, IlcCycle, Model, RobotParams, Trajectory};

fn model(branch: Branch) -> FourBarModel {
    FourBarModel::new(RobotParams::default().with_branch(branch)).unwrap()
}

fn start_angles(p: &RobotParams) -> [f64; 2] {
    let up = angles_at_zero_up(p);
    match p.branch {
        Branch::Up => up,
        Branch::Down => [-up[0], -up[1]],
    }
}

/// Inverse-dynamics torque along the whole thesis ILC cycle (3 s, every 1 ms, including the
/// crossing of the serial singularity θ2 = 0) agrees with the constrained open chain to
/// round-off, on both branches.
#[test]
fn inverse_dynamics_matches_constrained_open_chain_along_the_ilc_cycle() {
    let cycle = IlcCycle::default();
    for branch in [Branch::Up, Branch::Down] {
        let m = model(branch);
        let p = *m.params();
        let mut guess = start_angles(&p);
        let mut max_err = 0.0f64;
        let mut max_tau = 0.0f64;
        let mut max_kin_err = 0.0f64;
        let n = 3000;
        for k in 0..=n {
            let t = cycle.period_s() * k as f64 / n as f64;
            let r = cycle.sample(t);
            guess = solve_angles(&p, r.pos_rad, guess);
            let reference = inverse_dynamics(&p, r.pos_rad, r.vel_rad_s, r.acc_rad_s2, guess);
            let tau = m
                .inverse_dynamics(r.pos_rad, r.vel_rad_s, r.acc_rad_s2)
                .unwrap();
            max_err = max_err.max((tau - reference.tau).abs());
            max_tau = max_tau.max(reference.tau.abs());
            // M̄ is twice the kinetic energy per θ̇1².
            if r.vel_rad_s.abs() > 1e-3 {
                let mbar = m.mass_kgm2(r.pos_rad).unwrap();
                let from_t = 2.0 * reference.kinetic / (r.vel_rad_s * r.vel_rad_s);
                max_kin_err = max_kin_err.max((mbar - from_t).abs() / from_t);
            }
        }
        println!("{branch:?}: max |tau| {max_tau:.6e} N·m, max |diff| {max_err:.3e} N·m");
        assert!(max_tau > 1e-3, "the cycle must actually load the joint");
        assert!(
            max_err <= 1e-12 * max_tau,
            "{branch:?}: torque differs by {max_err:e} (peak {max_tau:e})"
        );
        assert!(
            max_kin_err < 1e-12,
            "{branch:?}: M̄ vs 2T/θ̇²: {max_kin_err:e}"
        );
    }
}

/// Peak link- and motor-side torque along the thesis cycle (Fig 5.4 reports a motor-side
/// peak below 0.04 N·m). Printed for the record with `--nocapture`.
#[test]
fn peak_torques_along_the_thesis_cycle() {
    let cycle = IlcCycle::default();
    let m = model(Branch::Up);
    let perturbed =
        FourBarModel::new(RobotParams::default().with_link1_inertia_offset(0.001)).unwrap();
    let mut peak = (0.0f64, 0.0f64);
    let mut peak_perturbed = 0.0f64;
    let n = 300_000; // 10 µs
    for k in 0..=n {
        let t = cycle.period_s() * k as f64 / n as f64;
        let r = cycle.sample(t);
        let tau = m
            .inverse_dynamics(r.pos_rad, r.vel_rad_s, r.acc_rad_s2)
            .unwrap();
        if tau.abs() > peak.0.abs() {
            peak = (tau, t);
        }
        let tp = perturbed
            .inverse_dynamics(r.pos_rad, r.vel_rad_s, r.acc_rad_s2)
            .unwrap();
        peak_perturbed = peak_perturbed.max(tp.abs());
    }
    let motor = m.motor_torque_nm(peak.0);
    println!(
        "thesis cycle: peak |tau_link| = {:.6} N·m at t = {:.5} s; peak |tau_motor| = {:.6} N·m; \
         with I1 + 0.001 kg·m²: peak |tau_link| = {:.6} N·m",
        peak.0.abs(),
        peak.1,
        motor.abs(),
        peak_perturbed
    );
    // The 1:4 pulley: motor torque is a quarter of the link torque.
    assert_eq!(motor, peak.0 / 4.0);
    // Fig 5.4: below 0.04 N·m motor side, and below the 128 mN·m nominal motor torque.
    assert!(motor.abs() < 0.04, "motor-side peak {motor}");
    // The perturbation adds 0.001·θ̈1 to the torque; θ̈1 peaks at
    // max p″ · π / tm² = 6.7358 · π / 0.25 = 84.64 rad/s² (p″ = 420 s²(1−s)²(1−2s)).
    assert!(peak_perturbed > peak.0.abs());
    assert!(peak_perturbed < peak.0.abs() + 0.001 * 84.65);
}

/// F̄ = ½ dM̄/dθ1 θ̇1² (one coordinate, no potential), with dM̄/dθ1 by a Richardson-extrapolated
/// central difference, over a full rotation, both branches.
#[test]
fn bias_is_half_the_mass_derivative_times_speed_squared() {
    for branch in [Branch::Up, Branch::Down] {
        let m = model(branch);
        let mut max_rel = 0.0f64;
        for k in 0..720 {
            let th = 2.0 * PI * k as f64 / 720.0 + 0.001;
            let h = 1e-3;
            let d =
                |h: f64| (m.mass_kgm2(th + h).unwrap() - m.mass_kgm2(th - h).unwrap()) / (2.0 * h);
            let dm = (4.0 * d(h / 2.0) - d(h)) / 3.0;
            let w = 3.7;
            let r = m.reduced(th, w).unwrap();
            let expected = 0.5 * dm * w * w;
            let scale = 0.5 * w * w * 1e-3; // |dM̄/dθ| is O(1e-3) kg·m²/rad
            max_rel = max_rel.max((r.bias_nm - expected).abs() / scale);
            assert!(r.mass_kgm2 > 0.0);
        }
        assert!(max_rel < 1e-8, "{branch:?}: {max_rel:e}");
    }
}

/// Power balance τ θ̇ = d/dt(½ M̄ θ̇²) along the cycle (kinetic energy differentiated in time
/// by a central difference).
#[test]
fn power_balance_along_the_cycle() {
    let cycle = IlcCycle::default();
    let m = model(Branch::Up);
    let energy = |t: f64| {
        let r = cycle.sample(t);
        0.5 * m.mass_kgm2(r.pos_rad).unwrap() * r.vel_rad_s * r.vel_rad_s
    };
    let mut max_err = 0.0f64;
    let mut max_power = 0.0f64;
    for k in 1..3000 {
        let t = k as f64 * 1e-3 + 3e-4; // off the segment joins
        let r = cycle.sample(t);
        let tau = m
            .inverse_dynamics(r.pos_rad, r.vel_rad_s, r.acc_rad_s2)
            .unwrap();
        let h = 1e-5;
        let de = (energy(t + h) - energy(t - h)) / (2.0 * h);
        max_err = max_err.max((tau * r.vel_rad_s - de).abs());
        max_power = max_power.max((tau * r.vel_rad_s).abs());
    }
    assert!(max_power > 0.01);
    assert!(max_err < 1e-7 * max_power, "{max_err:e} vs {max_power:e}");
}

/// The down assembly is the mirror image of the up one: M̄_down(θ) = M̄_up(−θ) and
/// F̄_down(θ, ω) = −F̄_up(−θ, ω).
#[test]
fn branches_are_mirror_images() {
    let up = model(Branch::Up);
    let down = model(Branch::Down);
    for k in 0..100 {
        let th = -PI + 2.0 * PI * k as f64 / 100.0 + 0.01;
        let a = up.reduced(-th, 2.0).unwrap();
        let b = down.reduced(th, 2.0).unwrap();
        assert!((a.mass_kgm2 - b.mass_kgm2).abs() < 1e-15);
        assert!((a.bias_nm + b.bias_nm).abs() < 1e-15);
    }
}

/// Rotor inertia reflects as J_r n²; viscous and Coulomb friction oppose the motion with
/// sign(0) = 0; the smoothed Coulomb term is c·tanh(ω/ε).
#[test]
fn plant_terms_rotor_and_friction() {
    let base = model(Branch::Up);
    let p = RobotParams {
        rotor_inertia_kgm2: 2e-6,
        viscous_nms_per_rad: 1e-3,
        coulomb_nm: 5e-3,
        ..RobotParams::default()
    };
    let m = FourBarModel::new(p).unwrap();
    for (th, w) in [(0.3, 2.0), (2.0, -1.5), (4.0, 0.0)] {
        let r0 = base.reduced(th, w).unwrap();
        let r = m.reduced(th, w).unwrap();
        assert!((r.mass_kgm2 - r0.mass_kgm2 - 2e-6 * 16.0).abs() < 1e-18);
        assert_eq!(r.bias_nm, r0.bias_nm);
        let sign = if w > 0.0 {
            1.0
        } else if w < 0.0 {
            -1.0
        } else {
            0.0
        };
        assert_eq!(r.friction_nm, 1e-3 * w + 5e-3 * sign);
    }
    let smooth = FourBarModel::new(RobotParams {
        coulomb_nm: 5e-3,
        coulomb_smoothing_rad_s: 0.01,
        ..RobotParams::default()
    })
    .unwrap();
    assert_eq!(smooth.friction_nm(0.0), 0.0);
    assert!((smooth.friction_nm(0.01) - 5e-3 * 1f64.tanh()).abs() < 1e-18);
    assert!((smooth.friction_nm(-1.0) + 5e-3).abs() < 1e-15);
}

/// Forward and inverse dynamics are inverses of each other.
#[test]
fn forward_inverts_inverse_dynamics() {
    let m = model(Branch::Up);
    for k in 0..50 {
        let th = k as f64 * 0.13;
        let w = (k as f64 * 0.7).sin() * 10.0;
        let a = (k as f64 * 1.3).cos() * 100.0;
        let tau = m.inverse_dynamics(th, w, a).unwrap();
        let back = m.forward_dynamics(th, w, tau).unwrap();
        assert!((back - a).abs() < 1e-11 * a.abs().max(1.0));
    }
}

/// Non-finite states are refused, not propagated.
#[test]
fn non_finite_state_is_an_error() {
    let m = model(Branch::Up);
    assert_eq!(
        m.reduced(f64::NAN, 0.0),
        Err(fourbar_core::ModelError::NonFinite)
    );
    assert_eq!(
        m.reduced(0.0, f64::INFINITY),
        Err(fourbar_core::ModelError::NonFinite)
    );
}
