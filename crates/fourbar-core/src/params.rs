//! Mechanical parameters of the four-bar robot (thesis Table 2.1, in SI), their validation and
//! the Grashof classification of the linkage.
//!
//! Frame (docs/model.md): link 1 (length `d1`, actuated) turns about O = (0, 0); link 3 (length
//! `d3`) turns about P = (−l, 0); link 2 (length `d2`) joins B (end of link 1) to C (end of
//! link 3). Centres of mass: link 1 at `lc1` from O, link 2 at `lc2` from B, link 3 at `lc3`
//! from P, all on the line of the link.

use core::f64::consts::PI;
use core::fmt;

/// Which of the two assemblies of the closed chain the robot is built in.
///
/// For a given θ1 the two circles (about B with radius d2, about P with radius d3) meet in two
/// mirror-image points C. `Up` is the assembly with C on the *right* of the directed line from B
/// to P, i.e. `(P − B) × (C − B) < 0`; for the thesis robot that is the configuration with C
/// above the ground line (θ3 in (0, π)) at every θ1. `Down` is its mirror image. The choice is
/// made by this sign, never by the thesis's arccos rule, which cannot tell the roots apart.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Branch {
    /// C on the right of B→P (above the ground line for the thesis robot): the thesis's
    /// configuration (Figure 2.4, left).
    #[default]
    Up,
    /// The mirror image of [`Branch::Up`] (Figure 2.4, right).
    Down,
}

impl Branch {
    /// +1 for `Up`, −1 for `Down`: the sign of the offset of C from the line B→P, measured
    /// along that line's clockwise normal.
    #[inline]
    #[must_use]
    pub const fn sign(self) -> f64 {
        match self {
            Self::Up => 1.0,
            Self::Down => -1.0,
        }
    }
}

/// Grashof classification of the four-bar, seen from the actuated link 1 (input) and link 3
/// (output). With s the shortest and L the longest of (d1, d2, d3, l), and p, q the other two:
/// Grashof if s + L < p + q, change point if equal, non-Grashof (triple rocker) if greater.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Grashof {
    /// Link 1 is the shortest: it turns fully, link 3 rocks. The thesis robot.
    CrankRocker,
    /// The ground link l is the shortest: both link 1 and link 3 turn fully.
    DoubleCrank,
    /// The coupler d2 is the shortest: links 1 and 3 both rock (Grashof double rocker).
    DoubleRocker,
    /// Link 3 is the shortest: link 3 turns fully while the input link 1 rocks.
    RockerCrank,
    /// s + L = p + q: the linkage can fold flat, where the two branches meet and the
    /// constraint Jacobian is singular.
    ChangePoint,
    /// s + L > p + q: no link turns fully (triple rocker).
    NonGrashof,
}

