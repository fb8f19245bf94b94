//! Zero-phase low-pass Q filters applied to a whole stored cycle between iterations.
//!
//! Both kinds have a real, non-negative frequency response (zero phase) and unity gain at DC,
//! so the filter of a constant is that constant. `cutoff_hz` always means the frequency where
//! the *overall* zero-phase response |Q| equals 1/√2 (−3 dB).

use crate::Complex;
use crate::IlcError;

/// Largest Butterworth order accepted (sections of the one-way filter = order / 2).
pub const MAX_BUTTERWORTH_ORDER: u8 = 8;
/// Largest half-length of the Gaussian kernel (taps = 2·half + 1). Sets the lowest Gaussian
/// cutoff: about `0.66 Hz · (1 ms / Ts)`.
pub const MAX_GAUSSIAN_HALF_TAPS: usize = 1024;
/// Cap on the warm-up used by [`Edge::Periodic`] for IIR sections, in samples per pass.
pub const MAX_WARMUP_SAMPLES: usize = 1 << 20;
/// Gaussian kernels are truncated at this many standard deviations (tail weight ≈ 6·10⁻⁷).
pub const GAUSSIAN_TRUNCATION_SIGMAS: f64 = 5.0;

const MAX_SECTIONS: usize = (MAX_BUTTERWORTH_ORDER / 2) as usize;

/// How a stored cycle is extended past its ends, wherever an operation looks beyond them
/// (Q filter, phase lead, difference derivatives, correction derivatives).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Edge {
    /// The cycle repeats: sample −1 is sample n−1. Right for continuous back-to-back
    /// operation (thesis §5.1.3: 200 cycles run without reset), where the end of one cycle
    /// flows into the start of the next. Filters then act as exact circular convolutions, so
    /// their effect equals the frequency response at the cycle's DFT bins. **Default.**
    #[default]
    Periodic,
    /// Each end is extended by its edge value (constant extension). IIR passes start from the
    /// steady state of that value, as scipy's `filtfilt` with `lfilter_zi`. Right when the
    /// plant is reset between cycles.
    Hold,
}

impl Edge {
    /// The samples just outside a cycle whose first and last samples are `first` and `last`:
    /// (x[−1], x[n]) after extension.
    #[inline]
    pub(crate) fn outside(self, first: f64, last: f64) -> (f64, f64) {
        match self {
            Self::Periodic => (last, first),
            Self::Hold => (first, last),
        }
    }

    /// Sample `i` (any integer) of the cycle `x` after extension; NaN for an empty `x`, which
    /// has no samples to extend.
    #[inline]
    pub fn sample(self, x: &[f64], i: isize) -> f64 {
        x.get(self.index(i, x.len())).copied().unwrap_or(f64::NAN)
    }

    /// Index of sample `i` (any integer) of a cycle of `n` samples after extension: `i`
    /// itself inside the cycle, else `i mod n` (periodic) or the nearer end (hold). A cycle
    /// of no samples has no index: 0 is returned, which no empty slice holds.
    #[inline]
    pub fn index(self, i: isize, n: usize) -> usize {
        let n_i = n as isize;
        if (0..n_i).contains(&i) {
            return i as usize;
        }
        if n == 0 {
            return 0;
        }
        match self {
            Self::Periodic => i.rem_euclid(n_i) as usize,
            Self::Hold => i.clamp(0, n_i - 1) as usize,
        }
    }
}

/// Which zero-phase low-pass to apply between cycles (`Q` in `a_{k+1} = Q(a_k + L e_k)`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum QFilter {
    /// Q = 1 (no filtering). **Default** — the thesis's laws are unfiltered.
    #[default]
    None,
    /// Butterworth low-pass of even `order` (2, 4, 6 or 8) run forward then backward
    /// (filtfilt): zero phase, magnitude |H|² = 1 / (1 + (√2−1)·(tan(πfTs)/tan(πf_cTs))^{2·order}),
    /// i.e. a roll-off of 2·order·20 dB/decade. The one-way design cutoff is raised so the
    /// two-pass response is −3 dB at `cutoff_hz`.
    Butterworth {
        /// −3 dB frequency of the zero-phase response, Hz; 0 < cutoff < 1/(2Ts).
        cutoff_hz: f64,
        /// One-way filter order: 2, 4, 6 or 8.
        order: u8,
    },
    /// Symmetric FIR with a sampled Gaussian kernel (normalised to unit sum), truncated at
    /// ±5σ. Response ≈ exp(−(ln 2 / 2)·(f/f_c)²): no overshoot in time, a smooth roll-off.
    /// Accurate while σ ≥ 1 sample, i.e. `cutoff_hz ≤ 0.13/Ts`.
    Gaussian {
        /// −3 dB frequency, Hz; 0 < cutoff < 1/(2Ts).
        cutoff_hz: f64,
    },
}

