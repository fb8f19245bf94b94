//! Identification: from a run's logged samples (measured angle, applied link torque) to the
//! robot's base dynamic parameters, by weighted least squares on the regressor of
//! [`fourbar_core::regressor`] (docs/identification.md).
//!
//! The data path, per contiguous run of samples (a segment: the log keeps whole cycles, and
//! consecutive cycles join):
//!
//! 1. the applied torque, held over each control period, is taken at the sample instant as the
//!    mean of the periods on either side (the zero-order hold's value at its step);
//! 2. the angle passes a zero-phase Butterworth low-pass at [`Options::state_cutoff_hz`] (the
//!    ILC crate's forward–backward filter, ends held), and velocity and acceleration are its
//!    central differences (the logged velocity of a drive is a backward difference, half a
//!    period late, and is not used);
//! 3. the regressor is formed at every sample, and each of its columns and the torque pass the
//!    same zero-phase low-pass at [`Options::cutoff_hz`] (parallel filtering: the filter is
//!    linear, so filtered torque = filtered regressor · parameters, with no phase lag between
//!    them, even across the Coulomb step at a reversal);
//! 4. the filter's end transients are cut ([`Options::trim_s`] at each end) and the rows are
//!    decimated to about twice the cutoff, where the filtered errors are roughly independent;
//! 5. ordinary least squares, then weighted least squares with each segment's rows weighted by
//!    the inverse of its residual standard deviation; the covariance is s²·(WᵀW)⁻¹ of the
//!    weighted problem.

pub mod base;
pub mod exciting;

use nalgebra::{DMatrix, DVector};

use fourbar_core::regressor::{STANDARD, STANDARD_PARAMETERS, standard_parameters};
use fourbar_core::{FourBarModel, RobotParams};
use ilc::{Edge, QFilter, ZeroPhaseFilter};

use crate::config::Config;
use crate::log::SampleRecord;
pub use base::BaseParameters;

/// Relative standard deviation above which a base parameter is reported as badly excited.
pub const BADLY_EXCITED_REL_STD: f64 = 0.1;

/// The standard parameters in the order in which they represent their group of base
/// parameters: friction first, then link 1, the coupler's first moment and inertia, link 3,
/// the rotor and the coupler's mass. m2y is left out (the hand model's centres lie on the
/// links).
pub const PREFERENCE: [usize; 8] = [7, 8, 0, 3, 5, 6, 1, 2];

/// How the data are prepared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// −3 dB frequency of the zero-phase Butterworth low-pass on the torque and the regressor
    /// columns (parallel filtering), Hz; it also sets the decimation.
    pub cutoff_hz: f64,
    /// −3 dB frequency of the zero-phase Butterworth low-pass on the angle before it is
    /// differentiated, Hz. Higher than `cutoff_hz`: a lower one rounds the velocity's kink
    /// where Coulomb friction reverses, and the Coulomb column then switches early or late.
    pub state_cutoff_hz: f64,
    /// One-way order of the Butterworth (2, 4, 6 or 8).
    pub order: u8,
    /// Time cut at each end of a segment, s (the filters' transients).
    pub trim_s: f64,
    /// Keep every n-th row; 0 = about twice the cutoff (⌊1/(2·f_c·Ts)⌋).
    pub decimation: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            cutoff_hz: 10.0,
            state_cutoff_hz: 100.0,
            order: 4,
            trim_s: 0.2,
            decimation: 0,
        }
    }
}

/// Measured against predicted torque over the rows used, for plots.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fit {
    /// Time of each row, s.
    pub t_s: Vec<f64>,
    /// Filtered measured link torque, N·m.
    pub measured_nm: Vec<f64>,
    /// The identified model's torque at the row's state, N·m.
    pub predicted_nm: Vec<f64>,
}

/// The result of [`identify`].
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// The base parameters: which standard parameters combine into each.
    pub base: BaseParameters,
    /// Each base parameter in words (`J1 + 16·Jr + …`).
    pub names: Vec<String>,
    /// SI unit of each base parameter.
    pub units: Vec<&'static str>,
    /// Weighted least-squares estimates.
    pub estimate: Vec<f64>,
    /// Their standard deviations.
    pub std_dev: Vec<f64>,
    /// Their covariance.
    pub covariance: DMatrix<f64>,
    /// The base parameters of the reference robot (the configuration's `robot`, e.g. CAD).
    pub reference: Vec<f64>,
    /// Condition number of the base regressor, columns normalised to unit length.
    pub condition_number: f64,
    /// RMS of measured − predicted torque over the rows, N·m.
    pub residual_rms_nm: f64,
    /// Rows of the regression.
    pub rows: usize,
    /// Contiguous segments the rows came from.
    pub segments: usize,
    /// The decimation used.
    pub decimation: usize,
    /// Badly excited parameters and mapping notes, one line each.
    pub warnings: Vec<String>,
    /// A robot with these base parameters: the unidentifiable parts fixed to the reference.
    pub robot: RobotParams,
    /// The fit, for plots.
    pub fit: Fit,
}

