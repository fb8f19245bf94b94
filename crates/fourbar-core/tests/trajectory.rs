//! Poly7 and the ILC cycle: boundary conditions, symmetry, agreement with the coefficient
//! form of eq 2.65–2.74 (a5 corrected), continuity at the joins, periodic wrapping.
#![cfg(test)]

use core::f64::consts::PI;

use fourbar_core::{CycleShape, IlcCycle, ParamError, Poly7, Setpoint, Trajectory};

/// eq 2.65–2.68 with the coefficients of eq 2.69–2.74, a5 = 84(θ0 − θf)/tf⁵ (docs/model.md).
fn coefficient_form(theta0: f64, thetaf: f64, tf: f64, t: f64) -> [f64; 4] {
    let a = [
        theta0,
        0.0,
        0.0,
        0.0,
        -35.0 * (theta0 - thetaf) / tf.powi(4),
        84.0 * (theta0 - thetaf) / tf.powi(5),
        -70.0 * (theta0 - thetaf) / tf.powi(6),
        20.0 * (theta0 - thetaf) / tf.powi(7),
    ];
    let mut out = [0.0; 4];
    for (d, o) in out.iter_mut().enumerate() {
        for (i, ai) in a.iter().enumerate().skip(d) {
            // d-th derivative of t^i: i!/(i−d)! t^(i−d)
            let fall: f64 = (0..d).map(|j| (i - j) as f64).product();
            *o += ai * fall * t.powi((i - d) as i32);
        }
    }
    out
}

fn as_array(s: Setpoint) -> [f64; 4] {
    [s.pos_rad, s.vel_rad_s, s.acc_rad_s2, s.jerk_rad_s3]
}

#[test]
fn poly7_matches_the_coefficient_form() {
    let mv = Poly7::new(0.3, -2.2, 0.8);
    for k in 0..=80 {
        let t = 0.8 * k as f64 / 80.0;
        let got = as_array(mv.sample(t));
        let want = coefficient_form(0.3, -2.2, 0.8, t);
        for d in 0..4 {
            let scale = [2.5, 2.5 / 0.8, 2.5 / 0.64, 2.5 / 0.512][d] * 100.0;
            assert!(
                (got[d] - want[d]).abs() < 1e-13 * scale,
                "t = {t}, derivative {d}: {} vs {}",
                got[d],
                want[d]
            );
        }
    }
}

#[test]
fn poly7_boundary_conditions_are_exact() {
    let mv = Poly7::new(0.0, PI, 0.5);
    assert_eq!(mv.sample(0.0), Setpoint::rest(0.0));
    assert_eq!(mv.sample(0.5), Setpoint::rest(PI));
    // Just inside the ends, every derivative is tiny (they vanish to third order).
    let e = 1e-6;
    let s = mv.sample(e);
    // s = 2e-6: |ẋ| ≤ π·140 s³/tf = 7.1e-15, |ẍ| ≤ π·420 s²/tf² = 2.2e-8, |x| ≤ π·35 s⁴.
    assert!(s.pos_rad.abs() < 2e-21);
    assert!(s.vel_rad_s.abs() < 7.1e-15 && s.acc_rad_s2.abs() < 2.2e-8);
    let s = mv.sample(0.5 - e);
    assert!((s.pos_rad - PI).abs() < 1e-15 && s.vel_rad_s.abs() < 7.1e-15);
    // Outside the move it rests.
    assert_eq!(mv.sample(-1.0), Setpoint::rest(0.0));
    assert_eq!(mv.sample(7.0), Setpoint::rest(PI));
}

/// θ(tf − t) = θ0 + θf − θ(t); velocity and jerk even, acceleration odd about tf/2.
#[test]
fn poly7_is_point_symmetric_about_its_midpoint() {
    let mv = Poly7::new(-1.0, 2.0, 0.5);
    for k in 0..=50 {
        let t = 0.5 * k as f64 / 50.0;
        let a = mv.sample(t);
        let b = mv.sample(0.5 - t);
        assert!((a.pos_rad + b.pos_rad - 1.0).abs() < 1e-14);
        assert!((a.vel_rad_s - b.vel_rad_s).abs() < 1e-12);
        assert!((a.acc_rad_s2 + b.acc_rad_s2).abs() < 1e-10);
        assert!((a.jerk_rad_s3 - b.jerk_rad_s3).abs() < 1e-8);
    }
    // Peak velocity 35Δ/(16 tf) at the midpoint.
    assert!((mv.sample(0.25).vel_rad_s - 35.0 * 3.0 / 8.0).abs() < 1e-13);
    assert_eq!(mv.peak_velocity_rad_s(), 35.0 * 3.0 / 8.0);
}

