//! The offset slider-crank (examples/slider_crank.urdf, .xml): a prismatic joint, which the
//! hand-derived four-bar cannot model, checked against its own closed form.
#![allow(missing_docs)]
#![cfg(test)]

mod common;

use std::f64::consts::TAU;

use common::example;
use fourbar_core::Model;
use prototype::{InputRange, PlanarModel};

const R: f64 = 0.05;
const ROD: f64 = 0.15;
const E: f64 = 0.01;
const M_CRANK: f64 = 0.1;
const LC_CRANK: f64 = 0.02;
const I_CRANK: f64 = 3e-5;
const M_ROD: f64 = 0.12;
const LC_ROD: f64 = 0.07;
const I_ROD: f64 = 2.5e-4;
const M_SLIDER: f64 = 0.2;

/// Closed form, hand-derived: slider at (x, e), rod angle ψ with ROD·sin ψ = e − r sin θ,
/// x = r cos θ + ROD cos ψ; returns (x, ψ, M̄, F̄/θ̇²).
fn closed_form(th: f64) -> (f64, f64, f64, f64) {
    let (s, c) = th.sin_cos();
    let sin_psi = (E - R * s) / ROD;
    let cos_psi = (1.0 - sin_psi * sin_psi).sqrt();
    let psi = sin_psi.atan2(cos_psi);
    let x = R * c + ROD * cos_psi;
    // ROD cos ψ ψ' = −r cos θ; differentiate again for ψ''.
    let dpsi = -R * c / (ROD * cos_psi);
    let ddpsi = (R * s + ROD * sin_psi * dpsi * dpsi) / (ROD * cos_psi);
    let dx = -R * s - ROD * sin_psi * dpsi;
    let ddx = -R * c - ROD * cos_psi * dpsi * dpsi - ROD * sin_psi * ddpsi;
    // Rod centre: A + lc (cos ψ, sin ψ), A = r (cos θ, sin θ).
    let v_rod = [
        -R * s - LC_ROD * sin_psi * dpsi,
        R * c + LC_ROD * cos_psi * dpsi,
    ];
    let a_rod = [
        -R * c - LC_ROD * (cos_psi * dpsi * dpsi + sin_psi * ddpsi),
        -R * s + LC_ROD * (cos_psi * ddpsi - sin_psi * dpsi * dpsi),
    ];
    let mass = M_CRANK * LC_CRANK * LC_CRANK
        + I_CRANK
        + M_ROD * (v_rod[0] * v_rod[0] + v_rod[1] * v_rod[1])
        + I_ROD * dpsi * dpsi
        + M_SLIDER * dx * dx;
    // The crank's centre moves on a circle at constant speed: v·a = 0.
    let bias = M_ROD * (v_rod[0] * a_rod[0] + v_rod[1] * a_rod[1])
        + I_ROD * dpsi * ddpsi
        + M_SLIDER * dx * ddx;
    (x, psi, mass, bias)
}

fn check(m: &PlanarModel) {
    assert_eq!(m.joint_count(), 3);
    assert_eq!(m.joint_name(m.input_joint()), Some("crank"));
    assert_eq!(m.input_range(), InputRange::FullTurn);
    assert_eq!(m.transmission_ratio(), 1.0);
    let slide = m.joint_index("slide").unwrap();
    let pin = m.joint_index("rod_pin").unwrap();
    let x0 = R + (ROD * ROD - E * E).sqrt();
    let psi0 = (E / ROD).asin();
    let scale = (0..360)
        .map(|i| closed_form(i as f64 * TAU / 360.0).3.abs())
        .fold(0.0, f64::max);
    for i in 0..500 {
        let th = -9.0 + i as f64 * 0.0371;
        let w = 7.0 - i as f64 * 0.03;
        let (x, psi, mass, bias) = closed_form(th);
        let ev = m.evaluate(th, w).unwrap();
        assert!((ev.positions[slide] - (x - x0)).abs() < 1e-14, "θ = {th}");
        let rel = ev.positions[pin] - (psi - th - psi0);
        assert!((rel - TAU * (rel / TAU).round()).abs() < 1e-13, "θ = {th}");
        assert!(
            (ev.reduced.mass_kgm2 - mass).abs() < 1e-12 * mass,
            "θ = {th}"
        );
        assert!(
            (ev.reduced.bias_nm - bias * w * w).abs() < 1e-12 * scale * w * w,
            "θ = {th}: {} vs {}",
            ev.reduced.bias_nm,
            bias * w * w
        );
    }
}

#[test]
fn urdf_slider_crank_matches_its_closed_form() {
    check(&prototype::load(example("slider_crank.urdf")).unwrap());
}

#[test]
fn mjcf_slider_crank_matches_its_closed_form() {
    check(&prototype::load(example("slider_crank.xml")).unwrap());
}

#[test]
fn slider_crank_torque_is_the_power_balance() {
    // Driving the crank at constant speed, τ θ̇ = d/dt(½ M̄ θ̇²) = ½ M̄' θ̇³.
    let m = prototype::load(example("slider_crank.urdf")).unwrap();
    let h = 1e-5;
    for i in 0..50 {
        let th = i as f64 * 0.13;
        let dm = (m.reduced(th + h, 0.0).unwrap().mass_kgm2
            - m.reduced(th - h, 0.0).unwrap().mass_kgm2)
            / (2.0 * h);
        let tau = m.inverse_dynamics(th, 5.0, 0.0).unwrap();
        assert!((tau - 0.5 * dm * 25.0).abs() < 1e-8 * dm.abs().max(1e-3) * 25.0);
    }
}
