//! Convergence watchdog: catches the classic ILC failure (RMS falls, then peaks grow, then
//! everything diverges — docs/ilc.md) and freezes learning or rolls back to the best correction.

use crate::IlcError;
use crate::metrics::CycleMetrics;

/// Longest history window the watchdog can compare against.
pub const MAX_WATCHDOG_WINDOW: usize = 64;

/// Which per-cycle quantity the watchdog watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Watched {
    /// RMS error (eq 5.1) only.
    Rms,
    /// Peak |e| only.
    Peak,
    /// Both; either one triggers. Peaks can grow while the RMS still falls (docs/ilc.md).
    /// **Default.**
    #[default]
    Both,
}

/// One of the two watched quantities, named in a [`Trigger`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Measure {
    /// RMS error.
    Rms,
    /// Peak |e|.
    Peak,
}

/// What the watchdog does when it triggers. Both stop learning (state
/// [`LearningState::Frozen`] or [`LearningState::RolledBack`]) until
/// [`crate::Learner::resume`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum WatchdogAction {
    /// Keep the current correction, stop updating it.
    Freeze,
    /// Restore the correction of the iteration with the lowest RMS error so far (kept in a
    /// second buffer; initially the zero correction of iteration 0), stop updating it.
    /// **Default.**
    #[default]
    Rollback,
}

/// Watchdog parameters. Growth is judged on the metric of the cycle just finished against
/// (a) the same metric `window_iterations` cycles earlier and (b) the best (lowest) value
/// seen so far; values at or below `floor` never trigger.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct WatchdogConfig {
    /// Watch the error; off, it never triggers (metrics and best correction are still kept).
    pub enabled: bool,
    /// Which metric is watched.
    pub watched: Watched,
    /// W: compare with the value W iterations earlier, 1..=64.
    pub window_iterations: u32,
    /// Trigger if metric_k > window_growth · metric_{k−W}; > 1.
    pub window_growth: f64,
    /// Trigger if metric_k > best_factor · min_{j<k} metric_j; > 1.
    pub best_factor: f64,
    /// Values ≤ floor never trigger (error units, ≥ 0), e.g. the sensor resolution so noise
    /// at the floor is not mistaken for growth.
    pub floor: f64,
    /// What to do on a trigger.
    pub action: WatchdogAction,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl WatchdogConfig {
    /// The defaults: on, both metrics, W = 10, window growth 1.5, best factor 2, floor 0,
    /// rollback. The window growth of 1.5 because a converging law can undershoot its error
    /// floor and climb back to it (the Gaussian-Q case in `tests/plant.rs` climbs 31 % in peak
    /// over 10 iterations), which 1.25 would mistake for divergence.
    pub const DEFAULT: Self = Self {
        enabled: true,
        watched: Watched::Both,
        window_iterations: 10,
        window_growth: 1.5,
        best_factor: 2.0,
        floor: 0.0,
        action: WatchdogAction::Rollback,
    };

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), IlcError> {
        if self.window_iterations == 0 || self.window_iterations as usize > MAX_WATCHDOG_WINDOW {
            return Err(IlcError::InvalidParameter {
                name: "window_iterations",
                value: f64::from(self.window_iterations),
            });
        }
        for (name, value) in [
            ("window_growth", self.window_growth),
            ("best_factor", self.best_factor),
        ] {
            if !(value.is_finite() && value > 1.0) {
                return Err(IlcError::InvalidParameter { name, value });
            }
        }
        if !(self.floor.is_finite() && self.floor >= 0.0) {
            return Err(IlcError::InvalidParameter {
                name: "floor",
                value: self.floor,
            });
        }
        Ok(())
    }
}

/// Whether the learner is updating its correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum LearningState {
    /// Updating every cycle.
    #[default]
    Learning,
    /// Stopped by the watchdog ([`WatchdogAction::Freeze`]) or by the caller; the correction is
    /// held.
    Frozen,
    /// Stopped by the watchdog after restoring the best correction.
    RolledBack,
}

impl LearningState {
    /// The lower-case name used in files, tables and logs (`learning`, `frozen`,
    /// `rolled_back`), as serde spells it.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Learning => "learning",
            Self::Frozen => "frozen",
            Self::RolledBack => "rolled_back",
        }
    }
}

