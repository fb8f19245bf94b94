//! Parameter studies: a grid or a Monte Carlo sample over any configuration field, expanded into
//! numbered runs, executed on all local cores (`rayon`), one summary row per run.
//!
//! A [`SweepSpec`] is a `base` configuration layer plus either a `grid` (dotted field name →
//! values, their cartesian product in row-major order: the last field varies fastest) or a
//! `monte_carlo` sample (`n` runs, a `seed`, dotted field name → [`Distribution`]). Each value
//! is set on the TOML form of the complete base configuration and the result deserialised and
//! validated like a file, so an unknown field or a value of the wrong type is found by
//! [`Sweep::new`], before any run starts, with the field named.
//!
//! Expansion is a pure function of the run index: run `i` of a grid is the `i`-th combination;
//! run `i` of a Monte Carlo sample draws its values, field by field in the order given, from a
//! xoshiro256++ generator seeded with the `i`-th output of SplitMix64 started at `seed`. Any
//! subset of the runs can therefore be executed anywhere ([`execute`] with a list of indices)
//! and gives the same rows, bit for bit.
//!
//! ```
//! use fourbar::sweep::{ExecOptions, Sweep, execute};
//!
//! let spec = r#"
//! [base.simulation]
//! iterations = 3
//! [grid]
//! "ilc.kp" = [0.1, 0.2]
//! "controller.model_error.inertia_scale" = [0.8, 1.0, 1.2]
//! "#;
//! let sweep = Sweep::from_toml_str(spec, "spec.toml").unwrap();
//! assert_eq!(sweep.len(), 6);
//! let mut rows = Vec::new();
//! execute(&sweep, &[0, 5], &ExecOptions::default(), |row| rows.push(row)).unwrap();
//! rows.sort_by_key(|r| r.index);
//! assert_eq!(rows[1].params[0].as_float(), Some(0.2));
//! assert_eq!(rows[1].completed_iterations, 3);
//! ```

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use rand::{RngCore, SeedableRng};
use rand_distr::{Distribution as _, Normal, Uniform};
use rand_xoshiro::{SplitMix64, Xoshiro256PlusPlus};
use rayon::iter::{ParallelBridge, ParallelIterator};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::error::{ConfigError, Error};
use crate::runner::{self, IterationMetrics, RunOptions, RunSink};

/// Reads a spec file without checking it against the configuration (a relative
/// `base.model.file` is made relative to the spec's directory).
///
/// # Errors
/// [`Error::Io`] when it cannot be read; [`Error::Config`] with the line and column when it is
/// not a spec.
pub fn read_spec(path: &Path) -> Result<SweepSpec, Error> {
    let text = crate::error::read_text(path)?;
    let origin = path.display().to_string();
    let mut spec: SweepSpec =
        toml::from_str(&text).map_err(|e| crate::config::toml_error(&text, &origin, &e))?;
    if let Some(toml::Value::Table(model)) = spec.base.get_mut("model")
        && let Some(toml::Value::String(file)) = model.get_mut("file")
        && Path::new(file.as_str()).is_relative()
        && let Some(dir) = path.parent()
    {
        *file = dir.join(file.as_str()).display().to_string();
    }
    Ok(spec)
}

/// Dotted field name → value, in the order written.
pub type FieldMap<V> = indexmap::IndexMap<String, V>;

/// A sweep as written: the TOML file `fourbar sweep` reads, or the dict `fourbar.sweep` builds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// The configuration every run starts from (the tables of a configuration file; absent:
    /// the defaults).
    #[serde(default)]
    pub base: toml::Table,
    /// Dotted field name → the values it takes; the runs are the cartesian product, row-major
    /// in the order the fields are written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<FieldMap<Vec<toml::Value>>>,
    /// A random sample of the fields.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monte_carlo: Option<MonteCarloSpec>,
}

/// A Monte Carlo sample: `n` runs, each field drawn from its distribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloSpec {
    /// Number of runs.
    pub n: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Dotted field name → its distribution (drawn in this order).
    pub fields: FieldMap<Distribution>,
}

