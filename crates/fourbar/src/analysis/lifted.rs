//! The lifted (cycle-to-cycle) operators: the learning law L and its transpose, the Q filter,
//! and the learning map `A = Q(I − L P)` applied matrix-free (each product is one O(N)
//! simulation of the LTV model, or its adjoint), so no N × N matrix is ever formed.

use ilc::{Derivative, Edge, IlcConfig, LawConfig, ZeroPhaseFilter};

use super::linear::{DIM, LinearCycle};
use crate::error::Error;

/// The learner's arithmetic as a linear operator on whole cycles.
#[derive(Clone, Debug)]
pub struct LawOperator {
    law: LawConfig,
    edge: Edge,
    ts_s: f64,
    filter: ZeroPhaseFilter,
    n: usize,
}

impl LawOperator {
    /// The operator of `config` on cycles of `n` samples.
    ///
    /// # Errors
    /// [`Error::Config`] (field `ilc`) when the Q filter cannot be designed.
    pub fn new(config: &IlcConfig, n: usize) -> Result<Self, Error> {
        let filter = ZeroPhaseFilter::new(config.q_filter, config.ts_s)
            .map_err(|e| Error::field("ilc.q_filter", e))?;
        Ok(Self {
            law: config.law,
            edge: config.edge,
            ts_s: config.ts_s,
            filter,
            n,
        })
    }

    /// The law.
    #[must_use]
    pub fn law(&self) -> &LawConfig {
        &self.law
    }

    /// The designed Q filter.
    #[must_use]
    pub fn filter(&self) -> &ZeroPhaseFilter {
        &self.filter
    }

    /// Whether Q = 1.
    #[must_use]
    pub fn unfiltered(&self) -> bool {
        self.filter.spec() == ilc::QFilter::None
    }

    fn idx(&self, i: isize) -> usize {
        self.edge.index(i, self.n)
    }

    /// `out = L(e, ė)`: the learned increment `Δ[i] = kp e[i+m] + kd ė[i+m] + ki ∫e`, the
    /// learner's own law ([`LawConfig::add_increment`]) added to zero.
    pub fn apply(&self, e: &[f64], e_rate: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let mut scratch = vec![0.0; out.len()];
        // Lengths match by construction (cycles of n samples); a mismatch would leave out zero.
        let _ = self
            .law
            .add_increment(self.ts_s, self.edge, e, e_rate, &mut scratch, out);
    }

    /// The transpose of [`LawOperator::apply`]: `(g_e, g_ė) = Lᵀ g`.
    pub fn transpose(&self, g: &[f64], g_e: &mut [f64], g_rate: &mut [f64]) {
        let (n, ts, l) = (self.n, self.ts_s, &self.law);
        let m = l.lead_samples as isize;
        let mut ginc = vec![0.0; n];
        for (i, gi) in g.iter().enumerate() {
            ginc[self.idx(i as isize + m)] += gi;
        }
        g_e.iter_mut().for_each(|v| *v = 0.0);
        g_rate.iter_mut().for_each(|v| *v = 0.0);
        // Integral: I_j = Σ_{1≤k≤j} ½Ts(e_k + e_{k−1}); suffix sums S_k = Σ_{j≥k} ki·ginc_j.
        let mut suffix = 0.0;
        for k in (1..n).rev() {
            suffix += l.ki * ginc[k];
            g_e[k] += 0.5 * ts * suffix;
            g_e[k - 1] += 0.5 * ts * suffix;
        }
        for (j, &gj) in ginc.iter().enumerate() {
            let ji = j as isize;
            g_e[j] += l.kp * gj;
            let prev = self.idx(ji - 1);
            match l.derivative {
                Derivative::MeasuredVelocityError => g_rate[j] += l.kd * gj,
                Derivative::BackwardDifference => {
                    g_e[j] += l.kd * gj / ts;
                    g_e[prev] -= l.kd * gj / ts;
                }
                Derivative::CentralDifference => {
                    g_e[self.idx(ji + 1)] += l.kd * gj / (2.0 * ts);
                    g_e[prev] -= l.kd * gj / (2.0 * ts);
                }
                Derivative::PerSampleDifference => {
                    g_e[j] += l.kd * gj;
                    g_e[prev] -= l.kd * gj;
                }
            }
        }
    }

