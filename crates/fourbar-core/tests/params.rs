//! Parameter validation: every field named in its error, closure checks, Grashof classes.
#![cfg(test)]

use core::f64::consts::PI;

use fourbar_core::{Branch, FourBarModel, Grashof, ParamError, RobotParams};

type Setter = fn(&mut RobotParams, f64);

/// (field, setter, zero allowed?)
fn fields() -> Vec<(&'static str, Setter, bool)> {
    vec![
        ("d1_m", |p, v| p.d1_m = v, false),
        ("d2_m", |p, v| p.d2_m = v, false),
        ("d3_m", |p, v| p.d3_m = v, false),
        ("l_m", |p, v| p.l_m = v, false),
        ("lc1_m", |p, v| p.lc1_m = v, true),
        ("lc2_m", |p, v| p.lc2_m = v, true),
        ("lc3_m", |p, v| p.lc3_m = v, true),
        ("m1_kg", |p, v| p.m1_kg = v, false),
        ("m2_kg", |p, v| p.m2_kg = v, false),
        ("m3_kg", |p, v| p.m3_kg = v, false),
        ("i1_kgm2", |p, v| p.i1_kgm2 = v, false),
        ("i2_kgm2", |p, v| p.i2_kgm2 = v, false),
        ("i3_kgm2", |p, v| p.i3_kgm2 = v, false),
        ("transmission_ratio", |p, v| p.transmission_ratio = v, false),
        ("rotor_inertia_kgm2", |p, v| p.rotor_inertia_kgm2 = v, true),
        (
            "viscous_nms_per_rad",
            |p, v| p.viscous_nms_per_rad = v,
            true,
        ),
        ("coulomb_nm", |p, v| p.coulomb_nm = v, true),
        (
            "coulomb_smoothing_rad_s",
            |p, v| p.coulomb_smoothing_rad_s = v,
            true,
        ),
    ]
}

#[test]
fn each_bad_field_is_named_with_its_value() {
    for (field, set, zero_ok) in fields() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut p = RobotParams::default();
            set(&mut p, bad);
            match p.validate() {
                Err(ParamError::NonFinite { field: f, value }) => {
                    assert_eq!(f, field);
                    assert!(value.is_nan() == bad.is_nan());
                }
                other => panic!("{field} = {bad}: {other:?}"),
            }
            assert!(FourBarModel::new(p).is_err());
        }
        let mut p = RobotParams::default();
        set(&mut p, -1.0);
        let expected = if zero_ok {
            ParamError::Negative { field, value: -1.0 }
        } else {
            ParamError::NonPositive { field, value: -1.0 }
        };
        assert_eq!(p.validate(), Err(expected));
        let mut p = RobotParams::default();
        set(&mut p, 0.0);
        if zero_ok {
            assert!(p.validate().is_ok(), "{field} = 0 should be allowed");
        } else {
            assert_eq!(
                p.validate(),
                Err(ParamError::NonPositive { field, value: 0.0 })
            );
        }
    }
}

#[test]
fn error_messages_name_the_field() {
    let e = ParamError::NonPositive {
        field: "m2_kg",
        value: -0.5,
    };
    assert_eq!(e.to_string(), "parameter `m2_kg` must be > 0, got -0.5");
    let e = ParamError::ClosureLost { theta1_rad: 3.0 };
    assert!(e.to_string().contains("theta1 = 3 rad"));
}

