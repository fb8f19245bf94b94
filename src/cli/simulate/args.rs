//! The flags of `fourbar simulate` and the configuration they make.

use std::path::PathBuf;

use clap::Args;

use super::super::parse_enum;
use fourbar::config::{
    Config, CtLaw, Derivative, Edge, Injection, LawKind, Operation, QFilter, Timing, WatchdogAction,
};
use fourbar::error::Error;
use fourbar_core::Integrator;

/// Arguments of `fourbar simulate`: every field of the configuration that an experiment varies,
/// as a flag that overrides the file (or the default).
#[derive(Debug, Default, Args)]
pub struct SimulateArgs {
    /// Configuration file; flags override its values.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Mechanism file (URDF `<robot>` or MJCF `<mujoco>`, told apart by the root element) for
    /// both the simulated plant and the controller, instead of the hand-derived four-bar
    /// (thesis 6.2.1); overrides the configuration's `model.file`. Plant effects and the
    /// controller's model error apply to it as to the hand model.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Number of ILC iterations (cycles).
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Control period, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub period_s: Option<f64>,
    /// Integrator: rk4 or rk8.
    #[arg(long, value_parser = parse_enum::<Integrator>)]
    pub integrator: Option<Integrator>,
    /// Integrator steps per control period.
    #[arg(long)]
    pub substeps: Option<u32>,
    /// Controller timing: sampled or continuous.
    #[arg(long, value_parser = parse_enum::<Timing>)]
    pub timing: Option<Timing>,
    /// Operation: continuous (state carries over) or reset (every cycle from rest).
    #[arg(long, value_parser = parse_enum::<Operation>)]
    pub operation: Option<Operation>,

    /// Computed-torque law: pid or pd.
    #[arg(long, value_parser = parse_enum::<CtLaw>)]
    pub ct_law: Option<CtLaw>,
    /// Computed-torque response time Tr, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub response_time_s: Option<f64>,
    /// Overrides the computed-torque Kp, 1/s².
    #[arg(long, allow_negative_numbers = true)]
    pub ct_kp: Option<f64>,
    /// Overrides the computed-torque Ki, 1/s³.
    #[arg(long, allow_negative_numbers = true)]
    pub ct_ki: Option<f64>,
    /// Overrides the computed-torque Kd, 1/s.
    #[arg(long, allow_negative_numbers = true)]
    pub ct_kd: Option<f64>,
    /// Controller link-side torque limit, N·m.
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub torque_limit_nm: Option<f64>,
    /// Added to link 1's inertia in the controller's model, kg·m² (thesis: 0.001; 0 = exact).
    #[arg(long, value_name = "KGM2", allow_negative_numbers = true)]
    pub inertia_offset_kgm2: Option<f64>,
    /// Scale of the controller model's inertia (0.5 = −50 %, 1.5 = +50 %).
    #[arg(long, allow_negative_numbers = true)]
    pub inertia_scale: Option<f64>,

    /// Learning law: none, p, pd or pid.
    #[arg(long, value_parser = parse_enum::<LawKind>)]
    pub law: Option<LawKind>,
    /// Proportional learning gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kp: Option<f64>,
    /// Derivative learning gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kd: Option<f64>,
    /// Integral learning gain, 1/s.
    #[arg(long, allow_negative_numbers = true)]
    pub ki: Option<f64>,
    /// Current-cycle (CITE) gain.
    #[arg(long, allow_negative_numbers = true)]
    pub kc: Option<f64>,
    /// Error derivative: measured_velocity_error, backward_difference, central_difference or
    /// per_sample_difference.
    #[arg(long, value_parser = parse_enum::<Derivative>)]
    pub derivative: Option<Derivative>,
    /// Phase lead, samples.
    #[arg(long)]
    pub lead_samples: Option<u32>,
    /// Injection: serial_position, serial_full or parallel_torque.
    #[arg(long, value_parser = parse_enum::<Injection>)]
    pub injection: Option<Injection>,
    /// Zero-phase Butterworth Q filter cutoff, Hz (0 = no Q filter).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub q_cutoff_hz: Option<f64>,
    /// Butterworth order of the Q filter (2, 4, 6, 8).
    #[arg(long)]
    pub q_order: Option<u8>,
    /// Cycle edge handling: periodic or hold.
    #[arg(long, value_parser = parse_enum::<Edge>)]
    pub edge: Option<Edge>,
    /// Switch the convergence watchdog off.
    #[arg(long)]
    pub no_watchdog: bool,
    /// Errors at or below this never trigger the watchdog, rad.
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub watchdog_floor: Option<f64>,
    /// Watchdog action: freeze or rollback.
    #[arg(long, value_parser = parse_enum::<WatchdogAction>)]
    pub watchdog_action: Option<WatchdogAction>,

