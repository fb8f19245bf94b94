//! The experiment configuration: one TOML file with the sections `robot`, `trajectory`,
//! `controller`, `ilc`, `simulation` and `log`. Every section rejects unknown keys and every field
//! has a default, so an empty file is the thesis scenario and `fourbar config` prints the whole
//! default file with a comment on each field.

use std::fmt::Write as _;
use std::path::Path;

use fourbar_core::params::RobotParams;
use fourbar_core::trajectory::IlcCycle;
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, Error};
pub use fourbar_core::Integrator;
pub use ilc::{Derivative, Edge, Injection, QFilter, WatchdogAction, WatchdogConfig};

/// The whole configuration of one experiment.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The mechanism (Table 2.1 by default). The controller's model is built from these
    /// parameters plus `controller.model_error`; the plant from these plus `simulation.plant`.
    pub robot: RobotParams,
    /// The repeated ILC cycle (thesis 5.1.1).
    pub trajectory: IlcCycle,
    /// The computed-torque feedback controller.
    pub controller: ControllerConfig,
    /// The learning law.
    pub ilc: IlcSection,
    /// The simulated experiment: iterations, timing, integrator, plant effects.
    pub simulation: SimulationConfig,
    /// Run logs.
    pub log: LogConfig,
    /// A mechanism file (URDF or MJCF) to use instead of the hand-derived four-bar.
    pub model: ModelFileConfig,
}

/// The mechanism file that replaces the hand-derived model (thesis chapter 3, 6.2.1).
///
/// With a file, the plant and the controller are both the planar model imported from it
/// (`prototype::load`): its geometry, masses, inertias, joint dynamics and transmission ratio
/// replace those of the `robot` section. The `robot` section's drive terms (viscous and Coulomb
/// friction, rotor inertia reflected by the file's ratio, Coulomb smoothing) still apply on the
/// input joint, to both; `simulation.plant` adds its effects to the plant and
/// `controller.model_error` perturbs the controller, exactly as for the hand-derived model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelFileConfig {
    /// URDF (`<robot>`) or MJCF (`<mujoco>`) file; a relative path in a configuration file is
    /// relative to that file's directory. Absent: the hand-derived four-bar of `robot`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<std::path::PathBuf>,
}

/// Which computed-torque law (thesis 2.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CtLaw {
    /// PID computed torque (eq 2.84–2.89): λ = 6.27/Tr, Kp = 3λ², Ki = λ³, Kd = 3λ.
    #[default]
    Pid,
    /// PD computed torque (eq 2.76–2.83): λ = 4.73/Tr, Kp = λ², Kd = 2λ.
    Pd,
}

pub use fourbar_core::AntiWindup;

/// The computed-torque controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// PID or PD computed torque.
    pub law: CtLaw,
    /// Closed-loop response time Tr, s (the gains follow from it, thesis 2.88–2.89).
    pub response_time_s: f64,
    /// Overrides the proportional gain Kp, 1/s² (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kp: Option<f64>,
    /// Overrides the integral gain Ki, 1/s³ (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ki: Option<f64>,
    /// Overrides the derivative gain Kd, 1/s (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kd: Option<f64>,
    /// Link-side torque limit of the controller output, N·m (absent: no limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_limit_link_nm: Option<f64>,
    /// Integrator anti-windup when the output saturates.
    pub anti_windup: AntiWindup,
    /// Samples by which the measurement lags the plant (a drive's transport delay): the
    /// learner then compares each measurement with the desired trajectory that many samples
    /// earlier, so it learns the tracking error rather than the lag. 0 or 1.
    pub measurement_delay_samples: u32,
    /// How the controller's model differs from the plant.
    pub model_error: ModelErrorConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            law: CtLaw::Pid,
            response_time_s: 0.25,
            kp: None,
            ki: None,
            kd: None,
            torque_limit_link_nm: None,
            anti_windup: AntiWindup::Conditional,
            measurement_delay_samples: 0,
            model_error: ModelErrorConfig::default(),
        }
    }
}

/// The controller's model error (the thesis adds 0.001 kg·m² to link 1's inertia, 5.1.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelErrorConfig {
    /// Added to link 1's inertia I1 in the controller's model, kg·m².
    pub link1_inertia_offset_kgm2: f64,
    /// Multiplies the controller model's whole reduced inertia M̄ and bias F̄ (1 = exact;
    /// 0.5 and 1.5 are the −50 % and +50 % robustness cases). Applied after the offset.
    pub inertia_scale: f64,
}

impl Default for ModelErrorConfig {
    fn default() -> Self {
        Self {
            link1_inertia_offset_kgm2: 0.001,
            inertia_scale: 1.0,
        }
    }
}

/// The learning law's structure (thesis eq 4.1, 4.3, 1.2). Gains a law does not use must be 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LawKind {
    /// No learning: computed torque alone.
    None,
    /// P-type, eq 4.1: a_{k+1} = a_k + kp·e_k.
    #[default]
    P,
    /// PD-type, eq 4.3: a_{k+1} = a_k + kp·e_k + kd·ė_k.
    Pd,
    /// PID-type, eq 1.2: a_{k+1} = a_k + kp·e_k + kd·ė_k + ki·∫e_k.
    Pid,
    /// Norm-optimal (Amann, Owens & Rogers 1996): a_{k+1} minimises
    /// q‖e_{k+1}‖² + r‖a_{k+1} − a_k‖² + s‖a_{k+1}‖² on the controller's own model of the
    /// closed loop, linearised along the cycle. Uses `error_weight`, `change_weight` and
    /// `effort_weight`; `kp` and `q_filter` are not used.
    NormOptimal,
}

impl LawKind {
    /// The lower-case name used in files.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::P => "p",
            Self::Pd => "pd",
            Self::Pid => "pid",
            Self::NormOptimal => "norm_optimal",
        }
    }
}

