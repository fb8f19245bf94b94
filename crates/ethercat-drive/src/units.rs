//! Conversions between the controller's SI link-side quantities and the drive's integer units.
//!
//! - Torque: link N·m → motor N·m through the pulley ratio (τ_motor = τ_link / ratio, thesis
//!   eq 2.18–2.24, ratio 4 for the 1:4 pulley) → per mille of the drive's torque basis
//!   (normally the motor rated torque 0x6076 in mN·m).
//! - Position: encoder counts (motor side) → link rad through counts per motor turn and the
//!   ratio; velocity the same per second.
//!
//! Every number is configurable: the thesis does not give the encoder resolution, and Elmo
//! drives scale torque objects by rated *current* in practice (then set `torque_basis_mnm` to
//! rated current × torque constant).
//!
//! ```
//! use ethercat_drive::units::DriveUnits;
//! let u = DriveUnits { transmission_ratio: 4.0, counts_per_motor_turn: 4096.0,
//!                      torque_basis_mnm: 128.0, ..DriveUnits::default() };
//! // 0.256 N·m on the link = 0.064 N·m at the motor = 500 ‰ of 128 mN·m.
//! assert_eq!(u.link_nm_to_command(0.256, 1000).unwrap().per_mille, 500);
//! // One motor turn = a quarter link turn.
//! assert!((u.counts_to_link_rad(4096) - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
//! ```

use crate::error::Error;
use core::f64::consts::TAU;

/// Drive unit configuration. All fields are public so a config file can set any of them.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct DriveUnits {
    /// Motor turns per link turn (pulley or gear ratio), > 0. Thesis robot: 4 (1:4 pulley).
    pub transmission_ratio: f64,
    /// Encoder counts per motor turn (after quadrature), > 0. Not given in the thesis; the
    /// default 4096 stands for a 1024-line quadrature encoder.
    pub counts_per_motor_turn: f64,
    /// Motor torque that 1000 ‰ stands for, mN·m, > 0. The motor rated torque 0x6076; the
    /// default is the thesis motor's nominal torque, 128 mN·m (section 5.1, fig 5.4).
    pub torque_basis_mnm: f64,
    /// Encoder count that corresponds to link angle 0 rad.
    pub zero_offset_counts: i32,
    /// Whether the drive's positive direction is the robot's clockwise (negative) direction.
    pub inverted: bool,
}

impl Default for DriveUnits {
    fn default() -> Self {
        Self {
            transmission_ratio: 4.0,
            counts_per_motor_turn: 4096.0,
            torque_basis_mnm: 128.0,
            zero_offset_counts: 0,
            inverted: false,
        }
    }
}

/// A torque set-point in drive units, after rounding and limiting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TorqueCommand {
    /// Value for 0x6071, per mille of the torque basis.
    pub per_mille: i16,
    /// Whether the request exceeded the limit and was clipped.
    pub saturated: bool,
}

