//! Reduced closed-chain dynamics of the four-bar by the Lagrange–d'Alembert projection
//! (thesis 2.3, eq 2.42–2.64, re-derived; docs/model.md lists the printed errors).
//!
//! Open the loop at C: coordinates θ = (θ1, θ2, θ3) with θ2 relative to link 1. The open-chain
//! model (eq 2.50) is M(θ) θ̈ + F(θ, θ̇) = β τ with, writing c2 = cos θ2, s2 = sin θ2,
//! J1 = I1 + m1 Lc1², A2 = m2 Lc2² + I2, K = m2 d1 Lc2, J3 = I3 + m3 Lc3²:
//!
//! ```text
//! M = [ J1 + m2 d1² + A2 + 2K c2   A2 + K c2   0  ]      F = [ −K s2 θ̇2 (2θ̇1 + θ̇2) ]
//!     [ A2 + K c2                  A2          0  ]          [  K s2 θ̇1²            ]
//!     [ 0                          0           J3 ]          [  0                    ]
//! ```
//!
//! (eq 2.51 with M₂₂ = m2 Lc2² + I2, not m2 Lc1² + I2; eq 2.52.) The closure constraint
//! (eq 2.54–2.60) makes θ̇ = S θ̇1 with S = [1; −J_g2⁻¹ J_g1] = [1; θ2′; θ3′] and
//! θ̈ = S θ̈1 + S′ θ̇1², S′ = [0; θ2″; θ3″] (′ = d/dθ1, from [`crate::kinematics`]). Projecting
//! with Sᵀ (eq 2.62–2.64, with the sign of the Ṡ term corrected):
//!
//! ```text
//! M̄(θ1)     = Sᵀ M S
//! F̄(θ1, θ̇1) = Sᵀ (F + M S′ θ̇1²)  = θ̇1² · [ −K s2 θ2′ (1 + θ2′) + θ2″ (M12 + M22 θ2′) + J3 θ3′ θ3″ ]
//! ```
//!
//! Optional plant terms: the rotor inertia reflected through the pulley, J_r·n², adds to M̄;
//! friction (viscous b·θ̇1 plus Coulomb) is returned separately in [`Reduced::friction_nm`].

use crate::error::ModelError;
use crate::kinematics::{Chain, PARALLEL_SINGULAR_SIN};
use crate::model::{Model, Reduced};
use crate::params::{ParamError, RobotParams};

/// The thesis four-bar robot as a [`Model`]: closed-form kinematics and reduced dynamics.
///
/// Construct with [`FourBarModel::new`], which validates the parameters and precomputes the
/// constant inertia combinations, so that one evaluation costs one `sincos`, one `sqrt`
/// and two divisions (1/ρ² and 1/sin(φ2 − θ3)), with no further trigonometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FourBarModel {
    pub(crate) params: RobotParams,
    /// +1 (up) or −1 (down).
    pub(crate) branch_sign: f64,
    /// d2², m².
    pub(crate) d2_sq: f64,
    /// d3², m².
    pub(crate) d3_sq: f64,
    /// ρ² = `rho2_const` + `two_l_d1`·cos θ1 (l² + d1², 2 l d1).
    pub(crate) rho2_const: f64,
    pub(crate) two_l_d1: f64,
    /// a = `a_const` + `l_d1`·cos θ1 ((d2² − d3² + l² + d1²)/2, l d1).
    pub(crate) a_const: f64,
    pub(crate) l_d1: f64,
    /// h² below this is a parallel singularity: (d2 d3 · [`PARALLEL_SINGULAR_SIN`])².
    pub(crate) singular_h2: f64,
    /// J1 + m2 d1² + J_r n²: the part of M̄ carried by link 1 and the rotor.
    m1_const: f64,
    /// A2 = m2 Lc2² + I2 (M22, constant part of M12).
    a2: f64,
    /// K / d2, with K = m2 d1 Lc2 (K enters only as K cos θ2 = (K/d2)·e1·(C − B)).
    k_over_d2: f64,
    /// J3 = I3 + m3 Lc3² (M33).
    j3: f64,
    pub(crate) inv_coulomb_smoothing: f64,
}