/// The learning law (the `ilc` crate does the arithmetic; this section chooses it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IlcSection {
    /// none, p, pd or pid.
    pub law: LawKind,
    /// Proportional learning gain (rad/rad for serial injection, N·m/rad for parallel).
    pub kp: f64,
    /// Derivative learning gain (units per `derivative`).
    pub kd: f64,
    /// Integral learning gain, 1/s.
    pub ki: f64,
    /// Current-cycle (CITE) gain on the latest error of the running cycle.
    pub kc: f64,
    /// norm_optimal: q, weight on the next cycle's error ‖e_{k+1}‖², 1/rad².
    pub error_weight: f64,
    /// norm_optimal: r, weight on the change of correction ‖a_{k+1} − a_k‖², 1/(correction
    /// unit)².
    pub change_weight: f64,
    /// norm_optimal: s, weight on the correction ‖a_{k+1}‖², 1/(correction unit)².
    pub effort_weight: f64,
    /// norm_optimal: apply the update in its current-cycle feedback form (serial_position or
    /// parallel_torque injection, no measurement delay; otherwise the feedforward form).
    pub norm_optimal_feedback: bool,
    /// How ė is taken for pd and pid.
    pub derivative: Derivative,
    /// Phase lead m: learn from e(t + m·Ts), samples (0 = none).
    pub lead_samples: u32,
    /// Where the correction enters.
    pub injection: Injection,
    /// The zero-phase Q filter applied between cycles.
    pub q_filter: QFilter,
    /// How the cycle is extended past its ends (filters, lead, differences).
    pub edge: Edge,
    /// The convergence watchdog.
    pub watchdog: WatchdogConfig,
}

impl Default for IlcSection {
    fn default() -> Self {
        Self {
            // The default law, chosen by simulation (docs/ilc.md, "the default learning law"):
            // P-type, kp = 0.65, serial full-reference injection, zero-phase Q at 20 Hz.
            law: LawKind::P,
            kp: 0.65,
            kd: 0.0,
            ki: 0.0,
            kc: 0.0,
            error_weight: ilc::NormOptimalConfig::DEFAULT.error_weight,
            // Chosen by simulation (perturbed model, ±50 % inertia, plant effects): 1e-3
            // learns ~100x per iteration at first and stays monotone in all of them.
            change_weight: 1e-3,
            effort_weight: ilc::NormOptimalConfig::DEFAULT.effort_weight,
            norm_optimal_feedback: true,
            derivative: Derivative::BackwardDifference,
            lead_samples: 0,
            injection: Injection::SerialFull,
            q_filter: QFilter::Butterworth {
                cutoff_hz: 20.0,
                order: 2,
            },
            edge: Edge::Periodic,
            watchdog: WatchdogConfig {
                floor: 1e-10,
                ..WatchdogConfig::DEFAULT
            },
        }
    }
}

impl IlcSection {
    /// The `ilc` crate's configuration for a control period `period_s`.
    #[must_use]
    pub fn to_ilc(&self, period_s: f64) -> ilc::IlcConfig {
        let learning = self.law != LawKind::None;
        // The norm-optimal update replaces the law and the Q filter; the watchdog still runs.
        let gains = learning && self.law != LawKind::NormOptimal;
        ilc::IlcConfig {
            ts_s: period_s,
            law: ilc::LawConfig {
                kp: if gains { self.kp } else { 0.0 },
                kd: if matches!(self.law, LawKind::Pd | LawKind::Pid) {
                    self.kd
                } else {
                    0.0
                },
                ki: if self.law == LawKind::Pid {
                    self.ki
                } else {
                    0.0
                },
                derivative: self.derivative,
                lead_samples: self.lead_samples,
                kc: if gains { self.kc } else { 0.0 },
            },
            q_filter: if gains { self.q_filter } else { QFilter::None },
            edge: self.edge,
            injection: self.injection,
            watchdog: WatchdogConfig {
                enabled: learning && self.watchdog.enabled,
                ..self.watchdog
            },
        }
    }

    /// The norm-optimal weights, when that is the law (the correction limit comes from the
    /// controller's torque limit).
    #[must_use]
    pub fn to_norm_optimal(&self) -> Option<ilc::NormOptimalConfig> {
        (self.law == LawKind::NormOptimal).then_some(ilc::NormOptimalConfig {
            error_weight: self.error_weight,
            change_weight: self.change_weight,
            effort_weight: self.effort_weight,
            correction_limit: None,
        })
    }
}

/// When the controller is evaluated in simulation (docs/ilc.md choice 3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    /// Torque computed once per control period and held (zero-order hold), as on the drive.
    #[default]
    Sampled,
    /// Torque re-evaluated at every integrator stage, the PID integral an ODE state (Simulink's
    /// continuous blocks); learned corrections are still held over each control period.
    Continuous,
}

/// Whether cycles run back to back (docs/ilc.md choice 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Operation {
    /// Plant state and PID integral carry over from one cycle to the next (thesis 600-s run).
    #[default]
    Continuous,
    /// Every cycle starts from rest at the initial setpoint with a zero integral.
    Reset,
}

/// Effects of the simulated plant that the controller's model does not know.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantEffects {
    /// Viscous friction added to the plant, link side, N·m·s/rad.
    pub viscous_nms_per_rad: f64,
    /// Coulomb friction added to the plant, link side, N·m.
    pub coulomb_nm: f64,
    /// Velocity scale of the plant's smoothed Coulomb friction, rad/s (used when
    /// `robot.coulomb_smoothing_rad_s` is 0; keeps the fixed-step integrator from chattering).
    pub coulomb_smoothing_rad_s: f64,
    /// Rotor inertia added to the plant, motor side, kg·m² (reflected by ratio²).
    pub rotor_inertia_kgm2: f64,
    /// Encoder counts per motor revolution (0 = no quantisation). The measured velocity is then
    /// the backward difference of the quantised angle, as a drive computes it.
    pub encoder_counts_per_rev: u32,
    /// Standard deviation of the noise on the measured link angle, rad.
    pub noise_std_rad: f64,
    /// Standard deviation of the noise on the measured link velocity, rad/s.
    pub noise_std_rad_s: f64,
    /// Seed of the noise generator (xoshiro256++).
    pub seed: u64,
    /// The controller sees the measurement of the previous sample (sampled timing only).
    pub one_sample_delay: bool,
    /// Motor torque saturation, motor side, N·m (absent: none; the thesis motor's nominal
    /// torque is 0.128 N·m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_torque_limit_nm: Option<f64>,
}

