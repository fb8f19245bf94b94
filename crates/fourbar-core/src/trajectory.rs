//! Reference trajectories: the rest-to-rest seventh-degree polynomial move (thesis 2.4,
//! eq 2.65–2.74, corrected) and the periodic ILC cycle of thesis 5.1.1.

use core::f64::consts::PI;

use crate::params::ParamError;

/// One sample of a reference: θ1 and its first three time derivatives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Setpoint {
    /// Position θ1, rad (absolute, counter-clockwise).
    pub pos_rad: f64,
    /// Velocity θ̇1, rad/s.
    pub vel_rad_s: f64,
    /// Acceleration θ̈1, rad/s².
    pub acc_rad_s2: f64,
    /// Jerk, rad/s³.
    pub jerk_rad_s3: f64,
}

impl Setpoint {
    /// At rest at `pos_rad`.
    #[must_use]
    pub const fn rest(pos_rad: f64) -> Self {
        Self {
            pos_rad,
            vel_rad_s: 0.0,
            acc_rad_s2: 0.0,
            jerk_rad_s3: 0.0,
        }
    }
}

/// A reference that can be sampled at any time.
pub trait Trajectory {
    /// The reference at time `t_s` (s). Defined for every t; how times outside
    /// `[0, duration_s)` are treated is stated by each implementation.
    fn sample(&self, t_s: f64) -> Setpoint;
    /// Length of the move or of one period, s.
    fn duration_s(&self) -> f64;
}

impl<T: Trajectory + ?Sized> Trajectory for &T {
    #[inline]
    fn sample(&self, t_s: f64) -> Setpoint {
        (**self).sample(t_s)
    }
    #[inline]
    fn duration_s(&self) -> f64 {
        (**self).duration_s()
    }
}

/// Rest-to-rest seventh-degree polynomial from θ0 to θf in `duration_s` (eq 2.65–2.74, with
/// eq 2.72 corrected to a5 = 84 (θ0 − θf)/tf⁵): with s = t/tf,
///
/// θ(t) = θ0 + (θf − θ0)(35s⁴ − 84s⁵ + 70s⁶ − 20s⁷),
///
/// whose velocity, acceleration and jerk vanish at both ends.
///
/// Before t = 0 the sample rests at θ0, after `duration_s` at θf. A zero, negative or NaN
/// `duration_s` is an instantaneous step at t = 0 with zero derivatives; [`Poly7::validate`]
/// rejects it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Poly7 {
    /// Start angle, rad.
    pub theta0_rad: f64,
    /// End angle, rad.
    pub thetaf_rad: f64,
    /// Duration of the move tf, s (> 0).
    pub duration_s: f64,
}

impl Poly7 {
    /// A move from `theta0_rad` to `thetaf_rad` in `duration_s`.
    #[must_use]
    pub const fn new(theta0_rad: f64, thetaf_rad: f64, duration_s: f64) -> Self {
        Self {
            theta0_rad,
            thetaf_rad,
            duration_s,
        }
    }

    /// Checks that the angles are finite and the duration finite and > 0.
    ///
    /// # Errors
    /// [`ParamError::NonFinite`] or [`ParamError::NonPositive`] naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        finite("theta0_rad", self.theta0_rad)?;
        finite("thetaf_rad", self.thetaf_rad)?;
        finite("duration_s", self.duration_s)?;
        if self.duration_s <= 0.0 {
            return Err(ParamError::NonPositive {
                field: "duration_s",
                value: self.duration_s,
            });
        }
        Ok(())
    }

    /// The polynomial's peak velocity, rad/s: (θf − θ0)·35/(16 tf), at s = ½.
    #[must_use]
    pub fn peak_velocity_rad_s(&self) -> f64 {
        (self.thetaf_rad - self.theta0_rad) * 35.0 / (16.0 * self.duration_s)
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError::NonFinite { field, value })
    }
}

