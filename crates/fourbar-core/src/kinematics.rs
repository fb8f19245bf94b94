//! Closed-form position and velocity/acceleration ratios of the four-bar (thesis 2.2,
//! eq 2.1–2.17, solved as a circle–circle intersection instead of the quadratic in cos θ3).
//!
//! The dynamics needs one `sincos` of θ1, one square root and two divisions (1/ρ² and
//! 1/h, see `Chain`): every other angle enters through dot and cross products of the
//! chain's vectors with e(θ1), which give the cosines and sines of angle differences without
//! further trigonometry. Angles are only formed (with `atan2`) for [`Position`], off the hot
//! path of the dynamics.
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

/// Internal: the chain at one θ1, in the few scalars the dynamics needs (no angle formed, no
/// point built). With e1 = e(θ1), B = d1 e1, D = P − B and C − B = (a·D + h·n)/ρ², n = (Dy, −Dx):
///
/// ```text
/// ρ² = |D|² = l² + d1² + 2 l d1 cos θ1      e1·D = −(l cos θ1 + d1)      e1 × D = l sin θ1
/// a  = (C − B)·D = (d2² − d3² + ρ²)/2       h² = d2² ρ² − a²             h = σ √h²
/// ```
///
/// so that e1·(C − B) = d2 cos θ2 and e1 × (C − B) = d2 sin θ2 follow from a, h and these
/// two projections, and (C − B) × D = h = d2 d3 sin(φ2 − θ3) is twice the area of the
/// triangle B C P (zero only at a parallel singularity).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Chain {
    /// cos θ1.
    pub cos_theta1: f64,
    /// sin θ1.
    pub sin_theta1: f64,
    /// 1/ρ², 1/m².
    pub inv_rho_sq: f64,
    /// a = (C − B)·(P − B), m².
    pub bc_dot_bp: f64,
    /// h = (C − B) × (P − B) = d2 d3 sin(φ2 − θ3), m² (signed by the branch).
    pub bc_cross_bp: f64,
    /// 1/h, 1/m².
    pub inv_bc_cross_bp: f64,
    /// e1·(P − B), m.
    pub e1_dot_bp: f64,
    /// e1·(C − B) = d2 cos θ2, m.
    pub d2_cos_theta2: f64,
    /// e1 × (C − B) = d2 sin θ2, m.
    pub d2_sin_theta2: f64,
    /// ρ²·d2 sin θ2, m³: the numerator of θ3′.
    pub theta3_rate_num: f64,
    /// ρ²·(d2 sin θ2 − e1 × (P − B)) = ρ²·d3 sin(θ3 − θ1), m³: the numerator of φ2′.
    pub phi2_rate_num: f64,
    /// d1 / (ρ² h), 1/m³: the common factor of θ3′ and φ2′.
    pub rate_factor: f64,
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

impl FourBarModel {
    /// Solves the loop closure at θ1 (eq 2.1) as the intersection of the circle of radius d2
    /// about B with the circle of radius d3 about P, on this model's branch.
    #[inline]
    pub(crate) fn chain(&self, theta1_rad: f64) -> Result<Chain, ModelError> {
        if !theta1_rad.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let (sin_theta1, cos_theta1) = libm::sincos(theta1_rad);
        self.chain_sc(sin_theta1, cos_theta1, theta1_rad)
    }

    /// [`FourBarModel::chain`] from sin θ1 and cos θ1 computed by the caller (the fused RK4
    /// step rotates them from the step's start); `theta1_rad` only names the angle in errors.
    // Always inlined, as the other helpers of the hot path (`rates`, `mass_and_bias_of`,
    // `rotate`): out of line, the fused RK4 step measured 20 % slower.
    #[inline(always)]
    pub(crate) fn chain_sc(
        &self,
        sin_theta1: f64,
        cos_theta1: f64,
        theta1_rad: f64,
    ) -> Result<Chain, ModelError> {
        let p = &self.params;
        let rho2 = self.rho2_const + self.two_l_d1 * cos_theta1;
        let a = self.a_const + self.l_d1 * cos_theta1;
        let h2 = self.d2_sq * rho2 - a * a;
        // ρ = 0 (B on P) or no intersection; NaN fails the comparison too.
        if !(rho2 > 0.0 && h2 >= 0.0) {
            return Err(ModelError::Unreachable { theta1_rad });
        }
        // |sin(φ2 − θ3)| = |h| / (d2 d3).
        if h2 < self.singular_h2 {
            return Err(ModelError::Singular { theta1_rad });
        }
        let h = self.branch_sign * libm::sqrt(h2);
        let inv_rho_sq = 1.0 / rho2;
        let e1_dot_bp = -(p.l_m * cos_theta1 + p.d1_m);
        let e1_cross_bp = p.l_m * sin_theta1;
        // With n = (Dy, −Dx): e1·n = e1 × D and e1 × n = −e1·D.
        let theta3_rate_num = a * e1_cross_bp - h * e1_dot_bp;
        Ok(Chain {
            cos_theta1,
            sin_theta1,
            inv_rho_sq,
            bc_dot_bp: a,
            bc_cross_bp: h,
            inv_bc_cross_bp: 1.0 / h,
            e1_dot_bp,
            d2_cos_theta2: (a * e1_dot_bp + h * e1_cross_bp) * inv_rho_sq,
            d2_sin_theta2: theta3_rate_num * inv_rho_sq,
            theta3_rate_num,
            phi2_rate_num: theta3_rate_num - e1_cross_bp * rho2,
            rate_factor: p.d1_m * inv_rho_sq / h,
        })
    }

