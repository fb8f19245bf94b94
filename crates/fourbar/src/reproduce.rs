//! The thesis's simulation cases (chapter 5, section 5.1): computed torque alone with the exact
//! and the perturbed model, P-type ILC with kp = 0.5 and 0.05, PD-type with kp = kd = 0.2,
//! 200 iterations each, with every choice the thesis leaves open stated — never tuned to match
//! a figure; then "beyond the thesis": the thesis's P and PD laws, the default P + Q law and
//! the norm-optimal law, each with three controller-model errors, as the simulation runs by
//! default (sampled controller), with iterations to 100× and 10⁴× and the floor reached.

use std::fmt::Write as _;

use crate::config::{Config, Derivative, Injection, LawKind, Operation, QFilter, Timing};
use crate::error::Error;
use crate::runner::{IterationMetrics, RunOptions, run};
use fourbar_core::Integrator;

/// The choices the thesis leaves unstated, applied to every case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choices {
    /// Where the correction enters (the thesis's Figure 4.2: the position reference).
    pub injection: Injection,
    /// How ė is taken for the PD case (Simulink's Derivative block: backward difference).
    pub derivative: Derivative,
    /// Controller timing (Simulink's continuous blocks: continuous).
    pub timing: Timing,
    /// Integrator (ode8 Dormand–Prince at 1 ms: rk8).
    pub integrator: Integrator,
    /// Back to back (the thesis's 600-s run) or reset.
    pub operation: Operation,
    /// Iterations per case (200 in the thesis).
    pub iterations: u32,
}

impl Default for Choices {
    fn default() -> Self {
        Self {
            injection: Injection::SerialPosition,
            derivative: Derivative::BackwardDifference,
            timing: Timing::Continuous,
            integrator: Integrator::Rk8,
            operation: Operation::Continuous,
            iterations: 200,
        }
    }
}

/// One thesis case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Case {
    /// Short name.
    pub name: &'static str,
    /// Where the thesis shows it.
    pub thesis: &'static str,
    /// Learning law.
    pub law: LawKind,
    /// kp.
    pub kp: f64,
    /// kd.
    pub kd: f64,
    /// Link-1 inertia offset of the controller model, kg·m².
    pub inertia_offset_kgm2: f64,
}

/// The five cases of section 5.1.
pub const CASES: [Case; 5] = [
    Case {
        name: "CT alone, exact model",
        thesis: "Fig 5.5",
        law: LawKind::None,
        kp: 0.0,
        kd: 0.0,
        inertia_offset_kgm2: 0.0,
    },
    Case {
        name: "CT alone, perturbed model",
        thesis: "Fig 5.6",
        law: LawKind::None,
        kp: 0.0,
        kd: 0.0,
        inertia_offset_kgm2: 0.001,
    },
    Case {
        name: "P-type kp = 0.5",
        thesis: "Fig 5.7",
        law: LawKind::P,
        kp: 0.5,
        kd: 0.0,
        inertia_offset_kgm2: 0.001,
    },
    Case {
        name: "P-type kp = 0.05",
        thesis: "Fig 5.8-5.11",
        law: LawKind::P,
        kp: 0.05,
        kd: 0.0,
        inertia_offset_kgm2: 0.001,
    },
    Case {
        name: "PD-type kp = kd = 0.2",
        thesis: "Fig 5.12-5.14",
        law: LawKind::Pd,
        kp: 0.2,
        kd: 0.2,
        inertia_offset_kgm2: 0.001,
    },
];

/// How a case ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// No learning: the error repeats.
    NoLearning,
    /// Fell and never grew past twice its best.
    Converged,
    /// Learning did not reduce the error by half.
    NoImprovement,
    /// RMS or max |e| grew past twice its best.
    Diverged {
        /// First iteration (1-based) where it did.
        iteration: usize,
        /// "RMS" or "peak error".
        measure: &'static str,
    },
    /// The simulation failed (the plant left the reachable range or went non-finite).
    Failed {
        /// The error.
        reason: String,
    },
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoLearning => write!(f, "no learning (error repeats)"),
            Self::Converged => write!(f, "converged"),
            Self::NoImprovement => write!(f, "no improvement"),
            Self::Diverged { iteration, measure } => {
                write!(
                    f,
                    "diverged: {measure} > 2x its best from iteration {iteration}"
                )
            }
            Self::Failed { reason } => write!(f, "failed: {reason}"),
        }
    }
}

