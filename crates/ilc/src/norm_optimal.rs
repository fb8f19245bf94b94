//! Norm-optimal ILC (Amann, Owens & Rogers, "Iterative learning control for discrete-time
//! systems with exponential rate of convergence", IEE Proc. D 143(2), 1996) for a
//! single-input single-output linear time-varying model of the closed loop, solved in
//! Riccati/costate form: one backward and one forward pass over the cycle, O(N·n³) work and
//! O(N·n) fixed memory, instead of inverting the N×N lifted matrix.
//!
//! The n×n helpers at the bottom are hand-written: the crate is `no_std` without `alloc`,
//! n is a small const generic (3 for the computed-torque loop), and a dozen loops over
//! `[[f64; NX]; NX]` do not justify a linear-algebra dependency here.
//!
//! # Model and sign
//!
//! The caller supplies the closed loop linearised along the cycle, from the correction `u` (at
//! whatever point it is injected) to the plant output `y`, starting at rest each cycle:
//!
//! ```text
//! x_{t+1} = A_t x_t + b_t u_t,   y_t = c_t·x_t + d_t u_t,   x_0 = 0,   t = 0 … N−1
//! ```
//!
//! In lifted form `y = G u` with `G[t][t] = d_t` and `G[t][j] = c_t A_{t−1}⋯A_{j+1} b_j` for
//! `j < t`. The tracking error is **e = r − y**, so on the model a change of correction changes
//! the error by minus its effect on the output: `e_{k+1} = e_k − G (u_{k+1} − u_k)`. (If the
//! caller's model outputs the error itself, negate `b_t` and `d_t`.)
//!
//! `y_t` must be the output where the caller samples `e_k[t]`. A sampled controller that
//! applies `u[t]` over [t, t+1) and records `e[t]` before the plant step has `d_t = 0` (the
//! first sample is then out of reach); one that records `e[t]` after that step sees
//! `c_{t+1}·x_{t+1}`, i.e. output row `c_{t+1} A_t` and feedthrough `c_{t+1}·b_t`.
//!
//! # Update
//!
//! `u_{k+1}` minimises `q‖e_{k+1}‖² + r‖u_{k+1} − u_k‖² + s‖u_{k+1}‖²` (scalar weights), i.e.
//!
//! ```text
//! u_{k+1} = u_k + (q GᵀG + (r + s) I)⁻¹ (q Gᵀ e_k − s u_k).
//! ```
//!
//! With Δ = u_{k+1} − u_k driving the model state z from z_0 = 0, the cost-to-go from sample
//! t is `zᵀP_t z − 2ξ_tᵀz + const` (P_N = 0, ξ_N = 0) and the minimiser at each sample is the
//! feedback-plus-feedforward law `Δ_t = v_t − k_t·z_t`. The backward pass, t = N−1 … 0:
//!
//! ```text
//! h_t = q d_t² + r + s + b_tᵀ P_{t+1} b_t                    (> 0: P is positive semidefinite)
//! k_t = (q d_t c_t + A_tᵀ P_{t+1} b_t) / h_t                 (gain, 1×n)
//! v_t = (q d_t e_k[t] − s u_k[t] + b_tᵀ ξ_{t+1}) / h_t      (feedforward, from the costate)
//! P_t = q c_t c_tᵀ + A_tᵀ P_{t+1} A_t − h_t k_t k_tᵀ          (Riccati)
//! ξ_t = q e_k[t] c_t + A_tᵀ ξ_{t+1} − h_t v_t k_t            (costate)
//! ```
//!
//! For a single input the optimal feedback is a row `k_t`, so it is `k_t` and `v_t`, not the
//! n×n Riccati matrix, that are kept per sample: P is needed only one sample back.
//!
//! The forward pass runs the model with that law from z_0 = 0 (the **feedforward-only**
//! update, [`NormOptimal::update`], computed between cycles from `e_k` and `u_k` alone). The
//! same minimiser written with the measured state, `Δ_t = v_t − k_t·(x_{k+1}[t] − x_k[t])`,
//! is the optimal solution's current-cycle feedback form; [`NormOptimal::compute_gains`],
//! [`NormOptimal::gain`], [`NormOptimal::feedforward`] and [`NormOptimal::feedback_change`]
//! give it to a caller that measures the state during the cycle.
//!
//! # What the weights do
//!
//! Only the ratios r/q and s/q matter. On an exact model with s = 0, each component of the
//! error along a left singular vector of G with singular value σ is multiplied by
//! `1/(1 + σ² q/r)` per iteration: every iteration is monotone in the 2-norm, large σ
//! (well-excited directions) converge fast, and r/q sets the speed. With a model error
//! `G_true = α G` the factor becomes `1 − α σ²/(σ² + r/q)`: monotone for any r when
//! 0 < α ≤ 2; for α > 2 it needs `r/q ≥ σ_max² (α/2 − 1)`. Raising r slows learning and buys
//! robustness to model error and to iteration-varying noise. s > 0 keeps the correction small
//! and leaves a nonzero converged error.
//!
//! Noise that changes from cycle to cycle (white, variance σ_n² per sample, s = 0, exact
//! model): the gain from e_k to Δ along a direction is `q σ / (q σ² + r)` ≤ ½√(q/r). With
//! `a = q σ²/(q σ² + r)` ∈ [0, 1), the learned output fluctuates around its converged value
//! (first order, factor 1 − a per iteration) and the error variance along that direction
//! settles at `σ_n² · 2/(2 − a)`: at most
//! twice the noise variance (small r), close to it for large r (a → 0). The correction's own
//! noise has variance `σ_n² a/((2 − a) σ²)` ≤ `σ_n² q/r` per direction: r bounds it.
//!
//! # Correction limit
//!
//! With [`NormOptimalConfig::correction_limit`] set, the unconstrained optimum is computed
//! and then **projected** onto the box: each sample is clamped to ±limit. That is not the
//! solution of the box-constrained quadratic programme (which would shift effort onto the
//! unclipped samples); the predicted error reported is that of the projected correction.
//!
//! ```rust
//! use ilc::{LtvSample, NormOptimal, NormOptimalConfig};
//!
//! // A "plant" that passes the correction straight through (y = u, so e = r − u): G = I.
//! // With q = r = 1, s = 0 the update is u += e/2, and every cycle halves the error.
//! let model = LtvSample::<1> { a: [[0.0]], b: [0.0], c: [0.0], d: 1.0 };
//! let config = NormOptimalConfig { change_weight: 1.0, ..NormOptimalConfig::DEFAULT };
//! let mut learner: NormOptimal<4, 1> = NormOptimal::new(config, 4)?;
//! let reference = [0.0, 1.0, -2.0, 1.0];
//! let mut u = [0.0; 4];
//! let mut rms = [0.0; 3];
//! for k in 0..3 {
//!     let e: [f64; 4] = core::array::from_fn(|t| reference[t] - u[t]); // measured cycle
//!     rms[k] = learner.update(&model, &e, &mut u, None)?.predicted_error_rms;
//! }
//! // RMS of the reference = √(6/4) = 1.2247…, halved by each update.
//! assert!((rms[0] - 0.612_372_436).abs() < 1e-9);
//! assert!((rms[2] - 0.153_093_109).abs() < 1e-9);
//! assert_eq!(u, [0.0, 0.875, -1.75, 0.875]);
//! # Ok::<(), ilc::IlcError>(())
//! ```

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use crate::IlcError;

