//! The learner: buffers for one cycle, the per-sample path and the between-cycle update.

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use crate::Complex;
use crate::IlcError;
use crate::analysis::{self, FrequencyPoint};
use crate::buffer::CycleBuffer;
use crate::filter::{Edge, QFilter, ZeroPhaseFilter};
use crate::law::LawConfig;
use crate::metrics::CycleMetrics;
use crate::watchdog::{History, LearningState, WatchdogAction, WatchdogConfig, WatchdogEvent};

/// Where the caller adds the correction (docs/ilc.md choice 1). The learner's arithmetic is the
/// same for all three; the choice changes the closed-loop map T from correction to output
/// that the analysis ([`crate::analysis`]) needs, and which learner outputs the caller reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Injection {
    /// Serial, thesis Figure 4.2: the correction (rad) is added to the position reference
    /// only; velocity and acceleration references stay as planned. Read
    /// [`Learner::correction`]. **Default** (the thesis's structure, as far as it says).
    #[default]
    SerialPosition,
    /// Serial, whole reference: position + u, velocity + u̇, acceleration + ü, with u̇ and ü the
    /// consistent derivatives of the stored correction (central differences, computed in
    /// [`Learner::end_cycle`]). Read [`Learner::correction_terms`]. Use with a Q filter: ü of
    /// an unfiltered correction amplifies sample-to-sample noise by up to 4/Ts².
    SerialFull,
    /// Parallel: the correction is a feedforward added to the torque command (N·m) or to the
    /// computed-torque acceleration channel (rad/s²); the caller decides which and scales
    /// `kp` accordingly. Read [`Learner::correction`].
    ParallelTorque,
}

/// Everything the learner needs. `Default` = no learning (all gains 0), Ts = 1 ms, no Q,
/// periodic edges, serial position injection, default watchdog.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct IlcConfig {
    /// Sample period Ts, s (thesis: 1 ms). Default 0.001.
    pub ts_s: f64,
    /// Learning law. Default [`LawConfig::DEFAULT`] (all gains 0).
    pub law: LawConfig,
    /// Q filter applied between cycles. Default [`QFilter::None`].
    pub q_filter: QFilter,
    /// Extension of the cycle past its ends. Default [`Edge::Periodic`].
    pub edge: Edge,
    /// Where the caller injects the correction (documentation for the caller, and whether
    /// u̇/ü are computed). Default [`Injection::SerialPosition`].
    pub injection: Injection,
    /// Convergence watchdog. Default [`WatchdogConfig::DEFAULT`].
    pub watchdog: WatchdogConfig,
}

impl Default for IlcConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl IlcConfig {
    /// The documented defaults (const, for statics).
    pub const DEFAULT: Self = Self {
        ts_s: 1e-3,
        law: LawConfig::DEFAULT,
        q_filter: QFilter::None,
        edge: Edge::Periodic,
        injection: Injection::SerialPosition,
        watchdog: WatchdogConfig::DEFAULT,
    };

    /// Defaults with this law.
    pub const fn with_law(law: LawConfig) -> Self {
        Self {
            law,
            ..Self::DEFAULT
        }
    }

    /// Checks every field (the Q filter is checked when designed).
    pub fn validate(&self) -> Result<(), IlcError> {
        if !(self.ts_s.is_finite() && self.ts_s > 0.0) {
            return Err(IlcError::InvalidParameter {
                name: "ts_s",
                value: self.ts_s,
            });
        }
        self.law.validate()?;
        self.watchdog.validate()
    }
}

/// All terms of the correction at one sample, for logging and for
/// [`Injection::SerialFull`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CorrectionTerms {
    /// Learned correction `u_k[i]` (stored, from the previous cycles).
    pub learned: f64,
    /// Current-cycle term kc · (latest recorded error).
    pub current: f64,
    /// `learned + current`: what [`Learner::correction`] returns.
    pub total: f64,
    /// `u̇_k[i]`, correction units per s (central difference of the stored correction).
    pub rate_per_s: f64,
    /// `ü_k[i]`, correction units per s².
    pub accel_per_s2: f64,
}

/// What [`Learner::end_cycle`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CycleReport {
    /// Metrics of the cycle just finished.
    pub metrics: CycleMetrics,
    /// Set when the watchdog fired on this cycle.
    pub event: Option<WatchdogEvent>,
    /// State after this call (whether the next cycle's correction was updated).
    pub state: LearningState,
    /// Iteration with the lowest RMS error so far (its correction is the rollback target).
    pub best_iteration: u32,
    /// That lowest RMS error.
    pub best_rms_error: f64,
}