/// The outcome of one case.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Per-iteration metrics (as far as the run got).
    pub metrics: Vec<IterationMetrics>,
    /// The verdict.
    pub verdict: Verdict,
}

/// Judges a metric series: the first iteration where RMS or max |e| exceeds twice its best
/// so far; otherwise converged if the last RMS is below half the first.
#[must_use]
pub fn judge(metrics: &[IterationMetrics], learning: bool) -> Verdict {
    if !learning {
        return Verdict::NoLearning;
    }
    let (mut best_rms, mut best_max) = (f64::INFINITY, f64::INFINITY);
    for m in metrics {
        if m.rms_rad > 2.0 * best_rms {
            return Verdict::Diverged {
                iteration: m.iteration,
                measure: "RMS",
            };
        }
        if m.max_abs_rad > 2.0 * best_max {
            return Verdict::Diverged {
                iteration: m.iteration,
                measure: "peak error",
            };
        }
        best_rms = best_rms.min(m.rms_rad);
        best_max = best_max.min(m.max_abs_rad);
    }
    match (metrics.first(), metrics.last()) {
        (Some(a), Some(b)) if b.rms_rad < 0.5 * a.rms_rad => Verdict::Converged,
        _ => Verdict::NoImprovement,
    }
}

/// The configuration of one case on top of `base`.
#[must_use]
pub fn case_config(base: &Config, case: &Case, choices: &Choices) -> Config {
    let mut cfg = base.clone();
    cfg.controller.model_error.link1_inertia_offset_kgm2 = case.inertia_offset_kgm2;
    cfg.controller.model_error.inertia_scale = 1.0;
    cfg.simulation.iterations = choices.iterations;
    cfg.simulation.timing = choices.timing;
    cfg.simulation.integrator = choices.integrator;
    cfg.simulation.operation = choices.operation;
    cfg.ilc.law = case.law;
    cfg.ilc.kp = case.kp;
    cfg.ilc.kd = case.kd;
    cfg.ilc.ki = 0.0;
    cfg.ilc.kc = 0.0;
    cfg.ilc.lead_samples = 0;
    cfg.ilc.derivative = choices.derivative;
    cfg.ilc.injection = choices.injection;
    // The thesis's laws are unfiltered and unguarded.
    cfg.ilc.q_filter = QFilter::None;
    cfg.ilc.watchdog.enabled = false;
    cfg
}

/// Runs one case. A simulation failure is a verdict, not an error.
///
/// # Errors
/// [`Error::Config`] when `base` cannot be used.
pub fn run_case(base: &Config, case: &Case, choices: &Choices) -> Result<CaseResult, Error> {
    let cfg = case_config(base, case, choices);
    let (metrics, verdict) = run_judged(&cfg, case.law != LawKind::None)?;
    Ok(CaseResult {
        case: *case,
        metrics,
        verdict,
    })
}

/// Runs `cfg`, keeping the metrics of a run that fails part-way, and judges them. A
/// simulation failure is a verdict, not an error.
fn run_judged(cfg: &Config, learning: bool) -> Result<(Vec<IterationMetrics>, Verdict), Error> {
    cfg.validate()?;
    struct Collect(Vec<IterationMetrics>);
    impl crate::runner::RunSink for Collect {
        fn on_iteration(&mut self, m: &IterationMetrics) {
            self.0.push(*m);
        }
    }
    let mut sink = Collect(Vec::with_capacity(cfg.simulation.iterations as usize));
    let options = RunOptions {
        drop_metrics: true,
        ..RunOptions::default()
    };
    let outcome = run(cfg, &options, &mut sink);
    let metrics = sink.0;
    let verdict = match outcome {
        Ok(_) => judge(&metrics, learning),
        Err(Error::Simulation { .. }) => {
            let reason = outcome.err().map(|e| e.to_string()).unwrap_or_default();
            Verdict::Failed { reason }
        }
        Err(e) => return Err(e),
    };
    Ok((metrics, verdict))
}

/// Runs every case (in parallel threads).
///
/// # Errors
/// As [`run_case`].
pub fn run_all(base: &Config, choices: &Choices) -> Result<Vec<CaseResult>, Error> {
    in_threads(&CASES, |case| run_case(base, case, choices))
}