/// A parameter set that cannot describe a working robot. Each variant names the field and
/// carries the offending value.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ParamError {
    /// A value that must be strictly positive (a link length, mass, inertia, ratio) is not.
    NonPositive {
        /// The field name, as in [`RobotParams`].
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A value that may be zero but not negative (centre-of-mass offset, rotor inertia,
    /// friction) is negative.
    Negative {
        /// The field name, as in [`RobotParams`].
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A value is NaN or infinite.
    NonFinite {
        /// The field name, as in [`RobotParams`] (or the argument name).
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The chain cannot be closed at any θ1: the distance |B − P| ranges over
    /// [`rho_min_m`, `rho_max_m`] but closure needs it within [|d2 − d3|, d2 + d3].
    NeverCloses {
        /// Smallest distance from B to P over a full turn of link 1, m (|l − d1|).
        rho_min_m: f64,
        /// Largest distance from B to P over a full turn of link 1, m (l + d1).
        rho_max_m: f64,
        /// Smallest distance the dyad (d2, d3) can span, m (|d2 − d3|).
        reach_min_m: f64,
        /// Largest distance the dyad (d2, d3) can span, m (d2 + d3).
        reach_max_m: f64,
    },
    /// The chain cannot close (or only closes flat, at a parallel singularity) at this θ1,
    /// which lies inside the commanded range.
    ClosureLost {
        /// An input angle inside the range where the chain does not close, rad.
        theta1_rad: f64,
    },
    /// The commanded range is empty (`theta_min_rad > theta_max_rad`).
    EmptyRange {
        /// Lower end of the range, rad.
        theta_min_rad: f64,
        /// Upper end of the range, rad.
        theta_max_rad: f64,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NonPositive { field, value } => {
                write!(f, "parameter `{field}` must be > 0, got {value}")
            }
            Self::Negative { field, value } => {
                write!(f, "parameter `{field}` must be >= 0, got {value}")
            }
            Self::NonFinite { field, value } => {
                write!(f, "parameter `{field}` must be finite, got {value}")
            }
            Self::NeverCloses {
                rho_min_m,
                rho_max_m,
                reach_min_m,
                reach_max_m,
            } => write!(
                f,
                "the linkage cannot close at any input angle: |B - P| spans [{rho_min_m}, {rho_max_m}] m \
                 but links 2 and 3 only span [{reach_min_m}, {reach_max_m}] m"
            ),
            Self::ClosureLost { theta1_rad } => write!(
                f,
                "the linkage cannot close at theta1 = {theta1_rad} rad, inside the commanded range"
            ),
            Self::EmptyRange {
                theta_min_rad,
                theta_max_rad,
            } => write!(
                f,
                "empty angle range: theta_min = {theta_min_rad} rad > theta_max = {theta_max_rad} rad"
            ),
        }
    }
}

impl core::error::Error for ParamError {}

/// Mechanical parameters of the robot, SI units. `Default` is thesis Table 2.1 with the 1:4
/// pulley and no rotor inertia or friction.
///
/// Lengths are link-axis distances; inertias are about each link's centre of mass, about the
/// joint axis (vertical, parallel to gravity, so gravity does no work). Friction and rotor
/// inertia are the optional "real plant" terms the thesis neglects.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct RobotParams {
    /// Length of link 1 (actuated crank), O to B, m. Table 2.1: 68.58 mm.
    pub d1_m: f64,
    /// Length of link 2 (coupler), B to C, m. Table 2.1: 149.225 mm.
    pub d2_m: f64,
    /// Length of link 3 (rocker), P to C, m. Table 2.1: 114.3 mm.
    pub d3_m: f64,
    /// Distance between the ground pivots O and P, m (P = (−l, 0)). Table 2.1: 149.225 mm.
    pub l_m: f64,
    /// Centre of mass of link 1, distance from O along the link, m. Table 2.1: 29.748 mm.
    pub lc1_m: f64,
    /// Centre of mass of link 2, distance from B along the link, m. Table 2.1: d2/2.
    pub lc2_m: f64,
    /// Centre of mass of link 3, distance from P along the link, m. Table 2.1: 53.54 mm.
    pub lc3_m: f64,
    /// Mass of link 1, kg. Table 2.1: 0.088 kg.
    pub m1_kg: f64,
    /// Mass of link 2, kg. Table 2.1: 0.166 kg.
    pub m2_kg: f64,
    /// Mass of link 3, kg. Table 2.1: 0.138 kg.
    pub m3_kg: f64,
    /// Moment of inertia of link 1 about its centre of mass, kg·m². Table 2.1: 6.449e-5.
    pub i1_kgm2: f64,
    /// Moment of inertia of link 2 about its centre of mass, kg·m². Table 2.1: 4.63e-4.
    pub i2_kgm2: f64,
    /// Moment of inertia of link 3 about its centre of mass, kg·m². Table 2.1: 2.265e-4.
    pub i3_kgm2: f64,
    /// Motor turns per link turn (4 for the 1:4 pulley, eq 2.21–2.24): τ_motor = τ_link / ratio.
    pub transmission_ratio: f64,
    /// Rotor (plus drive pulley) inertia on the motor side, kg·m²; reflected to the link side
    /// as `rotor_inertia_kgm2 · transmission_ratio²`. Default 0 (neglected by the thesis).
    pub rotor_inertia_kgm2: f64,
    /// Viscous friction coefficient on the link side, N·m·s/rad. Default 0.
    pub viscous_nms_per_rad: f64,
    /// Coulomb friction torque magnitude on the link side, N·m. Default 0.
    pub coulomb_nm: f64,
    /// Velocity scale of the smoothed Coulomb friction, rad/s: the friction torque is
    /// `coulomb_nm · tanh(θ̇1 / coulomb_smoothing_rad_s)` when this is > 0, and
    /// `coulomb_nm · sign(θ̇1)` with sign(0) = 0 when it is 0 (the default). The smooth form
    /// keeps a fixed-step integrator from chattering about θ̇1 = 0.
    pub coulomb_smoothing_rad_s: f64,
    /// The assembly branch: up (C above the ground line for the thesis robot) or its mirror
    /// image, down.
    pub branch: Branch,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self::THESIS
    }
}

/// `Ok(())` if `value` is finite and > 0.
fn positive(field: &'static str, value: f64) -> Result<(), ParamError> {
    if !value.is_finite() {
        Err(ParamError::NonFinite { field, value })
    } else if value <= 0.0 {
        Err(ParamError::NonPositive { field, value })
    } else {
        Ok(())
    }
}

