//! Closed-form position and velocity/acceleration ratios of the four-bar (thesis 2.2,
//! eq 2.1–2.17, solved as a circle–circle intersection instead of the quadratic in cos θ3).
//!
//! The position solution needs one `sincos` of θ1, one division and one square root; every
//! other angle enters through the unit vectors e(θ1), e(φ2), e(θ3), whose dot and cross products
//! give the cosines and sines of angle differences without further trigonometry. Angles are
//! only formed (with `atan2`) for [`Position`], off the hot path of the dynamics.
//!
//! Derivatives of the loop closure (eq 2.1) `d1 e(θ1) + d2 e(φ2) = P + d3 e(θ3)` with respect
//! to θ1, writing e⊥(a) = (−sin a, cos a) and ′ for d/dθ1:
//!
//! ```text
//! d1 e⊥(θ1) + d2 e⊥(φ2) φ2′ = d3 e⊥(θ3) θ3′
//! −d1 e(θ1) + d2 e⊥(φ2) φ2″ − d2 e(φ2) φ2′² = d3 e⊥(θ3) θ3″ − d3 e(θ3) θ3′²
//! ```
//!
//! Projecting on e(θ3) eliminates θ3′ (θ3″), projecting on e(φ2) eliminates φ2′ (φ2″); with
//! e⊥(a)·e(b) = sin(b − a) and e(a)·e(b) = cos(a − b) this gives the closed forms in
//! [`FourBarModel::ratios`]. The common denominator sin(φ2 − θ3) is det J_g2 / (d2 d3)
//! (eq 2.60); it vanishes only at a parallel singularity.

use core::f64::consts::PI;

use crate::dynamics::FourBarModel;
use crate::error::ModelError;

/// Below this |sin(φ2 − θ3)| (links 2 and 3 aligned: det J_g2 = d2·d3·sin(φ2 − θ3) ≈ 0) the
/// chain is treated as parallel-singular: the ratios would exceed ~1e10.
pub const PARALLEL_SINGULAR_SIN: f64 = 1e-10;

/// The assembled chain at one input angle.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Position {
    /// Input angle θ1 (absolute, link 1 from +x, counter-clockwise), rad, as given.
    pub theta1_rad: f64,
    /// θ2: angle of link 2 *relative to link 1*, rad, in (−π, π]. The absolute angle of link 2
    /// is φ2 = θ1 + θ2.
    pub theta2_rad: f64,
    /// θ3: absolute angle of link 3 at P = (−l, 0), rad, in (−π, π].
    pub theta3_rad: f64,
    /// Joint B (end of link 1), m, frame with origin O at link 1's pivot.
    pub b_m: [f64; 2],
    /// Joint C (links 2 and 3), m, same frame.
    pub c_m: [f64; 2],
    /// |d1 e(θ1) + d2 e(θ1 + θ2) − P − d3 e(θ3)| evaluated from the reported angles (eq 2.1),
    /// m: round-off for a correct solution.
    pub closure_residual_m: f64,
    /// Distance of θ2 from the serial singularities θ2 = 0 and θ2 = π (links 1 and 2
    /// aligned), rad, in [0, π/2].
    pub serial_margin_rad: f64,
    /// Transmission angle μ at C, between links 2 and 3 (the angle B–C–P), rad, in [0, π].
    /// The ideal is π/2; the chain is parallel-singular at 0 and π.
    pub transmission_angle_rad: f64,
    /// Distance of the transmission angle from the parallel singularities μ = 0 and μ = π,
    /// rad, in [0, π/2].
    pub parallel_margin_rad: f64,
}

/// Position and the derivatives of the passive angles with respect to the input angle.
/// Multiply by θ̇1 (and add the θ̇1² terms) to get rates: θ̇2 = dtheta2·θ̇1,
/// θ̈2 = dtheta2·θ̈1 + d2theta2·θ̇1².
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Ratios {
    /// The position at this θ1.
    pub position: Position,
    /// dθ2/dθ1 (θ2 relative to link 1), dimensionless.
    pub dtheta2: f64,
    /// dθ3/dθ1, dimensionless.
    pub dtheta3: f64,
    /// d²θ2/dθ1², 1/rad.
    pub d2theta2: f64,
    /// d²θ3/dθ1², 1/rad.
    pub d2theta3: f64,
}