impl Trajectory for Poly7 {
    fn sample(&self, t_s: f64) -> Setpoint {
        let tf = self.duration_s;
        if tf.is_nan() || tf <= 0.0 || t_s >= tf {
            // A step (invalid duration) or past the end: rest at θf, except before t = 0.
            return if t_s < 0.0 {
                Setpoint::rest(self.theta0_rad)
            } else {
                Setpoint::rest(self.thetaf_rad)
            };
        }
        if t_s.is_nan() || t_s <= 0.0 {
            // t <= 0 or NaN: at rest at the start.
            return Setpoint::rest(self.theta0_rad);
        }
        let inv_tf = 1.0 / tf;
        let s = t_s * inv_tf;
        let u = 1.0 - s;
        let s2 = s * s;
        let s3 = s2 * s;
        let u2 = u * u;
        let u3 = u2 * u;
        let delta = self.thetaf_rad - self.theta0_rad;
        // Factored derivatives of p(s) = 35s⁴ − 84s⁵ + 70s⁶ − 20s⁷ (eq 2.65–2.68 with
        // a0..a7 of eq 2.69–2.74, a5 corrected):
        //   p′ = 140 s³ (1−s)³,  p″ = 420 s² (1−s)² (1−2s),  p‴ = 840 s (1−s)(1 − 5s + 5s²).
        // The factored forms are exact zeros at the ends, the expanded ones only to round-off.
        // p(s) = 1 − p(1 − s): evaluate the half nearer its end so the bracket (8 at s = ½,
        // 35 at 0) never cancels as it would near s = 1 (35 − 84 + 70 − 20 = 1).
        let q = |x: f64| {
            let x2 = x * x;
            x2 * x2 * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))
        };
        let dp = 140.0 * s3 * u3;
        let ddp = 420.0 * s2 * u2 * (1.0 - 2.0 * s);
        let dddp = 840.0 * s * u * (1.0 - 5.0 * s + 5.0 * s2);
        Setpoint {
            pos_rad: if s <= 0.5 {
                self.theta0_rad + delta * q(s)
            } else {
                self.thetaf_rad - delta * q(u)
            },
            vel_rad_s: delta * dp * inv_tf,
            acc_rad_s2: delta * ddp * inv_tf * inv_tf,
            jerk_rad_s3: delta * dddp * inv_tf * inv_tf * inv_tf,
        }
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

/// The shape of the ILC cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum CycleShape {
    /// Thesis 5.1.1: dwell td at θ0, move θ0→θf, dwell 2td at θf, move θf→θ0, dwell td.
    /// Every cycle is identical.
    #[default]
    ThereAndBack,
    /// The same five segments and timing, but the second move continues in the same sense,
    /// θf → θ0 + 2π, so link 1 turns fully (through both serial singularities) each cycle.
    /// For the default θf = θ0 + π the two moves are equal half turns. The angle
    /// *accumulates*: cycle k (t in [k·T, (k+1)·T)) is cycle 0 shifted by k·2π, so position is
    /// continuous for all t and never wraps; velocity, acceleration and jerk are periodic.
    FullRotation,
    /// An exciting trajectory for identification: θ0 plus the finite Fourier series of
    /// [`IlcCycle::exciting`] with base period T = 4·td + 2·tm (θf is not used). It starts and
    /// ends each cycle at rest at θ0 when the series does ([`FourierSeries::starting_at_rest`]).
    Exciting,
}

/// Number of harmonics of [`FourierSeries`].
pub const EXCITING_HARMONICS: usize = 5;

/// A finite Fourier series of [`EXCITING_HARMONICS`] harmonics about θ0, with ω = 2π/T:
/// `θ(t) = θ0 + Σ_k sin_rad[k−1]·sin(kωt) + cos_rad[k−1]·(cos(kωt) − 1)`, so θ(0) = θ0.
/// The default (all zero) is rest at θ0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct FourierSeries {
    /// Amplitudes of sin(kωt), k = 1…5, rad.
    pub sin_rad: [f64; EXCITING_HARMONICS],
    /// Amplitudes of cos(kωt) − 1, k = 1…5, rad.
    pub cos_rad: [f64; EXCITING_HARMONICS],
}

