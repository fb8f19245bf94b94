//! A paced logging load for crash-safety tests (`fourbar __log-selftest`) and throughput runs.
//!
//! [`run`] logs one [`SampleRecord`] and one [`TimingRecord`] per millisecond of wall time, and
//! an [`IterationRecord`] every 1000 samples, until the time is up or its stop flag is raised
//! (the command line raises it on SIGINT/SIGTERM).
//! The values follow [`sample`] and [`iteration`], simple formulas a test can recompute.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::{
    IterationRecord, LogError, LogStats, Logger, LoggerOptions, RunInfo, SampleRecord,
    TimingRecord, WatchdogEvent,
};

/// Samples per selftest iteration (and per second: the load runs at 1 kHz).
pub const SAMPLES_PER_ITERATION: u64 = 1000;

/// The configuration text the selftest stores.
pub const CONFIG_TOML: &str = "# fourbar log selftest\n[selftest]\nrate_hz = 1000\n";

/// Sample `k` (from 0) of the selftest: `t_s = k/1000`, `error_rad = k·1e-6`,
/// `measured_rad = -k·1e-3`, the other fields fixed multiples of `k`.
pub fn sample(k: u64) -> SampleRecord {
    let x = k as f64;
    SampleRecord {
        t_s: x / 1000.0,
        iteration: (k / SAMPLES_PER_ITERATION + 1) as u32,
        sample: (k % SAMPLES_PER_ITERATION) as u32,
        desired_rad: x * 1e-3,
        desired_vel_rad_s: 1.0,
        reference_rad: x * 1e-3 + 0.5,
        measured_rad: -x * 1e-3,
        measured_vel_rad_s: -1.0,
        error_rad: x * 1e-6,
        tau_link_nm: 2.0 * x,
        tau_motor_nm: 0.5 * x,
        correction: 0.25,
        acc_ff_rad_s2: 3.0,
        p_rad_s2: 4.0,
        i_rad_s2: 5.0,
        d_rad_s2: 6.0,
        u_rad_s2: 18.0,
        saturated: k % 2 == 1,
    }
}

/// Iteration `n` (from 1) of the selftest: `rms_rad = 1/n`, `max_abs_rad = 2/n`.
pub fn iteration(n: u32) -> IterationRecord {
    let x = f64::from(n);
    IterationRecord {
        t_s: x,
        iteration: n,
        rms_rad: 1.0 / x,
        max_abs_rad: 2.0 / x,
        rms_ratio: 1.0 / x,
        max_ratio: 1.0 / x,
        watchdog_event: WatchdogEvent::None,
    }
}

/// Logs the paced load into `path` for `seconds` (or until `stop` is raised), printing
/// `logging to PATH` once the file exists, then the counts.
pub fn run(
    path: &Path,
    seconds: f64,
    stop: &AtomicBool,
    out: &mut impl Write,
) -> Result<LogStats, LogError> {
    run_with(path, seconds, LoggerOptions::default(), stop, out)
}

/// [`run`] with explicit logger options (crash tests flush more often and write slowly).
pub fn run_with(
    path: &Path,
    seconds: f64,
    options: LoggerOptions,
    stop: &AtomicBool,
    out: &mut impl Write,
) -> Result<LogStats, LogError> {
    let (logger, mut tx) = Logger::create_with(
        path,
        CONFIG_TOML,
        &RunInfo::new("__log-selftest").with("seconds", seconds.to_string()),
        options,
    )?;
    let io_err = |e: std::io::Error| LogError::io(path, "print progress for", &e);
    writeln!(out, "logging to {}", path.display()).map_err(io_err)?;
    out.flush().map_err(io_err)?;
    let start = Instant::now();
    let period = Duration::from_millis(1);
    let mut k = 0_u64;
    while start.elapsed().as_secs_f64() < seconds && !stop.load(Ordering::Relaxed) {
        let due = start + period * u32::try_from(k).unwrap_or(u32::MAX);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let woke = Instant::now();
        tx.send(sample(k));
        if (k + 1) % SAMPLES_PER_ITERATION == 0 {
            tx.send(iteration(((k + 1) / SAMPLES_PER_ITERATION) as u32));
        }
        let latency = woke.saturating_duration_since(due);
        tx.send(TimingRecord {
            t_ns: u64::try_from(woke.duration_since(start).as_nanos()).unwrap_or(u64::MAX),
            cycle: k,
            wake_latency_ns: i64::try_from(latency.as_nanos()).unwrap_or(i64::MAX),
            compute_ns: u64::try_from(woke.elapsed().as_nanos()).unwrap_or(u64::MAX),
            overrun: latency > period,
            measurement_age_cycles: 0,
            sync0_offset_ns: None,
            learning_update_ns: None,
            learning_update_late: None,
        });
        k += 1;
    }
    let stats = logger.finish()?;
    writeln!(
        out,
        "{} samples; {} messages, {} dropped, {} bytes",
        k, stats.messages, stats.dropped, stats.bytes
    )
    .map_err(io_err)?;
    Ok(stats)
}

/// What [`flood`] measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloodStats {
    /// The finished log's counts.
    pub log: LogStats,
    /// Mean time of one push into the queue, ns (the control loop's cost per record).
    pub push_ns: f64,
    /// Wall time from the first push to the finished file, s.
    pub wall_s: f64,
}

/// Writer throughput: pushes `samples` sample records back to back into a queue big enough to
/// hold them all (up to 2^20; waiting sends beyond, so none is dropped), then finishes the log.
pub fn flood(path: &Path, samples: u64) -> Result<FloodStats, LogError> {
    let options = LoggerOptions {
        queue_capacity: usize::try_from(samples.clamp(1, 1 << 20)).unwrap_or(1 << 20),
        ..LoggerOptions::default()
    };
    let (logger, mut tx) = Logger::create_with(
        path,
        CONFIG_TOML,
        &RunInfo::new("__log-selftest --flood").with("samples", samples.to_string()),
        options,
    )?;
    let start = Instant::now();
    for k in 0..samples {
        tx.send_wait(sample(k));
    }
    let push_s = start.elapsed().as_secs_f64();
    let log = logger.finish()?;
    Ok(FloodStats {
        log,
        push_ns: push_s * 1e9 / samples.max(1) as f64,
        wall_s: start.elapsed().as_secs_f64(),
    })
}