    /// Plant viscous friction (unknown to the controller), N·m·s/rad.
    #[arg(long, allow_negative_numbers = true)]
    pub viscous_nms_per_rad: Option<f64>,
    /// Plant Coulomb friction (unknown to the controller), N·m.
    #[arg(long, allow_negative_numbers = true)]
    pub coulomb_nm: Option<f64>,
    /// Plant rotor inertia (unknown to the controller), motor side, kg·m².
    #[arg(long, allow_negative_numbers = true)]
    pub rotor_inertia_kgm2: Option<f64>,
    /// Encoder counts per motor revolution (0 = no quantisation).
    #[arg(long)]
    pub encoder_counts: Option<u32>,
    /// Angle measurement noise, standard deviation, rad.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_std_rad: Option<f64>,
    /// Velocity measurement noise, standard deviation, rad/s.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_std_rad_s: Option<f64>,
    /// Noise seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// The controller sees the previous sample's measurement (and its learner is told so).
    #[arg(long)]
    pub one_sample_delay: bool,
    /// Motor torque saturation, motor side, N·m.
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub motor_torque_limit_nm: Option<f64>,

    /// Write one row per iteration to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub metrics_csv: Option<PathBuf>,
    /// Do not write an MCAP log.
    #[arg(long)]
    pub no_log: bool,
    /// Directory of the MCAP log.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Log only per-iteration metrics, no per-sample channels.
    #[arg(long)]
    pub no_samples: bool,
    /// Write the log's chunks uncompressed: about 1.5 times the file size, less of the writer
    /// thread's time (LZ4 is most of it).
    #[arg(long)]
    pub log_uncompressed: bool,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR (default
    /// 127.0.0.1:8765: loopback only unless another address is named), with the log's
    /// channels; open it in Foxglove or Lichtblick as a "Foxglove WebSocket" connection. The
    /// log's records go to it, so it needs the log (not with --no-log) and shows the
    /// iterations the log samples (log.sample_every_iterations).
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = fourbar::log::live::DEFAULT_ADDR,
        conflicts_with = "no_log"
    )]
    pub foxglove: Option<String>,
    /// Pace the simulation at F times real time (1: robot time runs as the wall clock; 2:
    /// twice as fast). Default: real time with --foxglove (unpaced, the run would be over
    /// before a viewer connects, and a client receives more than it can draw and drops most of
    /// it), as fast as possible without it. The results do not depend on it.
    #[arg(long, value_name = "F", allow_negative_numbers = true)]
    pub realtime_factor: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