impl DriveUnits {
    /// Checks that every scale is finite and positive.
    pub fn validate(&self) -> Result<(), Error> {
        for (field, value) in [
            ("transmission_ratio", self.transmission_ratio),
            ("counts_per_motor_turn", self.counts_per_motor_turn),
            ("torque_basis_mnm", self.torque_basis_mnm),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidUnits { field, value });
            }
        }
        Ok(())
    }

    fn sign(&self) -> f64 {
        if self.inverted { -1.0 } else { 1.0 }
    }

    /// Motor torque for a link torque, N·m (τ_m = τ_link / ratio: power balance, eq 2.18–2.24).
    pub fn link_to_motor_nm(&self, tau_link_nm: f64) -> f64 {
        tau_link_nm / self.transmission_ratio
    }

    /// Link torque for a motor torque, N·m.
    pub fn motor_to_link_nm(&self, tau_motor_nm: f64) -> f64 {
        tau_motor_nm * self.transmission_ratio
    }

    /// Motor torque in (unrounded) per mille of the torque basis, drive sign convention.
    pub fn motor_nm_to_per_mille(&self, tau_motor_nm: f64) -> f64 {
        // N·m → mN·m is ×1000, and per mille is ×1000 again.
        self.sign() * tau_motor_nm * 1.0e6 / self.torque_basis_mnm
    }

    /// Motor torque, N·m, for a per-mille value in the drive's sign convention.
    pub fn per_mille_to_motor_nm(&self, per_mille: f64) -> f64 {
        self.sign() * per_mille * self.torque_basis_mnm * 1.0e-6
    }

    /// Link torque, N·m, for a 0x6071/0x6077 value.
    pub fn per_mille_to_link_nm(&self, per_mille: i16) -> f64 {
        self.motor_to_link_nm(self.per_mille_to_motor_nm(f64::from(per_mille)))
    }

    /// The 0x6071 value for a link torque: rounded to the nearest per mille and clipped to
    /// ±`limit_per_mille` (itself at most `i16::MAX`). A non-finite torque is an error, never
    /// a silently zeroed command.
    pub fn link_nm_to_command(
        &self,
        tau_link_nm: f64,
        limit_per_mille: u16,
    ) -> Result<TorqueCommand, Error> {
        if !tau_link_nm.is_finite() {
            return Err(Error::NonFinite {
                what: "link torque",
            });
        }
        let limit = f64::from(limit_per_mille.min(i16::MAX as u16));
        let raw = libm::round(self.motor_nm_to_per_mille(self.link_to_motor_nm(tau_link_nm)));
        let clipped = raw.clamp(-limit, limit);
        Ok(TorqueCommand {
            // In range by the clamp above, so the cast is exact.
            per_mille: clipped as i16,
            saturated: clipped != raw,
        })
    }

    /// Link torque represented by one per mille, N·m (the torque quantisation step).
    pub fn torque_quantum_link_nm(&self) -> f64 {
        self.motor_to_link_nm(self.torque_basis_mnm * 1.0e-6)
    }

    /// Link angle, rad, for a position actual value 0x6064.
    pub fn counts_to_link_rad(&self, counts: i32) -> f64 {
        // wrapping_sub: the drive's 32-bit counter wraps, the difference to the zero does not
        // (for |θ| below 2^31 counts ≈ 1.3e5 link turns at the defaults).
        let rel = counts.wrapping_sub(self.zero_offset_counts);
        self.sign() * f64::from(rel) * TAU / (self.counts_per_motor_turn * self.transmission_ratio)
    }

    /// Position actual value, counts (nearest, saturating at the i32 range), for a link angle.
    pub fn link_rad_to_counts(&self, theta_link_rad: f64) -> i32 {
        let rel = libm::round(
            self.sign() * theta_link_rad * self.counts_per_motor_turn * self.transmission_ratio
                / TAU,
        );
        // `as` saturates (and maps NaN to 0), which is the behaviour wanted at the edge.
        (rel as i32).wrapping_add(self.zero_offset_counts)
    }

    /// Link angular velocity, rad/s, for a velocity actual value 0x606C.
    pub fn counts_per_s_to_link_rad_s(&self, counts_per_s: i32) -> f64 {
        self.sign() * f64::from(counts_per_s) * TAU
            / (self.counts_per_motor_turn * self.transmission_ratio)
    }

    /// Velocity actual value, counts/s (nearest, saturating), for a link velocity.
    pub fn link_rad_s_to_counts_per_s(&self, theta_link_rad_s: f64) -> i32 {
        libm::round(
            self.sign() * theta_link_rad_s * self.counts_per_motor_turn * self.transmission_ratio
                / TAU,
        ) as i32
    }

    /// Link angle represented by one count, rad (the position quantisation step).
    pub fn position_quantum_rad(&self) -> f64 {
        TAU / (self.counts_per_motor_turn * self.transmission_ratio)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn torque_hand_numbers() {
        let u = DriveUnits::default();
        // 0.04 N·m link (thesis fig 5.4 peak order) → 0.01 N·m motor → 10/128·1000 = 78.125 ‰.
        assert_eq!(u.link_nm_to_command(0.04, 1000).unwrap().per_mille, 78);
        assert_eq!(u.link_nm_to_command(-0.04, 1000).unwrap().per_mille, -78);
        // 1 ‰ = 0.128 mN·m motor = 0.512 mN·m link.
        assert!((u.torque_quantum_link_nm() - 0.000_512).abs() < 1e-15);
        assert!((u.per_mille_to_link_nm(1000) - 0.512).abs() < 1e-12);
        // Limit: 2 N·m link → 3906 ‰ requested, clipped to 1500.
        let c = u.link_nm_to_command(2.0, 1500).unwrap();
        assert_eq!(
            c,
            TorqueCommand {
                per_mille: 1500,
                saturated: true
            }
        );
        assert!(u.link_nm_to_command(f64::NAN, 1000).is_err());
    }

    #[test]
    fn inverted_and_offset() {
        let u = DriveUnits {
            inverted: true,
            zero_offset_counts: 100,
            ..DriveUnits::default()
        };
        // 100 + 16384 counts is one full link turn in the drive's positive direction.
        assert!((u.counts_to_link_rad(100 + 16384) + TAU).abs() < 1e-12);
        assert_eq!(u.link_rad_to_counts(-TAU), 100 + 16384);
        assert_eq!(u.link_nm_to_command(0.512, 2000).unwrap().per_mille, -1000);
    }

    #[test]
    fn counter_wrap_is_continuous() {
        let u = DriveUnits {
            zero_offset_counts: i32::MAX,
            ..DriveUnits::default()
        };
        // One count past i32::MAX wraps to i32::MIN but is still one count from the zero.
        assert!((u.counts_to_link_rad(i32::MIN) - u.position_quantum_rad()).abs() < 1e-15);
    }

    #[test]
    fn validate_rejects_bad_scales() {
        let bad = DriveUnits {
            counts_per_motor_turn: 0.0,
            ..DriveUnits::default()
        };
        assert_eq!(
            bad.validate(),
            Err(Error::InvalidUnits {
                field: "counts_per_motor_turn",
                value: 0.0
            })
        );
        assert!(DriveUnits::default().validate().is_ok());
    }

    proptest! {
        /// counts → rad → counts is exact, and rad → counts → rad is within half a count.
        #[test]
        fn position_roundtrip(c in -10_000_000i32..10_000_000, off in any::<i32>(),
                              inv in any::<bool>(), theta in -100.0f64..100.0) {
            let u = DriveUnits { zero_offset_counts: off, inverted: inv, ..DriveUnits::default() };
            prop_assert_eq!(u.link_rad_to_counts(u.counts_to_link_rad(c.wrapping_add(off))),
                            c.wrapping_add(off));
            let back = u.counts_to_link_rad(u.link_rad_to_counts(theta));
            prop_assert!((back - theta).abs() <= 0.5 * u.position_quantum_rad() + 1e-12);
        }

        /// Torque is quantised to within half a per mille and never exceeds the limit.
        #[test]
        fn torque_quantisation(tau in -1.0f64..1.0, limit in 1u16..5000) {
            let u = DriveUnits::default();
            let c = u.link_nm_to_command(tau, limit).unwrap();
            prop_assert!(c.per_mille.unsigned_abs() <= limit);
            if !c.saturated {
                prop_assert!((u.per_mille_to_link_nm(c.per_mille) - tau).abs()
                    <= 0.5 * u.torque_quantum_link_nm() + 1e-12);
            }
        }
    }
}