/// `Ok(())` if `value` is finite and >= 0.
fn non_negative(field: &'static str, value: f64) -> Result<(), ParamError> {
    if !value.is_finite() {
        Err(ParamError::NonFinite { field, value })
    } else if value < 0.0 {
        Err(ParamError::Negative { field, value })
    } else {
        Ok(())
    }
}

impl RobotParams {
    /// Thesis Table 2.1 in SI, 1:4 pulley, up branch, no rotor inertia, no friction.
    pub const THESIS: Self = Self {
        d1_m: 0.06858,
        d2_m: 0.149225,
        d3_m: 0.1143,
        l_m: 0.149225,
        lc1_m: 0.029748,
        lc2_m: 0.149225 / 2.0,
        lc3_m: 0.05354,
        m1_kg: 0.088,
        m2_kg: 0.166,
        m3_kg: 0.138,
        i1_kgm2: 6.449e-5,
        i2_kgm2: 4.63e-4,
        i3_kgm2: 2.265e-4,
        transmission_ratio: 4.0,
        rotor_inertia_kgm2: 0.0,
        viscous_nms_per_rad: 0.0,
        coulomb_nm: 0.0,
        coulomb_smoothing_rad_s: 0.0,
        branch: Branch::Up,
    };

    /// The same robot with `d_kgm2` added to the inertia of link 1 (thesis 5.1.2 perturbs the
    /// controller's model by +0.001 kg·m²).
    #[must_use]
    pub fn with_link1_inertia_offset(self, d_kgm2: f64) -> Self {
        Self {
            i1_kgm2: self.i1_kgm2 + d_kgm2,
            ..self
        }
    }

    /// The same robot in the other assembly branch.
    #[must_use]
    pub fn with_branch(self, branch: Branch) -> Self {
        Self { branch, ..self }
    }

    /// Checks every field and that the chain closes for at least one θ1, and classifies the
    /// linkage.
    ///
    /// Link lengths, masses, inertias about the centre of mass and the transmission ratio must
    /// be finite and > 0; centre-of-mass offsets, rotor inertia, friction and the friction
    /// smoothing must be finite and >= 0.
    ///
    /// # Errors
    /// The first offending field, in declaration order, or [`ParamError::NeverCloses`].
    pub fn validate(&self) -> Result<Grashof, ParamError> {
        positive("d1_m", self.d1_m)?;
        positive("d2_m", self.d2_m)?;
        positive("d3_m", self.d3_m)?;
        positive("l_m", self.l_m)?;
        non_negative("lc1_m", self.lc1_m)?;
        non_negative("lc2_m", self.lc2_m)?;
        non_negative("lc3_m", self.lc3_m)?;
        positive("m1_kg", self.m1_kg)?;
        positive("m2_kg", self.m2_kg)?;
        positive("m3_kg", self.m3_kg)?;
        positive("i1_kgm2", self.i1_kgm2)?;
        positive("i2_kgm2", self.i2_kgm2)?;
        positive("i3_kgm2", self.i3_kgm2)?;
        positive("transmission_ratio", self.transmission_ratio)?;
        non_negative("rotor_inertia_kgm2", self.rotor_inertia_kgm2)?;
        non_negative("viscous_nms_per_rad", self.viscous_nms_per_rad)?;
        non_negative("coulomb_nm", self.coulomb_nm)?;
        non_negative("coulomb_smoothing_rad_s", self.coulomb_smoothing_rad_s)?;

        // |B − P|² = l² + d1² + 2 l d1 cos θ1, so |B − P| spans [|l − d1|, l + d1]; the dyad of
        // links 2 and 3 reaches [|d2 − d3|, d2 + d3]. The chain closes somewhere iff these meet.
        let rho_min_m = (self.l_m - self.d1_m).abs();
        let rho_max_m = self.l_m + self.d1_m;
        let reach_min_m = (self.d2_m - self.d3_m).abs();
        let reach_max_m = self.d2_m + self.d3_m;
        if rho_max_m < reach_min_m || rho_min_m > reach_max_m {
            return Err(ParamError::NeverCloses {
                rho_min_m,
                rho_max_m,
                reach_min_m,
                reach_max_m,
            });
        }
        Ok(self.grashof())
    }

