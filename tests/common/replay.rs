//! A veth run's measurement ages and held commands, and a simulation that answers with
//! measurements exactly as old and applies the same held commands: the two then agree within
//! quantisation whatever the host's scheduling did.

use fourbar::config::Config;
use fourbar_cli::rt::{
    Drive, DriveError, EthercatDrive, Measurement, RtOptions, RtSummary, SimDrive, controller_for,
    run_loop,
};

/// The loop of `cfg` against `drive` as fast as it answers (no real-time wait): the reference
/// run a veth run is compared with.
pub fn run_offline<D: Drive>(cfg: &Config, drive: &mut D) -> RtSummary {
    let fast = RtOptions {
        realtime: false,
        ..RtOptions::default()
    };
    run_loop(cfg, controller_for(cfg).unwrap(), drive, &fast, None, None).unwrap()
}

/// The EtherCAT drive, with the age of every measurement it returned and, on each cycle where
/// the master held the previous command (after a bad cycle), the torque it sent instead.
pub struct Recording {
    pub inner: EthercatDrive,
    pub ages: Vec<u32>,
    pub held_nm: Vec<Option<f64>>,
}

impl Recording {
    pub fn new(inner: EthercatDrive) -> Self {
        Self {
            inner,
            ages: Vec::new(),
            held_nm: Vec::new(),
        }
    }
}

impl Drive for Recording {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let m = self.inner.exchange(tau_link_nm)?;
        self.ages.push(m.age_cycles);
        let held = self.inner.master().and_then(|master| {
            let units = master.units();
            let sent = master.last_feedback().command.per_mille;
            let asked = units
                .link_nm_to_command(tau_link_nm, master.config().torque_limit_per_mille)
                .ok()?
                .per_mille;
            (sent != asked).then(|| units.per_mille_to_link_nm(sent))
        });
        self.held_nm.push(held);
        Ok(m)
    }

    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool) {
        self.inner.stop(reason)
    }

    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

/// The simulated drive answering cycle c with the measurement it took `ages[c]` cycles before,
/// as a drive whose reply came late, and applying the recorded torque where the master held it.
pub struct Replaying {
    inner: SimDrive,
    ages: Vec<u32>,
    held_nm: Vec<Option<f64>>,
    taken: Vec<Measurement>,
}

impl Replaying {
    pub fn new(inner: SimDrive, recorded: &Recording) -> Self {
        Self {
            inner,
            ages: recorded.ages.clone(),
            held_nm: recorded.held_nm.clone(),
            taken: Vec::new(),
        }
    }
}

impl Drive for Replaying {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let c = self.taken.len();
        let tau = self
            .held_nm
            .get(c)
            .copied()
            .flatten()
            .unwrap_or(tau_link_nm);
        let now = self.inner.exchange(tau)?;
        self.taken.push(now);
        let age = self.ages.get(c).copied().unwrap_or(0);
        // Older than the run: the plant was at rest where the run started.
        Ok(Measurement {
            age_cycles: age,
            ..self.taken[c.saturating_sub(age as usize)]
        })
    }

    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool) {
        self.inner.stop(reason)
    }

    fn name(&self) -> &'static str {
        self.inner.name()
    }
}
