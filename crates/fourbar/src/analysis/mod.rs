//! `fourbar analyze`: predicts, before running, whether a learning law converges on the
//! simulated robot, how fast, at which frequencies it grows and where it settles.
//!
//! The closed loop (plant, computed torque on the controller's perturbed model, the PID
//! integral, zero-order hold or continuous timing, the optional one-sample delay and
//! current-cycle term) is linearised along the nominal first cycle ([`linear`]): a linear
//! time-varying system whose lifted matrix `P` (N × N, never formed) maps the learned
//! correction at its injection point to the recorded output. With the learner's L and Q
//! ([`lifted`]) the analysis reports (Bristow, Tharayil & Alleyne, IEEE CSM 2006; docs/ilc.md):
//!
//! - **Frequency factor** `max_f |Q(1 − L·T)|` with T the frozen-coefficient transfer function
//!   at points of the cycle (worst case over the cycle, and with the cycle-mean T), evaluated
//!   at the cycle's DFT bins; the bands where it exceeds 1 grow every iteration.
//! - **Lifted spectral radius** of `Q(I − LP)`: exact from the diagonal when the lifted map is
//!   lower triangular (causal law, Q = 1), otherwise a power-iteration estimate; for
//!   continuous operation also the radius of the iteration map including the state carried
//!   from one cycle into the next.
//! - **2-norms** (largest singular values, by power iteration on `AᵀA` with O(N) products):
//!   `‖Q(I − LP)‖₂` (monotonic decrease of the correction error) and, for Q = 1, the
//!   error-domain `‖I − PL‖₂` (monotonic decrease of the error itself).
//!
//! `P` is the map within one cycle from rest for `operation = "reset"` (then the lifted
//! model is the iteration exactly, up to linearisation). For back-to-back cycles it is the
//! periodic map in which a cycle starts from the state the same correction leaves at its end:
//! a quasi-static picture, since the real iteration starts cycle k+1 from the end of cycle k
//! (correction a_k, not a_{k+1}). Where the correction changes much from one iteration to the
//! next near the cycle's ends the norms are then indicative only; the linear prediction,
//! which carries the state over exactly, is the check (the tests compare it with the runner).
//! - **Iterations to divergence**: (a) from the lifted prediction — the linear model run for
//!   the configured iterations with the real learner — the first iteration whose RMS error
//!   exceeds the first iteration's; (b) from the frequency factor — the first k at which the
//!   growing bins of the first iteration's error, each multiplied by `|Q(1 − L T̄)|^{k−1}`,
//!   reach the first iteration's RMS (Parseval).
//! - **Converged error**: docs/ilc.md's `E∞ = (1 − Q)/(1 − Q(1 − LT̄)) · E₁` per DFT bin, and the
//!   floor of the lifted prediction.
//!
//! ```no_run
//! use fourbar::analysis::{AnalysisOptions, analyze};
//! use fourbar::config::Config;
//!
//! let report = analyze(&Config::default(), &AnalysisOptions::default()).unwrap();
//! println!("{}", report.text());
//! ```

pub mod lifted;
pub mod linear;
mod text;

use ilc::{Complex, Derivative, Injection, LearningState};
use realfft::RealFftPlanner;
use serde::Serialize;

use crate::config::{Config, LawKind, Operation};
use crate::controller::Learner;
use crate::error::Error;
use lifted::{
    LawOperator, LearningMap, LiftedPlant, largest_singular_value, spectral_radius_estimate,
};
use linear::{DIM, LinearCycle};

/// An iterative estimate whose relative change in its last steps exceeds this is reported as
/// not converged rather than as a result.
pub const CONVERGENCE_TOLERANCE: f64 = 1e-3;

/// Most iterations of the lifted prediction and of each power iteration: each is one or two
/// linear cycles, so 10⁵ take minutes; more would look like a hang.
pub const MAX_PREDICT_ITERATIONS: usize = 100_000;

fn converged(change: f64) -> bool {
    change <= CONVERGENCE_TOLERANCE
}

/// How much work the analysis does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalysisOptions {
    /// Frozen-coefficient transfer functions are evaluated at every `stride_samples`-th sample
    /// of the cycle.
    pub stride_samples: usize,
    /// Power iterations for the 2-norms.
    pub norm_iterations: usize,
    /// Power iterations for spectral-radius estimates.
    pub radius_iterations: usize,
    /// Iterations of the lifted prediction (`None`: the configuration's `simulation.iterations`).
    pub predict_iterations: Option<usize>,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            stride_samples: 10,
            norm_iterations: 100,
            radius_iterations: 400,
            predict_iterations: None,
        }
    }
}

/// A band of frequencies where the learning map grows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Band {
    /// Lowest frequency of the band, Hz.
    pub from_hz: f64,
    /// Highest frequency of the band, Hz.
    pub to_hz: f64,
    /// Largest |Q(1 − L·T)| in the band.
    pub max_gain: f64,
    /// Where it is largest, Hz.
    pub at_hz: f64,
}

