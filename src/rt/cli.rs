//! `fourbar run`: the ILC cycles in real time against the simulated plant (`--drive sim`), an
//! EtherCAT servo drive on a network interface (`--drive ethercat --iface IF`), or the virtual
//! servo drive in process (`--drive virtual`, EtherCAT frames with no socket and no privileges).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use clap::{Args, ValueEnum};
use ethercat_drive::master::{Master, MasterConfig, Transport};
use fourbar_core::Plant;
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive, inprocess};

use super::{
    DEFAULT_FIFO_PRIORITY, EthercatDrive, RtOptions, RtSummary, SimDrive, controller_for, run_loop,
};
use fourbar::config::Config;
use fourbar::error::{ConfigError, Error};
use fourbar::log::{LogSender, Logger, RunInfo};

/// Which drive executes the torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum DriveKind {
    /// The simulated plant, stepped in the loop.
    #[default]
    Sim,
    /// An EtherCAT CiA 402 drive on `--iface` (needs CAP_NET_RAW).
    Ethercat,
    /// The virtual servo drive in process, over EtherCAT frames (no privileges).
    Virtual,
}

/// Arguments of `fourbar run`.
#[derive(Debug, Default, Args)]
pub struct RunArgs {
    /// Drive: sim, ethercat or virtual.
    #[arg(long, value_enum, default_value_t = DriveKind::Sim)]
    pub drive: DriveKind,
    /// Network interface of the EtherCAT bus (with `--drive ethercat`).
    #[arg(long, value_name = "IF")]
    pub iface: Option<String>,
    /// Experiment configuration (robot, trajectory, controller, ILC, period).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Mechanism file (URDF or MJCF) for the controller and the simulated or virtual drive's
    /// plant instead of the hand-derived four-bar; overrides the configuration's `model.file`.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// EtherCAT master settings (TOML of `MasterConfig`: units, limits, fault policy, DC…).
    #[arg(long, value_name = "FILE")]
    pub ethercat_config: Option<PathBuf>,
    /// Number of ILC iterations (cycles).
    #[arg(long, value_name = "K")]
    pub iterations: Option<u32>,
    /// Control and bus cycle period, s (0.001 = 1 kHz; 0.00025 = 4 kHz).
    #[arg(long, value_name = "S")]
    pub period_s: Option<f64>,
    /// SCHED_FIFO priority (1–99) of the loop thread and of the EtherCAT TX/RX thread. A 1-kHz
    /// loop at normal scheduling wakes milliseconds late whenever the host is busy; when the
    /// priority is not granted (needs root, CAP_SYS_NICE or an rtprio limit), the run goes on
    /// with normal scheduling and says so.
    #[arg(long, value_name = "PRIO", allow_negative_numbers = true,
          default_value_t = DEFAULT_FIFO_PRIORITY, conflicts_with = "normal_scheduling")]
    pub priority: i32,
    /// Run the loop and the TX/RX thread with normal (SCHED_OTHER) scheduling instead.
    #[arg(long)]
    pub normal_scheduling: bool,
    /// Pin the loop thread to this CPU.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Lock memory (mlockall) before the loop.
    #[arg(long)]
    pub lock_memory: bool,
    /// Distributed clocks: SYNC0 at the cycle period (EtherCAT drives).
    #[arg(long)]
    pub dc: bool,
    /// MCAP run log to write (samples, iterations, timing, jitter histograms, how the run
    /// ended); by default `run-<UTC time>-<pid>.mcap` in the configuration's log directory
    /// (`runs/`).
    #[arg(long, value_name = "FILE", conflicts_with = "no_log")]
    pub log: Option<PathBuf>,
    /// Do not write an MCAP log.
    #[arg(long)]
    pub no_log: bool,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR (default
    /// 127.0.0.1:8765: loopback only unless another address is named), with the log's
    /// channels; open it in Foxglove or Lichtblick as a "Foxglove WebSocket" connection. The
    /// loop never waits for it: the log's writer thread publishes what it writes (so it needs
    /// the log, not --no-log), and a client too slow to read loses the oldest messages.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = fourbar::log::live::DEFAULT_ADDR,
        conflicts_with = "no_log"
    )]
    pub foxglove: Option<String>,
    /// Run as fast as the drive answers instead of at the period (lock-step drives only:
    /// `sim`, `virtual`).
    #[arg(long)]
    pub no_realtime: bool,
    /// With `--drive sim`: quantise angle, velocity and torque, and clip the torque, like the
    /// servo drive with the `--ethercat-config` settings.
    #[arg(long)]
    pub quantise: bool,
    /// With `--drive virtual`: let the drive's clock run this many parts per million faster
    /// than the host's (negative: slower), to watch the loop follow it with `--dc`.
    #[arg(
        long,
        value_name = "PPM",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub virtual_clock_drift_ppm: f64,
}

