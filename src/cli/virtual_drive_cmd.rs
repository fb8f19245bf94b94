//! `fourbar virtual-drive --iface IF`: the virtual EtherCAT servo drive (CiA 402, CST, the
//! simulated four-bar of the configuration inside) on a network interface, for a master on
//! the other end of a cable or veth pair. Needs root or CAP_NET_RAW. Runs until Ctrl-C.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use fourbar_core::Plant;
use virtual_drive::{DriveConfig, PlantClock, SlaveError, VirtualDrive, run_virtual_drive};

use fourbar::error::{ConfigError, Error};

/// Arguments of `fourbar virtual-drive`.
#[derive(Debug, clap::Args)]
pub struct VirtualDriveArgs {
    /// Network interface to serve the drive on (e.g. one end of a veth pair).
    #[arg(long)]
    pub iface: String,
    /// Configuration file: the robot, its start angle and the integrator of the plant.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Mechanism file (URDF or MJCF) simulated inside the drive instead of the hand-derived
    /// four-bar, with the configuration's plant effects; overrides its `model.file`.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Encoder counts per motor turn.
    #[arg(long, default_value_t = 4096)]
    pub counts_per_turn: u32,
    /// Leave out the distributed-clock unit.
    #[arg(long)]
    pub no_dc: bool,
    /// Let the drive's clock (its DC system time) run this many parts per million faster
    /// than the host's (negative: slower; a quartz is good to about ±100 ppm), to check that
    /// a master in DC mode follows it.
    #[arg(
        long,
        value_name = "PPM",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub clock_drift_ppm: f64,
    /// Advance the plant one period per process-data frame received instead of with the wall
    /// clock: the run is then sample for sample the simulation's, whatever the host's
    /// scheduling does to the master's timing (a stalled master freezes the plant rather
    /// than leaving it to coast on the held torque). A real drive runs on its own clock.
    #[arg(long)]
    pub lockstep: bool,
}

fn slave_error(e: &SlaveError) -> Error {
    match e {
        SlaveError::InvalidConfig { .. } | SlaveError::Params(_) => Error::Config(ConfigError {
            origin: "virtual drive".to_owned(),
            field: String::new(),
            line_col: None,
            reason: e.to_string(),
        }),
        SlaveError::NoSuchInterface { .. } => Error::flag("iface", e.to_string()),
        _ => Error::Drive {
            reason: e.to_string(),
        },
    }
}

/// Runs `fourbar virtual-drive`.
///
/// # Errors
/// [`Error::Config`] for an unusable configuration or interface; [`Error::Drive`] when the
/// socket cannot be opened (e.g. without CAP_NET_RAW) or fails.
pub fn run(args: &VirtualDriveArgs) -> Result<(), Error> {
    let mut cfg = crate::cli::load_config(args.config.as_deref())?;
    fourbar::models::apply_flag(&mut cfg, args.model.as_deref());
    let model = fourbar::models::plant_model(&cfg)?;
    let plant = Plant::new(model, cfg.trajectory.theta0_rad, cfg.simulation.integrator);
    let drive_cfg = DriveConfig {
        counts_per_motor_turn: args.counts_per_turn,
        distributed_clocks: !args.no_dc,
        clock_drift_ppm: args.clock_drift_ppm,
        // A drive on a wire runs on its own clock, frames or not.
        clock: if args.lockstep {
            PlantClock::Lockstep {
                dt_s: cfg.simulation.period_s,
            }
        } else {
            PlantClock::RealTime {
                max_step_s: cfg.simulation.period_s,
            }
        },
        ..DriveConfig::default()
    };
    let drive = VirtualDrive::new(drive_cfg, Box::new(plant)).map_err(|e| slave_error(&e))?;
    let cancel = crate::signal::install_sigint_flag().ok();
    let status = run_virtual_drive(&args.iface, drive, |handle| {
        eprintln!(
            "virtual drive on {}: waiting for a master (Ctrl-C to stop)",
            args.iface
        );
        if let Some(flag) = cancel {
            let h = handle.clone();
            std::thread::spawn(move || {
                while !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(50));
                }
                h.stop();
            });
        }
    })
    .map_err(|e| slave_error(&e))?;
    eprintln!(
        "virtual drive stopped: AL {} ({}), {} frames, {} cycles, {} watchdog trips",
        status.al_state,
        status.al_status_code,
        status.stats.frames,
        status.stats.cycles,
        status.stats.watchdog_trips
    );
    Ok(())
}
