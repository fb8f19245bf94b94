//! The controller that runs: injection of the learned correction, saturation with
//! anti-windup, the sampled integral, the reference table, construction in place, errors.
#![cfg(test)]

use fourbar_core::controller::{
    AntiWindup, ControlError, Controller, ControllerSettings, Saturation,
};
use fourbar_core::{FourBarModel, IlcCycle, Integrator, Model, ModelError, Plant, Trajectory};
use ilc::{IlcConfig, Injection, LawConfig, QFilter};

const N: usize = 3000;

/// A controller in a leaked heap slot (tests only: firmware uses a `static`).
fn controller(settings: &ControllerSettings) -> &'static mut Controller<FourBarModel, N> {
    let slot = Box::leak(Box::new_uninit());
    Controller::init(slot, FourBarModel::thesis(), settings).unwrap()
}

fn with_injection(injection: Injection) -> ControllerSettings {
    let mut s = ControllerSettings::thesis();
    s.ilc = IlcConfig {
        law: LawConfig::p_type(0.5),
        q_filter: QFilter::None,
        injection,
        ..s.ilc
    };
    s
}

/// A smooth test correction, one value per sample.
fn bump(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let x = (i as f64 - 900.0) / 50.0;
            1e-3 * (-x * x).exp()
        })
        .collect()
}

#[test]
fn serial_full_adds_the_correction_and_its_central_differences() {
    let c = controller(&with_injection(Injection::SerialFull));
    let u = bump(c.samples_per_cycle());
    c.load_correction(&u).unwrap();
    let i = 880;
    let ts = c.period_s();
    let d = c.desired(i);
    let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
    assert_eq!(out.reference.pos_rad, d.pos_rad + u[i]);
    let rate = (u[i + 1] - u[i - 1]) / (2.0 * ts);
    let accel = (u[i + 1] - 2.0 * u[i] + u[i - 1]) / (ts * ts);
    assert!((out.reference.vel_rad_s - (d.vel_rad_s + rate)).abs() < 1e-12);
    assert!((out.reference.acc_rad_s2 - (d.acc_rad_s2 + accel)).abs() < 1e-9);
    // Measured on the desired state: the PID sees exactly the correction as its error.
    let g = c.gains();
    assert!((out.terms.p_rad_s2 - g.kp * u[i]).abs() < 1e-12);
    assert!((out.terms.d_rad_s2 - g.kd * rate).abs() < 1e-9);
    assert_eq!(out.tau_feedforward_nm, 0.0);
}

#[test]
fn serial_position_leaves_velocity_and_acceleration_alone() {
    let c = controller(&with_injection(Injection::SerialPosition));
    let u = bump(c.samples_per_cycle());
    c.load_correction(&u).unwrap();
    let i = 900;
    let d = c.desired(i);
    let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
    assert_eq!(out.reference.pos_rad, d.pos_rad + u[i]);
    assert_eq!(out.reference.vel_rad_s, d.vel_rad_s);
    assert_eq!(out.reference.acc_rad_s2, d.acc_rad_s2);
}

#[test]
fn parallel_torque_adds_the_correction_to_the_computed_torque() {
    let c = controller(&with_injection(Injection::ParallelTorque));
    let u = bump(c.samples_per_cycle());
    c.load_correction(&u).unwrap();
    let i = 900;
    let d = c.desired(i);
    let out = c.evaluate(i, 0.0, d.pos_rad, d.vel_rad_s, 0.0).unwrap();
    assert_eq!(out.reference, out.desired);
    assert_eq!(out.tau_link_nm, out.terms.tau_link_unsat_nm + u[i]);
    assert_eq!(out.tau_motor_nm, out.tau_link_nm / 4.0);
}

#[test]
fn on_the_reference_at_rest_the_step_needs_no_torque() {
    let c = controller(&with_injection(Injection::SerialFull));
    let out = c.step(0, 0.0, 0.0).unwrap();
    assert_eq!(out.error_rad, 0.0);
    assert_eq!(out.tau_link_nm, 0.0);
    assert_eq!(c.integral_rad_s(), 0.0);
}

#[test]
fn torque_limit_clips_and_conditional_anti_windup_holds_the_integral() {
    let mut s = ControllerSettings::thesis();
    s.saturation = Saturation {
        limit_nm: 1e-3,
        anti_windup: AntiWindup::Conditional,
    };
    let c = controller(&s);
    // 0.1 rad behind the reference at rest: Kp·0.1 ≈ 189 rad/s² needs far more than 1 mN·m.
    let out = c.step(0, -0.1, 0.0).unwrap();
    assert!(out.saturated);
    assert_eq!(out.tau_link_nm, 1e-3);
    assert_eq!(c.integral_rad_s(), 0.0);
    // Conditional: held only while the error pushes further into the limit.
    assert_eq!(s.saturation.integral_rate(0.1, 1e-3, true), 0.0);
    assert_eq!(s.saturation.integral_rate(0.1, -1e-3, true), 0.1);
    assert_eq!(s.saturation.integral_rate(0.1, 1e-4, false), 0.1);
    // Without anti-windup the integral grows by e·Ts.
    s.saturation.anti_windup = AntiWindup::None;
    let c = controller(&s);
    c.step(0, -0.1, 0.0).unwrap();
    assert!((c.integral_rad_s() - 0.1 * 1e-3).abs() < 1e-15);
    // Unsaturated: the integral enters the next evaluation as Ki·∫e.
    let out = c.step(1, -0.1, 0.0).unwrap();
    assert!((out.terms.i_rad_s2 - c.gains().ki * 1e-4).abs() < 1e-12);
}

