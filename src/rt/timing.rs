//! Clock, absolute-deadline sleep, real-time scheduling set-up and wake-latency statistics.
//!
//! The loop wakes with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` at `t0 + k·T`: an
//! absolute deadline does not accumulate the drift a relative sleep of `T − work` would.

use std::fmt;

use hdrhistogram::Histogram;

use rustix::io::Errno;
use rustix::mm::{MlockAllFlags, mlockall};
use rustix::thread::{ClockId, CpuSet, clock_nanosleep_absolute, sched_setaffinity};
use rustix::time::{Timespec, clock_gettime};

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// CLOCK_MONOTONIC now, ns.
#[must_use]
pub fn now_ns() -> u64 {
    let ts = clock_gettime(ClockId::Monotonic);
    // Monotonic time is non-negative.
    let (s, ns) = (ts.tv_sec as u64, ts.tv_nsec as u64);
    s * NS_PER_S + ns
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it has passed).
/// Interrupted sleeps (EINTR, e.g. by Ctrl-C) are resumed: the caller checks its stop flag.
pub fn sleep_until(deadline_ns: u64) {
    let ts = Timespec {
        tv_sec: (deadline_ns / NS_PER_S) as i64,
        tv_nsec: (deadline_ns % NS_PER_S) as i64,
    };
    while clock_nanosleep_absolute(ClockId::Monotonic, &ts) == Err(Errno::INTR) {}
}

/// What the real-time set-up achieved, each item with a message a user can act on.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtSetup {
    /// SCHED_FIFO priority in effect, if it was granted.
    pub fifo_priority: Option<i32>,
    /// CPU the thread is pinned to, if pinning worked.
    pub pinned_cpu: Option<usize>,
    /// Whether memory is locked (no page faults in the loop).
    pub memory_locked: bool,
    /// One line per request that could not be honoured.
    pub messages: Vec<String>,
}

impl fmt::Display for RtSetup {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.fifo_priority {
            Some(p) => write!(f, "SCHED_FIFO priority {p}")?,
            None => f.write_str("normal scheduling")?,
        }
        match self.pinned_cpu {
            Some(c) => write!(f, ", pinned to CPU {c}")?,
            None => f.write_str(", not pinned")?,
        }
        f.write_str(if self.memory_locked {
            ", memory locked"
        } else {
            ", memory not locked"
        })?;
        for m in &self.messages {
            write!(f, "\n  note: {m}")?;
        }
        Ok(())
    }
}

/// Applies the requested real-time settings to the calling thread: SCHED_FIFO at `priority`
/// (1–99), pinning to `cpu`, and `mlockall` when `lock_memory`. Nothing here is fatal: what is
/// not permitted is reported and the loop runs without it.
#[must_use]
pub fn setup_realtime(priority: Option<i32>, cpu: Option<usize>, lock_memory: bool) -> RtSetup {
    let mut setup = RtSetup::default();
    if let Some(p) = priority {
        // libc: neither rustix nor nix wraps sched_setscheduler.
        let param = libc::sched_param {
            sched_priority: p.clamp(1, 99),
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            setup.fifo_priority = Some(param.sched_priority);
        } else {
            let e = std::io::Error::last_os_error();
            setup.messages.push(format!(
                "SCHED_FIFO priority {} not granted ({e}); needs root, CAP_SYS_NICE or an rtprio \
                 limit (ulimit -r); running with normal scheduling",
                param.sched_priority
            ));
        }
    }
    if let Some(c) = cpu {
        // CpuSet::set indexes a fixed array: a CPU past its size is refused here, not there.
        let r = if c < CpuSet::MAX_CPU {
            let mut set = CpuSet::new();
            set.set(c);
            sched_setaffinity(None, &set)
        } else {
            Err(Errno::INVAL)
        };
        match r {
            Ok(()) => setup.pinned_cpu = Some(c),
            Err(e) => setup.messages.push(format!(
                "cannot pin to CPU {c} ({}); the thread is not pinned",
                std::io::Error::from(e)
            )),
        }
    }
    if lock_memory {
        match mlockall(MlockAllFlags::CURRENT | MlockAllFlags::FUTURE) {
            Ok(()) => setup.memory_locked = true,
            Err(e) => setup.messages.push(format!(
                "mlockall failed ({}); page faults may add latency (needs CAP_IPC_LOCK or a \
                 memlock limit)",
                std::io::Error::from(e)
            )),
        }
    }
    setup
}