/// `job` for every item, one thread each, results in order.
fn in_threads<T: Sync, R: Send>(
    items: &[T],
    job: impl Fn(&T) -> Result<R, Error> + Sync,
) -> Result<Vec<R>, Error> {
    let job = &job;
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .iter()
            .map(|item| std::thread::Builder::new().spawn_scoped(s, move || job(item)))
            .collect();
        handles
            .into_iter()
            .map(|h| match h {
                Ok(h) => h.join().unwrap_or_else(|_| {
                    Err(Error::Write {
                        path: "reproduce".to_owned(),
                        reason: "a case's thread panicked".to_owned(),
                    })
                }),
                Err(e) => Err(Error::Write {
                    path: "reproduce".to_owned(),
                    reason: format!("cannot start a thread: {e}"),
                }),
            })
            .collect()
    })
}

/// The markdown report: the stated choices and one table row per case.
#[must_use]
pub fn markdown(results: &[CaseResult], choices: &Choices) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Thesis chapter 5 cases, {} iterations each. Choices (the thesis does not state them):\n\
         - injection: {:?} (the correction is added to the position reference only; velocity and \
         acceleration references as planned)\n\
         - PD derivative: {:?} of the recorded error, divided by Ts (kd in s)\n\
         - timing: {:?} (controller re-evaluated at every integrator stage, PID integral as ODE \
         state; learned correction held per 1-ms sample)\n\
         - integrator: {:?} fixed step 1 ms; operation: {:?} (state and PID integral carry over)\n\
         - no Q filter, no watchdog; plant = Table 2.1; controller model I1 + offset as listed\n",
        choices.iterations,
        choices.injection,
        choices.derivative,
        choices.timing,
        choices.integrator,
        choices.operation
    );
    let _ = writeln!(
        s,
        "| case | thesis | first RMS [rad] | last RMS [rad] | last/first | first max [rad] | last max [rad] | last/first | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for r in results {
        let (Some(a), Some(b)) = (r.metrics.first(), r.metrics.last()) else {
            let _ = writeln!(
                s,
                "| {} | {} | - | - | - | - | - | - | {} |",
                r.case.name, r.case.thesis, r.verdict
            );
            continue;
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.3e} | {:.3e} (it. {}) | {:.2e} | {:.3e} | {:.3e} | {:.2e} | {} |",
            r.case.name,
            r.case.thesis,
            a.rms_rad,
            b.rms_rad,
            b.iteration,
            b.rms_rad / a.rms_rad,
            a.max_abs_rad,
            b.max_abs_rad,
            b.max_abs_rad / a.max_abs_rad,
            r.verdict
        );
    }
    s
}

/// A learning law of the "beyond the thesis" comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BeyondLaw {
    /// The thesis's converging P-type law, kp = 0.05, no Q filter, no watchdog.
    ThesisP,
    /// The thesis's PD-type law, kp = kd = 0.2 (backward difference / Ts), no Q, no watchdog.
    ThesisPd,
    /// The base configuration's law (by default P-type kp = 0.65, serial full injection,
    /// zero-phase Q at 20 Hz, watchdog).
    DefaultPq,
    /// Norm-optimal on the controller's model, serial position injection, current-cycle
    /// feedback form, the base configuration's weights and watchdog.
    NormOptimal,
}

impl BeyondLaw {
    /// The four laws, in table order.
    pub const ALL: [Self; 4] = [
        Self::ThesisP,
        Self::ThesisPd,
        Self::DefaultPq,
        Self::NormOptimal,
    ];

