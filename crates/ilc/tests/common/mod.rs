//! Test-only plant and signal helpers, written independently of the crate's code.
#![allow(dead_code)]

use core::f64::consts::PI;
use ilc::{Complex, Learner};

pub const TS: f64 = 1e-3;
/// Samples per cycle in the plant tests (1 s at 1 kHz).
pub const N: usize = 1000;

/// Closed loop T(z) = (b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²): a discrete second-order
/// low-pass with poles at exp((−ζωn ± jωd)Ts), a zero at z = −1, unit DC gain and one sample
/// of delay — a stand-in for "computed torque closing a loop around the robot".
#[derive(Clone, Copy, Debug)]
pub struct SecondOrder {
    pub a1: f64,
    pub a2: f64,
    pub b1: f64,
    pub b2: f64,
    // Direct form II transposed state.
    z1: f64,
    z2: f64,
}

impl SecondOrder {
    pub fn new(fn_hz: f64, zeta: f64) -> Self {
        let wn = 2.0 * PI * fn_hz;
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let r = (-zeta * wn * TS).exp();
        let a1 = -2.0 * r * (wd * TS).cos();
        let a2 = r * r;
        let b = (1.0 + a1 + a2) / 2.0;
        Self {
            a1,
            a2,
            b1: b,
            b2: b,
            z1: 0.0,
            z2: 0.0,
        }
    }

    /// Output at the current sample (depends on past inputs only).
    pub fn output(&self) -> f64 {
        self.z1
    }

    /// Feeds the input of the current sample and advances one sample.
    pub fn step(&mut self, x: f64) {
        let y = self.z1;
        self.z1 = self.b1 * x - self.a1 * y + self.z2;
        self.z2 = self.b2 * x - self.a2 * y;
    }

    /// T(e^{j2πf·Ts}).
    pub fn response(&self, f_hz: f64) -> Complex {
        let w = 2.0 * PI * f_hz * TS;
        let zi = Complex::new(w.cos(), -w.sin());
        let zi2 = zi * zi;
        (zi * self.b1 + zi2 * self.b2) / (Complex::ONE + zi * self.a1 + zi2 * self.a2)
    }
}

/// Seventh-degree smoothstep 0 → 1 on τ ∈ [0, 1] (zero velocity, acceleration, jerk at ends).
pub fn poly7(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t.powi(4) * (35.0 - 84.0 * t + 70.0 * t * t - 20.0 * t.powi(3))
}

/// One there-and-back cycle of N samples like the thesis's (dwell, move, dwell, move back,
/// dwell), amplitude 1.
pub fn reference() -> Vec<f64> {
    (0..N)
        .map(|i| {
            let t = i as f64 * TS;
            if t < 0.1 {
                0.0
            } else if t < 0.4 {
                poly7((t - 0.1) / 0.3)
            } else if t < 0.6 {
                1.0
            } else if t < 0.9 {
                1.0 - poly7((t - 0.6) / 0.3)
            } else {
                0.0
            }
        })
        .collect()
}

/// Runs one cycle of the serial structure y = T(r + correction), e = r − y, against the
/// learner (record first, then read: the current-cycle term has no delay). Returns the error.
pub fn run_cycle<const M: usize>(
    plant: &mut SecondOrder,
    learner: &mut Learner<M>,
    r: &[f64],
) -> Vec<f64> {
    let mut e = Vec::with_capacity(r.len());
    for (i, &ri) in r.iter().enumerate() {
        let ei = ri - plant.output();
        learner.record(i, ei, 0.0).unwrap();
        plant.step(ri + learner.correction(i));
        e.push(ei);
    }
    e
}

/// Runs `cycles` cycles with no correction, bringing the plant to its periodic steady state.
pub fn settle(plant: &mut SecondOrder, r: &[f64], cycles: usize) {
    for _ in 0..cycles {
        for &ri in r {
            plant.step(ri);
        }
    }
}

/// Plain O(n²) DFT: X[k] = Σ x[i] e^{−j2πki/n}.
pub fn dft(x: &[f64]) -> Vec<Complex> {
    let n = x.len();
    (0..n)
        .map(|k| {
            let mut acc = Complex::ZERO;
            for (i, &xi) in x.iter().enumerate() {
                let a = -2.0 * PI * (k * i % n) as f64 / n as f64;
                acc += Complex::new(a.cos(), a.sin()) * xi;
            }
            acc
        })
        .collect()
}

/// Frequency of DFT bin k of an N-sample cycle, Hz (bins above n/2 are negative frequencies).
pub fn bin_hz(k: usize, n: usize) -> f64 {
    let k = if k <= n / 2 {
        k as f64
    } else {
        k as f64 - n as f64
    };
    k / (n as f64 * TS)
}

pub fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Zero-phase Butterworth magnitude from the analog formula (independent of the crate's
/// coefficients): 1 / (1 + (√2 − 1)(tan(πfTs)/tan(πf_cTs))^{2·order}).
pub fn butterworth_q(f_hz: f64, fc_hz: f64, order: u8) -> f64 {
    let t = (PI * f_hz.abs() * TS).tan() / (PI * fc_hz * TS).tan();
    1.0 / (1.0 + (2f64.sqrt() - 1.0) * t.powi(2 * i32::from(order)))
}