/// Iterative learning controller over cycles of at most `N` samples.
///
/// Per sample (inside a cycle): [`correction`](Self::correction) (a load, a multiply-add) and
/// [`record`](Self::record) (two stores). Between cycles: [`end_cycle`](Self::end_cycle)
/// computes metrics, runs the watchdog, and forms `u_{k+1} = Q(u_k + L e_k)`
/// (Bristow et al. 2006; thesis eqs 4.1, 4.3, 1.2), O(n·taps).
///
/// About `7·8·N` bytes plus 9 KiB: for the thesis's 3-s cycle at 1 kHz (N = 3000), 176 KB.
/// Keep it in a `static` (via [`Learner::empty`]) or a `Box`, not on a small stack.
#[derive(Debug, Clone)]
pub struct Learner<const N: usize> {
    config: IlcConfig,
    filter: ZeroPhaseFilter,
    n: usize,
    correction: CycleBuffer<N>,
    correction_rate: CycleBuffer<N>,
    correction_accel: CycleBuffer<N>,
    error: CycleBuffer<N>,
    error_rate: CycleBuffer<N>,
    best: CycleBuffer<N>,
    scratch: CycleBuffer<N>,
    last_error: f64,
    rejected: u32,
    iteration: u32,
    state: LearningState,
    history: History,
}

impl<const N: usize> Learner<N> {
    /// An unconfigured learner (usable in a `static`): `correction` returns 0, `record` and
    /// `end_cycle` return [`IlcError::NotConfigured`] until [`configure`](Self::configure).
    pub const fn empty() -> Self {
        Self {
            config: IlcConfig::DEFAULT,
            filter: ZeroPhaseFilter::IDENTITY,
            n: 0,
            correction: CycleBuffer::new(),
            correction_rate: CycleBuffer::new(),
            correction_accel: CycleBuffer::new(),
            error: CycleBuffer::new(),
            error_rate: CycleBuffer::new(),
            best: CycleBuffer::new(),
            scratch: CycleBuffer::new(),
            last_error: 0.0,
            rejected: 0,
            iteration: 0,
            state: LearningState::Learning,
            history: History::new(),
        }
    }

    /// Writes an unconfigured learner ([`Learner::empty`]) into `slot` without building it on
    /// the stack first: the cycle buffers are zeroed where they lie. For large `N` (a
    /// 16 384-sample learner is 0.9 MB), in a `static` or a heap allocation the caller made.
    pub fn init_in_place(slot: &mut MaybeUninit<Self>) -> &mut Self {
        let p = slot.as_mut_ptr();
        // SAFETY: every field is written exactly once through a raw pointer into `slot`
        // (no reference to uninitialised memory is formed); the cycle buffers are plain `f64`
        // arrays, for which all-zero bytes are the valid value 0.0. Afterwards every field is
        // initialised, so `assume_init_mut` is sound.
        unsafe {
            addr_of_mut!((*p).config).write(IlcConfig::DEFAULT);
            addr_of_mut!((*p).filter).write(ZeroPhaseFilter::IDENTITY);
            addr_of_mut!((*p).n).write(0);
            for b in [
                addr_of_mut!((*p).correction),
                addr_of_mut!((*p).correction_rate),
                addr_of_mut!((*p).correction_accel),
                addr_of_mut!((*p).error),
                addr_of_mut!((*p).error_rate),
                addr_of_mut!((*p).best),
                addr_of_mut!((*p).scratch),
            ] {
                CycleBuffer::zero_in_place(b);
            }
            addr_of_mut!((*p).last_error).write(0.0);
            addr_of_mut!((*p).rejected).write(0);
            addr_of_mut!((*p).iteration).write(0);
            addr_of_mut!((*p).state).write(LearningState::Learning);
            addr_of_mut!((*p).history).write(History::new());
            slot.assume_init_mut()
        }
    }

    /// A learner for cycles of `cycle_samples` samples (1 ≤ cycle_samples ≤ N; only the first
    /// `cycle_samples` entries of each buffer are used). Fails with
    /// [`IlcError::CycleLength`] otherwise, or on an invalid config.
    pub fn new(config: IlcConfig, cycle_samples: usize) -> Result<Self, IlcError> {
        let mut l = Self::empty();
        l.configure(config, cycle_samples)?;
        Ok(l)
    }