    /// Applies Q in place (the learner's zero-phase filter). Under [`Edge::Periodic`] Q is a
    /// symmetric circulant, so it is also Qᵀ; under [`Edge::Hold`] it is so only away from
    /// the ends.
    pub fn filter_in_place(&self, x: &mut [f64]) {
        let mut scratch = vec![0.0; x.len()];
        // Lengths match by construction; a failure would leave x unfiltered.
        let _ = self.filter.apply(x, &mut scratch, self.edge);
    }
}

/// The lifted plant: `P` from a zero initial deviation (every cycle from rest), or, for
/// cycles run back to back, the periodic map `P a + O E a` in which the cycle starts from the
/// state the same correction leaves at its end (`E`: correction → end state, `O`: initial
/// state → output). The periodic form drops the state carried over twice or more, which the
/// closed loop damps by the cycle's state-transition matrix (for the thesis loop with poles
/// near 25 rad/s over a 3-s cycle, e^{−75}).
#[derive(Clone, Copy)]
pub struct LiftedPlant<'a> {
    /// The LTV model.
    pub model: &'a LinearCycle,
    /// Periodic (back-to-back cycles) or from rest.
    pub periodic: bool,
}

impl LiftedPlant<'_> {
    /// `(y_pos, y_vel) = P a`.
    pub fn apply(&self, a: &[f64], y_pos: &mut [f64], y_vel: &mut [f64]) {
        let end = self.model.simulate(a, [0.0; DIM], y_pos, y_vel);
        if self.periodic {
            self.model.simulate(a, end, y_pos, y_vel);
        }
    }

    /// `g = Pᵀ (w_pos, w_vel)`.
    pub fn transpose(&self, w_pos: &[f64], w_vel: &[f64], g: &mut [f64]) {
        g.iter_mut().for_each(|v| *v = 0.0);
        let lam0 = self
            .model
            .adjoint_accumulate(Some((w_pos, w_vel)), [0.0; DIM], g);
        if self.periodic {
            let _ = self.model.adjoint_accumulate(None, lam0, g);
        }
    }
}

/// The learning map on corrections, `A a = Q(a − L P a)`, and its transpose.
pub struct LearningMap<'a> {
    /// The lifted plant (P).
    pub plant: LiftedPlant<'a>,
    /// The law (L, Q).
    pub law: &'a LawOperator,
}

impl LearningMap<'_> {
    /// `out = Q(a − L P a)`.
    pub fn apply(&self, a: &[f64], out: &mut [f64]) {
        let n = a.len();
        let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
        self.plant.apply(a, &mut yp, &mut yv);
        // e = −P a (the recorded error falls by what the correction moves the output).
        yp.iter_mut().for_each(|v| *v = -*v);
        yv.iter_mut().for_each(|v| *v = -*v);
        self.law.apply(&yp, &yv, out);
        for (o, ai) in out.iter_mut().zip(a) {
            *o += ai;
        }
        self.law.filter_in_place(out);
    }

    /// `out = Aᵀ g = (I − Pᵀ Lᵀ) Qᵀ g`.
    pub fn transpose(&self, g: &[f64], out: &mut [f64]) {
        let n = g.len();
        let mut qg = g.to_vec();
        self.law.filter_in_place(&mut qg);
        let (mut ge, mut gv) = (vec![0.0; n], vec![0.0; n]);
        self.law.transpose(&qg, &mut ge, &mut gv);
        self.plant.transpose(&ge, &gv, out);
        for (o, q) in out.iter_mut().zip(&qg) {
            *o = q - *o;
        }
    }

    /// The error-domain map for Q = 1 and a law on the position error only,
    /// `e ↦ (I − P L) e` (or its transpose): its 2-norm below 1 means the error itself
    /// decreases monotonically in the 2-norm.
    pub fn error_map(&self, e: &[f64], out: &mut [f64], transpose: bool) {
        let n = e.len();
        let zeros = vec![0.0; n];
        if transpose {
            // (I − Lᵀ Pᵀ) e, with only the position output of P weighted.
            let mut pe = vec![0.0; n];
            self.plant.transpose(e, &zeros, &mut pe);
            let (mut ge, mut gv) = (vec![0.0; n], vec![0.0; n]);
            self.law.transpose(&pe, &mut ge, &mut gv);
            for (o, (ei, g)) in out.iter_mut().zip(e.iter().zip(&ge)) {
                *o = ei - g;
            }
        } else {
            let mut inc = vec![0.0; n];
            self.law.apply(e, &zeros, &mut inc);
            let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
            self.plant.apply(&inc, &mut yp, &mut yv);
            for (o, (ei, y)) in out.iter_mut().zip(e.iter().zip(&yp)) {
                *o = ei - y;
            }
        }
    }
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// A deterministic, broadband start vector for the power iterations.
fn start_vector(n: usize) -> Vec<f64> {
    // Weyl sequence: no dependence on a random generator, content at every frequency.
    let mut x: Vec<f64> = (0..n)
        .map(|i| {
            let t = (i as f64 * 0.618_033_988_749_895).fract();
            t - 0.5
        })
        .collect();
    let s = norm(&x);
    x.iter_mut().for_each(|v| *v /= s);
    x
}