/// The closed loop at one sample: `x_{t+1} = a x_t + b u_t`, `y_t = c·x_t + d u_t`.
/// Units are the caller's: `u` in correction units (rad for serial position injection, N·m
/// for parallel torque), `y` in error units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LtvSample<const NX: usize> {
    /// State transition A_t, row-major: `a[i][j]` is the effect of x_j on the next x_i.
    pub a: [[f64; NX]; NX],
    /// Input column b_t: effect of the correction on the next state.
    pub b: [f64; NX],
    /// Output row c_t: effect of the state on the output at the same sample.
    pub c: [f64; NX],
    /// Feedthrough d_t from correction to output at the same sample (0 for a sampled loop in
    /// which the correction at t first moves the output at t + 1).
    pub d: f64,
}

impl<const NX: usize> LtvSample<NX> {
    /// All zeros (no effect of the correction).
    pub const ZERO: Self = Self {
        a: [[0.0; NX]; NX],
        b: [0.0; NX],
        c: [0.0; NX],
        d: 0.0,
    };

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.a.iter().flatten().all(|v| v.is_finite())
            && self.b.iter().all(|v| v.is_finite())
            && self.c.iter().all(|v| v.is_finite())
            && self.d.is_finite()
    }
}

/// The model the learner uses, sample by sample. Implement it to linearise on the fly, or use
/// the provided implementations: a slice `[LtvSample<NX>]` (one sample per entry, stored by
/// the caller) and a single [`LtvSample`] (time-invariant).
///
/// [`NormOptimal::update`] asks for every sample twice (backward, then forward pass) and
/// expects the same answer both times.
pub trait LtvSystem<const NX: usize> {
    /// The model at sample `t` (0 ≤ t < cycle samples), or `None` where it cannot be formed
    /// (the update then fails with [`IlcError::ModelUnavailable`] and changes nothing).
    fn sample(&self, t: usize) -> Option<LtvSample<NX>>;
}