impl SimulateArgs {
    /// Applies the flags to `cfg`.
    pub fn apply(&self, cfg: &mut Config) {
        fourbar::models::apply_flag(cfg, self.model.as_deref());
        let s = &mut cfg.simulation;
        set(&mut s.iterations, self.iterations);
        set(&mut s.period_s, self.period_s);
        set(&mut s.integrator, self.integrator);
        set(&mut s.substeps, self.substeps);
        set(&mut s.timing, self.timing);
        set(&mut s.operation, self.operation);
        let p = &mut s.plant;
        set(&mut p.viscous_nms_per_rad, self.viscous_nms_per_rad);
        set(&mut p.coulomb_nm, self.coulomb_nm);
        set(&mut p.rotor_inertia_kgm2, self.rotor_inertia_kgm2);
        set(&mut p.encoder_counts_per_rev, self.encoder_counts);
        set(&mut p.noise_std_rad, self.noise_std_rad);
        set(&mut p.noise_std_rad_s, self.noise_std_rad_s);
        set(&mut p.seed, self.seed);
        if self.one_sample_delay {
            // The delay is a property of the drive the controller is told about.
            p.one_sample_delay = true;
            cfg.controller.measurement_delay_samples = 1;
        }
        if self.motor_torque_limit_nm.is_some() {
            p.motor_torque_limit_nm = self.motor_torque_limit_nm;
        }
        let c = &mut cfg.controller;
        set(&mut c.law, self.ct_law);
        set(&mut c.response_time_s, self.response_time_s);
        for (dst, v) in [
            (&mut c.kp, self.ct_kp),
            (&mut c.ki, self.ct_ki),
            (&mut c.kd, self.ct_kd),
        ] {
            if v.is_some() {
                *dst = v;
            }
        }
        if self.torque_limit_nm.is_some() {
            c.torque_limit_link_nm = self.torque_limit_nm;
        }
        set(
            &mut c.model_error.link1_inertia_offset_kgm2,
            self.inertia_offset_kgm2,
        );
        set(&mut c.model_error.inertia_scale, self.inertia_scale);
        let l = &mut cfg.ilc;
        set(&mut l.law, self.law);
        set(&mut l.kp, self.kp);
        set(&mut l.kd, self.kd);
        set(&mut l.ki, self.ki);
        set(&mut l.kc, self.kc);
        set(&mut l.derivative, self.derivative);
        set(&mut l.lead_samples, self.lead_samples);
        set(&mut l.injection, self.injection);
        set(&mut l.edge, self.edge);
        match (self.q_cutoff_hz, self.q_order, l.q_filter) {
            (Some(0.0), _, _) => l.q_filter = QFilter::None,
            (Some(cutoff_hz), order, QFilter::Butterworth { order: o, .. }) => {
                l.q_filter = QFilter::Butterworth {
                    cutoff_hz,
                    order: order.unwrap_or(o),
                };
            }
            (Some(cutoff_hz), order, _) => {
                l.q_filter = QFilter::Butterworth {
                    cutoff_hz,
                    order: order.unwrap_or(2),
                };
            }
            (None, Some(order), QFilter::Butterworth { cutoff_hz, .. }) => {
                l.q_filter = QFilter::Butterworth { cutoff_hz, order };
            }
            _ => {}
        }
        if self.no_watchdog {
            l.watchdog.enabled = false;
        }
        set(&mut l.watchdog.action, self.watchdog_action);
        set(&mut l.watchdog.floor, self.watchdog_floor);
        if self.no_samples {
            cfg.log.per_sample = false;
        }
        if self.no_log {
            cfg.log.enabled = false;
        }
        if let Some(d) = &self.log_dir {
            cfg.log.directory = d.display().to_string();
        }
    }
}

fn set<T: Copy>(dst: &mut T, v: Option<T>) {
    if let Some(v) = v {
        *dst = v;
    }
}

/// The configuration of a command line: the file (validated as the file), then the flags
/// (validated as the command line).
///
/// # Errors
/// The first invalid value, naming the file or "command line".
pub fn effective_config(args: &SimulateArgs) -> Result<Config, Error> {
    let mut cfg = super::super::load_config(args.config.as_deref())?;
    args.apply(&mut cfg);
    // As `--law p --kd 0.5` is refused: a learning gain the chosen law does not use.
    if cfg.ilc.law == LawKind::None {
        for (flag, v) in [("kp", args.kp), ("kd", args.kd), ("ki", args.ki)] {
            if let Some(v) = v
                && v != 0.0
            {
                return Err(Error::flag(
                    flag,
                    format!("law \"none\" has no {flag} term (got {v}); choose --law p, pd or pid"),
                ));
            }
        }
    }
    cfg.validate().map_err(|mut e| {
        if let Error::Config(c) = &mut e {
            c.origin = "command line".to_owned();
        }
        e
    })?;
    Ok(cfg)
}