/// The distribution of a Monte Carlo field, written `{ dist = "uniform", low = 0.5, high = 1.5 }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Distribution {
    /// Uniform on [low, high).
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound (> low).
        high: f64,
    },
    /// Normal (Gaussian).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (≥ 0).
        std: f64,
    },
    /// `exp` of a uniform draw on [ln low, ln high): uniform in decades.
    LogUniform {
        /// Lower bound (> 0).
        low: f64,
        /// Upper bound (> low).
        high: f64,
    },
    /// A whole number uniform on [low, high], both included (seeds, counts).
    UniformInt {
        /// Lowest value.
        low: i64,
        /// Highest value (≥ low).
        high: i64,
    },
    /// One of the values, each equally likely (strings for enumerations such as `ilc.law`).
    Choice {
        /// The values (at least one).
        values: Vec<toml::Value>,
    },
}

impl Distribution {
    fn check(&self) -> Result<(), String> {
        let ok = match *self {
            Self::Uniform { low, high } => low.is_finite() && high.is_finite() && low < high,
            Self::Normal { mean, std } => mean.is_finite() && std.is_finite() && std >= 0.0,
            Self::LogUniform { low, high } => low > 0.0 && high.is_finite() && low < high,
            Self::UniformInt { low, high } => low <= high,
            Self::Choice { ref values } => !values.is_empty(),
        };
        if ok {
            Ok(())
        } else {
            Err(match self {
                Self::Uniform { .. } => "uniform needs finite low < high",
                Self::Normal { .. } => "normal needs a finite mean and a finite std ≥ 0",
                Self::LogUniform { .. } => "log_uniform needs 0 < low < high, finite",
                Self::UniformInt { .. } => "uniform_int needs low ≤ high",
                Self::Choice { .. } => "choice needs at least one value",
            }
            .to_owned())
        }
    }

    /// Values that stand for the distribution when the spec is checked (its bounds, its mean,
    /// every choice).
    fn representatives(&self) -> Vec<toml::Value> {
        match self {
            Self::Uniform { low, high } | Self::LogUniform { low, high } => {
                vec![toml::Value::Float(*low), toml::Value::Float(*high)]
            }
            Self::Normal { mean, .. } => vec![toml::Value::Float(*mean)],
            Self::UniformInt { low, high } => {
                vec![toml::Value::Integer(*low), toml::Value::Integer(*high)]
            }
            Self::Choice { values } => values.clone(),
        }
    }

    fn draw(&self, rng: &mut Xoshiro256PlusPlus) -> toml::Value {
        match self {
            Self::Uniform { low, high } => {
                toml::Value::Float(Uniform::new(*low, *high).map_or(*low, |u| u.sample(rng)))
            }
            Self::Normal { mean, std } => {
                toml::Value::Float(Normal::new(*mean, *std).map_or(*mean, |n| n.sample(rng)))
            }
            Self::LogUniform { low, high } => toml::Value::Float(
                Uniform::new(low.ln(), high.ln()).map_or(*low, |u| u.sample(rng).exp()),
            ),
            Self::UniformInt { low, high } => toml::Value::Integer(
                Uniform::new_inclusive(*low, *high).map_or(*low, |u| u.sample(rng)),
            ),
            Self::Choice { values } => {
                let n = values.len();
                let i = Uniform::new(0, n).map_or(0, |u| u.sample(rng));
                values
                    .get(i)
                    .cloned()
                    .unwrap_or(toml::Value::Boolean(false))
            }
        }
    }
}

#[derive(Clone, Debug)]
enum Space {
    Grid(Vec<Vec<toml::Value>>),
    MonteCarlo {
        n: usize,
        seed: u64,
        dists: Vec<Distribution>,
    },
}

/// A checked sweep: the complete base configuration, the fields and how run indices map to
/// their values.
#[derive(Clone, Debug)]
pub struct Sweep {
    origin: String,
    base: toml::Value,
    fields: Vec<String>,
    space: Space,
    len: usize,
}

/// The increment of SplitMix64's state (its golden-ratio constant).
const SPLITMIX_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