#[test]
fn linkage_that_never_closes_is_refused() {
    // |B − P| ∈ [0.1, 0.3] but links 2 and 3 reach only [0, 0.04].
    let p = RobotParams {
        d1_m: 0.1,
        d2_m: 0.02,
        d3_m: 0.02,
        l_m: 0.2,
        lc2_m: 0.01,
        lc3_m: 0.01,
        ..RobotParams::default()
    };
    match p.validate() {
        Err(ParamError::NeverCloses {
            rho_min_m,
            rho_max_m,
            reach_min_m,
            reach_max_m,
        }) => {
            assert!((rho_min_m - 0.1).abs() < 1e-15 && (rho_max_m - 0.3).abs() < 1e-15);
            assert!(reach_min_m == 0.0 && (reach_max_m - 0.04).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    // Dyad too long to ever reach down to |B − P| ≤ 0.3: |d2 − d3| = 0.5.
    let p = RobotParams {
        d1_m: 0.1,
        d2_m: 0.7,
        d3_m: 0.2,
        l_m: 0.2,
        ..RobotParams::default()
    };
    assert!(matches!(p.validate(), Err(ParamError::NeverCloses { .. })));
}

#[test]
fn commanded_range_must_keep_closure() {
    let thesis = RobotParams::default();
    assert_eq!(thesis.check_range(0.0, PI), Ok(()));
    assert_eq!(thesis.check_range(-20.0, 20.0), Ok(()));
    // Double rocker: closes only for θ1 in about (1.65, 2.7) rad (|B − P| within [0.05, 0.15]).
    let rocker = RobotParams {
        d1_m: 0.10,
        d2_m: 0.05,
        d3_m: 0.10,
        l_m: 0.12,
        lc2_m: 0.025,
        ..RobotParams::default()
    };
    assert_eq!(rocker.validate(), Ok(Grashof::DoubleRocker));
    assert_eq!(rocker.check_range(1.8, 2.5), Ok(()));
    // The far end is checked: cos is smallest at π, inside the range.
    assert_eq!(
        rocker.check_range(2.0, 4.0),
        Err(ParamError::ClosureLost { theta1_rad: PI })
    );
    // The near end: cos is largest at the lower bound 1.0.
    assert_eq!(
        rocker.check_range(1.0, 2.0),
        Err(ParamError::ClosureLost { theta1_rad: 1.0 })
    );
    assert_eq!(
        thesis.check_range(1.0, 0.0),
        Err(ParamError::EmptyRange {
            theta_min_rad: 1.0,
            theta_max_rad: 0.0
        })
    );
    assert!(matches!(
        thesis.check_range(f64::NAN, 0.0),
        Err(ParamError::NonFinite {
            field: "theta_min_rad",
            ..
        })
    ));
    // A change point closes only flat at θ1 = 0: refused by the strict check there.
    let flat = RobotParams {
        d1_m: 1.0,
        d2_m: 2.0,
        d3_m: 1.0,
        l_m: 2.0,
        ..RobotParams::default()
    };
    assert_eq!(flat.validate(), Ok(Grashof::ChangePoint));
    assert_eq!(
        flat.check_range(-0.5, 0.5),
        Err(ParamError::ClosureLost { theta1_rad: 0.0 })
    );
    assert_eq!(flat.check_range(0.5, 1.5), Ok(()));
}

#[test]
fn grashof_classes() {
    let with = |d1_m, d2_m, d3_m, l_m| RobotParams {
        d1_m,
        d2_m,
        d3_m,
        l_m,
        ..RobotParams::default()
    };
    assert_eq!(RobotParams::default().grashof(), Grashof::CrankRocker);
    // s + L < p + q with each link shortest in turn.
    assert_eq!(with(1.0, 3.0, 2.5, 3.5).grashof(), Grashof::CrankRocker);
    assert_eq!(with(3.0, 1.0, 2.5, 3.5).grashof(), Grashof::DoubleRocker);
    assert_eq!(with(3.0, 2.5, 1.0, 3.5).grashof(), Grashof::RockerCrank);
    assert_eq!(with(3.0, 3.5, 2.5, 1.0).grashof(), Grashof::DoubleCrank);
    assert_eq!(with(1.0, 2.0, 1.0, 2.0).grashof(), Grashof::ChangePoint);
    assert_eq!(with(2.0, 2.1, 2.2, 5.0).grashof(), Grashof::NonGrashof);
}

#[test]
fn defaults_are_table_2_1_in_si() {
    let p = RobotParams::default();
    assert_eq!(
        [p.d1_m, p.d2_m, p.d3_m, p.l_m],
        [68.58e-3, 149.225e-3, 114.3e-3, 149.225e-3]
    );
    assert_eq!([p.lc1_m, p.lc3_m], [29.748e-3, 53.54e-3]);
    assert!((p.lc2_m - 74.6125e-3).abs() < 1e-18);
    assert_eq!([p.m1_kg, p.m2_kg, p.m3_kg], [0.088, 0.166, 0.138]);
    assert_eq!(
        [p.i1_kgm2, p.i2_kgm2, p.i3_kgm2],
        [6.449e-5, 4.63e-4, 2.265e-4]
    );
    assert_eq!(p.transmission_ratio, 4.0);
    assert_eq!(p.branch, Branch::Up);
    assert_eq!(
        [p.rotor_inertia_kgm2, p.viscous_nms_per_rad, p.coulomb_nm],
        [0.0; 3]
    );
    let q = p.with_link1_inertia_offset(0.001);
    assert!((q.i1_kgm2 - (6.449e-5 + 0.001)).abs() < 1e-18);
    assert_eq!(q.i2_kgm2, p.i2_kgm2);
}

#[cfg(feature = "serde")]
#[test]
fn serde_defaults_lowercase_and_unknown_fields() {
    use fourbar_core::{CycleShape, IlcCycle, Integrator};
    let p: RobotParams = serde_json::from_str(r#"{"d1_m": 0.07, "branch": "down"}"#).unwrap();
    assert_eq!(p.d1_m, 0.07);
    assert_eq!(p.branch, Branch::Down);
    assert_eq!(p.d2_m, RobotParams::default().d2_m);
    assert!(serde_json::from_str::<RobotParams>(r#"{"d1": 0.07}"#).is_err());
    let i: Integrator = serde_json::from_str(r#""rk8""#).unwrap();
    assert_eq!(i, Integrator::Rk8);
    let c: IlcCycle = serde_json::from_str(r#"{"shape": "full_rotation"}"#).unwrap();
    assert_eq!(c.shape, CycleShape::FullRotation);
    assert_eq!(c.period_s(), 3.0);
}
