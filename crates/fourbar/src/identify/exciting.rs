//! An exciting trajectory: the coefficients of a five-harmonic Fourier series
//! ([`FourierSeries`], starting each cycle at rest) that minimise the condition number of the
//! stacked base regressor, within a joint range and a link-torque limit.
//!
//! The search is a seeded random search followed by coordinate refinement, written here
//! rather than taken from an optimiser crate: the problem has eight free coefficients (the
//! first harmonic is fixed by the rest-start condition), a cost evaluated in microseconds,
//! and constraints handled by scaling each candidate into the feasible set, which a
//! general-purpose Nelder–Mead would need a penalty for; a dependency with its own build tree
//! bought little. Each candidate is scaled by bisection to the largest amplitude within the
//! range and the torque limit (both grow with the amplitude), so every candidate compared is
//! feasible.

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use fourbar_core::regressor::STANDARD_PARAMETERS;
use fourbar_core::trajectory::{EXCITING_HARMONICS, FourierSeries};
use fourbar_core::{FourBarModel, Model, RobotParams};

use super::{BaseParameters, IdentifyError, structural_base};

/// What the trajectory must respect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Period of the series (the cycle), s.
    pub period_s: f64,
    /// Start and rest angle θ0, rad.
    pub theta0_rad: f64,
    /// Lowest angle allowed, rad.
    pub theta_min_rad: f64,
    /// Highest angle allowed, rad.
    pub theta_max_rad: f64,
    /// Largest |τ_link| of the robot's inverse dynamics along the trajectory, N·m.
    pub torque_limit_link_nm: f64,
}

/// An optimised exciting trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exciting {
    /// The coefficients.
    pub series: FourierSeries,
    /// Condition number of the column-normalised base regressor along it.
    pub condition_number: f64,
    /// Peak |τ_link| of the robot's inverse dynamics along it, N·m.
    pub peak_torque_link_nm: f64,
    /// Lowest and highest angle reached, rad.
    pub range_rad: (f64, f64),
}

/// Samples per period at which the trajectory is evaluated.
const SAMPLES: usize = 240;
/// Random candidates before the refinement.
const CANDIDATES: usize = 200;
/// Rounds of coordinate refinement (the step halves each round).
const ROUNDS: usize = 8;

struct Evaluation {
    condition_number: f64,
    peak_torque_link_nm: f64,
    range_rad: (f64, f64),
}

fn evaluate(
    model: &FourBarModel,
    base: &BaseParameters,
    limits: &Limits,
    series: &FourierSeries,
) -> Option<Evaluation> {
    let omega = core::f64::consts::TAU / limits.period_s;
    let mut w = DMatrix::zeros(SAMPLES, base.len());
    let (mut lo, mut hi, mut peak) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for i in 0..SAMPLES {
        let t = limits.period_s * i as f64 / SAMPLES as f64;
        let sp = series.sample(limits.theta0_rad, omega, t);
        lo = lo.min(sp.pos_rad);
        hi = hi.max(sp.pos_rad);
        let tau = model
            .inverse_dynamics(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2)
            .ok()?;
        peak = peak.max(tau.abs());
        let row: [f64; STANDARD_PARAMETERS] = model
            .regressor(sp.pos_rad, sp.vel_rad_s, sp.acc_rad_s2)
            .ok()?;
        for (j, v) in base.row(&row).into_iter().enumerate() {
            w[(i, j)] = v;
        }
    }
    for mut col in w.column_iter_mut() {
        let norm = col.norm();
        if norm == 0.0 {
            return None;
        }
        col /= norm;
    }
    let sv = w.singular_values();
    Some(Evaluation {
        condition_number: sv.max() / sv.min(),
        peak_torque_link_nm: peak,
        range_rad: (lo, hi),
    })
}

fn scaled(series: &FourierSeries, factor: f64) -> FourierSeries {
    FourierSeries {
        sin_rad: series.sin_rad.map(|v| v * factor),
        cos_rad: series.cos_rad.map(|v| v * factor),
    }
}

fn feasible(e: &Evaluation, limits: &Limits) -> bool {
    e.range_rad.0 >= limits.theta_min_rad
        && e.range_rad.1 <= limits.theta_max_rad
        && e.peak_torque_link_nm <= limits.torque_limit_link_nm
}

