//! The four-bar's reduced dynamics written linear in its dynamic parameters,
//! `τ_link = Y(θ1, θ̇1, θ̈1) · p`, for identification from measured motion and torque.
//!
//! Derivation (motion in the horizontal plane, so gravity does no work and no first moment of
//! link 1 or 3 enters). With ′ = d/dθ1, φ2 = θ1 + θ2 the coupler's absolute angle and the
//! velocity coefficients φ2′, θ3′ of [`crate::kinematics`], the kinetic energy is
//! `T = ½ M̄(θ1) θ̇1²` with
//!
//! ```text
//! M̄ = J1 + n²·Jr + d1²·m2 + φ2′²·I2B + 2 d1 φ2′ (cos θ2·m2x − sin θ2·m2y) + θ3′²·J3
//! ```
//!
//! where J1 is link 1's inertia about O, Jr the rotor inertia on the motor side (n motor turns
//! per link turn), m2 the coupler's mass, (m2x, m2y) its first moment about B along and
//! counter-clockwise normal to B→C, I2B its inertia about B, J3 link 3's inertia about P: the
//! coupler's term is m2·|v_B|² + 2 m2 v_B·(ω2 × r_c) + I2B ω2², with
//! v_B·(ω2 × r_c) = d1 θ̇1 φ̇2 (lc2 cos θ2 − off sin θ2). M̄ is linear in the parameters, and for
//! one coordinate without potential `τ = M̄ θ̈1 + ½ M̄′ θ̇1²`, so each column of Y is the
//! parameter's coefficient c(θ1) in M̄ as `c·θ̈1 + ½ c′·θ̇1²`:
//!
//! ```text
//! J1, Jr, m2 :  θ̈1,  n² θ̈1,  d1² θ̈1
//! I2B        :  φ2′² θ̈1 + φ2′ φ2″ θ̇1²
//! m2x        :  2 d1 [φ2′ cos θ2 θ̈1 + ½ (φ2″ cos θ2 − φ2′ θ2′ sin θ2) θ̇1²]
//! m2y        : −2 d1 [φ2′ sin θ2 θ̈1 + ½ (φ2″ sin θ2 + φ2′ θ2′ cos θ2) θ̇1²]
//! J3         :  θ3′² θ̈1 + θ3′ θ3″ θ̇1²
//! b, τc      :  θ̇1,  tanh(θ̇1/v_s) (sign θ̇1 without smoothing)
//! ```
//!
//! [`FourBarModel`]'s inverse dynamics is the independent formulation (the projected open
//! chain, eq 2.62–2.64): the tests hold `Y·p` to it at random states and parameters. The
//! hand model puts every centre of mass on its link's line, so its m2y is 0; the column is
//! there for a real coupler whose centre is off that line.
//!
//! Not every column is independent: a point mass at C belongs to the coupler or to link 3
//! alike (Y_m2 + d2 Y_m2x + d2² Y_I2B = d3² Y_J3), and J1, Jr, m2 share one column up to a
//! constant. The identifiable (base) parameters follow numerically, by QR of Y stacked over
//! many states (`fourbar::identify`).

use crate::dynamics::FourBarModel;
use crate::error::ModelError;
use crate::params::RobotParams;

/// Number of standard parameters, the length of a regressor row.
pub const STANDARD_PARAMETERS: usize = 9;

/// One standard parameter of [`FourBarModel::regressor`]: its name and unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StandardParameter {
    /// Short name, as in the module doc (`J1`, `Jr`, `m2`, `m2x`, `m2y`, `I2B`, `J3`, `b`, `tc`).
    pub name: &'static str,
    /// SI unit.
    pub unit: &'static str,
    /// What it is, in words.
    pub description: &'static str,
}

/// The standard parameters in regressor-column order.
pub const STANDARD: [StandardParameter; STANDARD_PARAMETERS] = [
    StandardParameter {
        name: "J1",
        unit: "kg·m²",
        description: "link 1's inertia about its pivot O, i1 + m1·lc1²",
    },
    StandardParameter {
        name: "Jr",
        unit: "kg·m²",
        description: "rotor inertia, motor side (seen at the link as Jr·n²)",
    },
    StandardParameter {
        name: "m2",
        unit: "kg",
        description: "coupler mass",
    },
    StandardParameter {
        name: "m2x",
        unit: "kg·m",
        description: "coupler's first moment about B along B→C, m2·lc2",
    },
    StandardParameter {
        name: "m2y",
        unit: "kg·m",
        description: "coupler's first moment about B normal to B→C (0 with the centre on the link)",
    },
    StandardParameter {
        name: "I2B",
        unit: "kg·m²",
        description: "coupler's inertia about B, i2 + m2·lc2²",
    },
    StandardParameter {
        name: "J3",
        unit: "kg·m²",
        description: "link 3's inertia about its pivot P, i3 + m3·lc3²",
    },
    StandardParameter {
        name: "b",
        unit: "N·m·s/rad",
        description: "viscous friction, link side",
    },
    StandardParameter {
        name: "tc",
        unit: "N·m",
        description: "Coulomb friction, link side",
    },
];