impl Default for PlantEffects {
    fn default() -> Self {
        Self {
            viscous_nms_per_rad: 0.0,
            coulomb_nm: 0.0,
            coulomb_smoothing_rad_s: 0.01,
            rotor_inertia_kgm2: 0.0,
            encoder_counts_per_rev: 0,
            noise_std_rad: 0.0,
            noise_std_rad_s: 0.0,
            seed: 1,
            one_sample_delay: false,
            motor_torque_limit_nm: None,
        }
    }
}

/// The simulated experiment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationConfig {
    /// Number of ILC iterations (cycles).
    pub iterations: u32,
    /// Control (sample) period Ts, s.
    pub period_s: f64,
    /// Fixed-step integrator of the plant.
    pub integrator: Integrator,
    /// Integrator steps per control period.
    pub substeps: u32,
    /// Sampled or continuous controller timing.
    pub timing: Timing,
    /// Continuous operation or reset per cycle.
    pub operation: Operation,
    /// Plant effects.
    pub plant: PlantEffects,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            iterations: 200,
            period_s: 0.001,
            integrator: Integrator::Rk4,
            substeps: 1,
            timing: Timing::Sampled,
            operation: Operation::Continuous,
            plant: PlantEffects::default(),
        }
    }
}

/// Run logs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Write an MCAP log of the run.
    pub enabled: bool,
    /// Directory of the logs (created if missing).
    pub directory: String,
    /// Log every sample (desired, reference, measured, torques, terms), not only per-iteration
    /// metrics.
    pub per_sample: bool,
    /// With `per_sample`, log the samples of iteration 1, of every iteration that is a multiple
    /// of this, and of the last one (1 = every iteration).
    pub sample_every_iterations: u32,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            directory: "runs".to_owned(),
            per_sample: true,
            sample_every_iterations: 10,
        }
    }
}

impl Config {
    /// Reads and validates a configuration file.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read; [`Error::Config`] naming the file, the field
    /// (and its line and column when known) and the reason otherwise.
    pub fn from_file(path: &Path) -> Result<Self, Error> {
        let text = crate::error::read_text(path)?;
        let mut cfg = Self::from_toml_str(&text, &path.display().to_string())?;
        // `model.file` is written relative to the configuration file, so a configuration and
        // its mechanism file move together.
        if let Some(file) = &mut cfg.model.file
            && file.is_relative()
            && let Some(dir) = path.parent()
        {
            *file = dir.join(&*file);
        }
        Ok(cfg)
    }

