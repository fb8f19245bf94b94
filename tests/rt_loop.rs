//! The real-time loop (`fourbar run`): against the offline simulation, through EtherCAT to the
//! in-process virtual drive, faults and Ctrl-C ending in an orderly stop with a complete log.
#![cfg(test)]

use std::sync::atomic::{AtomicBool, Ordering};

use ethercat_drive::master::MasterConfig;
use fourbar::config::Config;
use fourbar::log::{Logger, RunInfo, read};
use fourbar::runner::{self, RunOptions};
use fourbar_cli::rt::cli::start_virtual;
use fourbar_cli::rt::{
    Drive, DriveError, EthercatDrive, Measurement, RtOptions, RtSummary, SimDrive, controller_for,
    run_loop,
};
use virtual_drive::{DriveHandle, Fault};

/// Runs `f` on a thread whose 1 MiB stack is smaller than the 1.3-MB controller: a build or
/// a run that moved the controller through the stack would overflow it.
fn small_stack<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(1 << 20)
            .spawn_scoped(s, f)
            .unwrap()
            .join()
            .unwrap()
    })
}

fn thesis(iterations: u32) -> Config {
    let mut cfg = Config::default();
    cfg.simulation.iterations = iterations;
    cfg
}

/// The master for a lock-step run that need not keep time: a frame delayed by a loaded
/// machine is waited for (0.5 s), so the run is deterministic.
fn lockstep_master() -> MasterConfig {
    MasterConfig {
        cycle_timeout_s: 0.5,
        wait_for_reply: true,
        ..MasterConfig::default()
    }
}

fn fast() -> RtOptions {
    RtOptions {
        realtime: false,
        ..RtOptions::default()
    }
}

fn sim_loop(cfg: &Config) -> RtSummary {
    let mut d = SimDrive::new(cfg, None).unwrap();
    run_loop(
        cfg,
        controller_for(cfg).unwrap(),
        &mut d,
        &fast(),
        None,
        None,
    )
    .unwrap()
}

/// The loop with the simulated drive is the offline runner with a one-sample measurement
/// delay, computed by a different code path: same measured-error metrics to round-off.
#[test]
fn sim_loop_matches_the_offline_runner_with_one_sample_delay() {
    small_stack(|| {
        let cfg = thesis(3);
        let ours = sim_loop(&cfg);
        let mut off = cfg.clone();
        off.simulation.plant.one_sample_delay = true;
        let reference = runner::run(&off, &RunOptions::default(), &mut ()).unwrap();
        assert_eq!(ours.iterations.len(), 3);
        for (a, b) in ours.iterations.iter().zip(&reference.metrics) {
            assert!(
                (a.rms_rad - b.rms_measured_rad).abs() <= 1e-9 * b.rms_measured_rad,
                "iteration {}: {} vs {}",
                a.iteration,
                a.rms_rad,
                b.rms_measured_rad
            );
            assert!(
                (a.max_abs_rad - b.max_abs_measured_rad).abs() <= 1e-9 * b.max_abs_measured_rad
            );
        }
    });
}

