//! Empirical convergence order of the fixed-step integrators on ODEs with known solutions.
#![cfg(test)]

use fourbar_core::Integrator;

/// Global error at t = T of y′ = y·cos t (y = exp(sin t)) together with the harmonic
/// oscillator x″ = −x (x = cos t): time-dependent and oscillatory, exact solutions known.
fn global_error(integrator: Integrator, steps: usize) -> f64 {
    let t_end = 4.0;
    let h = t_end / steps as f64;
    let mut x = [1.0, 1.0, 0.0];
    let mut t = 0.0;
    for k in 0..steps {
        x = integrator
            .step(
                |t, x: &[f64; 3]| -> Result<[f64; 3], ()> { Ok([x[0] * t.cos(), x[2], -x[1]]) },
                t,
                &x,
                h,
            )
            .unwrap();
        t = (k + 1) as f64 * h;
    }
    let exact = [t_end.sin().exp(), t_end.cos(), -t_end.sin()];
    x.iter()
        .zip(&exact)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

fn observed_order(integrator: Integrator, coarse_steps: usize) -> f64 {
    let e1 = global_error(integrator, coarse_steps);
    let e2 = global_error(integrator, 2 * coarse_steps);
    println!(
        "{integrator:?}: err({coarse_steps}) = {e1:e}, err({}) = {e2:e}, ratio {}",
        2 * coarse_steps,
        e1 / e2
    );
    (e1 / e2).log2()
}

#[test]
fn rk4_is_fourth_order() {
    let p = observed_order(Integrator::Rk4, 80);
    assert!((p - 4.0).abs() < 0.1, "observed order {p}");
}

#[test]
fn rk8_is_eighth_order() {
    // Coarse enough (h = 0.4 and 0.29) that the error stays far above round-off at the finer
    // step; at these steps the ratio is 300–307 (p ≈ 8.2, approaching 2⁸ = 256 from above as
    // h shrinks), well apart from 2⁷ and 2⁹.
    for coarse in [10, 14] {
        let p = observed_order(Integrator::Rk8, coarse);
        assert!((p - 8.0).abs() < 0.4, "observed order {p}");
    }
}

#[test]
fn derivative_errors_stop_the_step() {
    #[derive(Debug, PartialEq)]
    struct Boom(usize);
    for integ in [Integrator::Rk4, Integrator::Rk8] {
        let mut calls = 0;
        let r = integ.step(
            |_t, x: &[f64; 1]| {
                calls += 1;
                if calls == 3 {
                    Err(Boom(calls))
                } else {
                    Ok([x[0]])
                }
            },
            0.0,
            &[1.0],
            0.1,
        );
        assert_eq!(r, Err(Boom(3)));
        assert_eq!(calls, 3);
        assert_eq!(
            integ.stages(),
            if integ == Integrator::Rk4 { 4 } else { 12 }
        );
    }
}

/// A polynomial right-hand side of degree ≤ 7 in t is integrated exactly by an 8th-order
/// method (quadrature of ∫ t⁷): one step from 0 to 1 gives 1/8.
#[test]
fn rk8_integrates_degree_seven_quadrature_exactly() {
    let y = Integrator::Rk8
        .step(
            |t, _x: &[f64; 1]| -> Result<[f64; 1], ()> { Ok([t.powi(7)]) },
            0.0,
            &[0.0],
            1.0,
        )
        .unwrap();
    assert!((y[0] - 0.125).abs() < 1e-15, "{}", y[0]);
    let y4 = Integrator::Rk4
        .step(
            |t, _x: &[f64; 1]| -> Result<[f64; 1], ()> { Ok([t.powi(4)]) },
            0.0,
            &[0.0],
            1.0,
        )
        .unwrap();
    // Simpson's rule, which RK4 reduces to, is not exact for t⁴: 5/24 instead of 1/5.
    assert!((y4[0] - 5.0 / 24.0).abs() < 1e-15);
}

/// A plant brought to rest never carries subnormal numbers in its state (they make every
/// later step several times slower): below `TINY_STATE` the state is exactly zero.
#[test]
fn a_plant_at_rest_settles_to_zero_not_to_subnormals() {
    use fourbar_core::plant::TINY_STATE;
    use fourbar_core::{FourBarModel, Plant};
    for integrator in [Integrator::Rk4, Integrator::Rk8] {
        let mut plant = Plant::new(FourBarModel::thesis(), 0.5, integrator);
        // A damped spring about θ1 = 2 rad: settles in ~5 s, then decays by e every ~0.5 s,
        // which would reach the subnormal range after a few hundred simulated seconds.
        let mut settled_at = None;
        for k in 0..400_000 {
            let tau = 0.05 * (2.0 - plant.theta1_rad) - 0.004 * plant.theta1d_rad_s;
            plant.step(tau, 1e-3).unwrap();
            for x in [plant.theta1_rad - 2.0, plant.theta1d_rad_s] {
                assert!(!x.is_subnormal(), "{integrator:?} step {k}: {x:e}");
            }
            assert!(
                plant.theta1d_rad_s == 0.0 || plant.theta1d_rad_s.abs() >= TINY_STATE,
                "{integrator:?} step {k}: {:e}",
                plant.theta1d_rad_s
            );
            if settled_at.is_none() && plant.theta1d_rad_s == 0.0 {
                settled_at = Some(k);
            }
        }
        // RK4 does come to rest (the case this guards); RK8's round-off leaves an
        // ulp-level limit cycle about θ1 = 2 instead, which must stay normal all the same.
        if integrator == Integrator::Rk4 {
            assert!(settled_at.is_some(), "{integrator:?}: never at rest");
        }
        assert!((plant.theta1_rad - 2.0).abs() < 1e-12, "{integrator:?}");
    }
}
