//! The checks a type cannot make: ranges, units, consistency between sections, a cycle that is
//! a whole number of samples. Each refusal names the dotted field; the caller adds the file and
//! the line (the `locate` module). Written out by hand: the rules are the thesis's and this
//! stack's, which no validation library knows.

use fourbar_core::trajectory::IlcCycle;

use super::{Config, LawKind, QFilter, Timing};
use crate::error::Error;

impl Config {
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
        if let Some(plant) = &self.simulation.plant.robot
            && let Err(e) = plant.validate().and_then(|_| plant.check_range(lo, hi))
        {
            return bad(
                &format!("simulation.plant.robot.{}", param_field(&e)),
                e.to_string(),
            );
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
    use fourbar_core::trajectory::{CycleShape, Trajectory};
    let a = tr.theta0_rad;
    let b = match tr.shape {
        CycleShape::ThereAndBack => tr.thetaf_rad,
        CycleShape::FullRotation => tr.theta0_rad + core::f64::consts::TAU,
        CycleShape::Exciting => {
            // The series' range, sampled finely enough for five harmonics (1 000 points per
            // period: the largest miss of an extremum is below 1e-4 of the amplitude).
            let (mut lo, mut hi) = (a, a);
            for i in 0..1000 {
                let t = tr.period_s() * f64::from(i) / 1000.0;
                let p = tr.sample(t).pos_rad;
                lo = lo.min(p);
                hi = hi.max(p);
            }
            return (lo, hi);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_must_fit_whole_samples() {
        assert_eq!(samples_per_cycle(3.0, 0.001), Ok(3000));
        assert!(samples_per_cycle(3.0, 0.0007).is_err());
        assert!(samples_per_cycle(3.0, 0.0).is_err());
    }
}