/// Why identification is refused; each is one line for the user (exit code 2).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// No per-sample records.
    #[error(
        "the log has no per-sample records (run with log.per_sample = true): nothing to identify from"
    )]
    NoSamples,
    /// Angle or torque not finite in the samples.
    #[error("sample at t = {t_s} s has a non-finite measured angle or torque")]
    NonFinite {
        /// Time of the sample, s.
        t_s: f64,
    },
    /// Too few rows after trimming and decimation.
    #[error(
        "too few samples: {rows} regression rows after trimming {trim_s} s per segment and decimating, need at least {needed}"
    )]
    TooFew {
        /// Rows left.
        rows: usize,
        /// Rows needed.
        needed: usize,
        /// The trim, s.
        trim_s: f64,
    },
    /// The motion leaves some base parameter unexcited.
    #[error("the trajectory does not excite {what}: the regressor has rank {rank} of {needed}")]
    NotExcited {
        /// The base parameters left out.
        what: String,
        /// Rank reached.
        rank: usize,
        /// Rank needed.
        needed: usize,
    },
    /// The options or the configuration cannot be used.
    #[error("{0}")]
    Invalid(String),
    /// The estimates do not make a valid robot.
    #[error(
        "the identified parameters give no valid robot ({0}); the data may be too noisy or the reference robot far off"
    )]
    NoRobot(String),
}

/// The base parameters of the four-bar `params` (its geometry and transmission), from the
/// regressor stacked over 400 states spread over a turn with varied velocity and acceleration.
///
/// # Errors
/// [`IdentifyError::Invalid`] when the robot cannot be evaluated.
pub fn structural_base(params: &RobotParams) -> Result<BaseParameters, IdentifyError> {
    let model = FourBarModel::new(*params).map_err(|e| IdentifyError::Invalid(e.to_string()))?;
    let states = 400;
    let mut w = DMatrix::zeros(states, STANDARD_PARAMETERS);
    for i in 0..states {
        let x = i as f64;
        let theta = core::f64::consts::TAU * x / states as f64;
        // Velocities and accelerations that vary independently of each other and of θ.
        let vel = 5.0 * (0.37 * x).sin() + 0.5 * (1.3 * x).cos();
        let acc = 50.0 * (0.71 * x).cos();
        let row = model
            .regressor(theta, vel, acc)
            .map_err(|e| IdentifyError::Invalid(e.to_string()))?;
        w.set_row(
            i,
            &nalgebra::RowSVector::<f64, STANDARD_PARAMETERS>::from(row),
        );
    }
    BaseParameters::from_regressor(&w, &PREFERENCE)
        .ok_or_else(|| IdentifyError::Invalid("non-finite regressor".to_owned()))
}

/// The Coulomb smoothing the plant uses (the robot's, else the plant effects'), which the
/// regressor's Coulomb column must share.
fn smoothing(cfg: &Config) -> f64 {
    if cfg.robot.coulomb_smoothing_rad_s > 0.0 {
        cfg.robot.coulomb_smoothing_rad_s
    } else {
        cfg.simulation.plant.coulomb_smoothing_rad_s
    }
}

/// One regression row: time, state, torque, segment.
struct Row {
    t_s: f64,
    standard: [f64; STANDARD_PARAMETERS],
    tau_nm: f64,
    segment: usize,
}

/// Contiguous runs of samples (consecutive times one period apart).
fn segments(samples: &[SampleRecord], period_s: f64) -> Vec<&[SampleRecord]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=samples.len() {
        let joined = i < samples.len()
            && ((samples[i].t_s - samples[i - 1].t_s) - period_s).abs() <= 0.01 * period_s;
        if !joined {
            out.push(&samples[start..i]);
            start = i;
        }
    }
    out
}