    /// Parses and validates TOML text; `origin` names the file in errors.
    ///
    /// # Errors
    /// [`Error::Config`] naming the origin, the field and the reason.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, Error> {
        let cfg: Self = toml::from_str(text).map_err(|e| toml_error(text, origin, &e))?;
        cfg.validate().map_err(|mut e| {
            if let Error::Config(c) = &mut e {
                c.origin = origin.to_owned();
                c.line_col = locate_key(text, &c.field);
            }
            e
        })?;
        Ok(cfg)
    }

    /// Checks every value a type cannot: positive periods, gains that make sense, a geometry
    /// that closes over the commanded range, a cycle that is a whole number of samples.
    ///
    /// # Errors
    /// [`Error::Config`] naming the field (origin left empty for the caller to fill).
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, reason: String| Err(Error::field(field, reason));
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;

        if let Err(e) = self.robot.validate() {
            return bad(&format!("robot.{}", param_field(&e)), e.to_string());
        }
        let (lo, hi) = trajectory_range(&self.trajectory);
        if let Err(e) = self.robot.check_range(lo, hi) {
            let field = match e {
                fourbar_core::params::ParamError::EmptyRange { .. } => "trajectory".to_owned(),
                _ => format!("robot.{}", param_field(&e)),
            };
            return bad(&field, e.to_string());
        }
        let tr = &self.trajectory;
        if !finite_nonneg(tr.dwell_s) {
            return bad(
                "trajectory.dwell_s",
                format!("must be >= 0 s, got {}", tr.dwell_s),
            );
        }
        if !finite_pos(tr.move_s) {
            return bad(
                "trajectory.move_s",
                format!("must be > 0 s, got {}", tr.move_s),
            );
        }
        if !tr.theta0_rad.is_finite() || !tr.thetaf_rad.is_finite() {
            return bad("trajectory.thetaf_rad", "angles must be finite".to_owned());
        }

        let c = &self.controller;
        if !finite_pos(c.response_time_s) {
            return bad(
                "controller.response_time_s",
                format!("must be > 0 s, got {}", c.response_time_s),
            );
        }
        for (name, v) in [("kp", c.kp), ("ki", c.ki), ("kd", c.kd)] {
            if let Some(v) = v
                && !finite_nonneg(v)
            {
                return bad(
                    &format!("controller.{name}"),
                    format!("a feedback gain must be finite and >= 0, got {v}"),
                );
            }
        }
        if c.measurement_delay_samples > 1 {
            return bad(
                "controller.measurement_delay_samples",
                format!("must be 0 or 1, got {}", c.measurement_delay_samples),
            );
        }
        if let Some(v) = c.torque_limit_link_nm
            && !finite_pos(v)
        {
            return bad(
                "controller.torque_limit_link_nm",
                format!("must be > 0 N·m, got {v}"),
            );
        }
        let me = &c.model_error;
        if !me.link1_inertia_offset_kgm2.is_finite()
            || self.robot.i1_kgm2 + me.link1_inertia_offset_kgm2 <= 0.0
        {
            return bad(
                "controller.model_error.link1_inertia_offset_kgm2",
                format!(
                    "link 1's inertia in the controller model would be {} kg·m² (must be > 0)",
                    self.robot.i1_kgm2 + me.link1_inertia_offset_kgm2
                ),
            );
        }
        if !finite_pos(me.inertia_scale) {
            return bad(
                "controller.model_error.inertia_scale",
                format!("must be > 0, got {}", me.inertia_scale),
            );
        }

        let l = &self.ilc;
        for (name, v) in [("kp", l.kp), ("kd", l.kd), ("ki", l.ki), ("kc", l.kc)] {
            if !finite_nonneg(v) {
                return bad(
                    &format!("ilc.{name}"),
                    format!("a learning gain must be finite and >= 0, got {v}"),
                );
            }
        }
        for (name, v, used) in [
            ("kd", l.kd, matches!(l.law, LawKind::Pd | LawKind::Pid)),
            ("ki", l.ki, l.law == LawKind::Pid),
        ] {
            if v != 0.0 && !used {
                return bad(
                    &format!("ilc.{name}"),
                    format!(
                        "law \"{}\" has no {name} term (got {v}); choose law = \"pd\" or \"pid\"",
                        l.law.as_str()
                    ),
                );
            }
        }
        for (name, v, ok) in [
            ("error_weight", l.error_weight, finite_pos(l.error_weight)),
            (
                "change_weight",
                l.change_weight,
                finite_pos(l.change_weight),
            ),
            (
                "effort_weight",
                l.effort_weight,
                finite_nonneg(l.effort_weight),
            ),
        ] {
            if !ok {
                return bad(
                    &format!("ilc.{name}"),
                    format!(
                        "a norm-optimal weight must be finite and {} 0, got {v}",
                        if name == "effort_weight" { ">=" } else { ">" }
                    ),
                );
            }
        }
        if l.law == LawKind::NormOptimal && l.kc != 0.0 {
            return bad(
                "ilc.kc",
                format!(
                    "law \"norm_optimal\" has no current-cycle term (got {}); set kc = 0",
                    l.kc
                ),
            );
        }
        let s = &self.simulation;
        if !finite_pos(s.period_s) {
            return bad(
                "simulation.period_s",
                format!("must be > 0 s, got {}", s.period_s),
            );
        }
        if s.iterations == 0 {
            return bad("simulation.iterations", "must be >= 1".to_owned());
        }
        if self.log.sample_every_iterations == 0 {
            return bad("log.sample_every_iterations", "must be >= 1".to_owned());
        }
        if s.substeps == 0 || s.substeps > MAX_SUBSTEPS {
            return bad(
                "simulation.substeps",
                format!("must be 1..={MAX_SUBSTEPS}, got {}", s.substeps),
            );
        }
        match samples_per_cycle(self.trajectory.period_s(), s.period_s) {
            Err(reason) => return bad("simulation.period_s", reason),
            Ok(n) if n > crate::controller::MAX_CYCLE_SAMPLES => {
                return bad(
                    "trajectory",
                    format!(
                        "the cycle of {} s at {} s per sample has {n} samples; the learning \
                         buffers hold at most {}",
                        self.trajectory.period_s(),
                        s.period_s,
                        crate::controller::MAX_CYCLE_SAMPLES
                    ),
                );
            }
            Ok(_) => {}
        }
        let nyquist_hz = 0.5 / s.period_s;
        if let QFilter::Butterworth { cutoff_hz, .. } | QFilter::Gaussian { cutoff_hz } = l.q_filter
            && cutoff_hz.is_finite()
            && cutoff_hz >= nyquist_hz
        {
            return bad(
                "ilc.q_filter",
                format!(
                    "cutoff_hz = {cutoff_hz} must be below the Nyquist frequency {nyquist_hz:.4} Hz \
                     of the period {} s",
                    s.period_s
                ),
            );
        }
        if c.response_time_s < s.period_s {
            return bad(
                "controller.response_time_s",
                format!(
                    "{} s is shorter than the control period {} s: no sampled loop responds \
                     faster than one sample",
                    c.response_time_s, s.period_s
                ),
            );
        }
        let g = crate::controller::gains_of(self);
        if ![g.kp, g.ki, g.kd].iter().all(|v| v.is_finite()) {
            return bad(
                "controller.response_time_s",
                format!(
                    "gives feedback gains that are not finite (kp {}, ki {}, kd {})",
                    g.kp, g.ki, g.kd
                ),
            );
        }
        if let Ok(n) = samples_per_cycle(self.trajectory.period_s(), s.period_s)
            && l.lead_samples as usize >= n
        {
            return bad(
                "ilc.lead_samples",
                format!(
                    "must be below the cycle's {n} samples, got {}",
                    l.lead_samples
                ),
            );
        }
        let ilc_cfg = l.to_ilc(s.period_s);
        let checked = ilc_cfg
            .validate()
            .and_then(|()| ilc::ZeroPhaseFilter::new(l.q_filter, s.period_s).map(|_| ()));
        if let Err(e) = checked {
            return bad(&ilc_field(&e), e.to_string());
        }
        let p = &s.plant;
        for (name, v) in [
            ("viscous_nms_per_rad", p.viscous_nms_per_rad),
            ("coulomb_nm", p.coulomb_nm),
            ("coulomb_smoothing_rad_s", p.coulomb_smoothing_rad_s),
            ("rotor_inertia_kgm2", p.rotor_inertia_kgm2),
            ("noise_std_rad", p.noise_std_rad),
            ("noise_std_rad_s", p.noise_std_rad_s),
        ] {
            if !finite_nonneg(v) {
                return bad(
                    &format!("simulation.plant.{name}"),
                    format!("must be finite and >= 0, got {v}"),
                );
            }
        }
        if let Some(v) = p.motor_torque_limit_nm
            && !finite_pos(v)
        {
            return bad(
                "simulation.plant.motor_torque_limit_nm",
                format!("must be > 0 N·m, got {v}"),
            );
        }
        if let Some(file) = &self.model.file
            && file.as_os_str().is_empty()
        {
            return bad(
                "model.file",
                "must name a URDF or MJCF file (or be left out)".to_owned(),
            );
        }
        if p.one_sample_delay && s.timing == Timing::Continuous {
            return bad(
                "simulation.plant.one_sample_delay",
                "a one-sample delay needs sampled timing (simulation.timing = \"sampled\")"
                    .to_owned(),
            );
        }
        Ok(())
    }

    /// The default configuration as TOML with a comment on every field.
    #[must_use]
    pub fn default_commented_toml() -> String {
        commented_toml(&Self::default())
    }

    /// This configuration as TOML with a comment on every field.
    #[must_use]
    pub fn to_commented_toml(&self) -> String {
        commented_toml(self)
    }
}