    /// Table label.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::ThesisP => "thesis P (kp 0.05)",
            Self::ThesisPd => "thesis PD (kp = kd = 0.2)",
            Self::DefaultPq => "default P + Q (kp 0.65, Q 20 Hz)",
            Self::NormOptimal => "norm-optimal",
        }
    }

    /// Sets the law's keys on `cfg` (other sections untouched).
    pub fn apply(self, cfg: &mut Config) {
        let thesis = |cfg: &mut Config, law: LawKind, kp: f64, kd: f64| {
            cfg.ilc.law = law;
            cfg.ilc.kp = kp;
            cfg.ilc.kd = kd;
            cfg.ilc.ki = 0.0;
            cfg.ilc.kc = 0.0;
            cfg.ilc.lead_samples = 0;
            cfg.ilc.derivative = Derivative::BackwardDifference;
            cfg.ilc.injection = Injection::SerialPosition;
            cfg.ilc.q_filter = QFilter::None;
            cfg.ilc.watchdog.enabled = false;
        };
        match self {
            Self::ThesisP => thesis(cfg, LawKind::P, 0.05, 0.0),
            Self::ThesisPd => thesis(cfg, LawKind::Pd, 0.2, 0.2),
            Self::DefaultPq => {}
            Self::NormOptimal => {
                cfg.ilc.law = LawKind::NormOptimal;
                cfg.ilc.kc = 0.0;
                cfg.ilc.injection = Injection::SerialPosition;
                cfg.ilc.norm_optimal_feedback = true;
            }
        }
    }
}

/// The controller-model errors of the comparison: (label, link-1 inertia offset kg·m²,
/// inertia scale).
pub const BEYOND_MODELS: [(&str, f64, f64); 3] = [
    ("I1 + 0.001 kg·m²", 0.001, 1.0),
    ("inertia −50 %", 0.0, 0.5),
    ("inertia +50 %", 0.0, 1.5),
];

/// One run of the comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct BeyondResult {
    /// The law.
    pub law: BeyondLaw,
    /// Index into [`BEYOND_MODELS`].
    pub model: usize,
    /// Per-iteration metrics (as far as the run got).
    pub metrics: Vec<IterationMetrics>,
    /// The verdict.
    pub verdict: Verdict,
}

impl BeyondResult {
    /// First iteration (1-based) whose RMS and max |e| are both at least `factor` below the
    /// first iteration's.
    #[must_use]
    pub fn iterations_to(&self, factor: f64) -> Option<usize> {
        let first = self.metrics.first()?;
        self.metrics
            .iter()
            .find(|m| {
                m.rms_rad * factor <= first.rms_rad && m.max_abs_rad * factor <= first.max_abs_rad
            })
            .map(|m| m.iteration)
    }

    /// The iteration with the lowest RMS.
    #[must_use]
    pub fn best(&self) -> Option<&IterationMetrics> {
        self.metrics
            .iter()
            .min_by(|a, b| a.rms_rad.total_cmp(&b.rms_rad))
    }
}

/// The configuration of one comparison run: `base` (the simulation as it runs by default:
/// sampled controller, RK4, cycles back to back) with the law and the model error.
#[must_use]
pub fn beyond_config(base: &Config, law: BeyondLaw, model: usize, iterations: u32) -> Config {
    let mut cfg = base.clone();
    if let Some(&(_, offset, scale)) = BEYOND_MODELS.get(model) {
        cfg.controller.model_error.link1_inertia_offset_kgm2 = offset;
        cfg.controller.model_error.inertia_scale = scale;
    }
    cfg.simulation.iterations = iterations;
    law.apply(&mut cfg);
    cfg
}

/// Runs the comparison: every law of [`BeyondLaw::ALL`] with every model error of
/// [`BEYOND_MODELS`] (in parallel threads), `iterations` each.
///
/// # Errors
/// [`Error::Config`] when `base` cannot be used.
pub fn run_beyond(base: &Config, iterations: u32) -> Result<Vec<BeyondResult>, Error> {
    let runs: Vec<(BeyondLaw, usize)> = BeyondLaw::ALL
        .iter()
        .flat_map(|&law| (0..BEYOND_MODELS.len()).map(move |model| (law, model)))
        .collect();
    in_threads(&runs, |&(law, model)| {
        let cfg = beyond_config(base, law, model, iterations);
        let (metrics, verdict) = run_judged(&cfg, true)?;
        Ok(BeyondResult {
            law,
            model,
            metrics,
            verdict,
        })
    })
}

