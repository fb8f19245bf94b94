//! What the controller sees on a cycle whose measurement is not this cycle's.
//!
//! A reply that comes late carries the state the drive latched when an earlier frame passed,
//! and a cycle with no new reply repeats the last good values: either way the values are
//! `age` periods old — at 10 rad/s and 1 ms, 10 mrad behind per period, as large as the whole
//! tracking error early in learning. Handed to the controller as they are, they become an
//! error spike the learning law stores and "corrects" in the next cycle, where the correction
//! itself is the error. Instead the loop predicts the state from the old measurement with the
//! accelerations it commanded since (computed torque makes θ̈1 follow the commanded u up to the
//! model error): θ ← θ + T·θ̇ + T²/2·u, θ̇ ← θ̇ + T·u per period, wrong by O(T²·(θ̈1 − u)),
//! micro-radians.
//!
//! The command computed in cycle j leaves with the frame of cycle j + 1 and drives the plant
//! from then on: over the period that starts at cycle j the plant follows u(j − 1).

/// Periods of commanded acceleration kept: a measurement older than this (a run of stale
/// cycles the fault policy has long stopped) is predicted with the oldest one kept.
const HISTORY: usize = 64;

/// Bridges old measurements by a constant-acceleration prediction per period.
#[derive(Clone, Debug)]
pub(crate) struct StalePredictor {
    /// The acceleration commanded in cycle j, rad/s², at `j % HISTORY`.
    commanded_rad_s2: [f64; HISTORY],
    /// The current cycle (the number of `commanded` calls so far).
    cycle: usize,
}

impl Default for StalePredictor {
    fn default() -> Self {
        Self {
            commanded_rad_s2: [0.0; HISTORY],
            cycle: 0,
        }
    }
}

impl StalePredictor {
    /// The state for the controller this cycle from a measurement `age_cycles` periods of
    /// `period_s` old (0: this cycle's, passed through).
    pub(crate) fn state(
        &self,
        theta_rad: f64,
        theta_rad_s: f64,
        age_cycles: u32,
        period_s: f64,
    ) -> (f64, f64) {
        let now = self.cycle;
        // Nothing was commanded before the first cycle: the plant was at rest.
        let from = now.saturating_sub(age_cycles as usize);
        let oldest_kept = now.saturating_sub(HISTORY);
        let (mut theta, mut thetad) = (theta_rad, theta_rad_s);
        for j in from..now {
            let u = match j.checked_sub(1) {
                Some(by) => self.commanded_rad_s2[by.max(oldest_kept) % HISTORY],
                None => 0.0,
            };
            theta += period_s * thetad + 0.5 * period_s * period_s * u;
            thetad += period_s * u;
        }
        (theta, thetad)
    }

    /// Records the acceleration the controller commanded this cycle and moves to the next.
    pub(crate) fn commanded(&mut self, u_rad_s2: f64) {
        self.commanded_rad_s2[self.cycle % HISTORY] = u_rad_s2;
        self.cycle += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::StalePredictor;

    #[test]
    fn this_cycles_measurement_passes_through() {
        let mut p = StalePredictor::default();
        assert_eq!(p.state(0.3, -2.0, 0, 1e-3), (0.3, -2.0));
        p.commanded(50.0);
        assert_eq!(p.state(0.1, 4.0, 0, 1e-3), (0.1, 4.0));
    }

    /// A plant that does what it is told, one period behind (the command of cycle j acts from
    /// cycle j + 1 on), sampled every T: the prediction from a measurement k periods old
    /// lands on the true state for every k, whatever the commands were.
    #[test]
    fn old_measurements_follow_the_commanded_accelerations() {
        let t = 1e-3;
        let commands = [40.0, -25.0, 10.0, 0.0, -60.0, 35.0, 5.0];
        // True states: x[0] at rest at 0.2 rad, then the delayed commands.
        let mut truth = vec![(0.2, 0.0)];
        for j in 0..commands.len() {
            let u = if j == 0 { 0.0 } else { commands[j - 1] };
            let (theta, thetad) = truth[j];
            truth.push((theta + t * thetad + 0.5 * t * t * u, thetad + t * u));
        }
        let mut p = StalePredictor::default();
        for (c, &u) in commands.iter().enumerate() {
            for age in 0..=c {
                let (theta0, thetad0) = truth[c - age];
                let (theta, thetad) = p.state(theta0, thetad0, age as u32, t);
                let (want, want_d) = truth[c];
                assert!(
                    (theta - want).abs() < 1e-15,
                    "c {c} age {age}: {theta} vs {want}"
                );
                assert!((thetad - want_d).abs() < 1e-12, "c {c} age {age}");
            }
            p.commanded(u);
        }
    }

    #[test]
    fn an_old_measurement_at_the_start_is_predicted_from_rest() {
        let p = StalePredictor::default();
        assert_eq!(p.state(0.25, 0.0, 3, 1e-3), (0.25, 0.0));
    }
}
