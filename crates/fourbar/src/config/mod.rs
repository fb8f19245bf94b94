//! The experiment configuration: one TOML file with the sections `robot`, `trajectory`,
//! `controller`, `ilc`, `simulation` and `log`. Every section rejects unknown keys and every field
//! has a default, so an empty file is the thesis scenario and `fourbar config` prints the whole
//! default file with a comment on each field.
//!
//! The types are here; [`validate`](Config::validate) checks what they cannot; `locate` finds a
//! field's line in a file for error messages; `commented` writes the commented file, whose
//! comments are the doc comments below (through their derived JSON schema, [`config_schema`]).

mod commented;
mod locate;
mod validate;

use std::path::Path;

use fourbar_core::params::RobotParams;
use fourbar_core::trajectory::IlcCycle;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::error::Error;
pub use commented::config_schema;
pub use fourbar_core::Integrator;
pub use ilc::{Derivative, Edge, Injection, QFilter, WatchdogAction, WatchdogConfig};
pub use locate::toml_error;
pub use validate::{MAX_SUBSTEPS, samples_per_cycle};

/// The whole configuration of one experiment.
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The mechanism: Table 2.1 of the thesis in SI units. The controller's model is built from
    /// these values (plus `controller.model_error`), the simulated plant from these plus
    /// `simulation.plant`.
    pub robot: RobotParams,
    /// The repeated ILC cycle of thesis 5.1.1: dwell td at theta0, move to thetaf, dwell 2·td,
    /// move back, dwell td.
    pub trajectory: IlcCycle,
    /// Computed torque (thesis 2.5) with a possibly perturbed model.
    pub controller: ControllerConfig,
    /// The learning law (crates/ilc): a_{k+1} = Q(a_k + L e_k), e = desired − measured angle.
    pub ilc: IlcSection,
    /// The simulated experiment: iterations, timing, integrator, plant effects.
    pub simulation: SimulationConfig,
    /// Run logs (MCAP).
    pub log: LogConfig,
    /// A mechanism file to use instead of the hand-derived four-bar (thesis chapter 3, 6.2.1).
    /// With `model.file` set, the plant and the controller are both the model imported from
    /// the file (as `fourbar validate-model` checks it): its geometry, masses, inertias, joint
    /// friction and transmission ratio replace the robot section's; the robot section's
    /// viscous and Coulomb friction, rotor inertia and Coulomb smoothing still apply on the
    /// input joint, `simulation.plant` adds its effects to the plant and
    /// `controller.model_error` perturbs the controller (the offset goes on the input link).
    /// `--model FILE` overrides it.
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
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ModelFileConfig {
    /// Optional URDF (`<robot>`) or MJCF (`<mujoco>`) file, relative to this configuration
    /// file's directory. Absent: the hand-derived four-bar of `robot`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = &"fourbar.urdf")]
    pub file: Option<std::path::PathBuf>,
}

/// Which computed-torque law (thesis 2.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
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
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// PID (eq 2.84–2.89) or PD (eq 2.76–2.83) computed torque.
    pub law: CtLaw,
    /// Closed-loop response time Tr, s; the gains follow from it (PID: λ = 6.27/Tr,
    /// Kp = 3λ², Ki = λ³, Kd = 3λ; thesis 2.88–2.89).
    pub response_time_s: f64,
    /// Optional override of the proportional gain Kp, 1/s² (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = 1887.0192)]
    pub kp: Option<f64>,
    /// Optional override of the integral gain Ki, 1/s³ (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = 15775.480512)]
    pub ki: Option<f64>,
    /// Optional override of the derivative gain Kd, 1/s (absent: from the response time).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = 75.24)]
    pub kd: Option<f64>,
    /// Optional link-side torque limit of the controller output, N·m (absent: no limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = 0.512)]
    pub torque_limit_link_nm: Option<f64>,
    /// Integrator anti-windup when the output saturates.
    pub anti_windup: AntiWindup,
    /// Samples by which the measurement lags the plant (a drive's transport delay), 0 or 1:
    /// the learner then compares each measurement with the desired trajectory that many
    /// samples earlier, so it learns the tracking error rather than the lag (set 1 with
    /// `simulation.plant.one_sample_delay`).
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
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ModelErrorConfig {
    /// Added to link 1's inertia I1 in the controller's model, kg·m² (thesis 5.1.2: 0.001;
    /// 0 = exact).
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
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
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct IlcSection {
    /// The learning law: none, P-type (eq 4.1), PD-type (eq 4.3), PID-type (eq 1.2) or
    /// norm-optimal (minimises q‖e_{k+1}‖² + r‖a_{k+1} − a_k‖² + s‖a_{k+1}‖² on the
    /// controller's model of the loop; `kp` and `q_filter` unused). Gains a law lacks must be 0.
    pub law: LawKind,
    /// Proportional learning gain (rad/rad for serial injection, N·m/rad for parallel).
    pub kp: f64,
    /// Derivative learning gain: s for measured_velocity_error, backward_difference and
    /// central_difference; dimensionless for per_sample_difference.
    pub kd: f64,
    /// Integral learning gain, 1/s (the integral restarts every cycle).
    pub ki: f64,
    /// Current-cycle (CITE) gain on the latest error of the running cycle (0 = off).
    pub kc: f64,
    /// norm_optimal: q > 0, weight on the next cycle's error ‖e_{k+1}‖², 1/rad² (only r/q and
    /// s/q matter).
    pub error_weight: f64,
    /// norm_optimal: r > 0, weight on the change of correction ‖a_{k+1} − a_k‖² per cycle,
    /// 1/(correction unit)²; larger is slower and more robust to model error and noise.
    pub change_weight: f64,
    /// norm_optimal: s ≥ 0, weight on the size of the correction ‖a_{k+1}‖², 1/(correction
    /// unit)² (0 = learn to zero error).
    pub effort_weight: f64,
    /// norm_optimal: apply the optimal change during the cycle from the measured state
    /// (v − k·(x_now − x_last_cycle)), robust to model error; with serial_position or
    /// parallel_torque injection and no measurement delay (otherwise the change is computed
    /// between cycles).
    pub norm_optimal_feedback: bool,
    /// How ė is taken for pd and pid.
    pub derivative: Derivative,
    /// Phase lead m: learn from e(t + m·Ts), samples (0 = none).
    pub lead_samples: u32,
    /// Where the correction enters: the position reference, the whole reference (position
    /// plus consistent velocity and acceleration), or the torque (N·m, added to the computed
    /// torque).
    pub injection: Injection,
    /// Zero-phase low-pass Q applied to the correction between cycles.
    pub q_filter: QFilter,
    /// How the cycle is extended past its ends (filters, lead, differences): periodic (the
    /// cycle repeats, continuous operation) or hold (ends extended by their values).
    pub edge: Edge,
    /// The convergence watchdog: detects growth of the error and freezes or rolls back the
    /// learning.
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Operation {
    /// Plant state and PID integral carry over from one cycle to the next (thesis 600-s run).
    #[default]
    Continuous,
    /// Every cycle starts from rest at the initial setpoint with a zero integral.
    Reset,
}

/// Effects of the simulated plant that the controller's model does not know.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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
    /// Optional motor torque saturation, motor side, N·m (absent: none; the thesis motor's
    /// nominal torque is 0.128 N·m).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = 0.128)]
    pub motor_torque_limit_nm: Option<f64>,
    /// Optional robot of the plant alone (a whole `[robot]` table: its absent fields take
    /// Table 2.1's values, not the `robot` section's). Absent: the plant is the `robot`
    /// section. The controller always uses `robot` (with `controller.model_error`), so a plant
    /// whose masses, inertias or friction differ from the controller's model is set here; the
    /// effects above still add to it. Used by `simulate`, `run --drive sim` and the virtual
    /// drive; ignored with `model.file`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schemars(example = serde_json::json!({"m2_kg": 0.1494, "viscous_nms_per_rad": 0.004}))]
    pub robot: Option<RobotParams>,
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
            robot: None,
        }
    }
}