fn spec_error(origin: &str, field: &str, reason: impl Into<String>) -> Error {
    Error::Config(ConfigError {
        origin: origin.to_owned(),
        field: field.to_owned(),
        line_col: None,
        reason: reason.into(),
    })
}

/// Sets the dotted `path` of a TOML table to `value`, creating missing tables (an unknown name
/// is refused later by the configuration's deserialisation).
fn set_path(root: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), String> {
    let mut parts = path.split('.').peekable();
    let mut node = root;
    let mut walked = String::new();
    while let Some(part) = parts.next() {
        if part.is_empty() {
            return Err("empty name in the dotted path".to_owned());
        }
        let toml::Value::Table(table) = node else {
            return Err(format!("`{walked}` is a value, not a table"));
        };
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        if parts.peek().is_none() {
            table.insert(part.to_owned(), value);
            return Ok(());
        }
        node = table
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    }
    Err("empty field name".to_owned())
}

/// The configuration of a TOML value, validated; errors name `origin` and, when the value set
/// was the culprit, `field`.
fn config_of(value: toml::Value, origin: &str, field: Option<&str>) -> Result<Config, Error> {
    let cfg = Config::deserialize(value).map_err(|e| {
        let reason = e.message().trim().replace('\n', " ");
        spec_error(origin, field.unwrap_or(""), reason)
    })?;
    cfg.validate().map_err(|mut e| {
        if let Error::Config(c) = &mut e {
            c.origin = origin.to_owned();
            if c.field.is_empty()
                && let Some(f) = field
            {
                f.clone_into(&mut c.field);
            }
        }
        e
    })?;
    Ok(cfg)
}

impl Sweep {
    /// Checks a spec: the base configuration, every field name, every grid value and the
    /// bounds of every distribution, each on the base configuration alone. `origin` names the
    /// spec in errors.
    ///
    /// # Errors
    /// [`Error::Config`] naming the spec, the field and the reason.
    pub fn new(spec: SweepSpec, origin: &str) -> Result<Self, Error> {
        let base_cfg =
            config_of(toml::Value::Table(spec.base), origin, None).map_err(|e| match e {
                Error::Config(mut c) if !c.field.is_empty() => {
                    c.field = format!("base.{}", c.field);
                    Error::Config(c)
                }
                other => other,
            })?;
        let base = toml::Value::try_from(&base_cfg)
            .map_err(|e| spec_error(origin, "base", e.to_string()))?;
        let (fields, space, candidates): (Vec<String>, Space, Vec<Vec<toml::Value>>) =
            match (spec.grid, spec.monte_carlo) {
                (Some(_), Some(_)) => {
                    return Err(spec_error(
                        origin,
                        "",
                        "a sweep has either `grid` or `monte_carlo`, not both",
                    ));
                }
                (None, None) => {
                    return Err(spec_error(
                        origin,
                        "",
                        "a sweep needs a `grid` (field = [values]) or a `monte_carlo` table",
                    ));
                }
                (Some(grid), None) => {
                    let fields: Vec<String> = grid.keys().cloned().collect();
                    let values: Vec<Vec<toml::Value>> = grid.into_iter().map(|(_, v)| v).collect();
                    (fields, Space::Grid(values.clone()), values)
                }
                (None, Some(mc)) => {
                    if mc.n == 0 {
                        return Err(spec_error(origin, "monte_carlo.n", "must be at least 1"));
                    }
                    let fields: Vec<String> = mc.fields.keys().cloned().collect();
                    let dists: Vec<Distribution> = mc.fields.into_iter().map(|(_, d)| d).collect();
                    for (f, d) in fields.iter().zip(&dists) {
                        d.check().map_err(|r| {
                            spec_error(origin, &format!("monte_carlo.fields.{f}"), r)
                        })?;
                    }
                    let reps = dists.iter().map(Distribution::representatives).collect();
                    let space = Space::MonteCarlo {
                        n: mc.n,
                        seed: mc.seed,
                        dists,
                    };
                    (fields, space, reps)
                }
            };
        if fields.is_empty() {
            return Err(spec_error(origin, "", "the sweep names no field"));
        }
        for (field, values) in fields.iter().zip(&candidates) {
            if values.is_empty() {
                return Err(spec_error(origin, field, "no values to sweep"));
            }
            for v in values {
                let mut value = base.clone();
                set_path(&mut value, field, v.clone()).map_err(|r| spec_error(origin, field, r))?;
                config_of(value, origin, Some(field))?;
            }
        }
        let len = match &space {
            Space::Grid(values) => values
                .iter()
                .try_fold(1_usize, |acc, v| acc.checked_mul(v.len()))
                .ok_or_else(|| spec_error(origin, "grid", "too many runs"))?,
            Space::MonteCarlo { n, .. } => *n,
        };
        Ok(Self {
            origin: origin.to_owned(),
            base,
            fields,
            space,
            len,
        })
    }

