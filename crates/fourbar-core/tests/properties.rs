//! Property tests over random states and random valid crank-rocker geometries: closure at
//! round-off, M̄ > 0, inverse dynamics equal to the independent constrained open chain,
//! F̄ = ½ dM̄/dθ1 θ̇1², and the branch rule.
#![cfg(test)]

mod common;

use core::f64::consts::PI;

use common::{inverse_dynamics, solve_angles};
use fourbar_core::{Branch, FourBarModel, Grashof, Model, RobotParams};
use proptest::prelude::*;

/// Random crank-rocker robots (link 1 turns fully), with random mass properties.
fn crank_rocker() -> impl Strategy<Value = RobotParams> {
    (
        (0.05f64..0.3, 0.05f64..0.3, 0.05f64..0.3, 0.1f64..0.9),
        (0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0),
        (0.01f64..1.0, 0.01f64..1.0, 0.01f64..1.0),
        (1e-6f64..1e-3, 1e-6f64..1e-3, 1e-6f64..1e-3),
        prop::bool::ANY,
    )
        .prop_map(
            |((d2, d3, l, f1), (c1, c2, c3), (m1, m2, m3), (i1, i2, i3), up)| {
                // d1 a fraction of the shortest other link, so it is the shortest.
                let d1 = f1 * d2.min(d3).min(l);
                RobotParams {
                    d1_m: d1,
                    d2_m: d2,
                    d3_m: d3,
                    l_m: l,
                    lc1_m: c1 * d1,
                    lc2_m: c2 * d2,
                    lc3_m: c3 * d3,
                    m1_kg: m1,
                    m2_kg: m2,
                    m3_kg: m3,
                    i1_kgm2: i1,
                    i2_kgm2: i2,
                    i3_kgm2: i3,
                    branch: if up { Branch::Up } else { Branch::Down },
                    ..RobotParams::default()
                }
            },
        )
        .prop_filter("crank-rocker that closes all the way round", |p| {
            p.validate() == Ok(Grashof::CrankRocker) && p.check_range(0.0, 2.0 * PI).is_ok()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_geometry_and_state_match_the_open_chain(
        p in crank_rocker(),
        theta1 in 0.0f64..(2.0 * PI),
        theta1d in -20.0f64..20.0,
        theta1dd in -300.0f64..300.0,
    ) {
        let m = FourBarModel::new(p).unwrap();
        let pos = m.kinematics(theta1).unwrap();
        // Stay clear of near-flat chains, where both formulations lose digits.
        prop_assume!(pos.parallel_margin_rad > 0.1);
        let scale_m = p.d1_m + p.d2_m + p.d3_m + p.l_m;
        prop_assert!(pos.closure_residual_m < 4.0 * f64::EPSILON * scale_m);
        // Branch rule: (P − B) × (C − B) < 0 on the up branch, > 0 on the down branch.
        let pb = [-p.l_m - pos.b_m[0], -pos.b_m[1]];
        let cb = [pos.c_m[0] - pos.b_m[0], pos.c_m[1] - pos.b_m[1]];
        let cross = pb[0] * cb[1] - pb[1] * cb[0];
        match p.branch {
            Branch::Up => prop_assert!(cross < 0.0),
            Branch::Down => prop_assert!(cross > 0.0),
        }
        // Newton from a perturbed start converges to the same assembly.
        let guess = [theta1 + pos.theta2_rad + 1e-3, pos.theta3_rad - 1e-3];
        let angles = solve_angles(&p, theta1, guess);
        let reference = inverse_dynamics(&p, theta1, theta1d, theta1dd, angles);
        let red = m.reduced(theta1, theta1d).unwrap();
        prop_assert!(red.mass_kgm2 > 0.0);
        let tau = red.torque_nm(theta1dd);
        let scale = red.mass_kgm2 * theta1dd.abs() + red.bias_nm.abs() + 1e-300;
        prop_assert!(
            (tau - reference.tau).abs() < 1e-10 * scale,
            "tau {} vs {} (scale {})", tau, reference.tau, scale
        );
        if theta1d.abs() > 0.1 {
            let from_t = 2.0 * reference.kinetic / (theta1d * theta1d);
            prop_assert!((red.mass_kgm2 - from_t).abs() < 1e-10 * from_t);
        }
    }

    #[test]
    fn bias_is_half_mass_derivative_for_random_geometry(
        p in crank_rocker(),
        theta1 in 0.0f64..(2.0 * PI),
        theta1d in -20.0f64..20.0,
    ) {
        let m = FourBarModel::new(p).unwrap();
        prop_assume!(m.kinematics(theta1).unwrap().parallel_margin_rad > 0.1);
        let h = 1e-4;
        let d = |h: f64| (m.mass_kgm2(theta1 + h).unwrap() - m.mass_kgm2(theta1 - h).unwrap()) / (2.0 * h);
        let dm = (4.0 * d(h / 2.0) - d(h)) / 3.0;
        let red = m.reduced(theta1, theta1d).unwrap();
        let expected = 0.5 * dm * theta1d * theta1d;
        // Relative to the mass scale: dM̄/dθ is at most of order M̄ / (parallel margin).
        let scale = red.mass_kgm2 * theta1d * theta1d * 100.0;
        prop_assert!((red.bias_nm - expected).abs() < 1e-7 * scale + 1e-300,
            "{} vs {}", red.bias_nm, expected);
        // The bias of the mirror assembly at −θ1 is opposite.
        let mirror = FourBarModel::new(p.with_branch(match p.branch {
            Branch::Up => Branch::Down,
            Branch::Down => Branch::Up,
        })).unwrap();
        let rm = mirror.reduced(-theta1, theta1d).unwrap();
        prop_assert!((rm.mass_kgm2 - red.mass_kgm2).abs() < 1e-12 * red.mass_kgm2);
        prop_assert!((rm.bias_nm + red.bias_nm).abs() < 1e-10 * scale + 1e-300);
    }
}

/// One RK4 step by the generic integrator ([`fourbar_core::plant::step`]), to hold the
/// four-bar's fused `Model::step_rk4` against.
fn generic_rk4(m: &FourBarModel, x: [f64; 2], tau: f64, h: f64) -> [f64; 2] {
    fourbar_core::plant::step(m, fourbar_core::Integrator::Rk4, x, tau, h).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// The fused RK4 step (one sincos, angle addition at the stages) is the generic RK4 step
    /// to round-off, for random robots with friction and rotor inertia, on both sides of the
    /// series threshold (|θ̇|·h up to 0.5 rad).
    #[test]
    fn fused_rk4_step_is_the_generic_step(
        p in crank_rocker(),
        (viscous, coulomb, smoothing, rotor) in (0.0f64..0.01, 0.0f64..0.05, 0.0f64..0.1, 0.0f64..1e-5),
        theta1 in -10.0f64..10.0,
        theta1d in -100.0f64..100.0,
        tau in -1.0f64..1.0,
        h in prop::sample::select(vec![1e-4, 1e-3, 5e-3]),
    ) {
        let p = RobotParams {
            viscous_nms_per_rad: viscous,
            coulomb_nm: coulomb,
            coulomb_smoothing_rad_s: smoothing,
            rotor_inertia_kgm2: rotor,
            ..p
        };
        let m = FourBarModel::new(p).unwrap();
        let fused = m.step_rk4(theta1, theta1d, tau, h).unwrap();
        let generic = generic_rk4(&m, [theta1, theta1d], tau, h);
        // Round-off relative to the sizes in play: the angles and the changes over the step
        // (near-singular random robots can turn by tens of radians in one 5-ms step).
        let (dtheta, dv) = ((generic[0] - theta1).abs(), (generic[1] - theta1d).abs());
        prop_assert!(
            (fused[0] - generic[0]).abs() <= 1e-14 * (1.0 + theta1.abs() + dtheta),
            "θ: fused {} generic {}", fused[0], generic[0]
        );
        prop_assert!(
            (fused[1] - generic[1]).abs() <= 1e-12 * (1.0 + theta1d.abs() + dv),
            "θ̇: fused {} generic {}", fused[1], generic[1]
        );
    }
}