impl FourBarModel {
    /// A model of the robot `params`.
    ///
    /// # Errors
    /// Any [`ParamError`] of [`RobotParams::validate`].
    pub fn new(params: RobotParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self::build(params))
    }

    /// The thesis robot (Table 2.1, [`RobotParams::THESIS`], which passes validation: tested).
    #[must_use]
    pub fn thesis() -> Self {
        Self::build(RobotParams::THESIS)
    }

    /// Precomputes the constant inertia combinations; `params` must be valid.
    fn build(params: RobotParams) -> Self {
        let p = &params;
        let j1 = p.i1_kgm2 + p.m1_kg * p.lc1_m * p.lc1_m;
        let a2 = p.m2_kg * p.lc2_m * p.lc2_m + p.i2_kgm2;
        let j3 = p.i3_kgm2 + p.m3_kg * p.lc3_m * p.lc3_m;
        Self {
            params,
            branch_sign: params.branch.sign(),
            d2_sq: p.d2_m * p.d2_m,
            d3_sq: p.d3_m * p.d3_m,
            rho2_const: p.l_m * p.l_m + p.d1_m * p.d1_m,
            two_l_d1: 2.0 * p.l_m * p.d1_m,
            a_const: 0.5 * (p.d2_m * p.d2_m - p.d3_m * p.d3_m + p.l_m * p.l_m + p.d1_m * p.d1_m),
            l_d1: p.l_m * p.d1_m,
            singular_h2: {
                let h = p.d2_m * p.d3_m * PARALLEL_SINGULAR_SIN;
                h * h
            },
            m1_const: j1
                + p.m2_kg * p.d1_m * p.d1_m
                + p.rotor_inertia_kgm2 * p.transmission_ratio * p.transmission_ratio,
            a2,
            k_over_d2: p.m2_kg * p.d1_m * p.lc2_m / p.d2_m,
            j3,
            inv_coulomb_smoothing: if p.coulomb_smoothing_rad_s > 0.0 {
                1.0 / p.coulomb_smoothing_rad_s
            } else {
                0.0
            },
        }
    }

    /// The parameters this model was built from.
    #[must_use]
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// The friction torque at θ̇1 (link side, opposing the motion): viscous plus Coulomb,
    /// with sign(0) = 0 or the tanh smoothing of [`RobotParams::coulomb_smoothing_rad_s`].
    #[inline]
    #[must_use]
    pub fn friction_nm(&self, theta1d_rad_s: f64) -> f64 {
        let p = &self.params;
        let coulomb = if p.coulomb_nm == 0.0 {
            0.0
        } else {
            p.coulomb_nm * self.coulomb_shape(theta1d_rad_s)
        };
        p.viscous_nms_per_rad * theta1d_rad_s + coulomb
    }

    /// M̄(θ1) and the coefficient F̄/θ̇1² at θ1.
    #[inline]
    fn mass_and_bias_coefficient(&self, theta1_rad: f64) -> Result<(f64, f64), ModelError> {
        let ch = self.chain(theta1_rad)?;
        Ok(self.mass_and_bias_of(&ch))
    }

    /// M̄ and F̄/θ̇1² from (sin θ1, cos θ1); `theta1_rad` only names the angle in errors.
    #[inline(always)]
    fn mass_and_bias_sc(
        &self,
        s1: f64,
        c1: f64,
        theta1_rad: f64,
    ) -> Result<(f64, f64), ModelError> {
        let ch = self.chain_sc(s1, c1, theta1_rad)?;
        Ok(self.mass_and_bias_of(&ch))
    }

    /// θ̈1 under the link torque `tau` at velocity `theta1d_rad_s`, from M̄ and F̄/θ̇1².
    #[inline(always)]
    fn acceleration(&self, (mass, bias_coef): (f64, f64), theta1d_rad_s: f64, tau: f64) -> f64 {
        // Multiplying by 1/M̄ rather than dividing by it lets the division start as soon as M̄
        // is known instead of after the numerator: the four RK4 stages are a chain of these.
        let inv_mass = 1.0 / mass;
        (tau - (bias_coef * theta1d_rad_s * theta1d_rad_s + self.friction_nm(theta1d_rad_s)))
            * inv_mass
    }

    /// M̄ and F̄/θ̇1² of the assembled chain.
    #[inline(always)]
    fn mass_and_bias_of(&self, ch: &Chain) -> (f64, f64) {
        let r = self.rates(ch);
        let phi2_d = r.phi2_d; // φ2′ = 1 + θ2′
        let theta2_d = phi2_d - 1.0; // θ2′ (θ2 relative to link 1)
        let theta3_d = r.theta3_d; // θ3′
        let k_cos2 = self.k_over_d2 * ch.d2_cos_theta2; // K cos θ2
        let k_sin2 = self.k_over_d2 * ch.d2_sin_theta2; // K sin θ2
        // eq 2.62: Sᵀ M S = M11 + 2 M12 θ2′ + M22 θ2′² + J3 θ3′², with
        // M11 = J1 + m2 d1² + A2 + 2K c2, M12 = A2 + K c2, M22 = A2, regrouped around
        // φ2′ = 1 + θ2′ (the chain's kinetic energy per θ̇1²/2):
        // M̄ = J1 + m2 d1² + A2 φ2′² + 2K c2 φ2′ + J3 θ3′² (+ the rotor).
        let mass = self.m1_const
            + self.a2 * phi2_d * phi2_d
            + 2.0 * k_cos2 * phi2_d
            + self.j3 * theta3_d * theta3_d;
        // eq 2.63 (corrected): Sᵀ (F + M S′ θ̇1²) / θ̇1²
        // = −K s2 θ2′ (1 + θ2′) + φ2″ (M12 + M22 θ2′) + J3 θ3′ θ3″.
        let m12_plus_m22_theta2_d = self.a2 * phi2_d + k_cos2;
        let bias_coef = -k_sin2 * theta2_d * phi2_d
            + r.phi2_dd * m12_plus_m22_theta2_d
            + self.j3 * theta3_d * r.theta3_dd;
        (mass, bias_coef)
    }

    /// M̄(θ1) alone, kg·m² (link side, including the reflected rotor inertia).
    ///
    /// # Errors
    /// As [`FourBarModel::kinematics`].
    pub fn mass_kgm2(&self, theta1_rad: f64) -> Result<f64, ModelError> {
        Ok(self.mass_and_bias_coefficient(theta1_rad)?.0)
    }
}

