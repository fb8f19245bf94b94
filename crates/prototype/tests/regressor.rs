//! The mechanism regressor by superposition: at states spread over the input range, the row
//! times the standard parameters equals the mechanism's own inverse dynamics at its actual
//! parameters, for the four-bar (URDF and MJCF) and the slider-crank, with joint friction,
//! armature and Coulomb smoothing on the input.
#![allow(missing_docs)]
#![cfg(test)]

mod common;

use common::example;
use fourbar_core::Model;
use prototype::planar::BODY_STANDARD_PARAMETERS;
use prototype::{InputRange, PlanarModel};

fn check(model: &PlanarModel) {
    let p = model.standard_parameters();
    let (lo, hi) = match model.input_range() {
        InputRange::FullTurn => (0.0, std::f64::consts::TAU),
        InputRange::Limited { lower, upper } => (lower, upper),
    };
    let states = 200;
    let mut checked = 0;
    for i in 0..states {
        let x = f64::from(i);
        // Inside the range, with velocity and acceleration varying independently of it.
        let input = lo + (hi - lo) * (0.01 + 0.98 * x / f64::from(states));
        let rate = 6.0 * (0.37 * x).sin();
        let accel = 80.0 * (0.71 * x).cos();
        let Ok(tau) = model.inverse_dynamics(input, rate, accel) else {
            continue;
        };
        let row = model.regressor(input, rate, accel).unwrap();
        assert_eq!(row.len(), p.len());
        assert_eq!(row.len() % BODY_STANDARD_PARAMETERS, 0);
        let terms: f64 = row.iter().zip(&p).map(|(y, q)| (y * q).abs()).sum();
        let predicted: f64 = row.iter().zip(&p).map(|(y, q)| y * q).sum();
        assert!(
            (predicted - tau).abs() <= 1e-12 * terms,
            "input {input}: Y·p = {predicted:e}, τ = {tau:e}"
        );
        checked += 1;
    }
    assert!(checked > states / 2, "only {checked} reachable states");
}

fn with_drive_terms(mut m: PlanarModel) -> PlanarModel {
    m = m.with_input_joint_terms(0.004, 0.008, 3e-5).unwrap();
    m.set_coulomb_smoothing_rad_s(0.01).unwrap();
    m
}

#[test]
fn four_bar_urdf_superposition() {
    check(&with_drive_terms(
        prototype::load(example("fourbar.urdf")).unwrap(),
    ));
}

#[test]
fn four_bar_mjcf_superposition() {
    check(&with_drive_terms(
        prototype::load(example("fourbar.xml")).unwrap(),
    ));
}

#[test]
fn slider_crank_superposition() {
    check(&with_drive_terms(
        prototype::load(example("slider_crank.urdf")).unwrap(),
    ));
}