/// Identifies the base parameters from `samples` of a run of `cfg` (the geometry,
/// transmission ratio, reference values and Coulomb smoothing come from its `robot` section,
/// the period from `simulation.period_s`).
///
/// # Errors
/// [`IdentifyError`]: no or non-finite samples, too few rows, a motion that excites nothing
/// or not every base parameter, estimates that make no valid robot.
pub fn identify(
    samples: &[SampleRecord],
    cfg: &Config,
    options: &Options,
) -> Result<Identification, IdentifyError> {
    if samples.is_empty() {
        return Err(IdentifyError::NoSamples);
    }
    if let Some(s) = samples
        .iter()
        .find(|s| !(s.measured_rad.is_finite() && s.tau_link_nm.is_finite() && s.t_s.is_finite()))
    {
        return Err(IdentifyError::NonFinite { t_s: s.t_s });
    }
    if let Some(file) = &cfg.model.file {
        return Err(IdentifyError::Invalid(format!(
            "the run used the mechanism file {} (model.file): identification works on the \
             hand-derived model of [robot] only",
            file.display()
        )));
    }
    let h = cfg.simulation.period_s;
    let reference_robot = RobotParams {
        coulomb_smoothing_rad_s: smoothing(cfg),
        ..cfg.robot
    };
    let model = FourBarModel::new(reference_robot)
        .map_err(|e| IdentifyError::Invalid(format!("robot: {e}")))?;
    let filter = ZeroPhaseFilter::new(
        QFilter::Butterworth {
            cutoff_hz: options.cutoff_hz,
            order: options.order,
        },
        h,
    )
    .map_err(|e| IdentifyError::Invalid(format!("low-pass filter: {e}")))?;
    let state_filter = ZeroPhaseFilter::new(
        QFilter::Butterworth {
            cutoff_hz: options.state_cutoff_hz,
            order: options.order,
        },
        h,
    )
    .map_err(|e| IdentifyError::Invalid(format!("state low-pass filter: {e}")))?;
    let decimation = if options.decimation > 0 {
        options.decimation
    } else {
        ((0.5 / (options.cutoff_hz * h)).floor() as usize).max(1)
    };
    let trim = (options.trim_s / h).ceil() as usize;

    let mut rows = Vec::new();
    let segs = segments(samples, h);
    for (k, seg) in segs.iter().enumerate() {
        let n = seg.len();
        if n < 2 * trim + 3 {
            continue;
        }
        let mut theta: Vec<f64> = seg.iter().map(|s| s.measured_rad).collect();
        let mut tau: Vec<f64> = (0..n)
            .map(|i| {
                let prev = seg[i.saturating_sub(1)].tau_link_nm;
                0.5 * (prev + seg[i].tau_link_nm)
            })
            .collect();
        let mut scratch = vec![0.0; n];
        state_filter
            .apply(&mut theta, &mut scratch, Edge::Hold)
            .map_err(|e| IdentifyError::Invalid(format!("state low-pass filter: {e}")))?;
        let mut low_pass = |x: &mut [f64]| {
            filter
                .apply(x, &mut scratch, Edge::Hold)
                .map_err(|e| IdentifyError::Invalid(format!("low-pass filter: {e}")))
        };
        // The regressor at every sample from the filtered angle, then each of its columns
        // through the same low-pass as the torque: the filter is linear, so the filtered torque
        // stays exactly the filtered regressor times the parameters, even where a column
        // changes faster than the filter passes (the smoothed Coulomb step at a reversal).
        let mut columns = vec![vec![0.0; n]; STANDARD_PARAMETERS];
        for i in 1..n - 1 {
            let vel = (theta[i + 1] - theta[i - 1]) / (2.0 * h);
            let acc = (theta[i + 1] - 2.0 * theta[i] + theta[i - 1]) / (h * h);
            let row = model
                .regressor(theta[i], vel, acc)
                .map_err(|e| IdentifyError::Invalid(format!("at t = {} s: {e}", seg[i].t_s)))?;
            for (c, v) in columns.iter_mut().zip(row) {
                c[i] = v;
            }
        }
        for c in &mut columns {
            // The ends have no central difference: hold their neighbours' values.
            c[0] = c[1];
            c[n - 1] = c[n - 2];
            low_pass(c)?;
        }
        low_pass(&mut tau)?;
        let first = trim.max(1);
        let last = n - trim.max(1);
        for i in (first..last).step_by(decimation) {
            rows.push(Row {
                t_s: seg[i].t_s,
                standard: core::array::from_fn(|j| columns[j][i]),
                tau_nm: tau[i],
                segment: k,
            });
        }
    }

    let structural = structural_base(&reference_robot)?;
    let p = structural.len();
    let needed = 10 * p;
    if rows.len() < needed {
        return Err(IdentifyError::TooFew {
            rows: rows.len(),
            needed,
            trim_s: options.trim_s,
        });
    }
    let w_std = DMatrix::from_fn(rows.len(), STANDARD_PARAMETERS, |i, j| rows[i].standard[j]);
    // The data must excite every structural base parameter: the same selection on the data
    // must keep the same columns.
    let excited = BaseParameters::from_regressor(&w_std, &PREFERENCE)
        .ok_or_else(|| IdentifyError::Invalid("non-finite regressor".to_owned()))?;
    let missing: Vec<&str> = structural
        .independent
        .iter()
        .filter(|c| !excited.independent.contains(c))
        .map(|&c| STANDARD[c].name)
        .collect();
    if !missing.is_empty() {
        return Err(IdentifyError::NotExcited {
            what: missing.join(", "),
            rank: excited.len(),
            needed: p,
        });
    }
    let base = structural;
    let w = DMatrix::from_fn(rows.len(), p, |i, j| rows[i].standard[base.independent[j]]);
    let tau = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.tau_nm));

    // Ordinary least squares, then each segment weighted by 1/σ of its residual.
    let ols = base::least_squares(&w, &tau).ok_or_else(|| IdentifyError::NotExcited {
        what: "every parameter".to_owned(),
        rank: 0,
        needed: p,
    })?;
    let residual = &tau - &w * &ols;
    let mut sum_sq = vec![0.0; segs.len()];
    let mut count = vec![0usize; segs.len()];
    for (r, row) in residual.iter().zip(&rows) {
        sum_sq[row.segment] += r * r;
        count[row.segment] += 1;
    }
    let floor = (residual.norm_squared() / rows.len() as f64).sqrt() * 1e-6 + f64::MIN_POSITIVE;
    let sigma: Vec<f64> = sum_sq
        .iter()
        .zip(&count)
        .map(|(s, &c)| {
            if c > p {
                (s / (c - p) as f64).sqrt().max(floor)
            } else {
                1.0
            }
        })
        .collect();
    let weight = DVector::from_iterator(rows.len(), rows.iter().map(|r| 1.0 / sigma[r.segment]));
    let mut ww = w.clone();
    for (i, mut row) in ww.row_iter_mut().enumerate() {
        row *= weight[i];
    }
    let tau_w = tau.component_mul(&weight);
    let estimate = base::least_squares(&ww, &tau_w).ok_or_else(|| IdentifyError::NotExcited {
        what: "every parameter".to_owned(),
        rank: 0,
        needed: p,
    })?;
    let residual_w = &tau_w - &ww * &estimate;
    let dof = (rows.len() - p) as f64;
    let s2 = residual_w.norm_squared() / dof;
    let normal = ww.transpose() * &ww;
    let covariance = normal
        .clone()
        .try_inverse()
        .ok_or_else(|| IdentifyError::NotExcited {
            what: "every parameter".to_owned(),
            rank: 0,
            needed: p,
        })?
        * s2;
    let std_dev: Vec<f64> = (0..p).map(|j| covariance[(j, j)].max(0.0).sqrt()).collect();
    let condition_number = {
        let mut normalised = ww.clone();
        for mut col in normalised.column_iter_mut() {
            let norm = col.norm();
            if norm > 0.0 {
                col /= norm;
            }
        }
        let sv = normalised.singular_values();
        sv.max() / sv.min()
    };
    let predicted = &w * &estimate;
    let residual_rms_nm = ((&tau - &predicted).norm_squared() / rows.len() as f64).sqrt();

    let mut warnings = Vec::new();
    let names: Vec<String> = (0..p).map(|j| base.describe(j)).collect();
    let units: Vec<&'static str> = base.independent.iter().map(|&c| STANDARD[c].unit).collect();
    for j in 0..p {
        let rel = std_dev[j] / estimate[j].abs();
        if rel.is_nan() || rel > BADLY_EXCITED_REL_STD {
            warnings.push(format!(
                "badly excited: {} = {:.6e} ± {:.2e} {} (relative std {:.0} % > {:.0} %)",
                names[j],
                estimate[j],
                std_dev[j],
                units[j],
                100.0 * rel,
                100.0 * BADLY_EXCITED_REL_STD
            ));
        }
    }
    let reference_std = standard_parameters(&reference_robot);
    let reference = base.of_standard(&reference_std);
    let robot = robot_from_base(&base, estimate.as_slice(), &reference_robot, &mut warnings)?;
    Ok(Identification {
        names,
        units,
        estimate: estimate.iter().copied().collect(),
        std_dev,
        covariance,
        reference,
        condition_number,
        residual_rms_nm,
        rows: rows.len(),
        segments: segs.len(),
        decimation,
        warnings,
        robot,
        fit: Fit {
            t_s: rows.iter().map(|r| r.t_s).collect(),
            measured_nm: tau.iter().copied().collect(),
            predicted_nm: predicted.iter().copied().collect(),
        },
        base,
    })
}