    /// (Re)configures in place and resets to iteration 0 with a zero correction. The sample
    /// count is checked here, once; the per-sample path then never checks it again beyond a
    /// bounds test.
    pub fn configure(&mut self, config: IlcConfig, cycle_samples: usize) -> Result<(), IlcError> {
        if cycle_samples == 0 || cycle_samples > N {
            return Err(IlcError::CycleLength {
                requested: cycle_samples,
                capacity: N,
            });
        }
        config.validate()?;
        self.filter = ZeroPhaseFilter::new(config.q_filter, config.ts_s)?;
        self.config = config;
        self.n = cycle_samples;
        self.reset();
        Ok(())
    }

    /// Back to iteration 0: zero correction, errors and history; learning enabled.
    pub fn reset(&mut self) {
        for b in [
            &mut self.correction,
            &mut self.correction_rate,
            &mut self.correction_accel,
            &mut self.error,
            &mut self.error_rate,
            &mut self.best,
            &mut self.scratch,
        ] {
            b.fill(0.0);
        }
        self.last_error = 0.0;
        self.rejected = 0;
        self.iteration = 0;
        self.state = LearningState::Learning;
        self.history = History::new();
    }

    /// The configuration in use.
    pub fn config(&self) -> &IlcConfig {
        &self.config
    }

    /// The designed Q filter (for [`crate::analysis`]).
    pub fn filter(&self) -> &ZeroPhaseFilter {
        &self.filter
    }

    /// [`analysis::analyse`] with this learner's law, Q filter and Ts against the caller's
    /// closed-loop `t` = T(e^{j2πf·Ts}).
    pub fn analyse(&self, freq_hz: f64, t: Complex) -> FrequencyPoint {
        analysis::analyse(&self.config.law, &self.filter, self.config.ts_s, freq_hz, t)
    }

    /// [`analysis::worst_case`] with this learner's law, Q filter and Ts.
    pub fn analyse_worst(
        &self,
        freqs_hz: impl IntoIterator<Item = f64>,
        t_of: impl FnMut(f64) -> Complex,
    ) -> Option<FrequencyPoint> {
        analysis::worst_case(
            &self.config.law,
            &self.filter,
            self.config.ts_s,
            freqs_hz,
            t_of,
        )
    }

    /// Samples per cycle (0 if unconfigured).
    pub fn cycle_samples(&self) -> usize {
        self.n
    }

    /// Iteration number of the cycle now running (0 before the first `end_cycle`).
    pub fn iteration(&self) -> u32 {
        self.iteration
    }

    /// Learning, frozen or rolled back.
    pub fn state(&self) -> LearningState {
        self.state
    }

    /// Correction to apply at sample `i` of the running cycle: learned `u_k[i]` plus
    /// `kc ×` the latest recorded error. O(1), never panics: for `i ≥ cycle_samples` the last
    /// sample's learned value is held (no step in the reference if a cycle overruns); an
    /// unconfigured learner returns 0.
    #[inline]
    pub fn correction(&self, i: usize) -> f64 {
        self.learned(i) + self.config.law.kc * self.last_error
    }

    #[inline]
    fn learned(&self, i: usize) -> f64 {
        let u = self.corrections();
        // Past the end the last sample is held; an unconfigured learner has no correction.
        match u.get(i).or(u.last()) {
            Some(&v) => v,
            None => 0.0,
        }
    }

    /// Every term of the correction at sample `i`, including u̇ and ü for
    /// [`Injection::SerialFull`] (0 past the end, where the held correction is constant).
    #[inline]
    pub fn correction_terms(&self, i: usize) -> CorrectionTerms {
        let learned = self.learned(i);
        let current = self.config.law.kc * self.last_error;
        let (rate_per_s, accel_per_s2) = match (
            self.correction_rates().get(i),
            self.correction_accels().get(i),
        ) {
            (Some(&rate), Some(&accel)) => (rate, accel),
            // Past the end the held correction is constant.
            _ => (0.0, 0.0),
        };
        CorrectionTerms {
            learned,
            current,
            total: learned + current,
            rate_per_s,
            accel_per_s2,
        }
    }

    /// Stores the error `e` (reference − output, thesis eq 4.2) and its rate `e_dot` measured
    /// at sample `i`. `e_dot` is used only with [`crate::Derivative::MeasuredVelocityError`]; pass
    /// 0.0 otherwise. A non-finite value is stored as 0 (no learning at that sample) and
    /// reported; an index past the cycle stores nothing. Both are counted in
    /// [`CycleMetrics::rejected_samples`].
    #[inline]
    pub fn record(&mut self, i: usize, e: f64, e_dot: f64) -> Result<(), IlcError> {
        if self.n == 0 {
            return Err(IlcError::NotConfigured);
        }
        if i >= self.n {
            self.rejected = self.rejected.saturating_add(1);
            return Err(IlcError::SampleIndex {
                index: i,
                samples: self.n,
            });
        }
        if !(e.is_finite() && e_dot.is_finite()) {
            self.error.set(i, 0.0);
            self.error_rate.set(i, 0.0);
            self.last_error = 0.0;
            self.rejected = self.rejected.saturating_add(1);
            return Err(IlcError::NonFinite { index: i });
        }
        self.error.set(i, e);
        self.error_rate.set(i, e_dot);
        self.last_error = e;
        Ok(())
    }