/// The learning map at one frequency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FrequencyRow {
    /// Frequency, Hz (a DFT bin of the cycle).
    pub freq_hz: f64,
    /// |Q(1 − L·T̄)| with the cycle-mean frozen T̄.
    pub gain_mean: f64,
    /// Worst |Q(1 − L·T_i)| over the cycle's points.
    pub gain_worst: f64,
    /// Time in the cycle of the worst point, s.
    pub worst_t_s: f64,
    /// Fraction of the cycle's points where |Q(1 − L·T_i)| > 1.
    pub growing_fraction: f64,
    /// |T̄|.
    pub t_mean_abs: f64,
    /// arg T̄, rad.
    pub t_mean_arg_rad: f64,
    /// |E₁| of the first iteration's error at this bin, rad (DFT amplitude / N, one-sided).
    pub first_error_amplitude_rad: f64,
}

/// Frequency-domain results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrequencyReport {
    /// max over bins and points of |Q(1 − L·T_i)|.
    pub max_gain_worst: f64,
    /// Where: frequency, Hz.
    pub max_gain_worst_hz: f64,
    /// Where: time in the cycle, s.
    pub max_gain_worst_t_s: f64,
    /// max over bins of |Q(1 − L·T̄)|.
    pub max_gain_mean: f64,
    /// Where, Hz.
    pub max_gain_mean_hz: f64,
    /// Bands where |Q(1 − L·T̄)| > 1.
    pub growing_bands_mean: Vec<Band>,
    /// Bands where the worst-case gain > 1.
    pub growing_bands_worst: Vec<Band>,
    /// Iterations to divergence from the growing bins of T̄ (definition (b) of the module doc).
    pub iterations_to_divergence_mean: Option<u64>,
    /// The same with the worst-case gains (a faster, pessimistic bound).
    pub iterations_to_divergence_worst: Option<u64>,
    /// docs/ilc.md's E∞ with T̄ and E₁ the error without learning in steady operation (for
    /// back-to-back cycles the second cycle's), RMS, rad (`None` where some bin has
    /// |Q(1 − L T̄)| ≥ 1).
    pub converged_rms_rad: Option<f64>,
    /// Per-bin rows (JSON only).
    pub rows: Vec<FrequencyRow>,
}

/// Lifted-system results.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiftedReport {
    /// Spectral radius of Q(I − LP) (P within one cycle from rest for reset operation, the
    /// periodic P for back-to-back cycles).
    pub spectral_radius: f64,
    /// Whether it is exact (lower-triangular map: from its diagonal) or a power-iteration
    /// estimate.
    pub spectral_radius_exact: bool,
    /// Convergence of the estimate (relative change, see
    /// [`lifted::spectral_radius_estimate`]; 0 when exact).
    pub spectral_radius_convergence: f64,
    /// Spectral radius of the iteration map with the state carried from cycle to cycle
    /// (continuous operation only; power-iteration estimate).
    pub spectral_radius_carry_over: Option<f64>,
    /// Convergence of that estimate.
    pub spectral_radius_carry_over_convergence: Option<f64>,
    /// ‖Q(I − LP)‖₂.
    pub norm2: f64,
    /// Relative change of the norm estimate in its last power iteration.
    pub norm2_convergence: f64,
    /// ‖I − PL‖₂ (Q = 1 and a law on the position error only).
    pub error_norm2: Option<f64>,
}

/// One iteration of the lifted prediction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PredictedIteration {
    /// 1-based iteration.
    pub iteration: usize,
    /// RMS of the recorded error, rad.
    pub rms_rad: f64,
    /// Max |recorded error|, rad.
    pub max_abs_rad: f64,
}

/// The lifted prediction: the linear model run with the learner.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Prediction {
    /// Per-iteration metrics.
    pub iterations: Vec<PredictedIteration>,
    /// First iteration whose RMS exceeds iteration 1's (definition (a)).
    pub divergence_rms_iteration: Option<usize>,
    /// First iteration whose max |e| exceeds iteration 1's.
    pub divergence_max_iteration: Option<usize>,
    /// Lowest RMS and its iteration.
    pub min_rms_rad: f64,
    /// Iteration of the lowest RMS.
    pub min_rms_iteration: usize,
    /// RMS of the last iteration, rad.
    pub final_rms_rad: f64,
}