/// One second-order low-pass section in transposed direct form II,
/// `H(z) = b0 (1 + 2 z⁻¹ + z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)` (the bilinear transform puts both
/// zeros at z = −1, so the numerator taps are b0, 2·b0, b0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b0: f64,
    a1: f64,
    a2: f64,
    /// Samples for the transient to fall below 1e-16 of its start (periodic warm-up length).
    settle: usize,
}

impl Biquad {
    /// Placeholder for the section slots past `n_sections` (never run).
    const UNUSED: Self = Self {
        b0: 0.0,
        a1: 0.0,
        a2: 0.0,
        settle: 0,
    };

    /// Low-pass section from the bilinear transform of
    /// `Ωc² / (s² + (Ωc/q) s + Ωc²)` with prewarped `k = tan(ω_c/2)`.
    fn lowpass(k: f64, q: f64) -> Self {
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        let a1 = 2.0 * (k * k - 1.0) * norm;
        let a2 = (1.0 - k / q + k * k) * norm;
        // Largest pole radius of z² + a1 z + a2.
        let disc = a1 * a1 - 4.0 * a2;
        let r = if disc < 0.0 {
            libm::sqrt(a2)
        } else {
            let s = libm::sqrt(disc);
            libm::fabs(-a1 - s).max(libm::fabs(-a1 + s)) / 2.0
        };
        // r^settle = 1e-16, padded ×2 for the polynomial factor of repeated-radius cascades.
        let settle = if r <= 0.0 {
            2
        } else {
            let s = 2.0 * (-36.84 / libm::log(r)) + 2.0;
            if s.is_finite() && s < MAX_WARMUP_SAMPLES as f64 {
                s as usize
            } else {
                MAX_WARMUP_SAMPLES
            }
        };
        Self { b0, a1, a2, settle }
    }

    fn response(&self, z_inv: Complex) -> Complex {
        let z_inv2 = z_inv * z_inv;
        let num = Complex::from(self.b0) + z_inv * (2.0 * self.b0) + z_inv2 * self.b0;
        let den = Complex::ONE + z_inv * self.a1 + z_inv2 * self.a2;
        num / den
    }

    /// One sample of the DF-II-T recursion: output y and the new state (z1, z2).
    #[inline(always)]
    fn step(&self, x: f64, z: &mut (f64, f64)) -> f64 {
        // b1·x = 2·(b0·x) and b2·x = b0·x exactly: one product serves all three taps.
        let w = self.b0 * x;
        let y = w + z.0;
        z.0 = (w + w) - self.a1 * y + z.1;
        z.1 = w - self.a2 * y;
        y
    }

    /// Runs the recursion over `x` (forward, or reversed) discarding the outputs.
    #[inline(always)]
    fn run_state(&self, x: &[f64], reverse: bool, z: &mut (f64, f64)) {
        if reverse {
            for &xi in x.iter().rev() {
                self.step(xi, z);
            }
        } else {
            for &xi in x {
                self.step(xi, z);
            }
        }
    }

    /// One causal pass in place, forward or reversed, with the edge handling of `edge`.
    fn pass(&self, x: &mut [f64], reverse: bool, edge: Edge) {
        let n = x.len();
        let mut z = (0.0, 0.0);
        match edge {
            Edge::Hold => {
                // Steady state of a constant input c (DC gain 1, so y = c): from the DF-II-T
                // recursions z2 = (b2 − a2)c = (b0 − a2)c and z1 = (b1 − a1)c + z2 = (1 − b0)c.
                if let Some(&c) = if reverse { x.last() } else { x.first() } {
                    z = ((1.0 - self.b0) * c, (self.b0 - self.a2) * c);
                }
            }
            Edge::Periodic if n > 0 => {
                // Run from rest over the `settle` samples that precede the pass in the
                // periodic extension (the last `settle % n` samples of the cycle, then whole
                // periods) until the transient has died out (< 1e-16 of its start); the state
                // is then the periodic steady state. Only what the transient needs is run, not
                // a whole period.
                let partial = self.settle % n; // < n
                let lead_in = if reverse {
                    x.split_at(partial).0
                } else {
                    x.split_at(n - partial).1
                };
                self.run_state(lead_in, reverse, &mut z);
                for _ in 0..self.settle / n {
                    self.run_state(x, reverse, &mut z);
                }
            }
            Edge::Periodic => {}
        }
        if reverse {
            for v in x.iter_mut().rev() {
                *v = self.step(*v, &mut z);
            }
        } else {
            for v in x.iter_mut() {
                *v = self.step(*v, &mut z);
            }
        }
    }
}