/// A robot with the base parameters `estimate`: the standard parameters outside the base
/// (dependent and left out: Jr, m2, J3 and m2y for the default preference) fixed to the
/// reference's, link 1's and link 3's inertia about their centres from J1 and J3 with the
/// reference's m·lc², the coupler's centre lc2 = m2x/m2 and inertia i2 = I2B − m2·lc2².
/// Friction estimates below 0 are set to 0, with a warning.
fn robot_from_base(
    base: &BaseParameters,
    estimate: &[f64],
    reference: &RobotParams,
    warnings: &mut Vec<String>,
) -> Result<RobotParams, IdentifyError> {
    let s = base.standard_from_base(estimate, &standard_parameters(reference));
    let r = reference;
    let m2 = s[2];
    let lc2 = s[3] / m2;
    let mut robot = RobotParams {
        i1_kgm2: s[0] - r.m1_kg * r.lc1_m * r.lc1_m,
        rotor_inertia_kgm2: s[1],
        m2_kg: m2,
        lc2_m: lc2,
        i2_kgm2: s[5] - m2 * lc2 * lc2,
        i3_kgm2: s[6] - r.m3_kg * r.lc3_m * r.lc3_m,
        viscous_nms_per_rad: s[7],
        coulomb_nm: s[8],
        ..*r
    };
    for (field, value) in [
        ("viscous_nms_per_rad", &mut robot.viscous_nms_per_rad),
        ("coulomb_nm", &mut robot.coulomb_nm),
    ] {
        if *value < 0.0 {
            warnings.push(format!(
                "{field} identified as {value:.3e} < 0: written as 0"
            ));
            *value = 0.0;
        }
    }
    if robot.lc2_m < 0.0 {
        return Err(IdentifyError::NoRobot(format!(
            "coupler centre lc2_m = {:.4e} m < 0",
            robot.lc2_m
        )));
    }
    robot
        .validate()
        .map_err(|e| IdentifyError::NoRobot(e.to_string()))?;
    Ok(robot)
}