impl FourierSeries {
    /// The same series with the first harmonic chosen so that velocity and acceleration
    /// vanish at t = 0 (Σ k·sin_k = 0, Σ k²·cos_k = 0): every cycle starts and ends at rest
    /// at θ0, so the plant can start there and cycles join smoothly.
    #[must_use]
    pub fn starting_at_rest(mut self) -> Self {
        let (mut vel, mut acc) = (0.0, 0.0);
        for k in 2..=EXCITING_HARMONICS {
            let kf = k as f64;
            vel += kf * self.sin_rad.get(k - 1).copied().unwrap_or(0.0);
            acc += kf * kf * self.cos_rad.get(k - 1).copied().unwrap_or(0.0);
        }
        if let (Some(s1), Some(c1)) = (self.sin_rad.first_mut(), self.cos_rad.first_mut()) {
            *s1 = -vel;
            *c1 = -acc;
        }
        self
    }

    /// Position and derivatives at `tau_s` for base angular frequency `omega_rad_s`, about θ0.
    #[must_use]
    pub fn sample(&self, theta0_rad: f64, omega_rad_s: f64, tau_s: f64) -> Setpoint {
        let mut sp = Setpoint::rest(theta0_rad);
        for (k, (a, b)) in self.sin_rad.iter().zip(&self.cos_rad).enumerate() {
            let w = (k + 1) as f64 * omega_rad_s;
            let (sin, cos) = libm::sincos(w * tau_s);
            sp.pos_rad += a * sin + b * (cos - 1.0);
            sp.vel_rad_s += w * (a * cos - b * sin);
            sp.acc_rad_s2 -= w * w * (a * sin + b * cos);
            sp.jerk_rad_s3 -= w * w * w * (a * cos - b * sin);
        }
        sp
    }
}

/// The periodic reference of the ILC experiments (thesis 5.1.1, Figure 5.3).
///
/// One cycle of period T = 4·td + 2·tm (3 s for the default td = 0.5 s, tm = 0.5 s):
/// `[0, td)` rest at θ0; `[td, td+tm)` [`Poly7`] θ0→θf; `[td+tm, 3td+tm)` rest at θf;
/// `[3td+tm, 3td+2tm)` Poly7 back to θ0 (or on to θ0 + 2π for
/// [`CycleShape::FullRotation`]); `[3td+2tm, T)` rest.
///
/// `sample(t)` wraps t periodically (t mod T, also for t < 0), so the cycle repeats forever,
/// with the position offset of [`CycleShape::FullRotation`] added. An invalid cycle (period
/// not > 0, non-finite fields; see [`IlcCycle::validate`]) or a NaN time samples as rest at θ0.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct IlcCycle {
    /// Rest angle at the start (and end) of the cycle, rad.
    pub theta0_rad: f64,
    /// Angle reached by the first move, rad.
    pub thetaf_rad: f64,
    /// Dwell td, s (the cycle dwells td, 2td and td).
    pub dwell_s: f64,
    /// Duration of each seventh-degree move tm, s.
    pub move_s: f64,
    /// There and back (θ0 → θf → θ0, the thesis), full rotation (θ0 → θ0 + 2π) or the
    /// exciting Fourier series of `exciting` (identification).
    pub shape: CycleShape,
    /// The Fourier coefficients of the `exciting` shape (unused by the other shapes; all zero
    /// by default). `fourbar trajectory --exciting` prints optimised ones.
    pub exciting: FourierSeries,
}

impl Default for IlcCycle {
    fn default() -> Self {
        Self::THESIS
    }
}

impl IlcCycle {
    /// The thesis cycle: 0 → π → 0 with td = 0.5 s and 0.5-s moves; period 3 s.
    pub const THESIS: Self = Self {
        theta0_rad: 0.0,
        thetaf_rad: PI,
        dwell_s: 0.5,
        move_s: 0.5,
        shape: CycleShape::ThereAndBack,
        exciting: FourierSeries {
            sin_rad: [0.0; EXCITING_HARMONICS],
            cos_rad: [0.0; EXCITING_HARMONICS],
        },
    };

