//! Position and ratio checks against independent computations: Newton's method on the loop
//! closure, the law of cosines, and finite differences.
#![cfg(test)]

mod common;

use core::f64::consts::PI;

use common::{angles_at_zero_up, solve_angles, wrap};
use fourbar_core::{Branch, FourBarModel, ModelError, RobotParams};

fn model(branch: Branch) -> FourBarModel {
    FourBarModel::new(RobotParams::default().with_branch(branch)).unwrap()
}

/// Over a full rotation in 0.1° steps, both branches: closure residual at round-off, the
/// angles equal the Newton solution continued from the law-of-cosines start, the joint
/// points are where the angles put them, and the up branch keeps C above the ground line.
#[test]
fn closure_and_angles_over_full_rotation_both_branches() {
    for branch in [Branch::Up, Branch::Down] {
        let m = model(branch);
        let p = *m.params();
        let up = angles_at_zero_up(&p);
        let mut guess = match branch {
            Branch::Up => up,
            Branch::Down => [-up[0], -up[1]],
        };
        let mut max_res = 0.0f64;
        for k in 0..=3600 {
            let th = 2.0 * PI * k as f64 / 3600.0;
            let pos = m.kinematics(th).unwrap();
            guess = solve_angles(&p, th, guess);
            max_res = max_res.max(pos.closure_residual_m);
            assert!(
                wrap(pos.theta1_rad + pos.theta2_rad - guess[0]).abs() < 1e-13,
                "{branch:?} θ1 = {th}: φ2 {} vs {}",
                pos.theta1_rad + pos.theta2_rad,
                guess[0]
            );
            assert!(wrap(pos.theta3_rad - guess[1]).abs() < 1e-13);
            let b = [p.d1_m * th.cos(), p.d1_m * th.sin()];
            let c = [-p.l_m + p.d3_m * guess[1].cos(), p.d3_m * guess[1].sin()];
            for i in 0..2 {
                assert!((pos.b_m[i] - b[i]).abs() < 1e-16);
                assert!((pos.c_m[i] - c[i]).abs() < 1e-15);
            }
            match branch {
                Branch::Up => assert!(pos.c_m[1] > 0.0 && pos.theta3_rad > 0.0),
                Branch::Down => assert!(pos.c_m[1] < 0.0 && pos.theta3_rad < 0.0),
            }
            // Transmission angle at C by the law of cosines on triangle B C P.
            let bp2 = (b[0] + p.l_m).powi(2) + b[1].powi(2);
            let mu = ((p.d2_m * p.d2_m + p.d3_m * p.d3_m - bp2) / (2.0 * p.d2_m * p.d3_m)).acos();
            assert!((pos.transmission_angle_rad - mu).abs() < 1e-12);
            assert!((pos.parallel_margin_rad - mu.min(PI - mu)).abs() < 1e-12);
            // Serial margin: distance of θ2 from 0 or ±π.
            let t2 = pos.theta2_rad.abs();
            assert!((pos.serial_margin_rad - t2.min(PI - t2)).abs() < 1e-15);
        }
        assert!(max_res < 1e-15, "{branch:?}: closure residual {max_res:e}");
    }
}

/// The thesis robot crosses the serial singularity θ2 = 0 during the 0 → π move (near
/// θ1 ≈ 2.63 rad on the up branch), and never approaches a parallel singularity.
#[test]
fn singularity_margins_of_the_thesis_robot() {
    let m = model(Branch::Up);
    let mut min_parallel = f64::INFINITY;
    let mut crossed = false;
    let mut prev = m.kinematics(0.0).unwrap().theta2_rad;
    for k in 1..=3600 {
        let th = PI * k as f64 / 3600.0;
        let pos = m.kinematics(th).unwrap();
        min_parallel = min_parallel.min(pos.parallel_margin_rad);
        if prev > 0.0 && pos.theta2_rad <= 0.0 {
            crossed = true;
            assert!(pos.serial_margin_rad < 1e-3, "{}", pos.serial_margin_rad);
            assert!((th - 2.63).abs() < 0.05, "crossing at {th}");
        }
        prev = pos.theta2_rad;
    }
    assert!(crossed);
    // Transmission angle stays well away from 0 and π (about 28° at worst).
    assert!(min_parallel > 0.4, "{min_parallel}");
}