impl<const NX: usize> LtvSystem<NX> for [LtvSample<NX>] {
    fn sample(&self, t: usize) -> Option<LtvSample<NX>> {
        self.get(t).copied()
    }
}

impl<const NX: usize> LtvSystem<NX> for LtvSample<NX> {
    fn sample(&self, _t: usize) -> Option<LtvSample<NX>> {
        Some(*self)
    }
}

/// Weights and limit of the norm-optimal update. Only the ratios r/q and s/q matter; q is
/// in 1/(error unit)², r and s in 1/(correction unit)².
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct NormOptimalConfig {
    /// q > 0: weight on the next cycle's error ‖e_{k+1}‖². Default 1.
    pub error_weight: f64,
    /// r > 0: weight on the change of correction ‖u_{k+1} − u_k‖². Default 0.01: on an exact
    /// model, directions with singular value σ ≈ 1 (unit closed-loop gain) shrink ~100× per
    /// iteration.
    pub change_weight: f64,
    /// s ≥ 0: weight on the size of the correction ‖u_{k+1}‖². Default 0.
    pub effort_weight: f64,
    /// |u| bound in correction units, applied by projection (clamping) after the optimal
    /// step; `None` = unbounded. Default `None`.
    pub correction_limit: Option<f64>,
}

impl Default for NormOptimalConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl NormOptimalConfig {
    /// q = 1, r = 0.01, s = 0, no limit.
    pub const DEFAULT: Self = Self {
        error_weight: 1.0,
        change_weight: 0.01,
        effort_weight: 0.0,
        correction_limit: None,
    };

    /// Checks every field: q and r finite and > 0, s finite and ≥ 0, the limit finite and > 0.
    pub fn validate(&self) -> Result<(), IlcError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.error_weight) {
            return Err(IlcError::InvalidParameter {
                name: "error_weight",
                value: self.error_weight,
            });
        }
        if !positive(self.change_weight) {
            return Err(IlcError::InvalidParameter {
                name: "change_weight",
                value: self.change_weight,
            });
        }
        if !(self.effort_weight.is_finite() && self.effort_weight >= 0.0) {
            return Err(IlcError::InvalidParameter {
                name: "effort_weight",
                value: self.effort_weight,
            });
        }
        if let Some(limit) = self.correction_limit {
            if !positive(limit) {
                return Err(IlcError::InvalidParameter {
                    name: "correction_limit",
                    value: limit,
                });
            }
        }
        Ok(())
    }
}