/// Everything `fourbar analyze` reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Analysis {
    /// One line describing the configuration.
    pub description: String,
    /// Samples per cycle.
    pub samples: usize,
    /// Control period, s.
    pub period_s: f64,
    /// Whether the law learns at all.
    pub learning: bool,
    /// RMS of the nominal first-cycle error (computed torque alone), rad.
    pub first_rms_rad: f64,
    /// Its max |e|, rad.
    pub first_max_abs_rad: f64,
    /// Saturated samples of the nominal cycle (zero loop gain in the model).
    pub saturated_samples: usize,
    /// Frequency-domain results.
    pub frequency: FrequencyReport,
    /// Lifted-system results.
    pub lifted: LiftedReport,
    /// Lifted prediction.
    pub prediction: Prediction,
    /// One-line verdict.
    pub verdict: String,
}

/// (RMS, max |e|) of a cycle, as the learner's metrics compute them.
fn rms_max(e: &[f64]) -> (f64, f64) {
    let (rms, max, _) = ilc::rms_and_peak(e);
    (rms, max)
}

/// One-sided DFT of a real cycle at bins 0..=n/2 (`realfft`, O(N log N)).
fn dft(x: &[f64]) -> Vec<Complex> {
    if x.is_empty() {
        return vec![Complex::ZERO];
    }
    let r2c = RealFftPlanner::<f64>::new().plan_fft_forward(x.len());
    let mut input = x.to_vec();
    let mut spectrum = r2c.make_output_vec();
    // Both buffers have the plan's lengths, the only thing `process` refuses; NaN (not a
    // silent zero) if that ever broke.
    if r2c.process(&mut input, &mut spectrum).is_err() {
        spectrum.fill(Complex::new(f64::NAN, f64::NAN));
    }
    spectrum
}

/// Weight of bin k in Parseval's sum over the one-sided spectrum.
fn bin_weight(k: usize, n: usize) -> f64 {
    if k == 0 || (n % 2 == 0 && k == n / 2) {
        1.0
    } else {
        2.0
    }
}

fn bands(rows: &[FrequencyRow], gain: impl Fn(&FrequencyRow) -> f64) -> Vec<Band> {
    let mut out: Vec<Band> = Vec::new();
    let mut open: Option<Band> = None;
    for r in rows {
        let g = gain(r);
        if g > 1.0 {
            let b = open.get_or_insert(Band {
                from_hz: r.freq_hz,
                to_hz: r.freq_hz,
                max_gain: g,
                at_hz: r.freq_hz,
            });
            b.to_hz = r.freq_hz;
            if g > b.max_gain {
                b.max_gain = g;
                b.at_hz = r.freq_hz;
            }
        } else if let Some(b) = open.take() {
            out.push(b);
        }
    }
    out.extend(open);
    out
}