    /// Ends the running cycle: computes its metrics, lets the watchdog judge them, updates
    /// the best correction, then (if still learning) forms the next correction
    /// `u_{k+1} = Q(u_k + L e_k)` and its derivatives. The recorded errors are kept (readable
    /// with [`errors`](Self::errors)) until overwritten by the next cycle's records.
    pub fn end_cycle(&mut self) -> Result<CycleReport, IlcError> {
        self.finish_cycle(None::<fn(&[f64], &mut [f64]) -> Result<(), IlcError>>)
    }

    /// [`end_cycle`](Self::end_cycle) with the caller's update in place of `Q(u_k + L e_k)`:
    /// metrics, watchdog, best correction and derivatives as usual, but when learning,
    /// `update(e_k, u_k)` overwrites `u_k` with the next correction (a model-based law such
    /// as [`crate::NormOptimal`]). The Q filter and the law's gains are not applied. If
    /// `update` fails, its error is returned and the iteration does not advance; the
    /// correction is whatever `update` left (it must leave it unchanged on error).
    pub fn end_cycle_with<F>(&mut self, update: F) -> Result<CycleReport, IlcError>
    where
        F: FnOnce(&[f64], &mut [f64]) -> Result<(), IlcError>,
    {
        self.finish_cycle(Some(update))
    }

    fn finish_cycle<F>(&mut self, external: Option<F>) -> Result<CycleReport, IlcError>
    where
        F: FnOnce(&[f64], &mut [f64]) -> Result<(), IlcError>,
    {
        let n = self.n;
        if n == 0 {
            return Err(IlcError::NotConfigured);
        }
        let metrics = CycleMetrics::compute(
            self.iteration,
            self.error.head(n),
            self.correction.head(n),
            self.rejected,
        );
        let trigger = self.history.judge(
            &self.config.watchdog,
            &metrics,
            self.state == LearningState::Learning,
        );
        // A cycle that fired the watchdog never becomes the rollback target, even if one of
        // its metrics is a new minimum (peaks can grow while the RMS still falls).
        let new_best = self.history.push(&metrics, trigger.is_none());
        let learning = trigger.is_none() && self.state == LearningState::Learning;
        if new_best {
            let (dst, src) = (self.best.head_mut(n), self.correction.head(n));
            dst.copy_from_slice(src);
        }
        let mut event = None;
        if let Some(trigger) = trigger {
            let action = self.config.watchdog.action;
            let restored_iteration = match action {
                WatchdogAction::Freeze => {
                    self.state = LearningState::Frozen;
                    metrics.iteration
                }
                WatchdogAction::Rollback => {
                    let (dst, src) = (self.correction.head_mut(n), self.best.head(n));
                    dst.copy_from_slice(src);
                    self.state = LearningState::RolledBack;
                    self.differentiate_correction();
                    self.history.min_rms_iteration
                }
            };
            event = Some(WatchdogEvent {
                iteration: metrics.iteration,
                trigger,
                action,
                restored_iteration,
            });
        } else if learning {
            match external {
                Some(update) => update(self.error.head(n), self.correction.head_mut(n))?,
                None => self.learn()?,
            }
            self.differentiate_correction();
        }
        self.iteration = self.iteration.saturating_add(1);
        self.rejected = 0;
        Ok(CycleReport {
            metrics,
            event,
            state: self.state,
            best_iteration: self.history.min_rms_iteration,
            best_rms_error: self.history.min_rms,
        })
    }

    /// Stops learning; the correction is held.
    pub fn freeze(&mut self) {
        self.state = LearningState::Frozen;
    }

    /// Resumes learning after a freeze or rollback. The watchdog's window restarts; the best
    /// correction and minima are kept.
    pub fn resume(&mut self) {
        self.state = LearningState::Learning;
        self.history.clear_window();
    }