/// Largest singular value of a linear map by power iteration on `AᵀA`. Returns the estimate
/// (a lower bound that increases to σ_max) and the relative change over the last iteration.
pub fn largest_singular_value(
    n: usize,
    iterations: usize,
    mut apply: impl FnMut(&[f64], &mut [f64]),
    mut transpose: impl FnMut(&[f64], &mut [f64]),
) -> (f64, f64) {
    let mut v = start_vector(n);
    let (mut av, mut w) = (vec![0.0; n], vec![0.0; n]);
    let (mut sigma, mut change) = (0.0, f64::INFINITY);
    for _ in 0..iterations.max(1) {
        apply(&v, &mut av);
        let s = norm(&av);
        change = if s > 0.0 {
            ((s - sigma) / s).abs()
        } else {
            0.0
        };
        sigma = s;
        transpose(&av, &mut w);
        let wn = norm(&w);
        if !(wn.is_finite() && wn > 0.0) {
            break;
        }
        v.iter_mut().zip(&w).for_each(|(vi, wi)| *vi = wi / wn);
    }
    (sigma, change)
}

/// Spectral radius estimate by power iteration: the geometric mean of the growth
/// `‖A^k v‖ / ‖A^{k−1} v‖` over the last quarter of `iterations` (complex dominant pairs make
/// single ratios oscillate; the mean over many steps converges to |λ_max|). Returns the
/// estimate and its convergence: the relative difference of the geometric means over the two
/// halves of that quarter (infinite when there are too few iterations to tell).
pub fn spectral_radius_estimate(
    n: usize,
    iterations: usize,
    mut apply: impl FnMut(&[f64], &mut [f64]),
) -> (f64, f64) {
    let mut v = start_vector(n);
    let mut w = vec![0.0; n];
    let iterations = iterations.max(4);
    let tail = iterations / 4;
    let half = tail / 2;
    let (mut first_half, mut second_half) = (0.0, 0.0);
    for k in 0..iterations {
        apply(&v, &mut w);
        let s = norm(&w);
        if !(s.is_finite() && s > 0.0) {
            // A nilpotent map (exactly 0) or an overflow (the map grows without bound): both
            // are exact answers, not estimates to converge.
            return (if s == 0.0 { 0.0 } else { f64::INFINITY }, 0.0);
        }
        if k >= iterations - tail {
            if k < iterations - tail + half {
                first_half += s.ln();
            } else {
                second_half += s.ln();
            }
        }
        v.iter_mut().zip(&w).for_each(|(vi, wi)| *vi = wi / s);
    }
    let estimate = ((first_half + second_half) / tail as f64).exp();
    let change = if half == 0 {
        f64::INFINITY
    } else {
        (second_half / (tail - half) as f64 - first_half / half as f64)
            .exp_m1()
            .abs()
    };
    (estimate, change)
}
