//! `fourbar inverse-dynamics`: the torque one ILC cycle needs (the data of the thesis's Fig 5.4).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use clap::Args;
use fourbar_core::{Model, Trajectory};
use prototype::PlanarModel;
use prototype::description::JointKind;

use super::Output;
use fourbar::config::{Config, samples_per_cycle};
use fourbar::error::{ConfigError, Error};
use fourbar::models::AnyModel;

/// Arguments of `fourbar inverse-dynamics`.
#[derive(Debug, Default, Args)]
pub struct InverseDynamicsArgs {
    /// Configuration file (robot, trajectory and model sections are used).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Mechanism file (URDF or MJCF) to evaluate instead of the hand-derived four-bar;
    /// overrides the configuration's `model.file`. The columns keep their names: theta2 is the
    /// angle, relative to the input link, of the link on the joint mounted on the input link;
    /// theta3 the absolute angle of the link on the other movable joint (the first in model
    /// order), so for a four-bar file they are the thesis's θ2 and θ3. A prismatic joint's
    /// column holds its coordinate instead, m from the file's configuration (slider-crank:
    /// theta2 = the rod's angle to the crank, theta3 = the slider's travel); a column without
    /// a joint is NaN.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Sample period, s (default: simulation.period_s of the configuration, 0.001).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub period_s: Option<f64>,
    /// Where the CSV goes: a file, or `-` for stdout (the default; the peaks then go to stderr).
    #[arg(long, value_name = "FILE|-")]
    pub output: Option<Output>,
}

/// One row of the inverse-dynamics table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDynamicsRow {
    /// Time in the cycle, s.
    pub t_s: f64,
    /// θ1, rad.
    pub theta1_rad: f64,
    /// θ̇1, rad/s.
    pub theta1d_rad_s: f64,
    /// θ̈1, rad/s².
    pub theta1dd_rad_s2: f64,
    /// θ2 (relative to link 1), rad; for an imported model see [`InverseDynamicsArgs::model`].
    pub theta2_rad: f64,
    /// θ3 (absolute), rad; for an imported model see [`InverseDynamicsArgs::model`].
    pub theta3_rad: f64,
    /// Link-side torque, N·m.
    pub tau_link_nm: f64,
    /// Motor-side torque, N·m.
    pub tau_motor_nm: f64,
}

/// The inverse dynamics of one cycle of `cfg.trajectory` for `cfg.robot`, sampled every
/// `period_s`.
///
/// # Errors
/// [`Error::Config`] for an invalid robot or period; [`Error::Simulation`] if the model cannot
/// be evaluated along the cycle.
pub fn inverse_dynamics(cfg: &Config, period_s: f64) -> Result<Vec<InverseDynamicsRow>, Error> {
    let bad = |reason: String| {
        Error::Config(ConfigError {
            origin: "--period-s".to_owned(),
            field: String::new(),
            line_col: None,
            reason,
        })
    };
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(bad(format!("the period must be > 0 s, got {period_s}")));
    }
    // The bound of a simulated cycle applies: a tiny period would allocate without bound.
    let max = fourbar::controller::MAX_CYCLE_SAMPLES;
    if cfg.trajectory.period_s() / period_s > max as f64 {
        return Err(bad(format!(
            "{period_s} s gives {:.3e} samples along the {} s cycle; at most {max}",
            cfg.trajectory.period_s() / period_s,
            cfg.trajectory.period_s()
        )));
    }
    let n = samples_per_cycle(cfg.trajectory.period_s(), period_s).map_err(bad)?;
    let model = fourbar::models::nominal_model(cfg)?;
    let columns = match &model {
        AnyModel::Planar(m) => Some(AngleColumns::of(cfg, m)?),
        AnyModel::FourBar(_) => None,
    };
    let mut rows = Vec::with_capacity(n + 1);
    for i in 0..=n {
        let t_s = i as f64 * period_s;
        let fail = |source| Error::Simulation {
            iteration: 0,
            sample: i,
            source,
        };
        // The last row closes the cycle at t = T (the start of the next one).
        let sp = if i == n {
            cfg.trajectory.sample(0.0)
        } else {
            cfg.trajectory.sample(t_s)
        };
        let (theta2_rad, theta3_rad) = match (&model, &columns) {
            (AnyModel::FourBar(m), _) => {
                let pos = m.kinematics(sp.pos_rad).map_err(fail)?;
                (pos.theta2_rad, pos.theta3_rad)
            }
            (AnyModel::Planar(m), Some(c)) => {
                let ev = m.evaluate(sp.pos_rad, sp.vel_rad_s).map_err(fail)?;
                c.angles(m, &ev)
            }
            (AnyModel::Planar(_), None) => (f64::NAN, f64::NAN),
        };
        let tau = model
            .inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2)
            .map_err(fail)?;
        rows.push(InverseDynamicsRow {
            t_s,
            theta1_rad: sp.pos_rad,
            theta1d_rad_s: sp.vel_rad_s,
            theta1dd_rad_s2: sp.acc_rad_s2,
            theta2_rad,
            theta3_rad,
            tau_link_nm: tau,
            tau_motor_nm: model.motor_torque_nm(tau),
        });
    }
    Ok(rows)
}