/// The standard parameters of `p`, in the order of [`STANDARD`] (m2y = 0: the hand model's
/// centres of mass lie on the links).
#[must_use]
pub fn standard_parameters(p: &RobotParams) -> [f64; STANDARD_PARAMETERS] {
    [
        p.i1_kgm2 + p.m1_kg * p.lc1_m * p.lc1_m,
        p.rotor_inertia_kgm2,
        p.m2_kg,
        p.m2_kg * p.lc2_m,
        0.0,
        p.i2_kgm2 + p.m2_kg * p.lc2_m * p.lc2_m,
        p.i3_kgm2 + p.m3_kg * p.lc3_m * p.lc3_m,
        p.viscous_nms_per_rad,
        p.coulomb_nm,
    ]
}

/// `Y·p`: the torque a regressor row predicts for the parameters `p`.
#[must_use]
pub fn predict(row: &[f64; STANDARD_PARAMETERS], standard: &[f64; STANDARD_PARAMETERS]) -> f64 {
    row.iter().zip(standard).map(|(y, p)| y * p).sum()
}

impl FourBarModel {
    /// The regressor row Y(θ1, θ̇1, θ̈1) (module doc): `Y·standard_parameters(p)` is the
    /// link-side torque of [`crate::Model::inverse_dynamics`]. It depends on the geometry
    /// (d1, d2, d3, l, branch), the transmission ratio and the Coulomb smoothing of this
    /// model's parameters, not on its masses, inertias or friction.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a non-finite state, else as [`FourBarModel::kinematics`].
    pub fn regressor(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        theta1dd_rad_s2: f64,
    ) -> Result<[f64; STANDARD_PARAMETERS], ModelError> {
        if !(theta1d_rad_s.is_finite() && theta1dd_rad_s2.is_finite()) {
            return Err(ModelError::NonFinite);
        }
        let ch = self.chain(theta1_rad)?;
        let r = self.rates(&ch);
        let p = &self.params;
        let (acc, vel_sq) = (theta1dd_rad_s2, theta1d_rad_s * theta1d_rad_s);
        let d1 = p.d1_m;
        let n = p.transmission_ratio;
        let cos2 = ch.d2_cos_theta2 / p.d2_m;
        let sin2 = ch.d2_sin_theta2 / p.d2_m;
        let theta2_d = r.phi2_d - 1.0;
        let m2x = 2.0
            * d1
            * (r.phi2_d * cos2 * acc
                + 0.5 * (r.phi2_dd * cos2 - r.phi2_d * theta2_d * sin2) * vel_sq);
        let m2y = -2.0
            * d1
            * (r.phi2_d * sin2 * acc
                + 0.5 * (r.phi2_dd * sin2 + r.phi2_d * theta2_d * cos2) * vel_sq);
        Ok([
            acc,
            n * n * acc,
            d1 * d1 * acc,
            m2x,
            m2y,
            r.phi2_d * r.phi2_d * acc + r.phi2_d * r.phi2_dd * vel_sq,
            r.theta3_d * r.theta3_d * acc + r.theta3_d * r.theta3_dd * vel_sq,
            theta1d_rad_s,
            self.coulomb_shape(theta1d_rad_s),
        ])
    }

    /// The Coulomb friction torque per unit `coulomb_nm`: tanh(θ̇1/v_s), or sign θ̇1 with
    /// sign(0) = 0 without smoothing.
    #[inline(always)]
    #[must_use]
    pub fn coulomb_shape(&self, theta1d_rad_s: f64) -> f64 {
        if self.inv_coulomb_smoothing > 0.0 {
            libm::tanh(theta1d_rad_s * self.inv_coulomb_smoothing)
        } else if theta1d_rad_s > 0.0 {
            1.0
        } else if theta1d_rad_s < 0.0 {
            -1.0
        } else {
            0.0
        }
    }
}