impl RunArgs {
    /// The SCHED_FIFO priority asked for; `None` with `--normal-scheduling`.
    #[must_use]
    pub fn fifo_priority(&self) -> Option<i32> {
        (!self.normal_scheduling).then_some(self.priority)
    }
}

fn config_err(origin: &str, reason: String) -> Error {
    Error::Config(ConfigError {
        origin: origin.to_owned(),
        field: String::new(),
        line_col: None,
        reason,
    })
}

/// The flags whose values need no configuration to be refused: a FIFO priority out of range, a
/// CPU that does not exist, an interface for a drive that has none.
fn check_flags(args: &RunArgs) -> Result<(), Error> {
    if let Some(p) = args.fifo_priority() {
        // libc: neither rustix nor nix wraps the scheduling-policy calls.
        // SAFETY: no preconditions; -1 on an unknown policy.
        let (lo, hi) = unsafe {
            (
                libc::sched_get_priority_min(libc::SCHED_FIFO),
                libc::sched_get_priority_max(libc::SCHED_FIFO),
            )
        };
        if !(lo..=hi).contains(&p) {
            return Err(Error::flag(
                "priority",
                format!("a SCHED_FIFO priority is {lo}..={hi}, got {p}"),
            ));
        }
    }
    if let Some(c) = args.cpu {
        let cpus = allowed_cpus();
        if !cpus.is_empty() && !cpus.contains(&c) {
            let list: Vec<String> = cpus.iter().map(ToString::to_string).collect();
            return Err(Error::flag(
                "cpu",
                format!(
                    "CPU {c} does not exist or is not available to this process; CPUs: {}",
                    list.join(", ")
                ),
            ));
        }
    }
    if let (DriveKind::Ethercat, Some(iface)) = (args.drive, &args.iface) {
        // Before the log is created and the worker starts: a mistyped interface or a missing
        // CAP_NET_RAW is bad input, not a drive that stopped the run.
        Transport::raw_socket(iface)
            .preflight()
            .map_err(|e| Error::flag("iface", format!("{iface}: {e}")))?;
    }
    if args.iface.is_some() && args.drive != DriveKind::Ethercat {
        return Err(Error::flag(
            "iface",
            format!(
                "only --drive ethercat uses a network interface (this is --drive {})",
                format!("{:?}", args.drive).to_lowercase()
            ),
        ));
    }
    Ok(())
}

/// The CPUs this process may run on (empty when the system does not say).
fn allowed_cpus() -> Vec<usize> {
    rustix::thread::sched_getaffinity(None).map_or_else(
        |_| Vec::new(),
        |set| {
            (0..rustix::thread::CpuSet::MAX_CPU)
                .filter(|&i| set.is_set(i))
                .collect()
        },
    )
}

fn load_master_config(path: Option<&PathBuf>) -> Result<MasterConfig, Error> {
    let Some(p) = path else {
        return Ok(MasterConfig::default());
    };
    let text = fourbar::error::read_text(p)?;
    toml::from_str(&text)
        .map_err(|e| fourbar::config::toml_error(&text, &p.display().to_string(), &e))
}

