//! The computed-torque law: gains of thesis 5.1.2, the terms it reports, and closed-loop
//! tracking on the simulated plant. The sampled controller around it (integral, saturation,
//! learning) is tested in `controller.rs`.
#![cfg(test)]

use fourbar_core::{
    ComputedTorque, FourBarModel, IlcCycle, Integrator, Model, ModelError, PidGains, Plant,
    RobotParams, Setpoint, Trajectory,
};

#[test]
fn gains_match_the_thesis_numbers() {
    // docs/model.md / thesis 5.1.2: λ = 6.27/0.25 = 25.08.
    let g = PidGains::pid_from_response_time(0.25);
    assert!((g.kp - 1887.0192).abs() < 1e-10);
    assert!((g.ki - 15775.480512).abs() < 1e-9);
    assert!((g.kd - 75.24).abs() < 1e-12);
    // eq 2.81–2.83: λ = 4.73/Tr, Kp = λ², Kd = 2λ. For Tr = 0.25: λ = 18.92.
    let g = PidGains::pd_from_response_time(0.25);
    assert!((g.kp - 357.9664).abs() < 1e-10);
    assert_eq!(g.ki, 0.0);
    assert!((g.kd - 37.84).abs() < 1e-12);
}

/// Max |θd − θ1| over one thesis cycle with the law evaluated continuously (at every
/// integrator stage; ∫e is the third state), Rk8 with h = 1 ms, starting on the reference.
fn continuous_tracking_error(controller_model: FourBarModel) -> f64 {
    let plant = FourBarModel::thesis();
    let cycle = IlcCycle::default();
    let ct = ComputedTorque::new(controller_model, PidGains::pid_from_response_time(0.25));
    let h = 1e-3;
    let mut x = [0.0, 0.0, 0.0];
    let mut max_err = 0.0f64;
    for k in 0..3000 {
        let t = k as f64 * h;
        x = Integrator::Rk8
            .step(
                |t, x: &[f64; 3]| -> Result<[f64; 3], ModelError> {
                    let r = cycle.sample(t);
                    let terms = ct.evaluate(&r, x[0], x[1], x[2])?;
                    let acc = plant.forward_dynamics(x[0], x[1], terms.tau_link_unsat_nm)?;
                    Ok([x[1], acc, r.pos_rad - x[0]])
                },
                t,
                &x,
                h,
            )
            .unwrap();
        let r = cycle.sample((k + 1) as f64 * h);
        max_err = max_err.max((r.pos_rad - x[0]).abs());
    }
    max_err
}

/// With the exact model the closed loop is θ̈1 = θ̈d + feedback, so the error stays at the
/// integration round-off (thesis Fig 5.5: order 1e-14).
#[test]
fn exact_model_tracks_to_round_off() {
    let err = continuous_tracking_error(FourBarModel::thesis());
    println!("exact model: max |e| over the cycle = {err:e} rad");
    assert!(err < 1e-12, "{err:e}");
}

/// With the thesis's +0.001 kg·m² perturbation of I1 the error is far above round-off but
/// still small (Fig 5.6).
#[test]
fn perturbed_model_leaves_a_visible_error() {
    let m = FourBarModel::new(RobotParams::default().with_link1_inertia_offset(0.001)).unwrap();
    let err = continuous_tracking_error(m);
    println!("perturbed model: max |e| over the cycle = {err:e} rad");
    assert!(err > 1e-5 && err < 0.1, "{err:e}");
}

#[test]
fn terms_add_up_and_use_the_model() {
    let model = FourBarModel::thesis();
    let g = PidGains {
        kp: 100.0,
        ki: 10.0,
        kd: 5.0,
    };
    let ct = ComputedTorque::new(model, g);
    let r = Setpoint {
        pos_rad: 1.0,
        vel_rad_s: 2.0,
        acc_rad_s2: 3.0,
        jerk_rad_s3: 0.0,
    };
    let t = ct.evaluate(&r, 0.9, 2.5, 0.01).unwrap();
    assert_eq!(t.acc_ff_rad_s2, 3.0);
    assert!((t.p_rad_s2 - 10.0).abs() < 1e-12);
    assert!((t.i_rad_s2 - 0.1).abs() < 1e-15);
    assert!((t.d_rad_s2 + 2.5).abs() < 1e-12);
    assert!((t.u_rad_s2 - 10.6).abs() < 1e-12);
    let red = model.reduced(0.9, 2.5).unwrap();
    assert_eq!(t.mass_kgm2, red.mass_kgm2);
    assert_eq!(t.bias_nm, red.bias_nm);
    assert_eq!(
        t.tau_link_unsat_nm,
        red.mass_kgm2 * t.u_rad_s2 + red.bias_nm + red.friction_nm
    );
}

#[test]
fn bad_inputs_are_errors() {
    let ct = ComputedTorque::new(
        FourBarModel::thesis(),
        PidGains::pid_from_response_time(0.25),
    );
    assert_eq!(
        ct.evaluate(&Setpoint::rest(f64::NAN), 0.0, 0.0, 0.0),
        Err(ModelError::NonFinite)
    );
    assert_eq!(
        ct.evaluate(&Setpoint::rest(0.0), 0.0, 0.0, f64::INFINITY),
        Err(ModelError::NonFinite)
    );
    // The plant refuses a NaN torque and keeps its state.
    let mut plant = Plant::new(FourBarModel::thesis(), 0.2, Integrator::Rk4);
    assert_eq!(plant.step(f64::NAN, 1e-3), Err(ModelError::NonFinite));
    assert_eq!(plant.state(), [0.2, 0.0]);
    assert_eq!(plant.t_s, 0.0);
}

/// A constant torque from rest on the plant conserves the energy balance
/// ∫τ θ̇ dt = ½ M̄(θ) θ̇² (τ·Δθ for constant τ), for both integrators.
#[test]
fn plant_energy_balance_under_constant_torque() {
    for integ in [Integrator::Rk4, Integrator::Rk8] {
        let model = FourBarModel::thesis();
        let mut plant = Plant::new(model, 0.1, integ);
        let tau = 0.1;
        for _ in 0..2000 {
            plant.step(tau, 1e-4).unwrap();
        }
        let work = tau * (plant.theta1_rad - 0.1);
        let kinetic =
            0.5 * model.mass_kgm2(plant.theta1_rad).unwrap() * plant.theta1d_rad_s.powi(2);
        assert!(plant.theta1_rad > 1.0, "the link should have turned");
        assert!(
            (work - kinetic).abs() < 1e-9 * work,
            "{integ:?}: {work} vs {kinetic}"
        );
    }
}