/// Internal: the chain at one θ1 as unit vectors, plus the ratios. Everything the dynamics
/// needs, with no angle formed.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Chain {
    /// e(θ1).
    pub e1: [f64; 2],
    /// e(θ3).
    pub e3: [f64; 2],
    /// B, m.
    pub b: [f64; 2],
    /// C, m.
    pub c: [f64; 2],
    /// sin θ2 = e1 × e2.
    pub s2: f64,
    /// cos θ2 = e1 · e2.
    pub c2: f64,
    /// sin(φ2 − θ3) = e3 × e2.
    pub s23: f64,
    /// 1 / sin(φ2 − θ3).
    pub inv_s23: f64,
    /// cos(φ2 − θ3) = e2 · e3.
    pub c23: f64,
}

/// Internal: first and second derivatives of φ2 and θ3 with respect to θ1.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Rates {
    /// dφ2/dθ1 = 1 + dθ2/dθ1.
    pub phi2_d: f64,
    /// dθ3/dθ1.
    pub theta3_d: f64,
    /// d²φ2/dθ1² = d²θ2/dθ1².
    pub phi2_dd: f64,
    /// d²θ3/dθ1².
    pub theta3_dd: f64,
}

#[inline]
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[inline]
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

impl FourBarModel {
    /// Solves the loop closure at θ1 (eq 2.1) as the intersection of the circle of radius d2
    /// about B with the circle of radius d3 about P, on this model's branch.
    #[inline]
    pub(crate) fn chain(&self, theta1_rad: f64) -> Result<Chain, ModelError> {
        if !theta1_rad.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let p = &self.params;
        let (s1, c1) = libm::sincos(theta1_rad);
        let b = [p.d1_m * c1, p.d1_m * s1];
        // D = P − B.
        let dx = -p.l_m - b[0];
        let dy = -b[1];
        let rho2 = dx * dx + dy * dy;
        // C = B + α·D + β·σ·n with n = (Dy, −Dx) the clockwise normal of D (|n| = ρ) and
        // σ = ±1 the branch: α·ρ is the foot of C on B→P and β·ρ its height above that line.
        let inv_rho2 = 1.0 / rho2;
        let alpha = 0.5 * (self.d2_sq_minus_d3_sq * inv_rho2 + 1.0);
        let beta2 = self.d2_sq * inv_rho2 - alpha * alpha;
        // ρ = 0 (B on P) makes β² NaN.
        if rho2 <= 0.0 || beta2.is_nan() || beta2 < 0.0 {
            return Err(ModelError::Unreachable { theta1_rad });
        }
        let beta = self.branch_sign * libm::sqrt(beta2);
        // sin(φ2 − θ3) = e3 × e2 = ((C − B) − D) × (C − B) / (d2 d3) = β ρ² / (d2 d3): twice
        // the area of triangle B C P over d2 d3. Formed from β directly so that the division
        // by it starts as soon as the square root is done.
        let s23 = beta * rho2 * self.inv_d2 * self.inv_d3;
        if s23.abs() < PARALLEL_SINGULAR_SIN {
            return Err(ModelError::Singular { theta1_rad });
        }
        let inv_s23 = 1.0 / s23;
        let bc = [alpha * dx + beta * dy, alpha * dy - beta * dx];
        let c = [b[0] + bc[0], b[1] + bc[1]];
        let e1 = [c1, s1];
        let e2 = [bc[0] * self.inv_d2, bc[1] * self.inv_d2];
        let e3 = [(c[0] + p.l_m) * self.inv_d3, c[1] * self.inv_d3];
        Ok(Chain {
            e1,
            e3,
            b,
            c,
            s2: cross(e1, e2),
            c2: dot(e1, e2),
            s23,
            inv_s23,
            c23: dot(e2, e3),
        })
    }