/// The simulated experiment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationConfig {
    /// Number of ILC iterations (cycles).
    pub iterations: u32,
    /// Control (sample) period Ts, s; the cycle must be a whole number of periods.
    pub period_s: f64,
    /// Fixed-step integrator of the plant: Runge–Kutta of order 4 or 8.
    pub integrator: Integrator,
    /// Integrator steps per control period.
    pub substeps: u32,
    /// Sampled (torque held over the period) or continuous (evaluated at every integrator
    /// stage) controller timing.
    pub timing: Timing,
    /// Continuous operation (state and integral carry over) or reset (every cycle from rest).
    pub operation: Operation,
    /// Plant effects the controller's model does not know.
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Write an MCAP log of each simulate run.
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

/// The thesis motor's nominal torque, motor side, N·m (thesis 5.1.1).
pub const THESIS_MOTOR_NOMINAL_NM: f64 = 0.128;

impl Config {
    /// The link-side torque a run is limited to, N·m, for a transmission of
    /// `transmission_ratio`: the controller's limit, else the plant motor's limit through the
    /// transmission, else the thesis motor's nominal torque through it.
    #[must_use]
    pub fn torque_limit_link_nm(&self, transmission_ratio: f64) -> f64 {
        self.controller
            .torque_limit_link_nm
            .or(self
                .simulation
                .plant
                .motor_torque_limit_nm
                .map(|m| m * transmission_ratio))
            .unwrap_or(THESIS_MOTOR_NOMINAL_NM * transmission_ratio)
    }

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
                c.line_col = locate::locate_key(text, &c.field);
            }
            e
        })?;
        Ok(cfg)
    }

    /// The default configuration as TOML with a comment on every field.
    #[must_use]
    pub fn default_commented_toml() -> String {
        commented::commented_toml(&Self::default())
    }

    /// This configuration as TOML with a comment on every field.
    #[must_use]
    pub fn to_commented_toml(&self) -> String {
        commented::commented_toml(self)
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
        assert!(!text.contains("(undocumented)"), "{text}");
        assert!(!text.contains("(no example)"), "{text}");
        let back = Config::from_toml_str(&text, "default").unwrap();
        let a = toml::to_string(&back).unwrap();
        let b = toml::to_string(&Config::default()).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn commented_toml_of_any_configuration_reads_back() {
        let mut cfg = Config::default();
        cfg.controller.kp = Some(100.0);
        cfg.ilc.q_filter = QFilter::Gaussian { cutoff_hz: 5.0 };
        cfg.simulation.plant.motor_torque_limit_nm = Some(0.1);
        let text = cfg.to_commented_toml();
        let back = Config::from_toml_str(&text, "commented").unwrap();
        assert_eq!(
            toml::to_string(&back).unwrap(),
            toml::to_string(&cfg).unwrap()
        );
        // A present optional field is a value with its doc, no longer a commented example.
        assert!(text.contains("# Optional override of the proportional gain Kp"));
        assert!(
            text.contains("\nkp = 100.0\n") && !text.contains("# kp = "),
            "{text}"
        );
        assert!(
            text.contains("[ilc.q_filter.gaussian]\n# −3 dB frequency"),
            "{text}"
        );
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
}