/// A designed zero-phase filter ready to run on cycles. Build with [`ZeroPhaseFilter::new`];
/// holds its coefficients inline (about 8 KiB for the Gaussian kernel).
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroPhaseFilter {
    spec: QFilter,
    ts_s: f64,
    sections: [Biquad; MAX_SECTIONS],
    n_sections: usize,
    /// Gaussian half kernel: `kernel[k]` weights samples i ± k.
    kernel: [f64; MAX_GAUSSIAN_HALF_TAPS + 1],
    half_taps: usize,
}

impl ZeroPhaseFilter {
    /// Q = 1.
    pub const IDENTITY: Self = Self {
        spec: QFilter::None,
        ts_s: 1e-3,
        sections: [Biquad::UNUSED; MAX_SECTIONS],
        n_sections: 0,
        kernel: [0.0; MAX_GAUSSIAN_HALF_TAPS + 1],
        half_taps: 0,
    };

    /// Designs `spec` for sample period `ts_s` (s).
    pub fn new(spec: QFilter, ts_s: f64) -> Result<Self, IlcError> {
        if !(ts_s.is_finite() && ts_s > 0.0) {
            return Err(IlcError::InvalidParameter {
                name: "ts_s",
                value: ts_s,
            });
        }
        let mut f = Self::IDENTITY;
        f.spec = spec;
        f.ts_s = ts_s;
        let nyquist_hz = 0.5 / ts_s;
        let check_cutoff = |c: f64| {
            if c.is_finite() && c > 0.0 && c < nyquist_hz {
                Ok(())
            } else {
                Err(IlcError::InvalidParameter {
                    name: "cutoff_hz",
                    value: c,
                })
            }
        };
        match spec {
            QFilter::None => {}
            QFilter::Butterworth { cutoff_hz, order } => {
                check_cutoff(cutoff_hz)?;
                if order == 0 || order % 2 != 0 || order > MAX_BUTTERWORTH_ORDER {
                    return Err(IlcError::InvalidParameter {
                        name: "order",
                        value: f64::from(order),
                    });
                }
                let n = usize::from(order);
                // Two passes square the magnitude: choose the one-way cutoff k so that
                // 1/(1 + (t/k)^{2n}) = 1/√2 at t = tan(π f_c Ts), i.e. (t/k)^{2n} = √2 − 1.
                let t = libm::tan(core::f64::consts::PI * cutoff_hz * ts_s);
                let k = t / libm::pow(core::f64::consts::SQRT_2 - 1.0, 1.0 / (2.0 * n as f64));
                f.n_sections = n / 2;
                for (i, sec) in f.sections.iter_mut().take(n / 2).enumerate() {
                    // Butterworth pole pair i: 1/q = 2 sin(π(2i+1)/(2n)).
                    let angle = core::f64::consts::PI * (2 * i + 1) as f64 / (2 * n) as f64;
                    *sec = Biquad::lowpass(k, 1.0 / (2.0 * libm::sin(angle)));
                }
            }
            QFilter::Gaussian { cutoff_hz } => {
                check_cutoff(cutoff_hz)?;
                // exp(−2π²σ²f_c²) = 1/√2  ⇒  σ = √(ln 2) / (2π f_c).
                let sigma_samples = libm::sqrt(core::f64::consts::LN_2)
                    / (2.0 * core::f64::consts::PI * cutoff_hz * ts_s);
                let half = libm::ceil(GAUSSIAN_TRUNCATION_SIGMAS * sigma_samples).max(1.0);
                if half > MAX_GAUSSIAN_HALF_TAPS as f64 {
                    return Err(IlcError::KernelTooLong {
                        half_taps: if half < usize::MAX as f64 {
                            half as usize
                        } else {
                            usize::MAX
                        },
                        max: MAX_GAUSSIAN_HALF_TAPS,
                    });
                }
                let half = half as usize;
                let mut sum = 0.0;
                for (k, w) in f.kernel.iter_mut().take(half + 1).enumerate() {
                    let x = k as f64 / sigma_samples;
                    *w = libm::exp(-0.5 * x * x);
                    sum += if k == 0 { *w } else { 2.0 * *w };
                }
                for w in f.kernel.iter_mut().take(half + 1) {
                    *w /= sum;
                }
                f.half_taps = half;
            }
        }
        Ok(f)
    }