#[test]
fn thesis_cycle_segments() {
    let c = IlcCycle::default();
    assert_eq!(c.period_s(), 3.0);
    assert_eq!(c.duration_s(), 3.0);
    let at = |t: f64| c.sample(t).pos_rad;
    assert_eq!(at(0.25), 0.0); // dwell td
    assert!((at(0.75) - PI / 2.0).abs() < 1e-15); // mid first move
    assert_eq!(at(1.0), PI); // dwell 2td from 1.0 to 2.0
    assert_eq!(at(1.99), PI);
    assert!((at(2.25) - PI / 2.0).abs() < 1e-15); // mid way back
    assert_eq!(at(2.5), 0.0);
    assert_eq!(at(2.9), 0.0);
    // The return is the mirror image of the outbound move.
    for k in 0..50 {
        let tau = 0.5 * k as f64 / 50.0;
        let out = c.sample(0.5 + tau);
        let back = c.sample(2.0 + tau);
        assert!((out.pos_rad + back.pos_rad - PI).abs() < 1e-14);
        assert!((out.vel_rad_s + back.vel_rad_s).abs() < 1e-12);
    }
}

/// Position, velocity and acceleration are continuous at every join (0.5, 1, 2, 2.5, 3 s).
#[test]
fn cycle_is_continuous_at_the_joins() {
    for shape in [CycleShape::ThereAndBack, CycleShape::FullRotation] {
        let c = IlcCycle {
            shape,
            ..IlcCycle::default()
        };
        for tj in [0.0, 0.5, 1.0, 2.0, 2.5, 3.0, 6.0] {
            let e = 1e-7;
            let a = as_array(c.sample(tj - e));
            let b = as_array(c.sample(tj + e));
            // Derivatives vanish to third order at the joins: |Δx| ≪ e for x, ẋ, ẍ.
            assert!((a[0] - b[0]).abs() < 1e-12, "{shape:?} pos at {tj}");
            assert!((a[1] - b[1]).abs() < 1e-10, "{shape:?} vel at {tj}");
            assert!((a[2] - b[2]).abs() < 1e-5, "{shape:?} acc at {tj}");
        }
    }
}

#[test]
fn cycle_wraps_periodically() {
    let c = IlcCycle::default();
    for k in 0..30 {
        let t = 0.1 * k as f64 + 0.013;
        let a = as_array(c.sample(t));
        for shift in [-6.0, -3.0, 3.0, 30.0] {
            let b = as_array(c.sample(t + shift));
            for d in 0..4 {
                assert!(
                    (a[d] - b[d]).abs() < 1e-9 * (1.0 + a[d].abs()),
                    "t {t} + {shift}"
                );
            }
        }
    }
    assert_eq!(c.split_time(-0.5), (-1, 2.5));
    assert_eq!(c.split_time(3.0), (1, 0.0));
}

/// Full rotation: 0 → π → 2π per cycle, and the angle accumulates 2π per cycle.
#[test]
fn full_rotation_accumulates_two_pi_per_cycle() {
    let c = IlcCycle {
        shape: CycleShape::FullRotation,
        ..IlcCycle::default()
    };
    assert_eq!(c.advance_per_cycle_rad(), 2.0 * PI);
    assert_eq!(c.sample(1.5).pos_rad, PI);
    assert_eq!(c.sample(2.9).pos_rad, 2.0 * PI);
    assert!((c.sample(2.25).pos_rad - 1.5 * PI).abs() < 1e-15);
    assert!(c.sample(2.25).vel_rad_s > 0.0);
    for k in 0..30 {
        let t = 0.1 * k as f64 + 0.013;
        let a = c.sample(t);
        let b = c.sample(t + 6.0);
        assert!((b.pos_rad - a.pos_rad - 4.0 * PI).abs() < 1e-12);
        assert!((b.vel_rad_s - a.vel_rad_s).abs() < 1e-9);
        let before = c.sample(t - 3.0);
        assert!((a.pos_rad - before.pos_rad - 2.0 * PI).abs() < 1e-12);
    }
}

#[test]
fn invalid_trajectories_are_rejected_and_sample_safely() {
    assert_eq!(
        Poly7::new(0.0, 1.0, 0.0).validate(),
        Err(ParamError::NonPositive {
            field: "duration_s",
            value: 0.0
        })
    );
    assert!(matches!(
        Poly7::new(f64::NAN, 1.0, 1.0).validate(),
        Err(ParamError::NonFinite {
            field: "theta0_rad",
            ..
        })
    ));
    assert_eq!(Poly7::new(0.0, 1.0, 0.0).sample(0.1), Setpoint::rest(1.0));
    let bad = IlcCycle {
        move_s: -1.0,
        ..IlcCycle::default()
    };
    assert_eq!(
        bad.validate(),
        Err(ParamError::NonPositive {
            field: "move_s",
            value: -1.0
        })
    );
    let bad = IlcCycle {
        dwell_s: -0.1,
        ..IlcCycle::default()
    };
    assert_eq!(
        bad.validate(),
        Err(ParamError::Negative {
            field: "dwell_s",
            value: -0.1
        })
    );
    assert_eq!(IlcCycle::default().validate(), Ok(()));
    let zero = IlcCycle {
        dwell_s: 0.0,
        move_s: 0.0,
        ..IlcCycle::default()
    };
    assert_eq!(zero.sample(1.0), Setpoint::rest(0.0));
    assert_eq!(IlcCycle::default().sample(f64::NAN), Setpoint::rest(0.0));
}