    /// Parses and checks a spec in TOML; `origin` names it in errors.
    ///
    /// # Errors
    /// [`Error::Config`] naming the origin, the field and the reason.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, Error> {
        let spec: SweepSpec =
            toml::from_str(text).map_err(|e| crate::config::toml_error(text, origin, &e))?;
        Self::new(spec, origin)
    }

    /// Reads and checks a spec file (a relative `base.model.file` is taken relative to it).
    ///
    /// # Errors
    /// [`Error::Io`] when it cannot be read; [`Error::Config`] as [`Sweep::from_toml_str`].
    pub fn from_file(path: &Path) -> Result<Self, Error> {
        Self::new(read_spec(path)?, &path.display().to_string())
    }

    /// Sets `simulation.iterations` of every run.
    ///
    /// # Errors
    /// [`Error::Config`] when the base configuration refuses it.
    pub fn set_iterations(&mut self, iterations: u32) -> Result<(), Error> {
        let mut value = self.base.clone();
        set_path(
            &mut value,
            "simulation.iterations",
            toml::Value::Integer(i64::from(iterations)),
        )
        .map_err(|r| spec_error(&self.origin, "simulation.iterations", r))?;
        config_of(value.clone(), &self.origin, Some("simulation.iterations"))?;
        self.base = value;
        Ok(())
    }

    /// Number of runs.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no runs (never, for a checked spec).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The swept fields' dotted names, in the spec's order.
    #[must_use]
    pub fn fields(&self) -> &[String] {
        &self.fields
    }

    /// What the spec is called in errors.
    #[must_use]
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The values of run `index` (`index < len()`), one per field.
    #[must_use]
    pub fn params(&self, index: usize) -> Vec<toml::Value> {
        match &self.space {
            Space::Grid(values) => {
                // Row-major: the last field varies fastest.
                let mut rest = index;
                let mut out = vec![toml::Value::Boolean(false); values.len()];
                for (slot, v) in out.iter_mut().zip(values).rev() {
                    let n = v.len().max(1);
                    if let Some(x) = v.get(rest % n) {
                        slot.clone_from(x);
                    }
                    rest /= n;
                }
                out
            }
            Space::MonteCarlo { seed, dists, .. } => {
                let key = SplitMix64::seed_from_u64(
                    seed.wrapping_add((index as u64).wrapping_mul(SPLITMIX_GAMMA)),
                )
                .next_u64();
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(key);
                dists.iter().map(|d| d.draw(&mut rng)).collect()
            }
        }
    }

    /// The configuration of run `index`.
    ///
    /// # Errors
    /// [`Error::Config`] when the combination of values is refused (each value alone was
    /// accepted by [`Sweep::new`]).
    pub fn config(&self, index: usize) -> Result<Config, Error> {
        let mut value = self.base.clone();
        for (field, v) in self.fields.iter().zip(self.params(index)) {
            set_path(&mut value, field, v).map_err(|r| spec_error(&self.origin, field, r))?;
        }
        config_of(value, &format!("{} run {index}", self.origin), None)
    }
}

