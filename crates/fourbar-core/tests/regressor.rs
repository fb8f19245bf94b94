//! The regressor `Y(θ1, θ̇1, θ̈1)` against the model's own inverse dynamics (the projected open
//! chain, an independent formulation of the same energy) at random states and parameters, the
//! bias columns against ½·d/dθ1 of their inertia coefficient, and the point-mass identity
//! that makes one coupler/link-3 combination unidentifiable.
#![cfg(test)]

use core::f64::consts::PI;

use fourbar_core::regressor::{STANDARD_PARAMETERS, predict, standard_parameters};
use fourbar_core::{FourBarModel, Model, RobotParams};
use proptest::prelude::*;

/// The thesis robot with every mass property, the rotor inertia and the friction perturbed
/// by the factors in `f` (each in [0.5, 1.5]).
fn perturbed(f: [f64; 10], smoothing: f64) -> RobotParams {
    let t = RobotParams::THESIS;
    RobotParams {
        m1_kg: t.m1_kg * f[0],
        m2_kg: t.m2_kg * f[1],
        m3_kg: t.m3_kg * f[2],
        i1_kgm2: t.i1_kgm2 * f[3],
        i2_kgm2: t.i2_kgm2 * f[4],
        i3_kgm2: t.i3_kgm2 * f[5],
        lc2_m: t.lc2_m * f[6],
        rotor_inertia_kgm2: 2e-6 * f[7],
        viscous_nms_per_rad: 0.01 * f[8],
        coulomb_nm: 0.02 * f[9],
        coulomb_smoothing_rad_s: smoothing,
        ..t
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn y_times_p_is_the_inverse_dynamics(
        f in prop::array::uniform10(0.5f64..1.5),
        smoothing in prop::sample::select(vec![0.0, 0.01, 0.5]),
        theta1 in -PI..PI,
        theta1d in -30.0f64..30.0,
        theta1dd in -500.0f64..500.0,
    ) {
        let p = perturbed(f, smoothing);
        let model = FourBarModel::new(p).unwrap();
        let row = model.regressor(theta1, theta1d, theta1dd).unwrap();
        let std = standard_parameters(&p);
        let tau = model.inverse_dynamics(theta1, theta1d, theta1dd).unwrap();
        // Relative to the size of the terms summed, so a state where they cancel is not
        // judged against a tiny total.
        let scale: f64 = row.iter().zip(&std).map(|(y, q)| (y * q).abs()).sum();
        let err = (predict(&row, &std) - tau).abs();
        prop_assert!(err <= 1e-12 * scale, "Y·p − τ = {err:e}, terms {scale:e}");
    }

    #[test]
    fn velocity_columns_are_half_the_derivative_of_the_inertia_coefficients(
        theta1 in -PI..PI,
    ) {
        // τ = c θ̈1 + ½ c′ θ̇1² per column: c from the row at (θ̇1 = 0, θ̈1 = 1), the θ̇1²
        // part from (θ̇1 = 1, θ̈1 = 0), c′ by a central difference of c (truncation error
        // ~h²·c‴/6 ≈ 1e-10 of c here, so a wrong sign or factor shows by orders of magnitude).
        let model = FourBarModel::thesis();
        let h = 1e-5;
        let c = |t: f64| model.regressor(t, 0.0, 1.0).unwrap();
        let (plus, minus) = (c(theta1 + h), c(theta1 - h));
        let vel = model.regressor(theta1, 1.0, 0.0).unwrap();
        // Columns 0..7 are inertial; b and τc see θ̇1 itself, not θ̇1².
        for j in 0..7 {
            let half_derivative = 0.5 * (plus[j] - minus[j]) / (2.0 * h);
            let size = plus[j].abs().max(minus[j].abs()).max(1e-3);
            prop_assert!(
                (vel[j] - half_derivative).abs() <= 1e-6 * size,
                "column {j}: {} vs ½c′ = {}", vel[j], half_derivative
            );
        }
    }
}

#[test]
fn a_point_mass_at_c_is_the_same_on_the_coupler_as_on_link_3() {
    // Y_m2 + d2·Y_m2x + d2²·Y_I2B = d3²·Y_J3 at every state: the regroupings the base
    // parameters must find.
    let model = FourBarModel::thesis();
    let p = model.params();
    for k in 0..100 {
        let theta1 = -PI + 2.0 * PI * f64::from(k) / 100.0;
        let y = model
            .regressor(theta1, 7.0 - 0.1 * f64::from(k), 40.0)
            .unwrap();
        let coupler = y[2] + p.d2_m * y[3] + p.d2_m * p.d2_m * y[5];
        let rocker = p.d3_m * p.d3_m * y[6];
        let scale =
            y[2].abs() + (p.d2_m * y[3]).abs() + (p.d2_m * p.d2_m * y[5]).abs() + rocker.abs();
        assert!(
            (coupler - rocker).abs() <= 1e-12 * scale,
            "θ1 = {theta1}: {coupler} vs {rocker}"
        );
    }
}

#[test]
fn the_rows_are_of_the_documented_length_and_refuse_bad_states() {
    let model = FourBarModel::thesis();
    assert_eq!(
        model.regressor(0.3, 1.0, 1.0).unwrap().len(),
        STANDARD_PARAMETERS
    );
    assert!(model.regressor(f64::NAN, 0.0, 0.0).is_err());
    assert!(model.regressor(0.0, f64::INFINITY, 0.0).is_err());
    assert!(model.regressor(0.0, 0.0, f64::NAN).is_err());
}