/// Starts the in-process virtual drive with the four-bar plant of `cfg` and a master on it.
///
/// # Errors
/// [`Error::Config`] for an unusable plant or drive setting; [`Error::Drive`] when the master
/// cannot bring the drive up.
pub fn start_virtual(
    cfg: &Config,
    master_cfg: MasterConfig,
    fifo_priority: Option<i32>,
    clock_drift_ppm: f64,
) -> Result<(Master, DriveHandle), Error> {
    let model = fourbar::models::plant_model(cfg)?;
    let plant = Plant::new(model, cfg.trajectory.theta0_rad, cfg.simulation.integrator);
    let u = master_cfg.units;
    let drive_cfg = DriveConfig {
        counts_per_motor_turn: u.counts_per_motor_turn.round() as u32,
        zero_offset_counts: u.zero_offset_counts,
        clock: PlantClock::Lockstep {
            dt_s: cfg.simulation.period_s,
        },
        clock_drift_ppm,
        ..DriveConfig::default()
    };
    let drive = VirtualDrive::new(drive_cfg, Box::new(plant))
        .map_err(|e| config_err("virtual drive", e.to_string()))?;
    let handle = DriveHandle::new(drive);
    let h = handle.clone();
    let mut transport = Transport::custom(move |tx, replies| {
        inprocess::run_replies(tx, replies, &[h], inprocess::Faults::default())
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    // The virtual drive answers in the TX/RX thread: it needs the loop's priority too.
    if let Some(p) = fifo_priority {
        transport = transport.with_fifo_priority(p);
    }
    let master = Master::start(master_cfg, transport).map_err(|e| Error::Drive {
        reason: format!("bring-up failed: {e}"),
    })?;
    Ok((master, handle))
}

/// Runs `fourbar run`.
///
/// # Errors
/// [`Error::Config`]/[`Error::Io`] for bad input, [`Error::Drive`] when the drive stopped the
/// run (after the orderly stop), [`Error::Cancelled`] after Ctrl-C (after the orderly stop).
pub fn run(args: &RunArgs) -> Result<(), Error> {
    check_flags(args)?;
    let mut cfg = crate::cli::load_config(args.config.as_deref())?;
    fourbar::models::apply_flag(&mut cfg, args.model.as_deref());
    if let Some(k) = args.iterations {
        cfg.simulation.iterations = k;
    }
    if let Some(p) = args.period_s {
        cfg.simulation.period_s = p;
    }
    cfg.validate()?;
    let mut master_cfg = load_master_config(args.ethercat_config.as_ref())?;
    master_cfg.cycle_period_s = cfg.simulation.period_s;
    master_cfg.distributed_clocks |= args.dc;
    master_cfg.units.transmission_ratio = cfg.robot.transmission_ratio;
    master_cfg
        .validate()
        .map_err(|e| config_err("--ethercat-config", e.to_string()))?;
    if args.no_realtime {
        // Lock-step run: wait for a frame a loaded machine delays instead of losing it.
        master_cfg.cycle_timeout_s = master_cfg.pdu_timeout_s;
        master_cfg.wait_for_reply = true;
    }
    if args.no_realtime && args.drive == DriveKind::Ethercat {
        return Err(Error::flag(
            "no-realtime",
            "a real drive runs on its own clock: the loop must keep the period",
        ));
    }
    let opts = RtOptions {
        realtime: !args.no_realtime,
        fifo_priority: args.fifo_priority(),
        cpu: args.cpu,
        lock_memory: args.lock_memory,
        ..RtOptions::default()
    };
    let config_text = toml::to_string(&cfg).unwrap_or_default();
    let info = RunInfo::new("run")
        .with("drive", format!("{:?}", args.drive).to_lowercase())
        .with("period_s", cfg.simulation.period_s.to_string());
    if args.virtual_clock_drift_ppm != 0.0 && args.drive != DriveKind::Virtual {
        return Err(Error::flag(
            "virtual-clock-drift-ppm",
            "applies to the virtual drive only (--drive virtual)",
        ));
    }
    let log_path = match &args.log {
        Some(path) => Some(path.clone()),
        None if args.no_log || !cfg.log.enabled => None,
        None => {
            std::fs::create_dir_all(&cfg.log.directory).map_err(|e| Error::Write {
                path: cfg.log.directory.clone(),
                reason: e.to_string(),
            })?;
            Some(default_log_path(&cfg.log.directory))
        }
    };
    if args.foxglove.is_some() && log_path.is_none() {
        return Err(Error::flag(
            "foxglove",
            "streams the log's records, and the configuration turns the log off (log.enabled = false)",
        ));
    }
    // The server starts before the log, so a bad or busy address leaves no log behind.
    let live = args
        .foxglove
        .as_deref()
        .map(|addr| crate::cli::simulate::start_live(addr, "fourbar run"))
        .transpose()?;
    let (logger, sender) = match &log_path {
        Some(path) => {
            // The 3D scene from the configured mechanism's kinematics (none if it does not load;
            // the run itself reports that).
            let scene = fourbar::models::plant_model(&cfg)
                .ok()
                .map(|m| fourbar::log::scene::source_for(&m, &cfg));
            let options = fourbar::log::LoggerOptions::default();
            let (l, s) =
                Logger::create_live(path, &config_text, &info, options, scene, live.as_ref())
                    .map_err(|e| Error::Write {
                        path: path.display().to_string(),
                        reason: e.to_string(),
                    })?;
            (Some(l), Some(s))
        }
        None => (None, None),
    };
    let cancel = crate::signal::install_sigint_flag().ok();
    let drive = args.drive;
    let iface = args.iface.clone();
    let quantise = args.quantise;
    let drift_ppm = args.virtual_clock_drift_ppm;
    // The loop (and, for EtherCAT, the master) runs in its own thread so that SCHED_FIFO and
    // pinning apply to it alone.
    let worker = std::thread::Builder::new()
        .name("fourbar-rt".into())
        .spawn(move || -> Result<RtSummary, Error> {
            let mut sender: Option<LogSender> = sender;
            let flag: Option<&AtomicBool> = cancel.as_deref();
            let ctrl = controller_for(&cfg)?;
            match drive {
                DriveKind::Sim => {
                    let mut d = SimDrive::new(&cfg, quantise.then_some(&master_cfg))?;
                    run_loop(&cfg, ctrl, &mut d, &opts, sender.as_mut(), flag)
                }
                DriveKind::Ethercat => {
                    let iface = iface
                        .ok_or_else(|| Error::flag("iface", "--drive ethercat needs --iface IF"))?;
                    let mut transport = Transport::raw_socket(&iface);
                    if let Some(p) = opts.fifo_priority {
                        // Frames leave and arrive in the TX/RX thread: same priority as the loop.
                        transport = transport.with_fifo_priority(p);
                    }
                    let master =
                        Master::start(master_cfg, transport).map_err(|e| Error::Drive {
                            reason: format!("bring-up on {iface} failed: {e}"),
                        })?;
                    eprintln!("{}", describe(&master));
                    let mut d = EthercatDrive::new(master);
                    run_loop(&cfg, ctrl, &mut d, &opts, sender.as_mut(), flag)
                }
                DriveKind::Virtual => {
                    let (master, handle) =
                        start_virtual(&cfg, master_cfg, opts.fifo_priority, drift_ppm)?;
                    eprintln!("{}", describe(&master));
                    let mut d = EthercatDrive::new(master);
                    let r = run_loop(&cfg, ctrl, &mut d, &opts, sender.as_mut(), flag);
                    handle.stop();
                    r
                }
            }
        })
        .map_err(|e| Error::Write {
            path: "fourbar-rt thread".into(),
            reason: e.to_string(),
        })?;
    let result = worker.join().unwrap_or_else(|_| {
        Err(Error::Drive {
            reason: "the real-time thread panicked".into(),
        })
    });
    // A failed log write (a full disk) stops the run like Ctrl-C does; it is reported as the
    // failure it is (exit code 1), not as an interruption.
    let mut log_failure = None;
    if let Some(l) = logger.and_then(|l| {
        // Bad input found once the worker started (a drive setting): nothing ran, no log.
        if matches!(&result, Err(e) if e.exit_code() == 2) {
            let path = l.path().to_path_buf();
            let _ = l.finish();
            let _ = std::fs::remove_file(path);
            None
        } else {
            Some(l)
        }
    }) {
        l.add_metadata(fourbar::log::records::METADATA_STOP, stop_metadata(&result));
        let path = l.path().display().to_string();
        match l.finish() {
            Ok(stats) => {
                eprintln!(
                    "log: {path} ({} messages, {} dropped)",
                    stats.messages, stats.dropped
                );
                if let Some(l) = &live {
                    eprintln!(
                        "live: {} messages to subscribed clients on ws://{}",
                        stats.live_published,
                        l.local_addr()
                    );
                }
            }
            Err(e) => {
                log_failure = Some(Error::Write {
                    path,
                    reason: e.reason(),
                });
            }
        }
    }
    if let Some(l) = live {
        l.stop();
    }
    let summary = result?;
    crate::cli::out(format_args!("{summary}\n"))?;
    if let Some(e) = log_failure {
        return Err(e);
    }
    if summary.interrupted {
        return Err(Error::Cancelled {
            completed: summary.iterations.len(),
        });
    }
    if let Some(r) = &summary.stop_reason {
        return Err(Error::Drive { reason: r.clone() });
    }
    Ok(())
}

/// A fresh log path under `dir`: `run-<UTC time>-<pid>.mcap`.
fn default_log_path(dir: &str) -> PathBuf {
    PathBuf::from(dir).join(format!(
        "run-{}-{}.mcap",
        fourbar::log::report::utc_file_stamp_now(),
        std::process::id()
    ))
}

/// How the run ended, for the log's `fourbar.stop` record.
fn stop_metadata(result: &Result<RtSummary, Error>) -> std::collections::BTreeMap<String, String> {
    let mut m = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_owned(), v);
    };
    match result {
        Ok(s) => {
            let outcome = if s.interrupted {
                "interrupted"
            } else if s.stop_reason.is_some() {
                "stopped"
            } else {
                "completed"
            };
            put("outcome", outcome.to_owned());
            put("reason", s.stop_reason.clone().unwrap_or_default());
            put("drive_safe", s.drive_safe.to_string());
            put("drive_report", s.drive_report.clone());
            put("cycles", s.cycles.to_string());
            put("stale_cycles", s.stale_cycles.to_string());
            put("overruns", s.latency.overruns.to_string());
        }
        Err(e) => {
            put("outcome", "failed".to_owned());
            put("reason", e.to_string());
        }
    }
    m
}

fn describe(m: &Master) -> String {
    let i = m.info();
    format!(
        "EtherCAT drive '{}' (vendor {:#010x}, product {:#010x}, rev {:#x}, serial {}) in OP, \
         operation enabled, CST; rated torque {} mN·m; DC {}; \
         TX/RX thread {}",
        i.name,
        i.vendor_id,
        i.product_code,
        i.revision,
        i.serial,
        i.rated_torque_mnm
            .map_or_else(|| "not read".to_owned(), |t| t.to_string()),
        if i.distributed_clocks { "on" } else { "off" },
        if m.txrx_priority_granted() {
            "SCHED_FIFO"
        } else {
            "normal scheduling"
        }
    )
}