impl Model for FourBarModel {
    #[inline]
    fn reduced(&self, theta1_rad: f64, theta1d_rad_s: f64) -> Result<Reduced, ModelError> {
        if !theta1d_rad_s.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let (mass_kgm2, bias_coef) = self.mass_and_bias_coefficient(theta1_rad)?;
        Ok(Reduced {
            mass_kgm2,
            bias_nm: bias_coef * theta1d_rad_s * theta1d_rad_s,
            friction_nm: self.friction_nm(theta1d_rad_s),
        })
    }

    #[inline]
    fn transmission_ratio(&self) -> f64 {
        self.params.transmission_ratio
    }

    /// One classical RK4 step with the four stages evaluated together: one `sincos` of θ1,
    /// the stage angles by angle addition from the nearest angle already known (`rotate` for
    /// the offsets h/2·θ̇1 and h·θ̇1, `rotate_small` for the second-order h²/4·θ̈1 and
    /// h²/2·θ̈2). Otherwise the arithmetic of [`crate::Integrator::step`]; a property test holds
    /// the two to round-off.
    #[inline]
    fn step_rk4(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        tau: f64,
        h_s: f64,
    ) -> Result<[f64; 2], ModelError> {
        if !(theta1_rad.is_finite() && theta1d_rad_s.is_finite() && tau.is_finite()) {
            return Err(ModelError::NonFinite);
        }
        let (theta, v1, h) = (theta1_rad, theta1d_rad_s, h_s);
        let half = 0.5 * h;
        let (s0, c0) = libm::sincos(theta);
        // Stages 1 and 2 sit at θ and θ + h/2·θ̇1, known before any acceleration: both
        // geometries first. Stage 3 is at stage 2's angle plus h/2·(h/2·θ̈1), stage 4 at
        // θ + h·θ̇1 plus h·(h/2·θ̈2): each rotated from the nearest angle already known.
        let (d2, d4) = (half * v1, h * v1);
        let (s2, c2) = rotate(s0, c0, theta, d2);
        let (s4, c4) = rotate(s0, c0, theta, d4);
        let mb1 = self.mass_and_bias_sc(s0, c0, theta)?;
        let mb2 = self.mass_and_bias_sc(s2, c2, theta + d2)?;
        let a1 = self.acceleration(mb1, v1, tau);
        let v2 = v1 + half * a1;
        let a2 = self.acceleration(mb2, v2, tau);
        let v3 = v1 + half * a2;
        let (theta3, e3) = (theta + d2, half * (half * a1));
        let (s3, c3) = rotate_small(s2, c2, theta3, e3);
        let a3 = self.acceleration(self.mass_and_bias_sc(s3, c3, theta3 + e3)?, v3, tau);
        let v4 = v1 + h * a3;
        let (theta4, e4) = (theta + d4, h * (half * a2));
        let (s4, c4) = rotate_small(s4, c4, theta4, e4);
        let a4 = self.acceleration(self.mass_and_bias_sc(s4, c4, theta4 + e4)?, v4, tau);
        // x + h·(k1/6 + k2/3 + k3/3 + k4/6), summed in the order of Integrator::step.
        let (h6, h3) = (h * (1.0 / 6.0), h * (1.0 / 3.0));
        Ok([
            theta + h6 * v1 + h3 * v2 + h3 * v3 + h6 * v4,
            v1 + h6 * a1 + h3 * a2 + h3 * a3 + h6 * a4,
        ])
    }
}