/// A TOML parse or type error as one line: the file, line and column, the dotted key and
/// toml's reason (without its multi-line caret diagram).
#[must_use]
pub fn toml_error(text: &str, origin: &str, e: &toml::de::Error) -> Error {
    let (field, line_col) = match e.span() {
        Some(span) => (field_at(text, span.start), Some(line_col(text, span.start))),
        None => (String::new(), None),
    };
    Error::Config(ConfigError {
        origin: origin.to_owned(),
        field,
        line_col,
        reason: e.message().trim().replace('\n', " "),
    })
}

/// Most integrator steps per control period.
pub const MAX_SUBSTEPS: u32 = 10_000;

/// The number of whole control periods in one cycle.
///
/// # Errors
/// A reason string when the cycle is not a whole number of periods (to 1e-9 relative).
pub fn samples_per_cycle(cycle_s: f64, period_s: f64) -> Result<usize, String> {
    fourbar_core::controller::samples_per_cycle(cycle_s, period_s).map_err(|e| e.to_string())
}

/// The dotted config field an `ilc` crate error is about.
fn ilc_field(e: &ilc::IlcError) -> String {
    match e {
        ilc::IlcError::InvalidParameter { name, .. } => match *name {
            "window_iterations" | "window_growth" | "best_factor" | "floor" => {
                format!("ilc.watchdog.{name}")
            }
            "cutoff_hz" | "order" => "ilc.q_filter".to_owned(),
            "ts_s" => "simulation.period_s".to_owned(),
            other => format!("ilc.{other}"),
        },
        ilc::IlcError::KernelTooLong { .. } => "ilc.q_filter".to_owned(),
        ilc::IlcError::CycleLength { .. } => "simulation.period_s".to_owned(),
        _ => "ilc".to_owned(),
    }
}

/// The range of θ1 the cycle commands (both ends of the move).
fn trajectory_range(tr: &IlcCycle) -> (f64, f64) {
    let a = tr.theta0_rad;
    let b = match tr.shape {
        fourbar_core::trajectory::CycleShape::ThereAndBack => tr.thetaf_rad,
        fourbar_core::trajectory::CycleShape::FullRotation => {
            tr.theta0_rad + core::f64::consts::TAU
        }
    };
    (a.min(b), a.max(b))
}

/// The field name carried by a parameter error.
fn param_field(e: &fourbar_core::params::ParamError) -> &'static str {
    use fourbar_core::params::ParamError as P;
    match *e {
        P::NonPositive { field, .. } | P::Negative { field, .. } | P::NonFinite { field, .. } => {
            field
        }
        P::NeverCloses { .. } => "d1_m/d2_m/d3_m/l_m",
        _ => "geometry",
    }
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, col)
}

/// The dotted field name at a byte offset of a TOML document: the last `[table]` header before
/// it plus the key of its line (best effort; an empty key when the offset is on a header).
fn field_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |p| p + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |p| offset + p);
    let line = text[line_start..line_end].trim();
    let mut section = String::new();
    for l in text[..line_start].lines() {
        let t = l.trim();
        if t.starts_with('[') && !t.starts_with("[[") {
            section = t.trim_matches(|c| c == '[' || c == ']').trim().to_owned();
        }
    }
    if line.starts_with('[') {
        return line
            .trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_owned();
    }
    let key = line
        .split('=')
        .next()
        .unwrap_or("")
        .trim()
        .trim_matches('"');
    match (section.is_empty(), key.is_empty()) {
        (true, _) => key.to_owned(),
        (false, true) => section,
        (false, false) => format!("{section}.{key}"),
    }
}

/// Line and column of a dotted key `a.b.c` in a document (header `[a.b]`, then `c = ...`).
fn locate_key(text: &str, dotted: &str) -> Option<(usize, usize)> {
    let (section, key) = dotted.rsplit_once('.').unwrap_or(("", dotted));
    let mut current = String::new();
    let mut offset = 0;
    for l in text.split_inclusive('\n') {
        let t = l.trim();
        if t.starts_with('[') {
            current = t.trim_matches(|c| c == '[' || c == ']').trim().to_owned();
        } else if current == section
            && t.split('=').next().map(str::trim) == Some(key)
            && t.contains('=')
        {
            let col = l.len() - l.trim_start().len();
            return Some(line_col(text, offset + col));
        }
        offset += l.len();
    }
    None
}