/// Why the watchdog fired, with the values it compared.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Trigger {
    /// `now > window_growth · then`.
    WindowGrowth {
        /// Quantity that grew.
        measure: Measure,
        /// Value in the cycle just finished.
        now: f64,
        /// Value `window` iterations earlier.
        then: f64,
        /// Window W, iterations.
        window: u32,
    },
    /// `now > best_factor · best`.
    AboveBest {
        /// Quantity that grew.
        measure: Measure,
        /// Value in the cycle just finished.
        now: f64,
        /// Lowest earlier value.
        best: f64,
        /// Iteration where `best` was seen.
        best_iteration: u32,
    },
}

/// Reported by [`crate::Learner::end_cycle`] when the watchdog fires.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WatchdogEvent {
    /// Iteration whose metrics fired it.
    pub iteration: u32,
    /// What grew, and by how much.
    pub trigger: Trigger,
    /// What the learner did.
    pub action: WatchdogAction,
    /// For a rollback: iteration whose correction was restored. For a freeze: `iteration`.
    pub restored_iteration: u32,
}

/// History kept by the watchdog: a ring of the last 64 metrics and the minima so far.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct History {
    rms: [f64; MAX_WATCHDOG_WINDOW],
    peak: [f64; MAX_WATCHDOG_WINDOW],
    count: usize,
    pub(crate) min_rms: f64,
    pub(crate) min_rms_iteration: u32,
    min_peak: f64,
    min_peak_iteration: u32,
}

impl History {
    pub(crate) const fn new() -> Self {
        Self {
            rms: [0.0; MAX_WATCHDOG_WINDOW],
            peak: [0.0; MAX_WATCHDOG_WINDOW],
            count: 0,
            min_rms: f64::INFINITY,
            min_rms_iteration: 0,
            min_peak: f64::INFINITY,
            min_peak_iteration: 0,
        }
    }

    /// Forgets the window (after [`crate::Learner::resume`]) but keeps the minima.
    pub(crate) fn clear_window(&mut self) {
        self.count = 0;
    }

    /// Judges `m` against the history (only if `armed` and enabled).
    pub(crate) fn judge(
        &self,
        cfg: &WatchdogConfig,
        m: &CycleMetrics,
        armed: bool,
    ) -> Option<Trigger> {
        if armed && cfg.enabled {
            self.check(cfg, m)
        } else {
            None
        }
    }

    /// Records `m` in the window; with `update_best`, also in the minima. Returns true if
    /// `m` is the new lowest RMS.
    pub(crate) fn push(&mut self, m: &CycleMetrics, update_best: bool) -> bool {
        let slot = self.count % MAX_WATCHDOG_WINDOW;
        if let (Some(r), Some(p)) = (self.rms.get_mut(slot), self.peak.get_mut(slot)) {
            *r = m.rms_error;
            *p = m.max_abs_error;
        }
        self.count += 1;
        if !update_best {
            return false;
        }
        if m.max_abs_error < self.min_peak {
            self.min_peak = m.max_abs_error;
            self.min_peak_iteration = m.iteration;
        }
        if m.rms_error < self.min_rms {
            self.min_rms = m.rms_error;
            self.min_rms_iteration = m.iteration;
            true
        } else {
            false
        }
    }

    fn check(&self, cfg: &WatchdogConfig, m: &CycleMetrics) -> Option<Trigger> {
        let w = cfg.window_iterations as usize;
        let measures: &[Measure] = match cfg.watched {
            Watched::Rms => &[Measure::Rms],
            Watched::Peak => &[Measure::Peak],
            Watched::Both => &[Measure::Rms, Measure::Peak],
        };
        for &measure in measures {
            let (now, ring, best, best_iteration) = match measure {
                Measure::Rms => (m.rms_error, &self.rms, self.min_rms, self.min_rms_iteration),
                Measure::Peak => (
                    m.max_abs_error,
                    &self.peak,
                    self.min_peak,
                    self.min_peak_iteration,
                ),
            };
            if now <= cfg.floor {
                continue;
            }
            if self.count >= w {
                let then = ring
                    .get((self.count - w) % MAX_WATCHDOG_WINDOW)
                    .copied()
                    .unwrap_or(f64::INFINITY);
                if now > cfg.window_growth * then {
                    return Some(Trigger::WindowGrowth {
                        measure,
                        now,
                        then,
                        window: cfg.window_iterations,
                    });
                }
            }
            if self.count >= 1 && now > cfg.best_factor * best {
                return Some(Trigger::AboveBest {
                    measure,
                    now,
                    best,
                    best_iteration,
                });
            }
        }
        None
    }
}