/// The summary of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// The run index.
    pub index: usize,
    /// The swept fields' values, in [`Sweep::fields`] order.
    pub params: Vec<toml::Value>,
    /// Iterations completed (fewer than configured when the run failed).
    pub completed_iterations: usize,
    /// RMS error of the first iteration, rad.
    pub first_rms_rad: Option<f64>,
    /// RMS error of the last completed iteration, rad.
    pub last_rms_rad: Option<f64>,
    /// Lowest RMS error of any iteration, rad.
    pub min_rms_rad: Option<f64>,
    /// Largest |e| of any iteration, rad.
    pub max_abs_rad: Option<f64>,
    /// `last_rms_rad / first_rms_rad`.
    pub last_over_first: Option<f64>,
    /// First iteration (1-based) whose RMS is at most a tenth of the first's.
    pub iterations_to_10x: Option<usize>,
    /// First iteration (1-based) whose RMS is at most a hundredth of the first's.
    pub iterations_to_100x: Option<usize>,
    /// Watchdog actions (each stops learning).
    pub watchdog_events: usize,
    /// The learner's state after the last iteration.
    pub final_state: Option<ilc::LearningState>,
    /// A watchdog fired, the run failed in the simulation, or the last RMS is above the first
    /// (or not finite).
    pub diverged: bool,
    /// Why the run failed (its configuration refused, the plant left the reachable range…).
    pub error: Option<String>,
    /// The RMS error of every iteration, rad, when asked for ([`ExecOptions::keep_rms`]).
    pub rms_rad: Option<Vec<f64>>,
}

/// Folds the iterations of a run into its row as they finish.
struct RowSink {
    row: SweepRow,
}

impl RunSink for RowSink {
    fn on_iteration(&mut self, m: &IterationMetrics) {
        let r = &mut self.row;
        r.completed_iterations = m.iteration;
        let first = *r.first_rms_rad.get_or_insert(m.rms_rad);
        r.last_rms_rad = Some(m.rms_rad);
        r.min_rms_rad = Some(r.min_rms_rad.map_or(m.rms_rad, |x| x.min(m.rms_rad)));
        r.max_abs_rad = Some(
            r.max_abs_rad
                .map_or(m.max_abs_rad, |x| x.max(m.max_abs_rad)),
        );
        if r.iterations_to_10x.is_none() && m.rms_rad <= first / 10.0 {
            r.iterations_to_10x = Some(m.iteration);
        }
        if r.iterations_to_100x.is_none() && m.rms_rad <= first / 100.0 {
            r.iterations_to_100x = Some(m.iteration);
        }
        if m.watchdog.is_some() {
            r.watchdog_events += 1;
        }
        r.final_state = Some(m.learning);
        if let Some(v) = &mut r.rms_rad {
            v.push(m.rms_rad);
        }
    }
}

/// Runs one run of the sweep into its row; a refused configuration, a failed simulation or a
/// panic is the row's `error`.
#[must_use]
pub fn run_one(sweep: &Sweep, index: usize, keep_rms: bool) -> SweepRow {
    run_one_cancellable(sweep, index, keep_rms, None)
}

fn run_one_cancellable(
    sweep: &Sweep,
    index: usize,
    keep_rms: bool,
    cancel: Option<&AtomicBool>,
) -> SweepRow {
    let mut sink = RowSink {
        row: SweepRow {
            index,
            params: sweep.params(index),
            completed_iterations: 0,
            first_rms_rad: None,
            last_rms_rad: None,
            min_rms_rad: None,
            max_abs_rad: None,
            last_over_first: None,
            iterations_to_10x: None,
            iterations_to_100x: None,
            watchdog_events: 0,
            final_state: None,
            diverged: false,
            error: None,
            rms_rad: keep_rms.then(Vec::new),
        },
    };
    let mut simulation_failed = false;
    let outcome: Result<(), String> = match sweep.config(index) {
        Err(e) => Err(e.to_string()),
        Ok(cfg) => {
            let options = RunOptions {
                keep_series: false,
                drop_metrics: true,
                cancel,
            };
            let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                runner::run(&cfg, &options, &mut sink)
            }));
            match run {
                Ok(Ok(_)) => Ok(()),
                Ok(Err(e)) => {
                    simulation_failed = matches!(e, Error::Simulation { .. });
                    Err(e.to_string())
                }
                Err(payload) => {
                    let msg = payload
                        .downcast_ref::<String>()
                        .map(String::as_str)
                        .or_else(|| payload.downcast_ref::<&str>().copied())
                        .unwrap_or("(no message)");
                    Err(format!("internal error (panic): {msg}"))
                }
            }
        }
    };
    let mut row = sink.row;
    row.error = outcome.err();
    row.last_over_first = match (row.first_rms_rad, row.last_rms_rad) {
        (Some(f), Some(l)) => Some(l / f),
        _ => None,
    };
    let grew = match (row.first_rms_rad, row.last_rms_rad) {
        (Some(f), Some(l)) => !(l <= f && l.is_finite()),
        _ => false,
    };
    row.diverged = row.watchdog_events > 0 || simulation_failed || grew;
    row
}