    /// Replaces the learned correction (e.g. one saved from an earlier run); `u.len()` must be
    /// the cycle length and every value finite. Derivatives are recomputed.
    pub fn load_correction(&mut self, u: &[f64]) -> Result<(), IlcError> {
        if self.n == 0 {
            return Err(IlcError::NotConfigured);
        }
        if u.len() != self.n {
            return Err(IlcError::LengthMismatch {
                expected: self.n,
                got: u.len(),
            });
        }
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(IlcError::NonFinite { index });
        }
        self.correction.head_mut(self.n).copy_from_slice(u);
        self.differentiate_correction();
        Ok(())
    }

    /// Overwrites the learned correction at sample `i` of the running cycle (a current-cycle
    /// update computed by the caller, e.g. the feedback form of [`crate::NormOptimal`]); it is
    /// what [`correction`](Self::correction) returns from now on and what the next
    /// [`end_cycle`](Self::end_cycle) learns from. u̇ and ü are not recomputed. A non-finite
    /// value or an index past the cycle changes nothing and is refused.
    #[inline]
    pub fn set_correction(&mut self, i: usize, u: f64) -> Result<(), IlcError> {
        if i >= self.n {
            return Err(IlcError::SampleIndex {
                index: i,
                samples: self.n,
            });
        }
        if !u.is_finite() {
            return Err(IlcError::NonFinite { index: i });
        }
        self.correction.set(i, u);
        Ok(())
    }

    /// The learned correction for the running cycle.
    pub fn corrections(&self) -> &[f64] {
        self.correction.head(self.n)
    }

    /// u̇ of the learned correction, per s.
    pub fn correction_rates(&self) -> &[f64] {
        self.correction_rate.head(self.n)
    }

    /// ü of the learned correction, per s².
    pub fn correction_accels(&self) -> &[f64] {
        self.correction_accel.head(self.n)
    }

    /// The correction of the best iteration so far (rollback target).
    pub fn best_correction(&self) -> &[f64] {
        self.best.head(self.n)
    }

    /// Errors recorded in the running (or just ended) cycle.
    pub fn errors(&self) -> &[f64] {
        self.error.head(self.n)
    }

    /// `u ← Q(u + L e)` (using `scratch` for L e unless the law is pure P-type).
    fn learn(&mut self) -> Result<(), IlcError> {
        let n = self.n;
        self.config.law.add_increment(
            self.config.ts_s,
            self.config.edge,
            self.error.head(n),
            self.error_rate.head(n),
            self.scratch.head_mut(n),
            self.correction.head_mut(n),
        )?;
        self.filter.apply(
            self.correction.head_mut(n),
            self.scratch.head_mut(n),
            self.config.edge,
        )
    }

    /// Central differences of the stored correction (zero phase, consistent with `edge`):
    /// u̇[i] = (u[i+1] − u[i−1])/(2Ts), ü[i] = (u[i+1] − 2u[i] + u[i−1])/Ts².
    fn differentiate_correction(&mut self) {
        let n = self.n;
        let ts = self.config.ts_s;
        let u = self.correction.head(n);
        let (Some(&first), Some(&last)) = (u.first(), u.last()) else {
            return;
        };
        // Neighbours of the two end samples under the edge extension.
        let (before_first, after_last) = self.config.edge.outside(first, last);
        // Multiplications by the reciprocals (same result up to round-off, no divisions).
        let (inv_2ts, inv_ts2) = (1.0 / (2.0 * ts), 1.0 / (ts * ts));
        let rates = self.correction_rate.head_mut(n);
        let accels = self.correction_accel.head_mut(n);
        let diff =
            |lo: f64, mid: f64, hi: f64| ((hi - lo) * inv_2ts, (hi - 2.0 * mid + lo) * inv_ts2);
        // The end samples' other neighbours: the second and the penultimate sample, or, for a
        // one-sample cycle, the edge extension on both sides.
        let (second, penultimate) = match u.get(1).zip(n.checked_sub(2).and_then(|k| u.get(k))) {
            Some((&second, &penultimate)) => (second, penultimate),
            None => (after_last, before_first),
        };
        // Interior: every window of three samples.
        let inner = rates.iter_mut().zip(accels.iter_mut()).skip(1);
        for ((r, a), w) in inner.zip(u.windows(3)) {
            if let [lo, mid, hi] = *w {
                (*r, *a) = diff(lo, mid, hi);
            }
        }
        if let (Some(r), Some(a)) = (rates.last_mut(), accels.last_mut()) {
            (*r, *a) = diff(penultimate, last, after_last);
        }
        if let (Some(r), Some(a)) = (rates.first_mut(), accels.first_mut()) {
            (*r, *a) = diff(before_first, first, second);
        }
    }
}