/// Definition (b): the first k ≥ 2 with √(Σ_{g>1} w|E₁|² g^{2(k−1)})/N ≥ RMS₁.
fn iterations_to_divergence(
    spectrum: &[Complex],
    gains: &[f64],
    n: usize,
    rms1: f64,
) -> Option<u64> {
    let nf = n as f64;
    let grow: Vec<(f64, f64)> = spectrum
        .iter()
        .zip(gains)
        .enumerate()
        .filter(|(_, (_, g))| **g > 1.0)
        .map(|(k, (e, g))| (bin_weight(k, n) * e.norm() * e.norm() / (nf * nf), g.ln()))
        .filter(|(p, _)| *p > 0.0)
        .collect();
    if grow.is_empty() || rms1.is_nan() || rms1 <= 0.0 {
        return None;
    }
    // log of Σ p·g^{2(k−1)}, evaluated stably.
    let log_power = |k: u64| -> f64 {
        let m = 2.0 * (k - 1) as f64;
        let terms: Vec<f64> = grow.iter().map(|(p, lg)| p.ln() + m * lg).collect();
        let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln()
    };
    let target = 2.0 * rms1.ln();
    let limit: u64 = 1 << 40;
    let mut hi = 2;
    while log_power(hi) < target {
        hi *= 2;
        if hi > limit {
            return None;
        }
    }
    let mut lo = hi / 2;
    if log_power(lo.max(2)) >= target {
        return Some(lo.max(2));
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if log_power(mid) >= target {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// Runs the analysis of `cfg`.
///
/// # Errors
/// [`Error::Config`] for a configuration the runner would refuse; [`Error::Simulation`] when
/// the nominal cycle cannot be simulated.
pub fn analyze(cfg: &Config, options: &AnalysisOptions) -> Result<Analysis, Error> {
    analyze_cancellable(cfg, options, None)
}

/// [`analyze`], stopping with [`Error::Cancelled`] when `cancel` is set (checked in the
/// lifted prediction, the part whose length the user sets).
///
/// # Errors
/// As [`analyze`]; [`Error::Config`] also for options that make an estimate meaningless.
pub fn analyze_cancellable(
    cfg: &Config,
    options: &AnalysisOptions,
    cancel: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Analysis, Error> {
    for (flag, v, min) in [
        ("stride", options.stride_samples, 1),
        ("norm-iterations", options.norm_iterations, 2),
        ("radius-iterations", options.radius_iterations, 8),
    ] {
        if v < min {
            return Err(Error::flag(
                flag,
                format!("must be >= {min}, got {v} (fewer give no estimate)"),
            ));
        }
    }
    for (flag, v) in [
        ("norm-iterations", options.norm_iterations),
        ("radius-iterations", options.radius_iterations),
    ] {
        if v > MAX_PREDICT_ITERATIONS {
            return Err(Error::flag(
                flag,
                format!(
                    "each power iteration runs the linear cycle: at most \
                     {MAX_PREDICT_ITERATIONS}, got {v}"
                ),
            ));
        }
    }
    let k_max = options
        .predict_iterations
        .unwrap_or(cfg.simulation.iterations as usize);
    if k_max > MAX_PREDICT_ITERATIONS {
        return Err(Error::flag(
            "iterations",
            format!(
                "the linear prediction runs one cycle per iteration: at most \
                 {MAX_PREDICT_ITERATIONS}, got {k_max}"
            ),
        ));
    }
    let stop = || cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed));
    let lin = LinearCycle::new(cfg)?;
    let n = lin.samples;
    if options.stride_samples >= n {
        return Err(Error::flag(
            "stride",
            format!(
                "must be below the cycle's {n} samples, got {} (a larger stride evaluates the \
                 cycle at t = 0 only)",
                options.stride_samples
            ),
        ));
    }
    let ts = lin.ts_s;
    let ilc_cfg = cfg.ilc.to_ilc(ts);
    let law_op = LawOperator::new(&ilc_cfg, n)?;
    let law = ilc_cfg.law;
    let learning = cfg.ilc.law != LawKind::None;
    let e1 = &lin.nominal.error_rad;
    let (rms1, max1) = rms_max(e1);

    // --- Frequency domain: frozen-coefficient T_i at points of the cycle, DFT bins.
    let stride = options.stride_samples.max(1);
    let points: Vec<usize> = (0..n).step_by(stride).collect();
    let bin_hz = 1.0 / (n as f64 * ts);
    let spectrum = dft(e1);
    let filter = law_op.filter();
    let mut rows = Vec::with_capacity(n / 2 + 1);
    let (mut worst, mut worst_hz, mut worst_t) = (0.0_f64, 0.0, 0.0);
    let gain_of = |f: f64, t: Complex| ilc::analysis::analyse(&law, filter, ts, f, t).learning_gain;
    for (k, e1k) in spectrum.iter().enumerate() {
        if stop() {
            return Err(Error::Cancelled { completed: 0 });
        }
        let f = k as f64 * bin_hz;
        let (mut sum, mut g_worst, mut at, mut growing) = (Complex::ZERO, 0.0_f64, 0usize, 0usize);
        for &i in &points {
            let t = lin.frozen_response(i, f);
            sum += t;
            let g = gain_of(f, t);
            if g > g_worst {
                g_worst = g;
                at = i;
            }
            growing += usize::from(g > 1.0);
        }
        let t_mean = sum * (1.0 / points.len() as f64);
        let g_mean = gain_of(f, t_mean);
        let row = FrequencyRow {
            freq_hz: f,
            gain_mean: g_mean,
            gain_worst: g_worst,
            worst_t_s: at as f64 * ts,
            growing_fraction: growing as f64 / points.len() as f64,
            t_mean_abs: t_mean.norm(),
            t_mean_arg_rad: t_mean.arg(),
            first_error_amplitude_rad: bin_weight(k, n) * e1k.norm() / n as f64,
        };
        if g_worst > worst {
            worst = g_worst;
            worst_hz = f;
            worst_t = row.worst_t_s;
        }
        rows.push(row);
    }
    let (mean_max, mean_max_hz) = rows
        .iter()
        .map(|r| (r.gain_mean, r.freq_hz))
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    let gains_mean: Vec<f64> = rows.iter().map(|r| r.gain_mean).collect();
    let gains_worst: Vec<f64> = rows.iter().map(|r| r.gain_worst).collect();
    // E∞ needs the error without learning in the steady state the learner converges in:
    // for back-to-back cycles, the second cycle's (started from the first's end state).
    let steady_error: Vec<f64> = if cfg.simulation.operation == Operation::Continuous {
        let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
        lin.simulate(&vec![0.0; n], lin.end_offset, &mut yp, &mut yv);
        e1.iter().zip(&yp).map(|(e, y)| e - y).collect()
    } else {
        e1.clone()
    };
    let steady_spectrum = dft(&steady_error);
    let converged_rms_rad = (learning && mean_max < 1.0).then(|| {
        let nf = n as f64;
        let mut ss = 0.0;
        for (k, e1k) in steady_spectrum.iter().enumerate() {
            let f = rows[k].freq_hz;
            let t_mean = Complex::from_polar(rows[k].t_mean_abs, rows[k].t_mean_arg_rad);
            let p = ilc::analysis::analyse(&law, filter, ts, f, t_mean);
            let e = p.converged_error_ratio * *e1k;
            ss += bin_weight(k, n) * e.norm() * e.norm();
        }
        (ss / (nf * nf)).sqrt()
    });
    let frequency = FrequencyReport {
        max_gain_worst: worst,
        max_gain_worst_hz: worst_hz,
        max_gain_worst_t_s: worst_t,
        max_gain_mean: mean_max,
        max_gain_mean_hz: mean_max_hz,
        growing_bands_mean: if learning {
            bands(&rows, |r| r.gain_mean)
        } else {
            Vec::new()
        },
        growing_bands_worst: if learning {
            bands(&rows, |r| r.gain_worst)
        } else {
            Vec::new()
        },
        iterations_to_divergence_mean: if learning {
            iterations_to_divergence(&spectrum, &gains_mean, n, rms1)
        } else {
            None
        },
        iterations_to_divergence_worst: if learning {
            iterations_to_divergence(&spectrum, &gains_worst, n, rms1)
        } else {
            None
        },
        converged_rms_rad,
        rows,
    };

    // --- Lifted system.
    let map = LearningMap {
        plant: LiftedPlant {
            model: &lin,
            periodic: cfg.simulation.operation == Operation::Continuous,
        },
        law: &law_op,
    };
    let lifted = lifted_report(cfg, &lin, &law_op, &map, options, &stop);
    if stop() {
        return Err(Error::Cancelled { completed: 0 });
    }

    // --- Lifted prediction with the real learner.
    let mut prediction = predict(cfg, &lin, options, cancel)?;
    if !learning {
        // Without learning the error repeats; round-off differences are no divergence.
        prediction.divergence_rms_iteration = None;
        prediction.divergence_max_iteration = None;
    }

    let verdict = verdict(learning, &frequency, &lifted, &prediction);
    Ok(Analysis {
        description: crate::config::describe(cfg),
        samples: n,
        period_s: ts,
        learning,
        first_rms_rad: rms1,
        first_max_abs_rad: max1,
        saturated_samples: lin.nominal.saturated_samples,
        frequency,
        lifted,
        prediction,
        verdict,
    })
}

fn lifted_report(
    cfg: &Config,
    lin: &LinearCycle,
    law_op: &LawOperator,
    map: &LearningMap<'_>,
    options: &AnalysisOptions,
    stop: &dyn Fn() -> bool,
) -> LiftedReport {
    let n = lin.samples;
    // On Ctrl-C a map returns zero: every power iteration then ends at once (the caller
    // discards the estimates and reports the cancellation).
    let guarded = |f: &dyn Fn(&[f64], &mut [f64]), a: &[f64], o: &mut [f64]| {
        if stop() {
            o.fill(0.0);
        } else {
            f(a, o);
        }
    };
    let law = law_op.law();
    // Lower triangular iff the law looks no further ahead than the plant's relative degree:
    // the farthest error row i uses is i + m (+1 for the central difference); a correction at
    // sample j first shows in the recorded output at j + 1 (+1 with the delay, −1 for
    // serial-full injection, whose central differences put a_{j} into the input of j − 1).
    let ahead = i64::from(law.lead_samples)
        + i64::from(law.kd != 0.0 && law.derivative == Derivative::CentralDifference);
    let relative_degree =
        1 + i64::from(lin.delay) - i64::from(lin.injection == Injection::SerialFull);
    let triangular = law_op.unfiltered()
        && !map.plant.periodic
        && ahead <= relative_degree
        // Serial-full wraps a_{n−1} into sample 0 under periodic edges: not triangular then.
        && !(lin.injection == Injection::SerialFull && lin.edge == ilc::Edge::Periodic);
    let (spectral_radius, exact, radius_change) = if triangular {
        (
            diagonal_radius(lin, law_op, ahead, relative_degree),
            true,
            0.0,
        )
    } else {
        let (r, change) = spectral_radius_estimate(n, options.radius_iterations, |a, o| {
            guarded(&|a, o| map.apply(a, o), a, o);
        });
        (r, false, change)
    };
    let carry = (cfg.simulation.operation == Operation::Continuous).then(|| {
        let dim = n + DIM;
        spectral_radius_estimate(dim, options.radius_iterations, |v, o| {
            if stop() {
                o.fill(0.0);
                return;
            }
            let (a, x0) = v.split_at(n);
            let mut x = [0.0; DIM];
            x.copy_from_slice(x0);
            let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
            let end = lin.simulate(a, x, &mut yp, &mut yv);
            yp.iter_mut().for_each(|y| *y = -*y);
            yv.iter_mut().for_each(|y| *y = -*y);
            let (oa, ox) = o.split_at_mut(n);
            law_op.apply(&yp, &yv, oa);
            oa.iter_mut().zip(a).for_each(|(o, ai)| *o += ai);
            law_op.filter_in_place(oa);
            ox.copy_from_slice(&end);
        })
    });
    let (norm2, norm2_convergence) = largest_singular_value(
        n,
        options.norm_iterations,
        |a, o| guarded(&|a, o| map.apply(a, o), a, o),
        |g, o| guarded(&|g, o| map.transpose(g, o), g, o),
    );
    let error_norm2 = (law_op.unfiltered() && law.derivative != Derivative::MeasuredVelocityError
        || law.kd == 0.0 && law_op.unfiltered())
    .then(|| {
        largest_singular_value(
            n,
            options.norm_iterations,
            |e, o| guarded(&|e, o| map.error_map(e, o, false), e, o),
            |e, o| guarded(&|e, o| map.error_map(e, o, true), e, o),
        )
        .0
    });
    LiftedReport {
        spectral_radius,
        spectral_radius_exact: exact,
        spectral_radius_convergence: radius_change,
        spectral_radius_carry_over: carry.map(|c| c.0),
        spectral_radius_carry_over_convergence: carry.map(|c| c.1),
        norm2,
        norm2_convergence,
        error_norm2,
    }
}

/// max |1 − (LP)_ii| for a lower-triangular LP. The diagonal is 0 unless the law's farthest
/// look-ahead equals the relative degree; then it is the law's coefficient on that error sample
/// times the plant's first Markov parameter. Rows whose look-ahead runs past the cycle's end
/// (wrapped or clamped by the edge rule) see no effect of their own correction: diagonal 0.
fn diagonal_radius(lin: &LinearCycle, law_op: &LawOperator, ahead: i64, rd: i64) -> f64 {
    let n = lin.samples;
    let law = law_op.law();
    let ts = lin.ts_s;
    let mut worst: f64 = 0.0;
    let mut any_zero = false;
    for i in 0..n {
        let Ok(j) = usize::try_from(i as i64 + ahead) else {
            any_zero = true;
            continue;
        };
        if ahead != rd || j >= n {
            any_zero = true;
            continue;
        }
        let (p_pos, p_vel) = lin.first_markov(i);
        let c = if law.kd != 0.0 && law.derivative == Derivative::CentralDifference {
            law.kd / (2.0 * ts)
        } else {
            law.kp
                + match law.derivative {
                    Derivative::BackwardDifference => law.kd / ts,
                    Derivative::PerSampleDifference => law.kd,
                    Derivative::MeasuredVelocityError | Derivative::CentralDifference => 0.0,
                }
                + if j >= 1 { 0.5 * ts * law.ki } else { 0.0 }
        };
        let mut d = c * p_pos;
        if law.derivative == Derivative::MeasuredVelocityError {
            d += law.kd * p_vel;
        }
        worst = worst.max((1.0 - d).abs());
        if d == 0.0 {
            any_zero = true;
        }
    }
    if any_zero { worst.max(1.0) } else { worst }
}

/// The norm-optimal law run on the linear model of the real loop: the learner, its weights,
/// its limit and the linearised loop it learns with are the controller's (built from the
/// configuration as the runner builds it), the errors come from [`LinearCycle`] (the plant's
/// loop), so model error shows in the prediction as in the simulation.
fn predict_norm_optimal(
    cfg: &Config,
    lin: &LinearCycle,
    k_max: usize,
    cancel: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Vec<PredictedIteration>, Error> {
    use fourbar_core::controller::NORM_OPTIMAL_STATES;
    type Nol = ilc::NormOptimal<{ crate::controller::MAX_CYCLE_SAMPLES }, NORM_OPTIMAL_STATES>;
    let n = lin.samples;
    let ctrl = crate::controller::build(crate::runner::controller_model(cfg)?, cfg)?;
    let Some(model) = ctrl.norm_optimal() else {
        return Err(Error::field(
            "ilc.law",
            "the controller has no norm-optimal law",
        ));
    };
    let ilc_error = |e: ilc::IlcError| Error::field("ilc", e.to_string());
    let mut slot = Box::<Nol>::new_uninit();
    Nol::init_in_place(&mut slot);
    // SAFETY: init_in_place initialised every field.
    let mut learner = unsafe { slot.assume_init() };
    learner
        .configure(*model.learner.config(), n)
        .map_err(ilc_error)?;
    let limit = model
        .learner
        .config()
        .correction_limit
        .unwrap_or(f64::INFINITY);
    let feedback = cfg.ilc.norm_optimal_feedback
        && cfg.controller.measurement_delay_samples == 0
        && cfg.ilc.injection != Injection::SerialFull;
    let shifted = cfg.ilc.injection == Injection::SerialFull;
    let e1 = &lin.nominal.error_rad;
    let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
    let mut e = vec![0.0; n];
    let mut a = vec![0.0; n];
    let mut prev = vec![[0.0; 3]; n];
    let mut x0 = [0.0; DIM];
    let mut primed = false;
    let mut out = Vec::with_capacity(k_max);
    for k in 1..=k_max {
        if cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
            return Err(Error::Cancelled { completed: k - 1 });
        }
        let end = lin.simulate_with(&mut a, x0, &mut yp, &mut yv, |i, x, a| {
            if !feedback {
                return;
            }
            let now = [
                x[linear::S_THETA],
                x[linear::S_THETA_D],
                x[linear::S_INTEGRAL],
            ];
            if primed {
                let z = [
                    now[0] - prev[i][0],
                    now[1] - prev[i][1],
                    now[2] - prev[i][2],
                    0.0,
                    0.0,
                ];
                if let Some(d) = learner.feedback_change(i, &z) {
                    a[i] = (a[i] + d).clamp(-limit, limit);
                }
            }
            prev[i] = now;
        });
        if cfg.simulation.operation == Operation::Continuous {
            for (x, (d, o)) in x0.iter_mut().zip(end.iter().zip(&lin.end_offset)) {
                *x = d + o;
            }
        } else {
            x0 = [0.0; DIM];
        }
        for i in 0..n {
            e[i] = e1[i] - yp[i];
        }
        let (rms, max) = rms_max(&e);
        out.push(PredictedIteration {
            iteration: k,
            rms_rad: rms,
            max_abs_rad: max,
        });
        if !rms.is_finite() {
            break;
        }
        if feedback {
            learner.compute_gains(&model, &e, &a).map_err(ilc_error)?;
            primed = true;
        } else {
            if shifted {
                a.rotate_left(1);
            }
            let r = learner.update(&model, &e, &mut a, None);
            if shifted {
                a.rotate_right(1);
            }
            r.map_err(ilc_error)?;
        }
    }
    Ok(out)
}

fn predict(
    cfg: &Config,
    lin: &LinearCycle,
    options: &AnalysisOptions,
    cancel: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Prediction, Error> {
    if cfg.ilc.law == LawKind::NormOptimal {
        let k_max = options
            .predict_iterations
            .unwrap_or(cfg.simulation.iterations as usize)
            .max(1);
        let out = predict_norm_optimal(cfg, lin, k_max, cancel)?;
        return Ok(summarise(out));
    }
    let n = lin.samples;
    let mut ilc_cfg = cfg.ilc.to_ilc(lin.ts_s);
    ilc_cfg.watchdog.enabled = false;
    let mut learner = Box::new(Learner::empty());
    learner
        .configure(ilc_cfg, n)
        .map_err(|e| Error::field("ilc", e.to_string()))?;
    let k_max = options
        .predict_iterations
        .unwrap_or(cfg.simulation.iterations as usize)
        .max(1);
    let e1 = &lin.nominal.error_rad;
    let e1d = &lin.nominal.error_rate_rad_s;
    let (mut yp, mut yv) = (vec![0.0; n], vec![0.0; n]);
    let mut e = vec![0.0; n];
    let mut x0 = [0.0; DIM];
    let mut out = Vec::with_capacity(k_max);
    let mut a = vec![0.0; n];
    for k in 1..=k_max {
        if cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
            return Err(Error::Cancelled { completed: k - 1 });
        }
        let end = lin.simulate(&a, x0, &mut yp, &mut yv);
        if cfg.simulation.operation == Operation::Continuous {
            // The next cycle starts where this one ended: the correction's deviation plus the
            // nominal cycle's own end-to-start mismatch.
            for (x, (d, o)) in x0.iter_mut().zip(end.iter().zip(&lin.end_offset)) {
                *x = d + o;
            }
        }
        let last_error = e1[n - 1] - yp[n - 1];
        for i in 0..n {
            e[i] = e1[i] - yp[i];
            // Non-finite values are refused by the learner and counted; the metrics show them.
            let _ = learner.record(i, e[i], e1d[i] - yv[i]);
        }
        let (rms, max) = rms_max(&e);
        out.push(PredictedIteration {
            iteration: k,
            rms_rad: rms,
            max_abs_rad: max,
        });
        if !rms.is_finite() {
            break;
        }
        let report = learner
            .end_cycle()
            .map_err(|err| Error::field("ilc", err.to_string()))?;
        if cfg.simulation.operation == Operation::Reset {
            // A reset restarts the plant and the integral but not the learner: its
            // current-cycle term starts the next cycle from this cycle's last error.
            x0 = [0.0; DIM];
            x0[linear::S_PREV_OUTPUT] = -last_error;
        }
        if report.state != LearningState::Learning {
            break;
        }
        a.copy_from_slice(learner.corrections());
    }
    Ok(summarise(out))
}

/// Divergence, minimum and final value of a predicted run.
fn summarise(out: Vec<PredictedIteration>) -> Prediction {
    let first = out.first().copied().unwrap_or(PredictedIteration {
        iteration: 1,
        rms_rad: 0.0,
        max_abs_rad: 0.0,
    });
    let (min_rms_iteration, min_rms_rad) = out
        .iter()
        .map(|p| (p.iteration, p.rms_rad))
        .fold((1, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    Prediction {
        divergence_rms_iteration: out
            .iter()
            .skip(1)
            .find(|p| p.rms_rad > first.rms_rad || p.rms_rad.is_nan())
            .map(|p| p.iteration),
        divergence_max_iteration: out
            .iter()
            .skip(1)
            .find(|p| p.max_abs_rad > first.max_abs_rad || p.max_abs_rad.is_nan())
            .map(|p| p.iteration),
        min_rms_rad,
        min_rms_iteration,
        final_rms_rad: out.last().map_or(0.0, |p| p.rms_rad),
        iterations: out,
    }
}

fn verdict(learning: bool, f: &FrequencyReport, l: &LiftedReport, p: &Prediction) -> String {
    if !learning {
        return "no learning: the first iteration's error repeats every cycle".to_owned();
    }
    let mono = if !converged(l.norm2_convergence) {
        format!(
            "monotonicity unknown (the ‖Q(I−LP)‖₂ estimate {:.4} has not converged: last \
             change {:.1e}; raise --norm-iterations)",
            l.norm2, l.norm2_convergence
        )
    } else if l.norm2 < 1.0 {
        format!(
            "monotonic in the correction (‖Q(I−LP)‖₂ = {:.4} < 1)",
            l.norm2
        )
    } else {
        format!("not monotonic (‖Q(I−LP)‖₂ = {:.4} ≥ 1)", l.norm2)
    };
    if f.max_gain_mean < 1.0 && p.divergence_rms_iteration.is_none() {
        format!(
            "converges: max |Q(1−LT̄)| = {:.4} < 1, {mono}; predicted floor {:.3e} rad RMS",
            f.max_gain_mean, p.final_rms_rad
        )
    } else if let Some(k) = p.divergence_rms_iteration {
        format!(
            "diverges: |Q(1−LT̄)| up to {:.4} at {:.1} Hz; the RMS error passes iteration 1's at \
             iteration {k} (linear prediction), {mono}",
            f.max_gain_mean, f.max_gain_mean_hz
        )
    } else {
        let k = f
            .iterations_to_divergence_mean
            .map_or_else(|| "beyond 2^40".to_owned(), |k| k.to_string());
        format!(
            "diverges slowly: |Q(1−LT̄)| up to {:.4} at {:.1} Hz; no growth past iteration 1 \
             within the predicted iterations (min RMS {:.3e} rad at iteration {}); growing \
             bins reach iteration 1's RMS after about {k} iterations; {mono}",
            f.max_gain_mean, f.max_gain_mean_hz, p.min_rms_rad, p.min_rms_iteration
        )
    }
}

impl Analysis {
    /// The report as JSON.
    ///
    /// # Errors
    /// Never in practice (every field serialises); a serialiser error is returned as
    /// [`Error::Write`].
    pub fn json(&self) -> Result<String, Error> {
        serde_json::to_string_pretty(self).map_err(|e| Error::Write {
            path: "-".to_owned(),
            reason: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook O(N²) sum, with the angle reduced mod n so no twiddle drifts.
    fn dft_by_definition(x: &[f64]) -> Vec<Complex> {
        let n = x.len();
        (0..=n / 2)
            .map(|k| {
                x.iter().enumerate().fold(Complex::ZERO, |acc, (i, v)| {
                    let ang = -2.0 * core::f64::consts::PI * ((k * i) % n) as f64 / n as f64;
                    acc + Complex::cis(ang) * *v
                })
            })
            .collect()
    }

    #[test]
    fn fft_spectrum_matches_the_definition() {
        // Cycle lengths as configured (3000 = 2³·3·5³, odd, prime), a tracking-error-like
        // signal: a few harmonics, a ramp and a deterministic pseudo-random part.
        for n in [3000_usize, 1001, 257, 16, 1] {
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let t = i as f64 / n as f64;
                    let noise = ((i * 7919 + 13) % 1009) as f64 / 1009.0 - 0.5;
                    1e-3 * (2.0 * core::f64::consts::PI * 3.0 * t).sin()
                        + 4e-4 * (2.0 * core::f64::consts::PI * 41.0 * t).cos()
                        + 2e-4 * t
                        + 1e-5 * noise
                })
                .collect();
            let (fast, slow) = (dft(&x), dft_by_definition(&x));
            assert_eq!(fast.len(), n / 2 + 1, "n = {n}");
            let scale = slow.iter().map(|c| c.norm()).fold(0.0, f64::max);
            let worst = fast
                .iter()
                .zip(&slow)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            assert!(
                worst <= 1e-12 * scale,
                "n = {n}: {worst:e} against {scale:e}"
            );
        }
    }
}