/// What [`NormOptimal::update`] reports (RMS over the cycle's samples).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NormOptimalReport {
    /// RMS of the measured error e_k the update learned from.
    pub error_rms: f64,
    /// RMS of the error the model predicts for the next cycle, `e_k − G (u_{k+1} − u_k)`, with
    /// the projected correction. `predicted_error_rms / error_rms` is the predicted contraction.
    pub predicted_error_rms: f64,
    /// RMS of the applied change `u_{k+1} − u_k` (after projection).
    pub change_rms: f64,
    /// Samples the projection clamped (0 without a limit).
    pub clipped_samples: usize,
}

/// Norm-optimal learner for cycles of at most `N` samples and a model with `NX` states.
/// It holds the per-sample gain `k_t`, feedforward `v_t` and the last change Δ_t; the
/// correction and error buffers belong to the caller, so it can double-buffer them and run
/// the update off the control thread.
///
/// `8·N·(NX + 2)` bytes plus a few words: for NX = 3, 120 KB at N = 3 000 and 655 KB at
/// N = 16 384. Keep it in a `static` ([`NormOptimal::empty`]) or build it in place on the heap
/// ([`NormOptimal::init_in_place`]); [`NormOptimal::new`] returns it by value, for small N.
#[derive(Debug, Clone)]
pub struct NormOptimal<const N: usize, const NX: usize> {
    config: NormOptimalConfig,
    samples: usize,
    gain: [[f64; NX]; N],
    feedforward: [f64; N],
    change: [f64; N],
}

impl<const N: usize, const NX: usize> NormOptimal<N, NX> {
    /// An unconfigured learner (usable in a `static`): [`update`](Self::update) returns
    /// [`IlcError::NotConfigured`] until [`configure`](Self::configure).
    pub const fn empty() -> Self {
        Self {
            config: NormOptimalConfig::DEFAULT,
            samples: 0,
            gain: [[0.0; NX]; N],
            feedforward: [0.0; N],
            change: [0.0; N],
        }
    }

    /// Writes [`empty`](Self::empty) into `slot` field by field, so a large learner never
    /// passes through the stack, and returns it. On the heap:
    ///
    /// ```rust
    /// # use ilc::NormOptimal;
    /// type Big = NormOptimal<16_384, 3>;
    /// let mut slot = Box::<Big>::new_uninit();
    /// Big::init_in_place(&mut slot);
    /// // SAFETY: init_in_place initialised every field.
    /// let learner: Box<Big> = unsafe { slot.assume_init() };
    /// assert_eq!(learner.cycle_samples(), 0);
    /// ```
    pub fn init_in_place(slot: &mut MaybeUninit<Self>) -> &mut Self {
        let p = slot.as_mut_ptr();
        // SAFETY: `p` is valid for writes and properly aligned (it comes from a
        // `&mut MaybeUninit<Self>`). Each field is written once through a raw pointer without
        // creating a reference to uninitialised memory; the arrays are written element by
        // element within their lengths. After the writes every field is initialised, so the
        // final `&mut *p` refers to a valid `Self`.
        unsafe {
            addr_of_mut!((*p).config).write(NormOptimalConfig::DEFAULT);
            addr_of_mut!((*p).samples).write(0);
            let gain = addr_of_mut!((*p).gain).cast::<[f64; NX]>();
            let feedforward = addr_of_mut!((*p).feedforward).cast::<f64>();
            let change = addr_of_mut!((*p).change).cast::<f64>();
            for t in 0..N {
                gain.add(t).write([0.0; NX]);
                feedforward.add(t).write(0.0);
                change.add(t).write(0.0);
            }
            &mut *p
        }
    }

    /// A configured learner, returned by value (for small `N`; see the type's doc).
    pub fn new(config: NormOptimalConfig, cycle_samples: usize) -> Result<Self, IlcError> {
        let mut l = Self::empty();
        l.configure(config, cycle_samples)?;
        Ok(l)
    }

