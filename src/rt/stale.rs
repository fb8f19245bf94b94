//! What the controller sees on a cycle whose reply came late.
//!
//! A drive that could not deliver a new measurement this cycle repeats the last one, which is
//! a period (or several) old: at 10 rad/s and 1 ms that is 10 mrad behind, as large as the
//! whole tracking error early in learning. Handed to the controller as it is, that old sample
//! becomes an error spike the learning law stores and "corrects" in the next cycle, where the
//! correction itself is the error. Instead the loop predicts the state from the last fresh
//! measurement with the acceleration it commanded since (computed torque makes θ̈1 follow the
//! commanded u up to the model error): θ ← θ + T·θ̇ + T²/2·u, θ̇ ← θ̇ + T·u per missed period,
//! wrong by O(T²·(θ̈1 − u)), micro-radians.

/// Bridges missed measurements by a constant-acceleration prediction per period.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct StalePredictor {
    /// The state handed to the controller last cycle (measured or predicted), rad and rad/s.
    state: Option<(f64, f64)>,
    /// The acceleration commanded last cycle, rad/s².
    commanded_rad_s2: f64,
}

impl StalePredictor {
    /// The state for the controller this cycle: the measurement when `fresh` (or when nothing
    /// was measured before), else the prediction one period `period_s` on from last cycle's.
    pub(crate) fn state(
        &mut self,
        theta_rad: f64,
        theta_rad_s: f64,
        fresh: bool,
        period_s: f64,
    ) -> (f64, f64) {
        let next = match self.state {
            Some((theta, thetad)) if !fresh => {
                let u = self.commanded_rad_s2;
                (
                    theta + period_s * thetad + 0.5 * period_s * period_s * u,
                    thetad + period_s * u,
                )
            }
            _ => (theta_rad, theta_rad_s),
        };
        self.state = Some(next);
        next
    }

    /// Records the acceleration the controller commanded this cycle.
    pub(crate) fn commanded(&mut self, u_rad_s2: f64) {
        self.commanded_rad_s2 = u_rad_s2;
    }
}

#[cfg(test)]
mod tests {
    use super::StalePredictor;

    #[test]
    fn fresh_measurements_pass_through() {
        let mut p = StalePredictor::default();
        assert_eq!(p.state(0.3, -2.0, true, 1e-3), (0.3, -2.0));
        p.commanded(50.0);
        assert_eq!(p.state(0.1, 4.0, true, 1e-3), (0.1, 4.0));
    }

    #[test]
    fn missed_periods_follow_the_commanded_acceleration() {
        // A plant that does what it is told: θ(t) = θ0 + v0·t + a·t²/2, sampled every T.
        let (theta0, v0, a, t) = (0.2, 3.0, -40.0, 1e-3);
        let exact = |k: f64| {
            (
                theta0 + v0 * k * t + 0.5 * a * (k * t).powi(2),
                v0 + a * k * t,
            )
        };
        let mut p = StalePredictor::default();
        assert_eq!(p.state(theta0, v0, true, t), (theta0, v0));
        for k in 1..=3 {
            p.commanded(a);
            // The drive repeats the last good values; the prediction moves on.
            let (theta, thetad) = p.state(theta0, v0, false, t);
            let (want_theta, want_thetad) = exact(f64::from(k));
            assert!(
                (theta - want_theta).abs() < 1e-15,
                "{k}: {theta} vs {want_theta}"
            );
            assert!(
                (thetad - want_thetad).abs() < 1e-12,
                "{k}: {thetad} vs {want_thetad}"
            );
        }
        // The next fresh measurement replaces the prediction.
        assert_eq!(p.state(0.5, 1.0, true, t), (0.5, 1.0));
    }

    #[test]
    fn a_stale_first_cycle_uses_what_the_drive_returned() {
        let mut p = StalePredictor::default();
        assert_eq!(p.state(0.25, 0.0, false, 1e-3), (0.25, 0.0));
    }
}