/// What the theta2 and theta3 columns hold for an imported model (see
/// [`InverseDynamicsArgs::model`]).
struct AngleColumns {
    /// Model index of the input joint.
    input: usize,
    /// The model's second and third movable joints, non-input, in model order, with whether
    /// each is prismatic.
    joints: [Option<(usize, bool)>; 2],
}

impl AngleColumns {
    fn of(cfg: &Config, m: &PlanarModel) -> Result<Self, Error> {
        // The model does not say which joints are prismatic; the file's description does.
        let path = cfg
            .model
            .file
            .as_deref()
            .unwrap_or_else(|| std::path::Path::new(""));
        let import = Error::Model;
        let text = fourbar::error::read_text(path)?;
        let (_, desc) = prototype::parse_str(&text, &path.display().to_string()).map_err(import)?;
        let prismatic = |i: usize| {
            m.joint_name(i).is_some_and(|name| {
                desc.joints
                    .iter()
                    .any(|j| j.name == name && j.kind == JointKind::Prismatic)
            })
        };
        let input = m.input_joint();
        // The θ2 column: the joint mounted on the input link (the coupler of a four-bar, the
        // rod of a slider-crank); θ3: the first other one in model order.
        let desc_of = |i: usize| {
            m.joint_name(i)
                .and_then(|name| desc.joints.iter().find(|j| j.name == name))
        };
        let input_link = desc_of(input).map(|j| j.child);
        let others = || (0..m.joint_count()).filter(|&i| i != input);
        let on_input = others().find(|&i| desc_of(i).map(|j| Some(j.parent)) == Some(input_link));
        let second = on_input.or_else(|| others().next());
        let third = others().find(|&i| Some(i) != second);
        Ok(Self {
            input,
            joints: [
                second.map(|i| (i, prismatic(i))),
                third.map(|i| (i, prismatic(i))),
            ],
        })
    }

    /// (theta2, theta3) at an evaluated state.
    fn angles(&self, m: &PlanarModel, ev: &prototype::Evaluation) -> (f64, f64) {
        let angle = |i| m.link_angle_rad(ev, i).unwrap_or(f64::NAN);
        let input_angle = angle(self.input);
        let col = |j: Option<(usize, bool)>, relative: bool| match j {
            None => f64::NAN,
            Some((i, true)) => ev.positions[i],
            Some((i, false)) if relative => angle(i) - input_angle,
            Some((i, false)) => angle(i),
        };
        (col(self.joints[0], true), col(self.joints[1], false))
    }
}

/// The CSV text of `rows`, header `t,theta1,theta1d,theta1dd,theta2,theta3,tau_link,tau_motor`.
#[must_use]
pub fn to_csv(rows: &[InverseDynamicsRow]) -> String {
    let mut s = String::with_capacity(rows.len() * 160);
    s.push_str("t,theta1,theta1d,theta1dd,theta2,theta3,tau_link,tau_motor\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            r.t_s,
            r.theta1_rad,
            r.theta1d_rad_s,
            r.theta1dd_rad_s2,
            r.theta2_rad,
            r.theta3_rad,
            r.tau_link_nm,
            r.tau_motor_nm
        );
    }
    s
}

/// Runs `fourbar inverse-dynamics`.
///
/// # Errors
/// Configuration, model or write errors.
pub fn run(args: &InverseDynamicsArgs) -> Result<(), Error> {
    let mut cfg = super::load_config(args.config.as_deref())?;
    fourbar::models::apply_flag(&mut cfg, args.model.as_deref());
    let period_s = args.period_s.unwrap_or(cfg.simulation.period_s);
    if let Some(Output::File(path)) = &args.output {
        super::check_output(path)?;
    }
    let rows = inverse_dynamics(&cfg, period_s)?;
    let csv = to_csv(&rows);
    let peak =
        |f: fn(&InverseDynamicsRow) -> f64| rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max);
    let summary = format!(
        "peak |tau_link| = {:.6} N·m, peak |tau_motor| = {:.6} N·m ({} samples, period {period_s} s)",
        peak(|r| r.tau_link_nm),
        peak(|r| r.tau_motor_nm),
        rows.len()
    );
    match args.output.clone().unwrap_or(Output::Stdout) {
        Output::Stdout => {
            let mut out = std::io::stdout().lock();
            out.write_all(csv.as_bytes())
                .and_then(|()| out.flush())
                .map_err(|e| Error::Write {
                    path: "stdout".to_owned(),
                    reason: e.to_string(),
                })?;
            eprintln!("{summary}");
        }
        Output::File(path) => {
            super::write_file(&path, &csv)?;
            super::out(format_args!("{summary}\nwrote {}\n", path.display()))?;
        }
    }
    Ok(())
}