/// How to execute a sweep.
#[derive(Clone, Copy, Debug, Default)]
pub struct ExecOptions<'a> {
    /// Worker threads (`None` or 0: one per core).
    pub threads: Option<usize>,
    /// Keep every iteration's RMS in [`SweepRow::rms_rad`].
    pub keep_rms: bool,
    /// When set, runs not yet started are skipped and runs in progress stop at their next
    /// sample (their rows are not delivered).
    pub cancel: Option<&'a AtomicBool>,
}

/// Executes the runs `indices` of `sweep` on a pool of worker threads, calling `on_row` on the
/// calling thread with each row as it finishes (completion order; the runs are started in the
/// order of `indices`, so rows arrive nearly in that order). A failed run is a row with its
/// error, never a failed sweep; memory does not grow with the number of runs.
///
/// # Errors
/// [`Error::Config`] for an index out of range or a thread pool that cannot start, before any
/// run; [`Error::Cancelled`] when the cancel flag was set.
pub fn execute<F: FnMut(SweepRow)>(
    sweep: &Sweep,
    indices: &[usize],
    options: &ExecOptions<'_>,
    mut on_row: F,
) -> Result<(), Error> {
    if let Some(&bad) = indices.iter().find(|&&i| i >= sweep.len()) {
        return Err(spec_error(
            sweep.origin(),
            "",
            format!(
                "run index {bad} out of range (the sweep has {} runs)",
                sweep.len()
            ),
        ));
    }
    let threads = options.threads.filter(|&n| n > 0).unwrap_or(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("fourbar-sweep-{i}"))
        .build()
        .map_err(|e| Error::flag("threads", format!("cannot start the worker threads: {e}")))?;
    let keep_rms = options.keep_rms;
    let cancel = options.cancel;
    let cancelled = || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    // Bounded: workers wait rather than pile up rows the caller has not taken yet.
    let (tx, rx) = std::sync::mpsc::sync_channel::<SweepRow>(4 * pool.current_num_threads());
    let mut delivered = 0;
    std::thread::scope(|scope| {
        scope.spawn(move || {
            pool.install(|| {
                indices.iter().par_bridge().for_each_with(tx, |tx, &i| {
                    if cancelled() {
                        return;
                    }
                    let row = run_one_cancellable(sweep, i, keep_rms, cancel);
                    if !cancelled() {
                        // The receiver is gone only when the caller stopped listening.
                        let _ = tx.send(row);
                    }
                });
            });
        });
        for row in rx {
            delivered += 1;
            on_row(row);
        }
    });
    if cancelled() {
        return Err(Error::Cancelled {
            completed: delivered,
        });
    }
    Ok(())
}

/// Every run index of a sweep, `0..len`.
#[must_use]
pub fn all_indices(sweep: &Sweep) -> Vec<usize> {
    (0..sweep.len()).collect()
}

/// The summary columns of a row after its parameters, as `fourbar sweep` and `fourbar.sweep`
/// name them (`index` and the swept fields' dotted names come first).
pub const SUMMARY_COLUMNS: [&str; 13] = [
    "completed_iterations",
    "first_rms_rad",
    "last_rms_rad",
    "min_rms_rad",
    "max_abs_rad",
    "last_over_first",
    "iterations_to_10x",
    "iterations_to_100x",
    "watchdog_events",
    "final_state",
    "diverged",
    "error",
    "rms_rad",
];