    /// (Re)configures in place and zeroes the gains. `cycle_samples` must be 1 ≤ … ≤ N
    /// ([`IlcError::CycleLength`]); only the first `cycle_samples` entries are used.
    pub fn configure(
        &mut self,
        config: NormOptimalConfig,
        cycle_samples: usize,
    ) -> Result<(), IlcError> {
        if cycle_samples == 0 || cycle_samples > N {
            return Err(IlcError::CycleLength {
                requested: cycle_samples,
                capacity: N,
            });
        }
        config.validate()?;
        self.config = config;
        self.samples = cycle_samples;
        self.gain.fill([0.0; NX]);
        self.feedforward.fill(0.0);
        self.change.fill(0.0);
        Ok(())
    }

    /// The configuration in use.
    pub fn config(&self) -> &NormOptimalConfig {
        &self.config
    }

    /// Samples per cycle (0 if unconfigured).
    pub fn cycle_samples(&self) -> usize {
        self.samples
    }

    /// The feedforward-only norm-optimal update, between cycles: from the measured error
    /// `error` = e_k and the correction `correction` = u_k that produced it, overwrites
    /// `correction` with u_{k+1} (projected onto ±limit if one is set). If `predicted_error` is
    /// given it receives the model's e_{k+1}. All slices must hold exactly
    /// [`cycle_samples`](Self::cycle_samples) values ([`IlcError::LengthMismatch`]).
    ///
    /// On any error `correction` is left unchanged (`predicted_error` may be partly written):
    /// [`IlcError::ModelUnavailable`] if the model has no sample, [`IlcError::NonFiniteUpdate`]
    /// if an input, the model or the result is not finite at a sample.
    pub fn update<S: LtvSystem<NX> + ?Sized>(
        &mut self,
        system: &S,
        error: &[f64],
        correction: &mut [f64],
        mut predicted_error: Option<&mut [f64]>,
    ) -> Result<NormOptimalReport, IlcError> {
        self.compute_gains(system, error, correction)?;
        let n = self.samples;
        if let Some(p) = &predicted_error {
            check_length(n, p.len())?;
        }
        let limit = self.config.correction_limit;

        // z: model state under the optimal change (drives the law); z_applied: under the
        // projected change (gives the predicted error of what is actually applied).
        let mut z = [0.0; NX];
        let mut z_applied = [0.0; NX];
        let mut sum_e2 = 0.0;
        let mut sum_pred2 = 0.0;
        let mut sum_change2 = 0.0;
        let mut clipped_samples = 0;
        let stored = self.gain.iter().zip(&self.feedforward);
        let samples = error
            .iter()
            .zip(correction.iter())
            .zip(self.change.iter_mut());
        for (t, ((gain, &feedforward), ((&e, &u_k), change))) in stored.zip(samples).enumerate() {
            let m = system
                .sample(t)
                .ok_or(IlcError::ModelUnavailable { sample: t })?;
            let optimal = feedforward - dot(gain, &z);
            // Unclipped samples keep Δ as computed, so they get exactly u_k + Δ as without a
            // limit; clipped ones store the step to the bound.
            let applied = match limit {
                Some(l) => {
                    let target = u_k + optimal;
                    let projected = target.clamp(-l, l);
                    if projected == target {
                        optimal
                    } else {
                        clipped_samples += 1;
                        projected - u_k
                    }
                }
                None => optimal,
            };
            let predicted = e - dot(&m.c, &z_applied) - m.d * applied;
            if !(optimal.is_finite() && predicted.is_finite()) {
                return Err(IlcError::NonFiniteUpdate { sample: t });
            }
            if let Some(slot) = predicted_error.as_deref_mut().and_then(|p| p.get_mut(t)) {
                *slot = predicted;
            }
            *change = applied;
            sum_e2 += e * e;
            sum_pred2 += predicted * predicted;
            sum_change2 += applied * applied;
            z = add(&mat_vec(&m.a, &z), &scale(&m.b, optimal));
            z_applied = add(&mat_vec(&m.a, &z_applied), &scale(&m.b, applied));
        }

        for (u, delta) in correction.iter_mut().zip(&self.change[..n]) {
            let next = *u + delta;
            // Re-clamping keeps the bound exact whatever the rounding of (projected − u) + u.
            *u = match limit {
                Some(l) => next.clamp(-l, l),
                None => next,
            };
        }
        let count = n as f64;
        Ok(NormOptimalReport {
            error_rms: libm::sqrt(sum_e2 / count),
            predicted_error_rms: libm::sqrt(sum_pred2 / count),
            change_rms: libm::sqrt(sum_change2 / count),
            clipped_samples,
        })
    }

