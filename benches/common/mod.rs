//! Shared set-up of the benches: the thesis scenario's states and criterion settings short
//! enough for the whole suite to run in a few minutes on a loaded 2-core machine.
#![allow(dead_code)]

use std::time::Duration;

use criterion::Criterion;
use fourbar_core::trajectory::{IlcCycle, Trajectory};

/// States visited per bench: a power of two so the index wraps with a mask.
pub const STATES: usize = 1024;

/// Criterion settings for the nanosecond-scale benches: 1 s warm-up, 3 s of measurement,
/// 50 samples. Medians move by a few per cent between runs on this machine; the budgets
/// have more margin than that or are missed outright.
#[must_use]
pub fn fast() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(50)
        .noise_threshold(0.05)
        .without_plots()
}

/// Settings for the whole-scenario bench (one iteration ≈ 0.1 s): criterion's minimum of 10
/// samples over ~2 s.
#[must_use]
pub fn slow() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(10)
        .without_plots()
}

/// (θ1 rad, θ̇1 rad/s, θ̈1 rad/s²) at `STATES` instants spread over the thesis's 3-s ILC cycle
/// (both moves and the dwells): the states a controller and a plant really see, so branch
/// prediction and the `sqrt`/`sincos` paths are not flattered by one repeated input.
#[must_use]
pub fn cycle_states() -> Vec<(f64, f64, f64)> {
    let cycle = IlcCycle::THESIS;
    let period = cycle.period_s();
    (0..STATES)
        .map(|j| {
            let s = cycle.sample(period * j as f64 / STATES as f64);
            // A small tracking error so the measured state is not exactly the reference.
            (s.pos_rad + 1e-3, s.vel_rad_s - 2e-3, s.acc_rad_s2)
        })
        .collect()
}

/// The thesis robot as a URDF (crates/prototype's example).
#[must_use]
pub fn fourbar_urdf() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/fourbar.urdf")
}

/// Criterion measurement of the benchmarking thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`)
/// instead of wall-clock time: on this shared 2-core machine, with a load average far above
/// the core count, wall-clock medians include the time the thread waits preempted; the CPU
/// time does not (it still includes cache and TLB refills after each preemption). Reported
/// beside the wall-clock figures by scripts/bench; the budgets are judged on wall-clock time.
pub struct ThreadCpuTime;

fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &raw mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

/// Formats nanoseconds as criterion's wall-clock formatter does.
pub struct NsFormatter;

impl criterion::measurement::ValueFormatter for NsFormatter {
    fn scale_values(&self, typical_ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if typical_ns < 1e3 {
            (1.0, "ns")
        } else if typical_ns < 1e6 {
            (1e-3, "µs")
        } else if typical_ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        for v in values.iter_mut() {
            *v *= factor;
        }
        unit
    }

    fn scale_throughputs(
        &self,
        _typical: f64,
        _throughput: &criterion::Throughput,
        _values: &mut [f64],
    ) -> &'static str {
        "per iteration"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl criterion::measurement::Measurement for ThreadCpuTime {
    type Intermediate = f64;
    type Value = f64;

    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, start: f64) -> f64 {
        thread_cpu_ns() - start
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        &NsFormatter
    }
}

/// [`fast`] with thread CPU time.
#[must_use]
pub fn fast_cpu() -> Criterion<ThreadCpuTime> {
    fast().with_measurement(ThreadCpuTime)
}

/// [`slow`] with thread CPU time.
#[must_use]
pub fn slow_cpu() -> Criterion<ThreadCpuTime> {
    slow().with_measurement(ThreadCpuTime)
}

/// The group name of a bench measured in wall-clock time (`cpu` false) or thread CPU time.
#[must_use]
pub fn group(name: &str, cpu: bool) -> String {
    if cpu {
        format!("{name} (CPU time)")
    } else {
        name.to_owned()
    }
}