#[test]
fn the_sampled_loop_on_the_plant_tracks_closely() {
    let c = controller(&ControllerSettings::thesis());
    let model = FourBarModel::thesis();
    let mut plant = Plant::new(model, 0.0, Integrator::Rk8);
    let mut max_err = 0.0f64;
    for i in 0..N {
        let out = c.step(i, plant.theta1_rad, plant.theta1d_rad_s).unwrap();
        max_err = max_err.max(out.error_rad.abs());
        plant.step(out.tau_link_nm, 1e-3).unwrap();
    }
    println!("sampled 1 kHz, exact model: max |e| = {max_err:e} rad");
    assert!((plant.t_s - 3.0).abs() < 1e-12);
    // The held torque lags the reference acceleration by about half a sample: an acceleration
    // deficit of jerk·dt/2 ≈ 1 rad/s² at the jerk peaks, i.e. an error of order 1/Kp ≈ 5e-4
    // rad. A small error, but not round-off.
    assert!(max_err > 1e-6 && max_err < 2e-3, "{max_err:e}");
    let summary = c.end_cycle().unwrap();
    assert_eq!(summary.iteration, 1);
    assert!((summary.report.metrics.max_abs_error - max_err).abs() < 1e-15);
}

#[test]
fn learning_lowers_the_error_from_cycle_to_cycle() {
    // The application's default law: P-type 0.65, full-reference injection, zero-phase
    // second-order Butterworth Q at 20 Hz.
    let mut s = ControllerSettings::thesis();
    s.ilc.law = LawConfig::p_type(0.65);
    s.ilc.injection = Injection::SerialFull;
    s.ilc.q_filter = QFilter::Butterworth {
        cutoff_hz: 20.0,
        order: 2,
    };
    let c = controller(&s);
    let plant_model =
        FourBarModel::new(fourbar_core::RobotParams::default().with_link1_inertia_offset(0.001))
            .unwrap();
    let mut plant = Plant::new(plant_model, 0.0, Integrator::Rk4);
    let mut rms = Vec::new();
    for _ in 0..4 {
        for i in 0..N {
            let out = c.step(i, plant.theta1_rad, plant.theta1d_rad_s).unwrap();
            plant.step(out.tau_link_nm, 1e-3).unwrap();
        }
        rms.push(c.end_cycle().unwrap().report.metrics.rms_error);
    }
    println!("RMS per cycle: {rms:?}");
    assert!(rms.windows(2).all(|w| w[1] < w[0]), "{rms:?}");
    assert!(rms[3] < 0.1 * rms[0], "{rms:?}");
}

#[test]
fn reference_is_the_trajectory_on_and_off_the_sample_grid() {
    let c = controller(&ControllerSettings::thesis());
    let cycle = IlcCycle::THESIS;
    for (i, off) in [
        (600, 0.0),
        (600, 0.5e-3),
        (700, 1e-3),
        (701, 0.3e-3),
        (2999, 1e-3),
    ] {
        let a = c.evaluate(i, off, 0.0, 0.0, 0.0).unwrap().desired;
        let b = cycle.sample(i as f64 * 1e-3 + off);
        assert!((a.pos_rad - b.pos_rad).abs() < 1e-12, "{i} {off}");
        assert!((a.vel_rad_s - b.vel_rad_s).abs() < 1e-9, "{i} {off}");
        assert!((a.acc_rad_s2 - b.acc_rad_s2).abs() < 1e-6, "{i} {off}");
    }
}

#[test]
fn a_cycle_that_does_not_fit_or_is_not_whole_is_refused_with_its_numbers() {
    let slot = Box::leak(Box::<Controller<FourBarModel, 1000>>::new_uninit());
    let e =
        Controller::init(slot, FourBarModel::thesis(), &ControllerSettings::thesis()).unwrap_err();
    assert_eq!(
        e,
        ControlError::CycleTooLong {
            cycle_s: 3.0,
            period_s: 1e-3,
            samples: 3000,
            capacity: 1000
        }
    );
    assert!(e.to_string().contains("hold at most 1000"), "{e}");
    let mut s = ControllerSettings::thesis();
    s.period_s = 0.7e-3;
    let slot = Box::leak(Box::<Controller<FourBarModel, N>>::new_uninit());
    let e = Controller::init(slot, FourBarModel::thesis(), &s).unwrap_err();
    assert!(matches!(e, ControlError::CycleNotWhole { .. }), "{e:?}");
    s = ControllerSettings::thesis();
    s.saturation.limit_nm = 0.0;
    let slot = Box::leak(Box::<Controller<FourBarModel, N>>::new_uninit());
    let e = Controller::init(slot, FourBarModel::thesis(), &s).unwrap_err();
    assert_eq!(
        e,
        ControlError::InvalidSetting {
            name: "torque_limit_link_nm",
            value: 0.0
        }
    );
}