    /// The derivatives of φ2 and θ3 with respect to θ1 (module doc for the derivation).
    #[inline(always)]
    pub(crate) fn rates(&self, ch: &Chain) -> Rates {
        let d1 = self.params.d1_m;
        // First order, projected on e(θ3) and e(φ2):
        //   φ2′ = d1 sin(θ3 − θ1) / (d2 sin(φ2 − θ3)),  θ3′ = d1 sin θ2 / (d3 sin(φ2 − θ3)),
        // with d3 sin(θ3 − θ1) = e1 × (C − P) = d2 sin θ2 − e1 × D and
        // d2 d3 sin(φ2 − θ3) = h (the numerators and factor of `Chain`):
        let phi2_d = ch.phi2_rate_num * ch.rate_factor;
        let theta3_d = ch.theta3_rate_num * ch.rate_factor;
        // Second order, same projections:
        //   φ2″ = −(d1 cos(θ1 − θ3) + d2 cos(φ2 − θ3) φ2′² − d3 θ3′²) / (d2 sin(φ2 − θ3))
        //   θ3″ = (−d1 cos θ2 − d2 φ2′² + d3 cos(φ2 − θ3) θ3′²) / (d3 sin(φ2 − θ3))
        // with d3 cos(θ1 − θ3) = d2 cos θ2 − e1·D and
        // d2 d3 cos(φ2 − θ3) = (C − B)·(C − P) = d2² − a:
        let d1_d3_cos13 = d1 * (ch.d2_cos_theta2 - ch.e1_dot_bp);
        let d2_d3_cos23 = self.d2_sq - ch.bc_dot_bp;
        let phi2_d_sq = phi2_d * phi2_d;
        let theta3_d_sq = theta3_d * theta3_d;
        let phi2_dd = -(d1_d3_cos13 + d2_d3_cos23 * phi2_d_sq - self.d3_sq * theta3_d_sq)
            * ch.inv_bc_cross_bp;
        let theta3_dd = (-d1 * ch.d2_cos_theta2 - self.d2_sq * phi2_d_sq
            + d2_d3_cos23 * theta3_d_sq)
            * ch.inv_bc_cross_bp;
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
        let b = [p.d1_m * ch.cos_theta1, p.d1_m * ch.sin_theta1];
        let d = [-p.l_m - b[0], -b[1]];
        // C = B + (a·D + h·n)/ρ², n = (Dy, −Dx).
        let bc = [
            (ch.bc_dot_bp * d[0] + ch.bc_cross_bp * d[1]) * ch.inv_rho_sq,
            (ch.bc_dot_bp * d[1] - ch.bc_cross_bp * d[0]) * ch.inv_rho_sq,
        ];
        let c = [b[0] + bc[0], b[1] + bc[1]];
        let theta2_rad = libm::atan2(ch.d2_sin_theta2, ch.d2_cos_theta2);
        let theta3_rad = libm::atan2(c[1], c[0] + p.l_m);
        // Residual of eq 2.1 from the reported angles, so it checks the angles a caller sees
        // (θ1's sine and cosine are the chain's: the same `sincos` of the same angle).
        let (s1, c1) = (ch.sin_theta1, ch.cos_theta1);
        let (s12, c12) = libm::sincos(theta1_rad + theta2_rad);
        let (s3, c3) = libm::sincos(theta3_rad);
        let rx = p.d1_m * c1 + p.d2_m * c12 + p.l_m - p.d3_m * c3;
        let ry = p.d1_m * s1 + p.d2_m * s12 - p.d3_m * s3;
        let closure_residual_m = libm::sqrt(rx * rx + ry * ry);
        // μ = the angle between C − B and C − P: sin μ ∝ |h|, cos μ ∝ d2² − a.
        let transmission_angle_rad = libm::atan2(ch.bc_cross_bp.abs(), self.d2_sq - ch.bc_dot_bp);
        Position {
            theta1_rad,
            theta2_rad,
            theta3_rad,
            b_m: b,
            c_m: c,
            closure_residual_m,
            serial_margin_rad: libm::atan2(ch.d2_sin_theta2.abs(), ch.d2_cos_theta2.abs()),
            transmission_angle_rad,
            parallel_margin_rad: transmission_angle_rad.min(PI - transmission_angle_rad),
        }
    }
}