/// Wake-latency distribution: an HdrHistogram (3 significant digits from 1 ns to 100 s),
/// allocated once before the loop; [`LatencyStats::record`] is constant time and allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct LatencyStats {
    hist: Histogram<u64>,
    max_ns: i64,
    min_ns: i64,
    overruns: u64,
}

/// Summary of a [`LatencyStats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LatencySummary {
    /// Cycles measured.
    pub cycles: u64,
    /// Median wake latency, ns (three significant digits).
    pub p50_ns: i64,
    /// 99th percentile, ns.
    pub p99_ns: i64,
    /// Largest, ns.
    pub max_ns: i64,
    /// Smallest (negative: woke early), ns.
    pub min_ns: i64,
    /// Cycles that finished after their deadline.
    pub overruns: u64,
}

/// Nanoseconds as microseconds, for printing.
pub(crate) fn us(ns: i64) -> f64 {
    ns as f64 / 1000.0
}

impl fmt::Display for LatencySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "wake latency over {} cycles: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {} overruns",
            self.cycles,
            us(self.p50_ns),
            us(self.p99_ns),
            us(self.max_ns),
            self.overruns
        )
    }
}

impl Default for LatencyStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyStats {
    /// Empty statistics.
    #[must_use]
    pub fn new() -> Self {
        // Constant bounds within what hdrhistogram accepts (low >= 1, high >= 2 low, <= 5 digits).
        #[allow(clippy::expect_used)]
        let hist = Histogram::new_with_bounds(1, 100 * NS_PER_S, 3).expect("valid bounds");
        Self {
            hist,
            max_ns: i64::MIN,
            min_ns: i64::MAX,
            overruns: 0,
        }
    }

    /// Counts one cycle. Early wake-ups (negative latencies) count as 0 in the quantiles; the
    /// minimum keeps their value. Latencies past 100 s count as 100 s.
    pub fn record(&mut self, latency_ns: i64, overrun: bool) {
        self.max_ns = self.max_ns.max(latency_ns);
        self.min_ns = self.min_ns.min(latency_ns);
        self.overruns += u64::from(overrun);
        self.hist
            .saturating_record(u64::try_from(latency_ns).unwrap_or(0));
    }

    /// The latency below which a fraction `q` of the cycles fall, ns (the histogram's highest
    /// value equivalent to it, at most the largest seen; 0 without cycles).
    #[must_use]
    pub fn quantile_ns(&self, q: f64) -> i64 {
        if self.hist.is_empty() {
            return 0;
        }
        let v = i64::try_from(self.hist.value_at_quantile(q.clamp(0.0, 1.0))).unwrap_or(i64::MAX);
        v.min(self.max_ns.max(0))
    }

    /// p50 / p99 / max / overruns.
    #[must_use]
    pub fn summary(&self) -> LatencySummary {
        let empty = self.hist.is_empty();
        LatencySummary {
            cycles: self.hist.len(),
            p50_ns: self.quantile_ns(0.5),
            p99_ns: self.quantile_ns(0.99),
            max_ns: if empty { 0 } else { self.max_ns },
            min_ns: if empty { 0 } else { self.min_ns },
            overruns: self.overruns,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut s = LatencyStats::new();
        // 100 cycles: latencies 0.5, 1.5, …, 99.5 µs.
        for k in 0..100 {
            s.record(k * 1000 + 500, k == 99);
        }
        s.record(-3_000, false);
        let m = s.summary();
        assert_eq!(m.cycles, 101);
        // 101 values: -3 (counted as 0), 0.5, 1.5, ..., 99.5 µs. The 51st is 49.5 µs, the
        // 100th 98.5 µs; three significant digits resolve 0.1 % of them.
        assert!((49_500..=49_550).contains(&m.p50_ns), "{}", m.p50_ns);
        assert!((98_500..=98_600).contains(&m.p99_ns), "{}", m.p99_ns);
        assert_eq!(m.max_ns, 99_500);
        assert_eq!(m.min_ns, -3_000);
        assert_eq!(m.overruns, 1);
        assert_eq!(LatencyStats::new().summary(), LatencySummary::default());
    }

    #[test]
    fn sleep_until_reaches_the_deadline() {
        let t = now_ns() + 2_000_000;
        sleep_until(t);
        assert!(now_ns() >= t);
    }
}