/// Through EtherCAT frames to the virtual drive (encoder counts, counts/s, per-mille torque)
/// the tracking errors of several ILC iterations match the pure simulation within the
/// quantisation: the RMS within the RMS of a uniform position quantisation error (q/√12),
/// the peak within one count plus the peak error a one-per-mille torque error can cause.
#[test]
fn ethercat_in_process_matches_the_pure_simulation_within_quantisation() {
    small_stack(|| {
        let cfg = thesis(3);
        let pure = sim_loop(&cfg);
        let (master, handle) = start_virtual(&cfg, lockstep_master(), None, 0.0).unwrap();
        let q = master.units().position_quantum_rad();
        let mut d = EthercatDrive::new(master);
        let ec = run_loop(
            &cfg,
            controller_for(&cfg).unwrap(),
            &mut d,
            &fast(),
            None,
            None,
        )
        .unwrap();
        handle.stop();
        assert!(ec.stop_reason.is_none(), "{ec}");
        assert!(ec.drive_safe, "{ec}");
        assert_eq!(ec.iterations.len(), 3);
        // The ILC learns through the bus as it does in simulation.
        assert!(
            ec.iterations[2].rms_rad < 0.6 * ec.iterations[0].rms_rad,
            "{ec}"
        );
        for (e, p) in ec.iterations.iter().zip(&pure.iterations) {
            assert!(
                (e.rms_rad - p.rms_rad).abs() <= q / 12f64.sqrt(),
                "iteration {}: EtherCAT {} vs pure {} (q = {q})",
                e.iteration,
                e.rms_rad,
                p.rms_rad
            );
            assert!(
                (e.max_abs_rad - p.max_abs_rad).abs() <= 2.0 * q,
                "iteration {}: EtherCAT max {} vs pure {}",
                e.iteration,
                e.max_abs_rad,
                p.max_abs_rad
            );
        }
        let report = d.report().unwrap();
        assert_eq!(report.counters.lost_frames, 0);
        assert_eq!(report.counters.wkc_errors, 0);
    });
}

/// The norm-optimal law through EtherCAT to the in-process virtual drive learns as it does
/// against the simulated drive that quantises like it (encoder counts, counts/s, torque per
/// mille): the same iterations, within one count on the RMS; and both fall to the floor the
/// encoder's quantisation leaves.
#[test]
fn norm_optimal_over_ethercat_learns_as_in_simulation_down_to_the_quantisation_floor() {
    small_stack(|| {
        let mut cfg = thesis(5);
        cfg.ilc.law = fourbar::config::LawKind::NormOptimal;
        cfg.ilc.injection = fourbar::config::Injection::SerialPosition;
        // A 1.2-s cycle: unoptimised, the update of a 3 000-sample cycle takes ~85 ms on the
        // control thread (measured), close to the drive's 100-ms sync-manager watchdog.
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.4;
        // Built (and its loop linearised) before the bus runs, as `fourbar run` does: the
        // drive's sync-manager watchdog does not wait for it.
        let ctrl = controller_for(&cfg).unwrap();
        let master_cfg = lockstep_master();
        let (master, handle) = start_virtual(&cfg, master_cfg, None, 0.0).unwrap();
        let q = master.units().position_quantum_rad();
        let mut d = EthercatDrive::new(master);
        let ec = run_loop(&cfg, ctrl, &mut d, &fast(), None, None).unwrap();
        handle.stop();
        assert!(ec.stop_reason.is_none(), "{ec}");
        let mut sim = SimDrive::new(&cfg, Some(&master_cfg)).unwrap();
        let quantised = run_loop(
            &cfg,
            controller_for(&cfg).unwrap(),
            &mut sim,
            &fast(),
            None,
            None,
        )
        .unwrap();
        let pure = sim_loop(&cfg);
        for ((e, s), p) in ec
            .iterations
            .iter()
            .zip(&quantised.iterations)
            .zip(&pure.iterations)
        {
            eprintln!(
                "iteration {}: EtherCAT {:.4e} / {:.4e}, quantised sim {:.4e} / {:.4e}, pure {:.4e} / {:.4e} (q/sqrt12 {:.3e})",
                e.iteration,
                e.rms_rad,
                e.max_abs_rad,
                s.rms_rad,
                s.max_abs_rad,
                p.rms_rad,
                p.max_abs_rad,
                q / 12f64.sqrt()
            );
        }
        assert_eq!(ec.iterations.len(), 5);
        for (e, s) in ec.iterations.iter().zip(&quantised.iterations) {
            assert!(
                (e.rms_rad - s.rms_rad).abs() <= q / 12f64.sqrt(),
                "iteration {}: EtherCAT {} vs quantised simulation {} (q = {q})",
                e.iteration,
                e.rms_rad,
                s.rms_rad
            );
        }
        // Uniform quantisation of the measured angle alone: q/√12 RMS.
        let floor = q / 12f64.sqrt();
        let first = ec.iterations[0].rms_rad;
        assert!(first > 100.0 * floor, "{ec}");
        let last = ec.iterations[4].rms_rad;
        assert!(
            last <= 2.0 * floor,
            "RMS {last} at iteration 5, floor {floor}: {ec}"
        );
        let report = d.report().unwrap();
        assert_eq!(report.counters.lost_frames, 0);
    });
}