    /// The backward pass alone: computes the gain `k_t` and feedforward `v_t` of every sample
    /// from e_k and u_k (see the module doc), leaving the correction to the caller. Use it for
    /// the current-cycle feedback form with [`feedback_change`](Self::feedback_change);
    /// [`update`](Self::update) calls it first. Errors as for `update`; on error the gains are
    /// partly overwritten and must not be used.
    pub fn compute_gains<S: LtvSystem<NX> + ?Sized>(
        &mut self,
        system: &S,
        error: &[f64],
        correction: &[f64],
    ) -> Result<(), IlcError> {
        if self.samples == 0 {
            return Err(IlcError::NotConfigured);
        }
        let n = self.samples;
        check_length(n, error.len())?;
        check_length(n, correction.len())?;
        let q = self.config.error_weight;
        let r = self.config.change_weight;
        let s = self.config.effort_weight;

        let mut p = [[0.0; NX]; NX]; // P_{t+1}
        let mut xi = [0.0; NX]; // ξ_{t+1}
        let samples = error.iter().zip(correction);
        let stored = self.gain.iter_mut().zip(self.feedforward.iter_mut());
        for (t, ((&e, &u), (gain, feedforward))) in samples.zip(stored).enumerate().rev() {
            let m = system
                .sample(t)
                .ok_or(IlcError::ModelUnavailable { sample: t })?;
            if !(m.is_finite() && e.is_finite() && u.is_finite()) {
                return Err(IlcError::NonFiniteUpdate { sample: t });
            }
            let pb = mat_vec(&p, &m.b);
            let h = q * m.d * m.d + r + s + dot(&m.b, &pb);
            // k = (q d c + Aᵀ P b) / h
            let mut k = mat_t_vec(&m.a, &pb);
            for (ki, &ci) in k.iter_mut().zip(&m.c) {
                *ki = (q * m.d * ci + *ki) / h;
            }
            let v = (q * m.d * e - s * u + dot(&m.b, &xi)) / h;
            if !(h.is_finite() && h > 0.0 && v.is_finite() && k.iter().all(|x| x.is_finite())) {
                return Err(IlcError::NonFiniteUpdate { sample: t });
            }

            // P_t = q c cᵀ + Aᵀ P A − h k kᵀ,  ξ_t = q e c + Aᵀ ξ − h v k.
            p = mat_t_mul(&m.a, &mat_mul(&p, &m.a));
            for (p_row, (&ci, &ki)) in p.iter_mut().zip(m.c.iter().zip(&k)) {
                for (pij, (&cj, &kj)) in p_row.iter_mut().zip(m.c.iter().zip(&k)) {
                    *pij = q * ci * cj + *pij - h * ki * kj;
                }
            }
            xi = mat_t_vec(&m.a, &xi);
            for (xi_i, (&ci, &ki)) in xi.iter_mut().zip(m.c.iter().zip(&k)) {
                *xi_i = q * e * ci + *xi_i - h * v * ki;
            }
            // P is symmetric in exact arithmetic; keeping it so stops round-off from feeding
            // an antisymmetric part back through N samples.
            let p_t = transpose(&p);
            for (p_row, p_t_row) in p.iter_mut().zip(&p_t) {
                for (pij, &pji) in p_row.iter_mut().zip(p_t_row) {
                    *pij = 0.5 * (*pij + pji);
                }
            }
            *gain = k;
            *feedforward = v;
        }
        Ok(())
    }

    /// Gain `k_t` of the last backward pass (`None` past the cycle).
    pub fn gain(&self, t: usize) -> Option<&[f64; NX]> {
        self.gain.get(..self.samples)?.get(t)
    }