/// Offsets up to this use the series in [`rotate`]; its first omitted terms (δ¹¹/11!,
/// δ¹²/12!) are below 2e-22 there, far under one ulp of sin and cos.
const SERIES_ANGLE_RAD: f64 = 0.05;

/// Second-order offsets up to this use the short series in [`rotate_small`]: its first
/// omitted terms, ε⁴/4! and ε⁵/5!, are below 5e-18 there, under one ulp of sin and cos.
const TINY_ANGLE_RAD: f64 = 1e-4;

/// [`rotate`] for the offsets ε = O(h²·θ̈1) of stages 3 and 4 (about 1e-5 rad at 1 ms): sin ε
/// = ε − ε³/6 and cos ε − 1 = −ε²/2. These offsets depend on the previous stage's acceleration,
/// so the series sits on the step's critical path, where three terms cost a third of ten.
#[inline(always)]
fn rotate_small(s: f64, c: f64, theta_rad: f64, eps: f64) -> (f64, f64) {
    if eps.abs() > TINY_ANGLE_RAD || eps.is_nan() {
        return rotate(s, c, theta_rad, eps);
    }
    if eps.abs() < NEGLIGIBLE_ANGLE_RAD {
        return (s + c * eps, c - s * eps);
    }
    let e2 = eps * eps;
    let (half_e2, sixth_e3) = (0.5 * e2, eps * e2 * (1.0 / 6.0));
    (
        s + (c * eps - (s * half_e2 + c * sixth_e3)),
        c - (s * eps + (c * half_e2 - s * sixth_e3)),
    )
}

/// Below this offset sin δ = δ and cos δ = 1 to far under one ulp; the series is skipped so
/// that its powers never go subnormal (slow) as a plant comes to rest.
const NEGLIGIBLE_ANGLE_RAD: f64 = 1e-30;

/// (sin(θ + δ), cos(θ + δ)) from s = sin θ and c = cos θ by angle addition, with sin δ and
/// cos δ − 1 from their Taylor series up to δ¹⁰; `sincos` for offsets past
/// [`SERIES_ANGLE_RAD`].
#[inline(always)]
fn rotate(s: f64, c: f64, theta_rad: f64, delta: f64) -> (f64, f64) {
    if delta.abs() > SERIES_ANGLE_RAD || delta.is_nan() {
        return libm::sincos(theta_rad + delta);
    }
    if delta.abs() < NEGLIGIBLE_ANGLE_RAD {
        return (s + c * delta, c - s * delta);
    }
    let d2 = delta * delta;
    let sin_d = delta
        * (1.0
            + d2 * (-1.0 / 6.0
                + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 + d2 * (1.0 / 362_880.0)))));
    let cos_d_minus_1 = d2
        * (-0.5
            + d2 * (1.0 / 24.0
                + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40_320.0 + d2 * (-1.0 / 3_628_800.0)))));
    (
        s + (s * cos_d_minus_1 + c * sin_d),
        c + (c * cos_d_minus_1 - s * sin_d),
    )
}