/// Comments of every field, by dotted name. Fields missing here are printed with a note, and a
/// unit test fails, so the printed file never goes undocumented silently.
const FIELD_DOCS: &[(&str, &str)] = &[
    (
        "robot",
        "The mechanism: Table 2.1 of the thesis in SI units. The controller's model is built from\n these values (plus controller.model_error), the simulated plant from these plus simulation.plant.",
    ),
    ("robot.d1_m", "Length of link 1 (the actuated crank), m."),
    ("robot.d2_m", "Length of link 2 (the coupler), m."),
    ("robot.d3_m", "Length of link 3 (the rocker), m."),
    (
        "robot.l_m",
        "Distance between the ground pivots O and P = (-l, 0), m.",
    ),
    ("robot.lc1_m", "Centre of mass of link 1 from O, m."),
    ("robot.lc2_m", "Centre of mass of link 2 from B, m."),
    ("robot.lc3_m", "Centre of mass of link 3 from P, m."),
    ("robot.m1_kg", "Mass of link 1, kg."),
    ("robot.m2_kg", "Mass of link 2, kg."),
    ("robot.m3_kg", "Mass of link 3, kg."),
    (
        "robot.i1_kgm2",
        "Inertia of link 1 about its centre of mass, kg·m².",
    ),
    (
        "robot.i2_kgm2",
        "Inertia of link 2 about its centre of mass, kg·m².",
    ),
    (
        "robot.i3_kgm2",
        "Inertia of link 3 about its centre of mass, kg·m².",
    ),
    (
        "robot.transmission_ratio",
        "Motor turns per link turn (1:4 pulley): tau_motor = tau_link / ratio.",
    ),
    (
        "robot.rotor_inertia_kgm2",
        "Rotor and pulley inertia, motor side, kg·m² (reflected by ratio²).",
    ),
    (
        "robot.viscous_nms_per_rad",
        "Viscous friction at joint 1, link side, N·m·s/rad.",
    ),
    (
        "robot.coulomb_nm",
        "Coulomb friction at joint 1, link side, N·m.",
    ),
    (
        "robot.coulomb_smoothing_rad_s",
        "Velocity scale of the smoothed Coulomb friction (tanh), rad/s; 0 = sign function.",
    ),
    (
        "robot.branch",
        "Assembly branch: \"up\" (C above the ground line) or \"down\".",
    ),
    (
        "trajectory",
        "The repeated ILC cycle of thesis 5.1.1: dwell, move theta0 -> thetaf, dwell 2x, move back, dwell.",
    ),
    (
        "trajectory.theta0_rad",
        "Start (and end) angle of link 1, rad.",
    ),
    ("trajectory.thetaf_rad", "Far end of the move, rad."),
    (
        "trajectory.dwell_s",
        "Dwell time td, s (the middle dwell lasts 2·td).",
    ),
    (
        "trajectory.move_s",
        "Duration of each seventh-degree move, s.",
    ),
    (
        "trajectory.shape",
        "\"there_and_back\" (0 -> pi -> 0, the thesis) or \"full_rotation\" (0 -> 2 pi).",
    ),
    (
        "controller",
        "Computed torque (thesis 2.5) with a possibly perturbed model.",
    ),
    (
        "controller.law",
        "\"pid\" (eq 2.84-2.89) or \"pd\" (eq 2.76-2.83).",
    ),
    (
        "controller.response_time_s",
        "Response time Tr, s: PID lambda = 6.27/Tr, Kp = 3 lambda², Ki = lambda³, Kd = 3 lambda.",
    ),
    ("controller.kp", "Optional override of Kp, 1/s²."),
    ("controller.ki", "Optional override of Ki, 1/s³."),
    ("controller.kd", "Optional override of Kd, 1/s."),
    (
        "controller.torque_limit_link_nm",
        "Optional limit of the controller's link-side torque, N·m.",
    ),
    (
        "controller.anti_windup",
        "\"conditional\" (stop integrating while saturated further) or \"none\".",
    ),
    (
        "controller.measurement_delay_samples",
        "Samples the measurement lags (0 or 1); the learner aligns its error with it\n (set to 1 with simulation.plant.one_sample_delay).",
    ),
    (
        "controller.model_error",
        "How the controller's model differs from the plant.",
    ),
    (
        "controller.model_error.link1_inertia_offset_kgm2",
        "Added to I1 in the controller's model, kg·m² (thesis 5.1.2: 0.001; 0 = exact).",
    ),
    (
        "controller.model_error.inertia_scale",
        "Multiplies the controller model's reduced inertia and bias (0.5 / 1.5 = -50 % / +50 %).",
    ),
    (
        "ilc",
        "The learning law (crates/ilc): a_{k+1} = Q(a_k + L e_k), e = desired - measured angle.",
    ),
    (
        "ilc.law",
        "\"none\", \"p\" (eq 4.1), \"pd\" (eq 4.3), \"pid\" (eq 1.2) or \"norm_optimal\"\n (minimises q|e_k+1|² + r|a_k+1 - a_k|² + s|a_k+1|² on the controller's model of the loop;\n kp and q_filter unused); gains a law lacks must be 0.",
    ),
    (
        "ilc.kp",
        "Proportional learning gain (rad/rad serial, N·m/rad parallel).",
    ),
    (
        "ilc.kd",
        "Derivative learning gain: s for measured_velocity_error/backward_difference/central_difference,\n dimensionless for per_sample_difference.",
    ),
    (
        "ilc.ki",
        "Integral learning gain, 1/s (integral restarts every cycle).",
    ),
    (
        "ilc.kc",
        "Current-cycle (CITE) gain on the latest error of the running cycle (0 = off).",
    ),
    (
        "ilc.error_weight",
        "norm_optimal: q > 0, weight on the next cycle's error, 1/rad² (only r/q and s/q matter).",
    ),
    (
        "ilc.change_weight",
        "norm_optimal: r > 0, weight on the change of correction per cycle; larger = slower,\n more robust to model error and noise (correction units⁻²).",
    ),
    (
        "ilc.effort_weight",
        "norm_optimal: s >= 0, weight on the size of the correction (0 = learn to zero error).",
    ),
    (
        "ilc.norm_optimal_feedback",
        "norm_optimal: apply the optimal change during the cycle from the measured state\n (v - k·(x_now - x_last_cycle)), robust to model error; with serial_position or parallel_torque\n injection and no measurement delay (otherwise the change is computed between cycles).",
    ),
    (
        "ilc.derivative",
        "\"measured_velocity_error\", \"backward_difference\", \"central_difference\" or \"per_sample_difference\".",
    ),
    (
        "ilc.lead_samples",
        "Phase lead m: learn from e(t + m·Ts), samples.",
    ),
    (
        "ilc.injection",
        "\"serial_position\", \"serial_full\" (position + consistent velocity and acceleration)\n or \"parallel_torque\" (correction in N·m added to the computed torque).",
    ),
    (
        "ilc.q_filter",
        "Zero-phase low-pass Q applied to the correction between cycles: \"none\",\n { butterworth = { cutoff_hz, order } } or { gaussian = { cutoff_hz } }.",
    ),
    (
        "ilc.q_filter.butterworth",
        "Butterworth run forward and backward (zero phase).",
    ),
    (
        "ilc.q_filter.butterworth.cutoff_hz",
        "-3 dB frequency of the zero-phase response, Hz (below 1/(2·period_s)).",
    ),
    (
        "ilc.q_filter.butterworth.order",
        "One-way filter order: 2, 4, 6 or 8.",
    ),
    ("ilc.q_filter.gaussian", "Symmetric Gaussian FIR."),
    ("ilc.q_filter.gaussian.cutoff_hz", "-3 dB frequency, Hz."),
    (
        "ilc.edge",
        "\"periodic\" (the cycle repeats: continuous operation) or \"hold\" (ends extended by their values).",
    ),
    (
        "ilc.watchdog",
        "Detects growth of the error and freezes or rolls back the learning.",
    ),
    ("ilc.watchdog.enabled", "Watch the error."),
    ("ilc.watchdog.watched", "\"rms\", \"peak\" or \"both\"."),
    (
        "ilc.watchdog.window_iterations",
        "W: compare each iteration with the one W iterations earlier (1..64).",
    ),
    (
        "ilc.watchdog.window_growth",
        "Growth over the window that triggers (> 1).",
    ),
    (
        "ilc.watchdog.best_factor",
        "Growth over the best value so far that triggers (> 1).",
    ),
    (
        "ilc.watchdog.floor",
        "Errors at or below this, rad, never trigger (round-off, sensor resolution, noise).",
    ),
    (
        "ilc.watchdog.action",
        "\"freeze\" (keep the correction) or \"rollback\" (restore the best one); both stop learning.",
    ),
    ("simulation", "The simulated experiment."),
    (
        "simulation.iterations",
        "Number of ILC iterations (cycles).",
    ),
    (
        "simulation.period_s",
        "Control (sample) period Ts, s; the cycle must be a whole number of periods.",
    ),
    (
        "simulation.integrator",
        "\"rk4\" or \"rk8\" (8th-order fixed-step Runge-Kutta).",
    ),
    (
        "simulation.substeps",
        "Integrator steps per control period.",
    ),
    (
        "simulation.timing",
        "\"sampled\" (torque held over the period) or \"continuous\" (evaluated at every integrator stage).",
    ),
    (
        "simulation.operation",
        "\"continuous\" (state and integral carry over) or \"reset\" (every cycle from rest).",
    ),
    (
        "simulation.plant",
        "Plant effects the controller's model does not know.",
    ),
    (
        "simulation.plant.viscous_nms_per_rad",
        "Extra viscous friction, link side, N·m·s/rad.",
    ),
    (
        "simulation.plant.coulomb_nm",
        "Extra Coulomb friction, link side, N·m.",
    ),
    (
        "simulation.plant.coulomb_smoothing_rad_s",
        "Velocity scale of the plant's tanh Coulomb friction, rad/s (when robot's is 0).",
    ),
    (
        "simulation.plant.rotor_inertia_kgm2",
        "Extra rotor inertia, motor side, kg·m².",
    ),
    (
        "simulation.plant.encoder_counts_per_rev",
        "Encoder counts per motor revolution (0 = no quantisation).",
    ),
    (
        "simulation.plant.noise_std_rad",
        "Noise on the measured angle, standard deviation, rad.",
    ),
    (
        "simulation.plant.noise_std_rad_s",
        "Noise on the measured velocity, standard deviation, rad/s.",
    ),
    ("simulation.plant.seed", "Seed of the noise generator."),
    (
        "simulation.plant.one_sample_delay",
        "The controller sees the previous sample's measurement (sampled timing only).",
    ),
    (
        "simulation.plant.motor_torque_limit_nm",
        "Optional motor torque saturation, motor side, N·m (the thesis motor: 0.128 nominal).",
    ),
    (
        "model",
        "A mechanism file to use instead of the hand-derived four-bar (thesis chapter 3, 6.2.1).\n \
         With model.file set, the plant and the controller are both the model imported from the\n \
         file (as `fourbar validate-model` checks it): its geometry, masses, inertias, joint\n \
         friction and transmission ratio replace the robot section's; the robot section's\n \
         viscous/Coulomb friction, rotor inertia and Coulomb smoothing still apply on the input\n \
         joint, simulation.plant adds its effects to the plant and controller.model_error\n \
         perturbs the controller (the offset goes on the input link). `--model FILE` overrides it.",
    ),
    (
        "model.file",
        "Optional URDF or MJCF file, relative to this configuration file's directory.",
    ),
    ("log", "Run logs (MCAP)."),
    ("log.enabled", "Write a log of each simulate run."),
    ("log.directory", "Directory of the logs."),
    (
        "log.per_sample",
        "Log per-sample channels, not only per-iteration metrics.",
    ),
    (
        "log.sample_every_iterations",
        "Log the samples of iteration 1, of multiples of this, and of the last (1 = all).",
    ),
];