/// The candidate scaled to the largest feasible amplitude (bisection on the factor, 30
/// halvings) and its evaluation; `None` when even a tiny amplitude is infeasible.
fn fit_into_limits(
    model: &FourBarModel,
    base: &BaseParameters,
    limits: &Limits,
    series: &FourierSeries,
) -> Option<(FourierSeries, Evaluation)> {
    let mut lo_factor = 0.0;
    let mut hi_factor = 1.0;
    // Grow until infeasible (the start is a unit-scale candidate).
    loop {
        let e = evaluate(model, base, limits, &scaled(series, hi_factor));
        match e {
            Some(e) if feasible(&e, limits) && hi_factor < 1e3 => {
                lo_factor = hi_factor;
                hi_factor *= 2.0;
            }
            _ => break,
        }
    }
    for _ in 0..30 {
        let mid = 0.5 * (lo_factor + hi_factor);
        match evaluate(model, base, limits, &scaled(series, mid)) {
            Some(e) if feasible(&e, limits) => lo_factor = mid,
            _ => hi_factor = mid,
        }
    }
    if lo_factor == 0.0 {
        return None;
    }
    let s = scaled(series, lo_factor);
    let e = evaluate(model, base, limits, &s)?;
    Some((s, e))
}

/// Optimises an exciting trajectory for `robot` (its geometry, inertias and friction give the
/// torque) within `limits`, from the random seed `seed`.
///
/// # Errors
/// [`IdentifyError::Invalid`] for limits that leave no room (an empty range, θ0 outside it, a
/// torque limit ≤ 0) or a robot that cannot be evaluated.
pub fn optimise(
    robot: &RobotParams,
    limits: &Limits,
    seed: u64,
) -> Result<Exciting, IdentifyError> {
    let invalid = |m: &str| Err(IdentifyError::Invalid(m.to_owned()));
    if !(limits.period_s.is_finite() && limits.period_s > 0.0) {
        return invalid("the period must be > 0 s");
    }
    if !(limits.theta_min_rad < limits.theta0_rad && limits.theta0_rad < limits.theta_max_rad) {
        return invalid("θ0 must lie strictly inside the angle range");
    }
    if !(limits.torque_limit_link_nm.is_finite() && limits.torque_limit_link_nm > 0.0) {
        return invalid("the torque limit must be > 0 N·m");
    }
    let model = FourBarModel::new(*robot).map_err(|e| IdentifyError::Invalid(e.to_string()))?;
    let base = structural_base(robot)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut best: Option<(FourierSeries, Evaluation)> = None;
    let better = |a: &Evaluation, b: &Option<(FourierSeries, Evaluation)>| {
        b.as_ref()
            .is_none_or(|(_, e)| a.condition_number < e.condition_number)
    };
    for _ in 0..CANDIDATES {
        let mut s = FourierSeries::default();
        for k in 1..EXCITING_HARMONICS {
            // Amplitudes falling with the harmonic, so no one harmonic dominates the torque.
            let a = 1.0 / (k + 1) as f64;
            s.sin_rad[k] = rng.random_range(-a..a);
            s.cos_rad[k] = rng.random_range(-a..a);
        }
        let s = s.starting_at_rest();
        if let Some((s, e)) = fit_into_limits(&model, &base, limits, &s)
            && better(&e, &best)
        {
            best = Some((s, e));
        }
    }
    let Some((mut series, mut eval)) = best else {
        return invalid("no candidate trajectory fits the range and the torque limit");
    };
    let mut step = 0.1;
    for _ in 0..ROUNDS {
        for k in 1..EXCITING_HARMONICS {
            for which in 0..2 {
                for sign in [1.0, -1.0] {
                    let mut trial = series;
                    let coef = if which == 0 {
                        &mut trial.sin_rad[k]
                    } else {
                        &mut trial.cos_rad[k]
                    };
                    *coef += sign * step * coef.abs().max(0.01);
                    let trial = trial.starting_at_rest();
                    if let Some((s, e)) = fit_into_limits(&model, &base, limits, &trial)
                        && e.condition_number < eval.condition_number
                    {
                        series = s;
                        eval = e;
                    }
                }
            }
        }
        step *= 0.5;
    }
    Ok(Exciting {
        series,
        condition_number: eval.condition_number,
        peak_torque_link_nm: eval.peak_torque_link_nm,
        range_rad: eval.range_rad,
    })
}