/// A drive that injects a fault into the virtual drive (or raises the Ctrl-C flag) at a given
/// cycle, then behaves as the EtherCAT drive.
struct Injecting<'a> {
    inner: EthercatDrive,
    handle: DriveHandle,
    at_cycle: u64,
    cycle: u64,
    fault: Option<Fault>,
    cancel: Option<&'a AtomicBool>,
}

impl Drive for Injecting<'_> {
    fn exchange(&mut self, tau_link_nm: f64) -> Result<Measurement, DriveError> {
        if self.cycle == self.at_cycle {
            if let Some(f) = self.fault {
                self.handle.inject(f).unwrap();
            }
            if let Some(c) = self.cancel {
                c.store(true, Ordering::Relaxed);
            }
        }
        self.cycle += 1;
        self.inner.exchange(tau_link_nm)
    }
    fn stop(&mut self, reason: Option<DriveError>) -> (String, bool) {
        self.inner.stop(reason)
    }
    fn name(&self) -> &'static str {
        "ethercat (fault injection)"
    }
}

fn faulty_run(
    fault: Option<Fault>,
    cancel: Option<&AtomicBool>,
    tag: &str,
) -> (RtSummary, read::RunLog) {
    let cfg = thesis(2);
    let (master, handle) = start_virtual(&cfg, lockstep_master(), None, 0.0).unwrap();
    let mut d = Injecting {
        inner: EthercatDrive::new(master),
        handle: handle.clone(),
        at_cycle: 1500,
        cycle: 0,
        fault,
        cancel,
    };
    let path = std::env::temp_dir().join(format!("fourbar-rt-{tag}-{}.mcap", std::process::id()));
    let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("test")).unwrap();
    let summary = run_loop(
        &cfg,
        controller_for(&cfg).unwrap(),
        &mut d,
        &fast(),
        Some(&mut tx),
        cancel,
    )
    .unwrap();
    handle.stop();
    logger.finish().unwrap();
    let log = read::read_log(&path, &read::ReadOptions::default()).unwrap();
    std::fs::remove_file(&path).ok();
    (summary, log)
}

#[test]
fn drive_fault_mid_cycle_stops_in_order_with_a_complete_log() {
    small_stack(|| {
        let (s, log) = faulty_run(Some(Fault::Drive { error_code: 0x7305 }), None, "fault");
        let reason = s.stop_reason.clone().unwrap();
        assert!(
            reason.starts_with("drive error 0x7305: incremental sensor 1 fault (encoder)"),
            "{reason}"
        );
        assert!(s.drive_safe, "{s}");
        assert!(s.drive_report.contains("power stage disabled: yes"), "{s}");
        assert!(s.iterations.is_empty());
        // Every cycle before the fault is in the log, and the file is complete.
        assert!(log.finished);
        assert_eq!(log.dropped(), Some(0));
        assert!(
            log.samples.len() >= 1500 && log.samples.len() <= 1510,
            "{}",
            log.samples.len()
        );
        assert_eq!(log.samples[1499].sample, 1499);
    });
}

#[test]
fn ctrl_c_is_an_orderly_stop() {
    small_stack(|| {
        let flag = AtomicBool::new(false);
        let (s, log) = faulty_run(None, Some(&flag), "sigint");
        assert!(s.interrupted);
        assert!(s.stop_reason.is_none());
        assert!(s.drive_safe, "{s}");
        assert!(s.drive_report.starts_with("stopped on request"), "{s}");
        assert!(log.finished);
        assert_eq!(log.samples.len(), 1501);
    });
}