/// Optional fields that are absent from the default and printed commented out, with an example.
const OPTIONAL_EXAMPLES: &[(&str, &str)] = &[
    ("controller.kp", "1887.0192"),
    ("controller.ki", "15775.480512"),
    ("controller.kd", "75.24"),
    ("controller.torque_limit_link_nm", "0.512"),
    ("simulation.plant.motor_torque_limit_nm", "0.128"),
    ("model.file", "\"fourbar.urdf\""),
];

fn doc_of(dotted: &str) -> Option<&'static str> {
    FIELD_DOCS
        .iter()
        .find(|(k, _)| *k == dotted)
        .map(|(_, d)| *d)
}

fn comment(out: &mut String, text: &str) {
    for l in text.lines() {
        let _ = writeln!(out, "#{}{}", if l.starts_with(' ') { "" } else { " " }, l);
    }
}

/// Writes `cfg` as TOML with the comments of [`FIELD_DOCS`].
fn commented_toml(cfg: &Config) -> String {
    let mut out = String::from(
        "# fourbar experiment configuration. Every field is optional: an absent field takes the\n\
         # value shown here (the thesis scenario). Units are SI; names carry them.\n",
    );
    let value = toml::Table::try_from(cfg).unwrap_or_default();
    write_table(&mut out, "", &value);
    out
}