    /// The Grashof class of the linkage (no validation).
    #[must_use]
    pub fn grashof(&self) -> Grashof {
        let links = [self.d1_m, self.d2_m, self.d3_m, self.l_m];
        let [first, ..] = links;
        // (index, length) of the first shortest and the first longest link.
        let (mut shortest, mut longest) = ((0, first), (0, first));
        for (i, len) in links.into_iter().enumerate() {
            if len < shortest.1 {
                shortest = (i, len);
            }
            if len > longest.1 {
                longest = (i, len);
            }
        }
        let total: f64 = links.iter().sum();
        let s_plus_l = shortest.1 + longest.1;
        let p_plus_q = total - s_plus_l;
        // Relative tolerance for the change-point equality: the sums are of 4 lengths.
        let tol = 8.0 * f64::EPSILON * total;
        if (s_plus_l - p_plus_q).abs() <= tol {
            Grashof::ChangePoint
        } else if s_plus_l > p_plus_q {
            Grashof::NonGrashof
        } else {
            match shortest.0 {
                0 => Grashof::CrankRocker,
                1 => Grashof::DoubleRocker,
                2 => Grashof::RockerCrank,
                _ => Grashof::DoubleCrank,
            }
        }
    }

    /// Checks that the chain closes, away from the flat (parallel-singular) configurations,
    /// at every θ1 in `[theta_min_rad, theta_max_rad]`.
    ///
    /// # Errors
    /// [`ParamError::NonFinite`] or [`ParamError::EmptyRange`] for a bad range, any error of
    /// [`RobotParams::validate`], or [`ParamError::ClosureLost`] with an angle of the range at
    /// which the chain does not close.
    pub fn check_range(&self, theta_min_rad: f64, theta_max_rad: f64) -> Result<(), ParamError> {
        if !theta_min_rad.is_finite() {
            return Err(ParamError::NonFinite {
                field: "theta_min_rad",
                value: theta_min_rad,
            });
        }
        if !theta_max_rad.is_finite() {
            return Err(ParamError::NonFinite {
                field: "theta_max_rad",
                value: theta_max_rad,
            });
        }
        if theta_min_rad > theta_max_rad {
            return Err(ParamError::EmptyRange {
                theta_min_rad,
                theta_max_rad,
            });
        }
        self.validate()?;
        // |B − P| grows monotonically with −cos θ1, so its extremes over the range are where
        // cos θ1 is extreme: at a multiple of π inside the range, or at an end.
        let (theta_cos_max, theta_cos_min) = cos_extremes(theta_min_rad, theta_max_rad);
        let reach_min = (self.d2_m - self.d3_m).abs();
        let reach_max = self.d2_m + self.d3_m;
        for theta in [theta_cos_max, theta_cos_min] {
            let rho = self.b_to_p_m(theta);
            // Strict: at the boundary the chain closes only flat, where J_g2 is singular.
            if !(rho > reach_min && rho < reach_max) {
                return Err(ParamError::ClosureLost { theta1_rad: theta });
            }
        }
        Ok(())
    }

    /// Distance from B (end of link 1) to the ground pivot P of link 3 at `theta1_rad`, m.
    fn b_to_p_m(&self, theta1_rad: f64) -> f64 {
        let (s, c) = libm::sincos(theta1_rad);
        let dx = -self.l_m - self.d1_m * c;
        let dy = -self.d1_m * s;
        libm::sqrt(dx * dx + dy * dy)
    }
}

/// The angles in `[lo, hi]` where cos is largest and smallest.
fn cos_extremes(lo: f64, hi: f64) -> (f64, f64) {
    let two_pi = 2.0 * PI;
    // Smallest multiple of 2π (cos = 1) and odd multiple of π (cos = −1) that are >= lo.
    let k_max = libm::ceil(lo / two_pi) * two_pi;
    let k_min = libm::ceil((lo - PI) / two_pi) * two_pi + PI;
    let end_max = if libm::cos(lo) >= libm::cos(hi) {
        lo
    } else {
        hi
    };
    let end_min = if libm::cos(lo) <= libm::cos(hi) {
        lo
    } else {
        hi
    };
    let at_max = if k_max <= hi { k_max } else { end_max };
    let at_min = if k_min <= hi { k_min } else { end_min };
    (at_max, at_min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_robot_is_a_crank_rocker() {
        assert_eq!(RobotParams::default().validate(), Ok(Grashof::CrankRocker));
    }

    #[test]
    fn cos_extremes_finds_interior_multiples_of_pi() {
        let (a, b) = cos_extremes(0.1, 4.0);
        assert_eq!(b, PI);
        assert_eq!(a, 0.1);
        let (a, b) = cos_extremes(-1.0, 1.0);
        assert_eq!(a, 0.0);
        assert_eq!(b, -1.0);
        let (a, b) = cos_extremes(5.0, 7.0);
        assert_eq!(a, 2.0 * PI);
        assert_eq!(b, 5.0);
    }
}