/// `fourbar run` end to end: the binary, the virtual drive over in-process EtherCAT, a log.
#[test]
fn cli_run_virtual_drive_writes_a_log() {
    small_stack(|| {
        let path = std::env::temp_dir().join(format!("fourbar-rt-cli-{}.mcap", std::process::id()));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_fourbar"))
            .args([
                "run",
                "--drive",
                "virtual",
                "--iterations",
                "1",
                "--no-realtime",
                "--log",
            ])
            .arg(&path)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stdout}\n{stderr}");
        assert!(stderr.contains("in OP, operation enabled, CST"), "{stderr}");
        assert!(stdout.contains("power stage disabled: yes"), "{stdout}");
        let log = read::read_log(&path, &read::ReadOptions::default()).unwrap();
        std::fs::remove_file(&path).ok();
        assert!(log.finished);
        assert_eq!(log.samples.len(), 3000);
        assert_eq!(log.iterations.len(), 1);
    });
}

/// A short real-time run with the simulated plant: jitter statistics and histograms exist and
/// are consistent (no timing claims: the machine is shared).
#[test]
fn realtime_sim_run_reports_jitter() {
    small_stack(|| {
        let mut cfg = thesis(1);
        // 0.6 s of the cycle is enough to exercise the timing path.
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.1;
        let path = std::env::temp_dir().join(format!("fourbar-rt-jit-{}.mcap", std::process::id()));
        let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("test")).unwrap();
        let mut d = SimDrive::new(&cfg, None).unwrap();
        let opts = RtOptions {
            jitter_span_cycles: 200,
            ..RtOptions::default()
        };
        let s = run_loop(
            &cfg,
            controller_for(&cfg).unwrap(),
            &mut d,
            &opts,
            Some(&mut tx),
            None,
        )
        .unwrap();
        logger.finish().unwrap();
        let log = read::read_log(&path, &read::ReadOptions::default()).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(s.cycles, 600);
        assert_eq!(s.latency.cycles, 600);
        assert!(
            s.latency.p50_ns <= s.latency.p99_ns
                && s.latency.p99_ns <= s.latency.max_ns.max(0) + 1000
        );
        assert_eq!(log.timing.len(), 600);
        // No distributed clock in a simulated drive.
        assert!(s.sync0_offset.is_none());
        assert!(log.timing.iter().all(|t| t.sync0_offset_ns.is_none()));
        let counted: u64 = log.jitter.iter().map(|h| h.cycles).sum();
        assert_eq!(counted, 600);
        let overruns = log.timing.iter().filter(|t| t.overrun).count() as u64;
        assert_eq!(overruns, s.latency.overruns);
    });
}

/// The between-cycle update runs on the control thread after each cycle's last step: every
/// one is timed, its duration and whether it overran the next deadline go with that step's
/// timing record, and the summary counts them (no timing claims: the machine is shared).
#[test]
fn realtime_run_times_every_learning_update() {
    small_stack(|| {
        let mut cfg = thesis(2);
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.1;
        cfg.ilc.law = fourbar::config::LawKind::NormOptimal;
        cfg.ilc.injection = fourbar::config::Injection::SerialPosition;
        let path = std::env::temp_dir().join(format!("fourbar-rt-upd-{}.mcap", std::process::id()));
        let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("test")).unwrap();
        let mut d = SimDrive::new(&cfg, None).unwrap();
        let s = run_loop(
            &cfg,
            controller_for(&cfg).unwrap(),
            &mut d,
            &RtOptions::default(),
            Some(&mut tx),
            None,
        )
        .unwrap();
        logger.finish().unwrap();
        let log = read::read_log(&path, &read::ReadOptions::default()).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(s.cycles, 1200);
        assert_eq!(s.learning_updates.count, 2, "{s}");
        assert!(s.learning_updates.max_ns > 0, "{s}");
        assert_eq!(log.timing.len(), 1200);
        let timed: Vec<_> = log
            .timing
            .iter()
            .filter(|t| t.learning_update_ns.is_some())
            .collect();
        assert_eq!(
            timed.iter().map(|t| t.cycle).collect::<Vec<_>>(),
            vec![599, 1199]
        );
        assert!(timed.iter().all(|t| t.learning_update_late.is_some()));
        let total: u64 = timed.iter().filter_map(|t| t.learning_update_ns).sum();
        assert_eq!(total, s.learning_updates.total_ns);
        let late = timed
            .iter()
            .filter(|t| t.learning_update_late == Some(true))
            .count() as u64;
        assert_eq!(late, s.learning_updates.late);
        assert!(s.to_string().contains("learning updates: 2"), "{s}");
    });
}