/// The "beyond the thesis" markdown table.
#[must_use]
pub fn beyond_markdown(results: &[BeyondResult], base: &Config, iterations: u32) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Beyond the thesis: the thesis's laws against the default and the norm-optimal law, {} \
         iterations each, as the simulation runs by default: timing {:?}, integrator {:?} at \
         {} s, operation {:?}. \"to 100x\": first iteration whose RMS and max |e| are both \
         100x below the first's; \"best RMS\": the floor, the lowest RMS reached.\n",
        iterations,
        base.simulation.timing,
        base.simulation.integrator,
        base.simulation.period_s,
        base.simulation.operation,
    );
    let _ = writeln!(
        s,
        "| law | controller model | to 100x | to 10^4x | best RMS [rad] (it.) | last RMS [rad] | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    let it = |k: Option<usize>| k.map_or_else(|| "-".to_owned(), |k| k.to_string());
    for r in results {
        let model = BEYOND_MODELS.get(r.model).map_or("?", |m| m.0);
        let (Some(best), Some(last)) = (r.best(), r.metrics.last()) else {
            let _ = writeln!(
                s,
                "| {} | {model} | - | - | - | - | {} |",
                r.law.label(),
                r.verdict
            );
            continue;
        };
        let _ = writeln!(
            s,
            "| {} | {model} | {} | {} | {:.3e} ({}) | {:.3e} | {} |",
            r.law.label(),
            it(r.iterations_to(1e2)),
            it(r.iterations_to(1e4)),
            best.rms_rad,
            best.iteration,
            last.rms_rad,
            r.verdict
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(iteration: usize, rms: f64, max: f64) -> IterationMetrics {
        IterationMetrics {
            iteration,
            rms_rad: rms,
            max_abs_rad: max,
            rms_measured_rad: rms,
            max_abs_measured_rad: max,
            max_abs_tau_link_nm: 0.0,
            max_abs_tau_motor_nm: 0.0,
            rms_correction: 0.0,
            saturated_samples: 0,
            learning: ilc::LearningState::Learning,
            watchdog: None,
        }
    }

    #[test]
    fn judge_finds_growth_of_either_measure() {
        let falling = [m(1, 1.0, 2.0), m(2, 0.5, 1.0), m(3, 0.2, 0.5)];
        assert_eq!(judge(&falling, true), Verdict::Converged);
        assert_eq!(judge(&falling, false), Verdict::NoLearning);
        let peak_grows = [m(1, 1.0, 2.0), m(2, 0.5, 1.0), m(3, 0.4, 2.5)];
        assert_eq!(
            judge(&peak_grows, true),
            Verdict::Diverged {
                iteration: 3,
                measure: "peak error"
            }
        );
        let flat = [m(1, 1.0, 1.0), m(2, 0.9, 1.0)];
        assert_eq!(judge(&flat, true), Verdict::NoImprovement);
    }

    #[test]
    fn iterations_to_needs_both_rms_and_max() {
        let r = BeyondResult {
            law: BeyondLaw::NormOptimal,
            model: 0,
            metrics: vec![
                m(1, 1.0, 1.0),
                m(2, 1e-3, 0.5),
                m(3, 1e-3, 1e-3),
                m(4, 1e-5, 1e-4),
            ],
            verdict: Verdict::Converged,
        };
        assert_eq!(r.iterations_to(1e2), Some(3));
        assert_eq!(r.iterations_to(1e4), Some(4));
        assert_eq!(r.iterations_to(1e5), None);
        assert_eq!(r.best().map(|b| b.iteration), Some(4));
    }

    #[test]
    fn beyond_config_sets_the_law_and_the_model_error_only() {
        let base = Config::default();
        let c = beyond_config(&base, BeyondLaw::ThesisPd, 2, 7);
        assert_eq!((c.ilc.law, c.ilc.kp, c.ilc.kd), (LawKind::Pd, 0.2, 0.2));
        assert_eq!(c.ilc.q_filter, QFilter::None);
        assert_eq!(c.controller.model_error.inertia_scale, 1.5);
        assert_eq!(c.controller.model_error.link1_inertia_offset_kgm2, 0.0);
        assert_eq!(c.simulation.iterations, 7);
        assert_eq!(c.simulation.timing, base.simulation.timing);
        let d = beyond_config(&base, BeyondLaw::DefaultPq, 0, 7);
        assert_eq!(d.ilc, base.ilc);
        let n = beyond_config(&base, BeyondLaw::NormOptimal, 0, 7);
        assert_eq!(n.ilc.law, LawKind::NormOptimal);
        assert!(n.validate().is_ok());
    }
}