    /// The derivatives of φ2 and θ3 with respect to θ1 (module doc for the derivation).
    #[inline]
    pub(crate) fn rates(&self, ch: &Chain) -> Rates {
        let inv_s23 = ch.inv_s23;
        // First order, projected on e(θ3) and e(φ2):
        //   φ2′ = d1 sin(θ3 − θ1) / (d2 sin(φ2 − θ3)),  θ3′ = d1 sin θ2 / (d3 sin(φ2 − θ3)).
        let s31 = cross(ch.e1, ch.e3);
        let c31 = dot(ch.e1, ch.e3);
        let phi2_d = self.d1_over_d2 * s31 * inv_s23;
        let theta3_d = self.d1_over_d3 * ch.s2 * inv_s23;
        // Second order, same projections:
        //   φ2″ = −(d1 cos(θ1 − θ3) + d2 cos(φ2 − θ3) φ2′² − d3 θ3′²) / (d2 sin(φ2 − θ3))
        //   θ3″ = (−d1 cos θ2 − d2 φ2′² + d3 cos(φ2 − θ3) θ3′²) / (d3 sin(φ2 − θ3))
        let phi2_d_sq = phi2_d * phi2_d;
        let theta3_d_sq = theta3_d * theta3_d;
        let phi2_dd =
            -(self.d1_over_d2 * c31 + ch.c23 * phi2_d_sq - self.d3_over_d2 * theta3_d_sq) * inv_s23;
        let theta3_dd = (-self.d1_over_d3 * ch.c2 - self.d2_over_d3 * phi2_d_sq
            + ch.c23 * theta3_d_sq)
            * inv_s23;
        Rates {
            phi2_d,
            theta3_d,
            phi2_dd,
            theta3_dd,
        }
    }

    /// The position of the chain at `theta1_rad` on this model's branch: passive angles, joint
    /// points, loop-closure residual and singularity margins.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a NaN/infinite angle, [`ModelError::Unreachable`] where
    /// the chain cannot close, [`ModelError::Singular`] at a parallel singularity.
    pub fn kinematics(&self, theta1_rad: f64) -> Result<Position, ModelError> {
        let ch = self.chain(theta1_rad)?;
        Ok(self.position(theta1_rad, &ch))
    }

    /// Position plus dθ2/dθ1, dθ3/dθ1 and the second derivatives, from differentiating the
    /// closure equations (module doc).
    ///
    /// # Errors
    /// As [`FourBarModel::kinematics`].
    pub fn ratios(&self, theta1_rad: f64) -> Result<Ratios, ModelError> {
        let ch = self.chain(theta1_rad)?;
        let r = self.rates(&ch);
        Ok(Ratios {
            position: self.position(theta1_rad, &ch),
            dtheta2: r.phi2_d - 1.0,
            dtheta3: r.theta3_d,
            d2theta2: r.phi2_dd,
            d2theta3: r.theta3_dd,
        })
    }

    fn position(&self, theta1_rad: f64, ch: &Chain) -> Position {
        let p = &self.params;
        let theta2_rad = libm::atan2(ch.s2, ch.c2);
        let theta3_rad = libm::atan2(ch.e3[1], ch.e3[0]);
        // Residual of eq 2.1 from the reported angles, so it checks the angles a caller sees.
        let (s1, c1) = libm::sincos(theta1_rad);
        let (s12, c12) = libm::sincos(theta1_rad + theta2_rad);
        let (s3, c3) = libm::sincos(theta3_rad);
        let rx = p.d1_m * c1 + p.d2_m * c12 + p.l_m - p.d3_m * c3;
        let ry = p.d1_m * s1 + p.d2_m * s12 - p.d3_m * s3;
        let closure_residual_m = libm::sqrt(rx * rx + ry * ry);
        let transmission_angle_rad = libm::atan2(ch.s23.abs(), ch.c23);
        Position {
            theta1_rad,
            theta2_rad,
            theta3_rad,
            b_m: ch.b,
            c_m: ch.c,
            closure_residual_m,
            serial_margin_rad: libm::atan2(ch.s2.abs(), ch.c2.abs()),
            transmission_angle_rad,
            parallel_margin_rad: transmission_angle_rad.min(PI - transmission_angle_rad),
        }
    }
}