#[test]
fn the_norm_optimal_law_needs_its_storage() {
    let mut s = ControllerSettings::thesis();
    s.norm_optimal = Some(ilc::NormOptimalConfig::DEFAULT);
    // The default third parameter: no storage for the law.
    let slot = Box::leak(Box::<Controller<FourBarModel, N>>::new_uninit());
    let e = Controller::init(slot, FourBarModel::thesis(), &s).unwrap_err();
    assert_eq!(
        e,
        ControlError::NormOptimalTooLong {
            samples: 3000,
            capacity: 0
        }
    );
    assert!(e.to_string().contains("holds 0"), "{e}");
    let slot = Box::leak(Box::<Controller<FourBarModel, N, 2999>>::new_uninit());
    let e = Controller::init(slot, FourBarModel::thesis(), &s).unwrap_err();
    assert!(
        matches!(e, ControlError::NormOptimalTooLong { capacity: 2999, .. }),
        "{e:?}"
    );
    let slot = Box::leak(Box::<Controller<FourBarModel, N, N>>::new_uninit());
    let c = Controller::init(slot, FourBarModel::thesis(), &s).unwrap();
    assert!(c.norm_optimal().is_some());
}

#[test]
fn a_model_error_leaves_the_integral_unchanged() {
    let c = controller(&ControllerSettings::thesis());
    c.set_integral(0.1);
    assert_eq!(c.step(0, f64::NAN, 0.0), Err(ModelError::NonFinite));
    assert_eq!(c.integral_rad_s(), 0.1);
}

#[test]
fn a_full_rotation_cycle_advances_the_desired_angle_by_a_turn() {
    let mut s = ControllerSettings::thesis();
    s.trajectory.shape = fourbar_core::CycleShape::FullRotation;
    let c = controller(&s);
    let before = c.desired(10).pos_rad;
    c.end_cycle().unwrap();
    let after = c.desired(10).pos_rad;
    assert!((after - before - core::f64::consts::TAU).abs() < 1e-12);
    c.restart();
    assert_eq!(c.desired(10).pos_rad, before);
}

#[test]
fn size_is_the_buffers_plus_a_few_hundred_bytes() {
    // Ten cycle buffers of N doubles (seven in the learner, three in the reference table).
    let per_sample = 10 * 8;
    // The norm-optimal law's storage, per sample of the third parameter: linearised loop 168,
    // gains and change 56, measured state 24.
    let per_norm_optimal_sample = 248;
    let size = core::mem::size_of::<Controller<FourBarModel, N>>();
    let buffers = per_sample * N;
    println!("Controller<FourBarModel, {N}>: {size} B");
    assert!(size >= buffers && size < buffers + 16 * 1024, "{size}");
    // Model is a generic parameter: the plant model's size counts, the learner's does not
    // change with it.
    assert_eq!(
        core::mem::size_of::<Controller<FourBarModel, 16_384>>() - size,
        per_sample * (16_384 - N)
    );
    assert_eq!(
        core::mem::size_of::<Controller<FourBarModel, N, N>>() - size,
        per_norm_optimal_sample * N
    );
    let _ = FourBarModel::thesis().transmission_ratio();
}

#[test]
fn the_norm_optimal_law_needs_248_bytes_per_sample() {
    use fourbar_core::controller::{LoopSample, NORM_OPTIMAL_STATES};
    type Law<const M: usize> = ilc::NormOptimal<M, NORM_OPTIMAL_STATES>;
    // Per sample: the controller's linearised loop (3×3 transition, four 3-vector input
    // columns), the learner's gain row (5), feedforward and change, the measured (θ, θ̇, ∫e).
    assert_eq!(core::mem::size_of::<LoopSample>(), 21 * 8);
    for (samples, learner) in [
        (3_000, core::mem::size_of::<Law<3_000>>()),
        (16_384, core::mem::size_of::<Law<16_384>>()),
    ] {
        assert!(
            learner >= 56 * samples && learner < 56 * samples + 256,
            "{learner}"
        );
        let law = learner + samples * (core::mem::size_of::<LoopSample>() + 3 * 8);
        println!("norm-optimal law, {samples} samples per cycle: {law} B");
        assert!(law >= 248 * samples && law < 248 * samples + 256, "{law}");
    }
}