    /// Period T = 4·td + 2·tm, s.
    #[must_use]
    pub fn period_s(&self) -> f64 {
        4.0 * self.dwell_s + 2.0 * self.move_s
    }

    /// Net change of θ1 over one cycle, rad: 0 for there-and-back, 2π for full rotation.
    #[must_use]
    pub fn advance_per_cycle_rad(&self) -> f64 {
        match self.shape {
            CycleShape::ThereAndBack | CycleShape::Exciting => 0.0,
            CycleShape::FullRotation => 2.0 * PI,
        }
    }

    /// Checks that the angles are finite, the dwell finite and non-negative and the move
    /// finite and positive.
    ///
    /// # Errors
    /// [`ParamError::NonFinite`], [`ParamError::Negative`] or [`ParamError::NonPositive`]
    /// naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        finite("theta0_rad", self.theta0_rad)?;
        finite("thetaf_rad", self.thetaf_rad)?;
        finite("dwell_s", self.dwell_s)?;
        finite("move_s", self.move_s)?;
        for v in self.exciting.sin_rad.iter().chain(&self.exciting.cos_rad) {
            finite("exciting", *v)?;
        }
        if self.dwell_s < 0.0 {
            return Err(ParamError::Negative {
                field: "dwell_s",
                value: self.dwell_s,
            });
        }
        if self.move_s <= 0.0 {
            return Err(ParamError::NonPositive {
                field: "move_s",
                value: self.move_s,
            });
        }
        Ok(())
    }

    /// The index k of the cycle containing `t_s` and the time inside it, in `[0, T)`.
    #[must_use]
    pub fn split_time(&self, t_s: f64) -> (i64, f64) {
        let period = self.period_s();
        let k = libm::floor(t_s / period);
        let mut tau = t_s - k * period;
        let mut k = k as i64;
        // Round-off in t − k·T can land exactly on T or just below 0.
        if tau >= period {
            tau -= period;
            k += 1;
        }
        if tau < 0.0 {
            tau = 0.0;
        }
        (k, tau)
    }

    /// The sample at time `tau_s` inside cycle 0 (no wrapping), `tau_s` in `[0, T)`.
    fn sample_in_cycle(&self, tau_s: f64) -> Setpoint {
        if self.shape == CycleShape::Exciting {
            let omega = 2.0 * PI / self.period_s();
            return self.exciting.sample(self.theta0_rad, omega, tau_s);
        }
        let td = self.dwell_s;
        let tm = self.move_s;
        let back_to = self.theta0_rad + self.advance_per_cycle_rad();
        let first = Poly7::new(self.theta0_rad, self.thetaf_rad, tm);
        let second = Poly7::new(self.thetaf_rad, back_to, tm);
        if tau_s < td {
            Setpoint::rest(self.theta0_rad)
        } else if tau_s < td + tm {
            first.sample(tau_s - td)
        } else if tau_s < 3.0 * td + tm {
            Setpoint::rest(self.thetaf_rad)
        } else if tau_s < 3.0 * td + 2.0 * tm {
            second.sample(tau_s - (3.0 * td + tm))
        } else {
            Setpoint::rest(back_to)
        }
    }
}

impl Trajectory for IlcCycle {
    fn sample(&self, t_s: f64) -> Setpoint {
        let period = self.period_s();
        if period.is_nan() || period <= 0.0 || !period.is_finite() || !t_s.is_finite() {
            return Setpoint::rest(self.theta0_rad);
        }
        let (k, tau) = self.split_time(t_s);
        let mut sp = self.sample_in_cycle(tau);
        sp.pos_rad += k as f64 * self.advance_per_cycle_rad();
        sp
    }

    fn duration_s(&self) -> f64 {
        self.period_s()
    }
}