/// The identified robot as a configuration file of its own: `[robot]` and an exact
/// controller model (`controller.model_error` zero), with the estimates in a comment header.
#[must_use]
pub fn robot_toml(id: &Identification, source: &str) -> String {
    #[derive(serde::Serialize)]
    struct ModelError {
        link1_inertia_offset_kgm2: f64,
        inertia_scale: f64,
    }
    #[derive(serde::Serialize)]
    struct Controller {
        model_error: ModelError,
    }
    #[derive(serde::Serialize)]
    struct File<'a> {
        robot: &'a RobotParams,
        controller: Controller,
    }
    let mut out = format!(
        "# Identified by `fourbar identify` from {source}: {} rows, condition number {:.1}, \
         residual RMS {:.3e} N·m.\n# Base parameters (estimate ± std):\n",
        id.rows, id.condition_number, id.residual_rms_nm
    );
    for j in 0..id.estimate.len() {
        out.push_str(&format!(
            "#   {} = {:.6e} ± {:.1e} {}\n",
            id.names[j], id.estimate[j], id.std_dev[j], id.units[j]
        ));
    }
    out.push_str(
        "# Standard parameters outside the base are the reference robot's (the log's [robot]).\n",
    );
    let body = toml::to_string(&File {
        robot: &id.robot,
        controller: Controller {
            model_error: ModelError {
                link1_inertia_offset_kgm2: 0.0,
                inertia_scale: 1.0,
            },
        },
    })
    .unwrap_or_default();
    out.push_str(&body);
    out
}

/// The identification as the text `fourbar identify` prints.
#[must_use]
pub fn report(id: &Identification) -> String {
    let mut s = format!(
        "rows {} from {} segment(s), decimation {}, condition number {:.1}, residual RMS {:.3e} N·m\n",
        id.rows, id.segments, id.decimation, id.condition_number, id.residual_rms_nm
    );
    s.push_str(&format!(
        "{:<48} {:>14} {:>10} {:>8} {:>14}\n",
        "base parameter", "estimate", "std", "rel std", "reference"
    ));
    for j in 0..id.estimate.len() {
        s.push_str(&format!(
            "{:<48} {:>14.6e} {:>10.2e} {:>7.2}% {:>14.6e}  {}\n",
            id.names[j],
            id.estimate[j],
            id.std_dev[j],
            100.0 * id.std_dev[j] / id.estimate[j].abs(),
            id.reference[j],
            id.units[j]
        ));
    }
    for w in &id.warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}