fn write_table(out: &mut String, prefix: &str, table: &toml::Table) {
    let (plain, nested): (Vec<_>, Vec<_>) = table.iter().partition(|(_, v)| !v.is_table());
    for (k, v) in &plain {
        let dotted = if prefix.is_empty() {
            (*k).clone()
        } else {
            format!("{prefix}.{k}")
        };
        comment(out, doc_of(&dotted).unwrap_or("(undocumented field)"));
        let _ = writeln!(out, "{k} = {v}");
    }
    // Optional fields absent from the serialised default: print them commented out.
    for (dotted, example) in OPTIONAL_EXAMPLES {
        if let Some((section, key)) = dotted.rsplit_once('.')
            && section == prefix
            && !table.contains_key(key)
        {
            comment(out, doc_of(dotted).unwrap_or("(undocumented field)"));
            let _ = writeln!(out, "# {key} = {example}");
        }
    }
    for (k, v) in nested {
        let dotted = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        if let Some(t) = v.as_table() {
            out.push('\n');
            comment(out, doc_of(&dotted).unwrap_or("(undocumented section)"));
            let _ = writeln!(out, "[{dotted}]");
            write_table(out, &dotted, t);
        }
    }
}

/// One line describing the experiment's choices.
#[must_use]
pub fn describe(cfg: &Config) -> String {
    let l = &cfg.ilc;
    let q = match l.q_filter {
        QFilter::None => "no Q filter".to_owned(),
        QFilter::Butterworth { cutoff_hz, order } => {
            format!("zero-phase Butterworth Q (order {order}, {cutoff_hz} Hz)")
        }
        QFilter::Gaussian { cutoff_hz } => format!("zero-phase Gaussian Q ({cutoff_hz} Hz)"),
    };
    format!(
        "law {} (kp {}, kd {}, ki {}, lead {}), {:?} injection, {q}, {:?} derivative; \
         {:?} timing, {:?} at {} s x {} substeps, {:?} operation; controller model: I1 {:+} kg·m², \
         inertia x{}",
        l.law.as_str(),
        l.kp,
        l.kd,
        l.ki,
        l.lead_samples,
        l.injection,
        l.derivative,
        cfg.simulation.timing,
        cfg.simulation.integrator,
        cfg.simulation.period_s,
        cfg.simulation.substeps,
        cfg.simulation.operation,
        cfg.controller.model_error.link1_inertia_offset_kgm2,
        cfg.controller.model_error.inertia_scale,
    ) + &match &cfg.model.file {
        Some(f) => format!("; model imported from {}", f.display()),
        None => String::new(),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn default_toml_round_trips_and_every_field_is_documented() {
        let text = Config::default_commented_toml();
        assert!(!text.contains("undocumented"), "{text}");
        let back = Config::from_toml_str(&text, "default").unwrap();
        let a = toml::to_string(&back).unwrap();
        let b = toml::to_string(&Config::default()).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn empty_file_is_the_default() {
        let cfg = Config::from_toml_str("", "empty").unwrap();
        assert_eq!(
            toml::to_string(&cfg).unwrap(),
            toml::to_string(&Config::default()).unwrap()
        );
    }

    #[test]
    fn unknown_key_names_field_line_and_column() {
        let text = "[simulation]\niterations = 3\nbogus = 1\n";
        let e = Config::from_toml_str(text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.toml:3:1:"), "{e}");
        assert!(e.contains("simulation.bogus"), "{e}");
        assert!(e.contains("unknown field"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let text = "[ilc]\nkp = \"big\"\n";
        let e = Config::from_toml_str(text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ilc.kp"), "{e}");
        assert!(e.starts_with("x.toml:2:"), "{e}");
    }

    #[test]
    fn negative_period_is_rejected_with_its_line() {
        let text = "[simulation]\n\nperiod_s = -0.001\n";
        let e = Config::from_toml_str(text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("simulation.period_s"), "{e}");
        assert!(e.starts_with("x.toml:3:1:"), "{e}");
    }

    #[test]
    fn cycle_must_fit_whole_samples() {
        assert_eq!(samples_per_cycle(3.0, 0.001), Ok(3000));
        assert!(samples_per_cycle(3.0, 0.0007).is_err());
        assert!(samples_per_cycle(3.0, 0.0).is_err());
    }

    #[test]
    fn field_at_finds_section_and_key() {
        let text = "[a]\nx = 1\n[b.c]\n  y = 2\n";
        let off = text.find("y").unwrap();
        assert_eq!(field_at(text, off), "b.c.y");
        assert_eq!(line_col(text, off), (4, 3));
        assert_eq!(locate_key(text, "b.c.y"), Some((4, 3)));
        assert_eq!(locate_key(text, "a.x"), Some((2, 1)));
    }
}