    /// The specification this filter was designed from.
    pub fn spec(&self) -> QFilter {
        self.spec
    }

    /// Sample period the filter was designed for, s.
    pub fn ts_s(&self) -> f64 {
        self.ts_s
    }

    /// Number of FIR taps (Gaussian) or 0 (IIR / identity).
    pub fn taps(&self) -> usize {
        if self.half_taps == 0 {
            0
        } else {
            2 * self.half_taps + 1
        }
    }

    /// Filters `x` in place. `scratch` (at least `x.len()` long) is used by the FIR kind and
    /// left with unspecified contents. Cost: O(n·taps) for the Gaussian, O(n·order) plus the
    /// periodic warm-up for the Butterworth.
    pub fn apply(&self, x: &mut [f64], scratch: &mut [f64], edge: Edge) -> Result<(), IlcError> {
        let n = x.len();
        if n == 0 {
            return Ok(());
        }
        match self.spec {
            QFilter::None => {}
            QFilter::Butterworth { .. } => {
                // Forward-backward per section: the sections' circular operators commute, so
                // this equals forward-all-then-backward-all under periodic extension.
                for sec in self.sections.iter().take(self.n_sections) {
                    sec.pass(x, false, edge);
                    sec.pass(x, true, edge);
                }
            }
            QFilter::Gaussian { .. } => {
                let got = scratch.len();
                let src = scratch
                    .get_mut(..n)
                    .ok_or(IlcError::LengthMismatch { expected: n, got })?;
                src.copy_from_slice(x);
                let [w0, rest @ ..] = &self.kernel;
                let w0 = *w0;
                let taps = rest.split_at(self.half_taps.min(rest.len())).0;
                let h = taps.len();
                let src = &*src;
                // Same sum, same order, for every sample: w0·x[i] + Σ_k w_k (x[i−k] + x[i+k]).
                let edge_sample = |i: usize| {
                    let ii = i as isize;
                    let mut acc = w0 * edge.sample(src, ii);
                    for (k, &w) in taps.iter().enumerate() {
                        let k = k as isize + 1;
                        acc += w * (edge.sample(src, ii - k) + edge.sample(src, ii + k));
                    }
                    acc
                };
                // Interior samples (the whole window inside the cycle) read straight from the
                // window slice; only the first and last h samples need the edge extension.
                let interior = n.saturating_sub(2 * h);
                for (i, out) in x.iter_mut().enumerate().take(h.min(n)) {
                    *out = edge_sample(i);
                }
                let windows = src.windows(2 * h + 1);
                for (out, win) in x.iter_mut().skip(h).take(interior).zip(windows) {
                    let (lo_side, rest) = win.split_at(h);
                    let Some((&mid, hi_side)) = rest.split_first() else {
                        continue;
                    };
                    let mut acc = w0 * mid;
                    for ((&w, &lo), &hi) in taps.iter().zip(lo_side.iter().rev()).zip(hi_side) {
                        acc += w * (lo + hi);
                    }
                    *out = acc;
                }
                for (i, out) in x.iter_mut().enumerate().skip(h + interior) {
                    *out = edge_sample(i);
                }
            }
        }
        Ok(())
    }

    /// Zero-phase response Q(e^{jωTs}) at `freq_hz`, evaluated from the designed coefficients
    /// (Butterworth: ∏|H_i|², Gaussian: w₀ + 2Σ w_k cos(kωTs)). Real and ≥ 0 for Butterworth;
    /// real for Gaussian. Under [`Edge::Periodic`] this is exactly the gain applied to the
    /// cycle's DFT bin at `freq_hz`.
    pub fn frequency_response(&self, freq_hz: f64) -> f64 {
        let w = 2.0 * core::f64::consts::PI * freq_hz * self.ts_s;
        match self.spec {
            QFilter::None => 1.0,
            QFilter::Butterworth { .. } => {
                let z_inv = Complex::cis(-w);
                self.sections
                    .iter()
                    .take(self.n_sections)
                    .map(|s| {
                        let h = s.response(z_inv).norm();
                        h * h
                    })
                    .product()
            }
            QFilter::Gaussian { .. } => {
                let [w0, ..] = self.kernel;
                let mut q = w0;
                for (k, &wk) in self
                    .kernel
                    .iter()
                    .enumerate()
                    .take(self.half_taps + 1)
                    .skip(1)
                {
                    q += 2.0 * wk * libm::cos(k as f64 * w);
                }
                q
            }
        }
    }
}
