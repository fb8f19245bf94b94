//! A veth run's measurement ages, and a simulation that answers with measurements exactly as
//! old: the two then agree within quantisation whatever the host's scheduling did.

use fourbar_cli::rt::{Drive, DriveError, EthercatDrive, Measurement, SimDrive};

/// The EtherCAT drive, with the age of every measurement it returned.
pub struct Recording {
    pub inner: EthercatDrive,
    pub ages: Vec<u32>,
}

impl Recording {
    pub fn new(inner: EthercatDrive) -> Self {
        Self {
            inner,
            ages: Vec::new(),
        }
    }
}

impl Drive for Recording {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let m = self.inner.exchange(tau_link_nm)?;
        self.ages.push(m.age_cycles);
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
/// as a drive whose reply came late.
pub struct Replaying {
    inner: SimDrive,
    ages: Vec<u32>,
    taken: Vec<Measurement>,
}

impl Replaying {
    pub fn new(inner: SimDrive, ages: Vec<u32>) -> Self {
        Self {
            inner,
            ages,
            taken: Vec::new(),
        }
    }
}

impl Drive for Replaying {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        let now = self.inner.exchange(tau_link_nm)?;
        self.taken.push(now);
        let c = self.taken.len() - 1;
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