/// `--ethercat-config FILE`: every field optional, unknown keys refused.
#[test]
fn master_config_file_parses_and_refuses_unknown_keys() {
    let c: MasterConfig =
        toml::from_str("cycle_timeout_s = 0.002\n[units]\ncounts_per_motor_turn = 8192.0\n")
            .unwrap();
    assert_eq!(c.cycle_timeout_s, 0.002);
    assert_eq!(c.units.counts_per_motor_turn, 8192.0);
    assert_eq!(c.units.transmission_ratio, 4.0);
    assert_eq!(c.max_consecutive_bad_cycles, 10);
    assert!(toml::from_str::<MasterConfig>("cycle_timeout = 1.0").is_err());
}

/// Circular distance between two offsets within a period of `p` ns.
fn phase_gap_ns(a: u64, b: u64, p: u64) -> u64 {
    let d = a.abs_diff(b) % p;
    d.min(p - d)
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

/// With distributed clocks the loop runs on the drive's clock, not the host's: against a
/// virtual drive whose clock runs 1000 ppm fast, the frames keep their place in the SYNC0
/// period. On the host's period they would slide by 1 µs per cycle, half a period (0.5 ms)
/// between the two windows compared here.
#[test]
fn dc_loop_follows_a_drifting_drive_clock() {
    small_stack(|| {
        let mut cfg = thesis(1);
        // A 0.8-s cycle: 800 cycles at 1 kHz.
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.2;
        let master_cfg = MasterConfig {
            distributed_clocks: true,
            ..MasterConfig::default()
        };
        let (master, handle) = start_virtual(&cfg, master_cfg, None, 1000.0).unwrap();
        let path = std::env::temp_dir().join(format!("fourbar-rt-dc-{}.mcap", std::process::id()));
        let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("test")).unwrap();
        let mut d = EthercatDrive::new(master);
        let s = run_loop(
            &cfg,
            controller_for(&cfg).unwrap(),
            &mut d,
            &RtOptions::default(),
            Some(&mut tx),
            None,
        );
        handle.stop();
        logger.finish().unwrap();
        let log = read::read_log(&path, &read::ReadOptions::default()).unwrap();
        std::fs::remove_file(&path).ok();
        let s = s.unwrap();
        assert_eq!(s.cycles, 800, "{:?}", s.stop_reason);
        let offsets: Vec<u64> = log
            .timing
            .iter()
            .filter_map(|t| t.sync0_offset_ns)
            .collect();
        // Every answered frame read the drive's clock (a lost frame would have none).
        assert!(offsets.len() + s.stale_cycles as usize >= 800 && offsets.len() > 700);
        let period = 1_000_000;
        assert!(offsets.iter().all(|&o| o < period));
        // Medians over windows: robust to the wake-up jitter of a loaded machine.
        let early = median(offsets[100..200].to_vec());
        let late = median(offsets[offsets.len() - 100..].to_vec());
        let summary = s.sync0_offset.expect("a DC run reports its SYNC0 offsets");
        assert_eq!(summary.cycles as usize, offsets.len());
        let gap = phase_gap_ns(early, late, period);
        assert!(
            gap < 150_000,
            "SYNC0 offset moved from {early} ns to {late} ns: the loop does not follow the drive's clock"
        );
    });
}