/// dθ/dθ1 and d²θ/dθ1² against 4th-order central differences of the positions and of the
/// first ratios, both branches, over a full rotation.
#[test]
fn ratios_match_finite_differences() {
    for branch in [Branch::Up, Branch::Down] {
        let m = model(branch);
        for k in 0..360 {
            let th = 2.0 * PI * k as f64 / 360.0 + 0.003;
            let h = 1e-3;
            let r = m.ratios(th).unwrap();
            let fd = |f: &dyn Fn(f64) -> f64| {
                (-f(th + 2.0 * h) + 8.0 * f(th + h) - 8.0 * f(th - h) + f(th - 2.0 * h))
                    / (12.0 * h)
            };
            // Unwrapped around th so the difference never crosses the ±π cut.
            let th2 = |x: f64| wrap(m.kinematics(x).unwrap().theta2_rad - r.position.theta2_rad);
            let th3 = |x: f64| wrap(m.kinematics(x).unwrap().theta3_rad - r.position.theta3_rad);
            let d2 = |x: f64| m.ratios(x).unwrap().dtheta2;
            let d3 = |x: f64| m.ratios(x).unwrap().dtheta3;
            assert!((r.dtheta2 - fd(&th2)).abs() < 1e-9, "{branch:?} {th}");
            assert!((r.dtheta3 - fd(&th3)).abs() < 1e-9, "{branch:?} {th}");
            assert!((r.d2theta2 - fd(&d2)).abs() < 1e-8, "{branch:?} {th}");
            assert!((r.d2theta3 - fd(&d3)).abs() < 1e-8, "{branch:?} {th}");
        }
    }
}

/// The velocity ratios satisfy the differentiated closure J_g θ̇ = 0 (eq 2.57–2.59) exactly.
#[test]
fn ratios_satisfy_the_constraint_jacobian() {
    let m = model(Branch::Up);
    let p = *m.params();
    for k in 0..100 {
        let th = 0.0628 * k as f64;
        let r = m.ratios(th).unwrap();
        let phi2 = th + r.position.theta2_rad;
        let th3 = r.position.theta3_rad;
        // eq 2.59, with θ̇ = (1, dθ2, dθ3).
        let gx = (-p.d2_m * phi2.sin() - p.d1_m * th.sin()) - p.d2_m * phi2.sin() * r.dtheta2
            + p.d3_m * th3.sin() * r.dtheta3;
        let gy = (p.d2_m * phi2.cos() + p.d1_m * th.cos()) + p.d2_m * phi2.cos() * r.dtheta2
            - p.d3_m * th3.cos() * r.dtheta3;
        assert!(gx.abs() < 1e-16 && gy.abs() < 1e-16, "{gx:e} {gy:e}");
    }
}

/// A linkage that cannot close over part of the rotation reports `Unreachable` there; a
/// change-point linkage in its flat configuration reports a singular or unreachable state,
/// never a number.
#[test]
fn unreachable_and_singular_states_are_errors() {
    // Double rocker (coupler shortest): |B − P| spans [0.02, 0.22] m but links 2 and 3 only
    // reach [0.05, 0.15] m, so link 1 rocks within about θ1 ∈ (1.6, 2.6) rad.
    let p = RobotParams {
        d1_m: 0.10,
        d2_m: 0.05,
        d3_m: 0.10,
        l_m: 0.12,
        lc2_m: 0.025,
        ..RobotParams::default()
    };
    let m = FourBarModel::new(p).unwrap();
    assert_eq!(
        m.kinematics(PI),
        Err(ModelError::Unreachable { theta1_rad: PI })
    );
    assert_eq!(
        m.kinematics(0.3),
        Err(ModelError::Unreachable { theta1_rad: 0.3 })
    );
    assert!(m.kinematics(2.0).is_ok());
    // Change point: d1 = d3 = 1, d2 = l = 2; at θ1 = 0, |B − P| = 3 = d2 + d3 (flat).
    let p = RobotParams {
        d1_m: 1.0,
        d2_m: 2.0,
        d3_m: 1.0,
        l_m: 2.0,
        lc1_m: 0.5,
        lc2_m: 1.0,
        lc3_m: 0.5,
        ..RobotParams::default()
    };
    let m = FourBarModel::new(p).unwrap();
    match m.kinematics(0.0) {
        Err(ModelError::Singular { theta1_rad } | ModelError::Unreachable { theta1_rad }) => {
            assert_eq!(theta1_rad, 0.0)
        }
        other => panic!("flat change point gave {other:?}"),
    }
    assert!(m.kinematics(1.0).is_ok());
    assert_eq!(m.kinematics(f64::NAN), Err(ModelError::NonFinite));
}