    /// Feedforward `v_t` of the last backward pass (`None` past the cycle).
    pub fn feedforward(&self, t: usize) -> Option<f64> {
        self.feedforward.get(..self.samples)?.get(t).copied()
    }

    /// Current-cycle form of the optimal change at sample `t`: `v_t − k_t·z` with
    /// `state_change` = `z = x_{k+1}[t] − x_k[t]`, the model state now minus the state at the
    /// same sample of the cycle the gains were computed from. On the exact model with no
    /// disturbance this equals the feedforward update's change; with a disturbance it feeds
    /// the state difference back within the cycle. The caller adds it to `u_k[t]`, applies its
    /// own limit and keeps what it applied as the next u_k. `None` past the cycle.
    pub fn feedback_change(&self, t: usize, state_change: &[f64; NX]) -> Option<f64> {
        Some(self.feedforward(t)? - dot(self.gain(t)?, state_change))
    }

    /// The change u_{k+1} − u_k applied by the last successful [`update`](Self::update)
    /// (after projection), one value per sample of the cycle.
    pub fn last_change(&self) -> &[f64] {
        &self.change[..self.samples.min(N)]
    }
}

fn check_length(expected: usize, got: usize) -> Result<(), IlcError> {
    if expected == got {
        Ok(())
    } else {
        Err(IlcError::LengthMismatch { expected, got })
    }
}

fn dot<const NX: usize>(x: &[f64; NX], y: &[f64; NX]) -> f64 {
    x.iter().zip(y).fold(0.0, |acc, (a, b)| acc + a * b)
}

fn add<const NX: usize>(x: &[f64; NX], y: &[f64; NX]) -> [f64; NX] {
    let mut out = *x;
    for (o, &b) in out.iter_mut().zip(y) {
        *o += b;
    }
    out
}

fn scale<const NX: usize>(x: &[f64; NX], factor: f64) -> [f64; NX] {
    x.map(|v| v * factor)
}

/// M x.
fn mat_vec<const NX: usize>(m: &[[f64; NX]; NX], x: &[f64; NX]) -> [f64; NX] {
    m.map(|row| dot(&row, x))
}

/// Mᵀ x.
fn mat_t_vec<const NX: usize>(m: &[[f64; NX]; NX], x: &[f64; NX]) -> [f64; NX] {
    let mut out = [0.0; NX];
    for (row, &xi) in m.iter().zip(x) {
        for (o, &mij) in out.iter_mut().zip(row) {
            *o += mij * xi;
        }
    }
    out
}

/// L R.
fn mat_mul<const NX: usize>(l: &[[f64; NX]; NX], r: &[[f64; NX]; NX]) -> [[f64; NX]; NX] {
    let mut out = [[0.0; NX]; NX];
    for (out_row, l_row) in out.iter_mut().zip(l) {
        for (&lik, r_row) in l_row.iter().zip(r) {
            for (o, &rkj) in out_row.iter_mut().zip(r_row) {
                *o += lik * rkj;
            }
        }
    }
    out
}

/// Lᵀ R.
fn mat_t_mul<const NX: usize>(l: &[[f64; NX]; NX], r: &[[f64; NX]; NX]) -> [[f64; NX]; NX] {
    let mut out = [[0.0; NX]; NX];
    for (l_row, r_row) in l.iter().zip(r) {
        for (out_row, &lki) in out.iter_mut().zip(l_row) {
            for (o, &rkj) in out_row.iter_mut().zip(r_row) {
                *o += lki * rkj;
            }
        }
    }
    out
}

/// Mᵀ.
fn transpose<const NX: usize>(m: &[[f64; NX]; NX]) -> [[f64; NX]; NX] {
    let mut out = *m;
    for (j, out_row) in out.iter_mut().enumerate() {
        for (o, row) in out_row.iter_mut().zip(m) {
            if let Some(&v) = row.get(j) {
                *o = v;
            }
        }
    }
    out
}
