//! virtual-drive: a virtual EtherCAT servo drive — an EtherCAT slave (SubDevice) emulator
//! that real masters (ethercrab, SOEM, KickCAT) bring to OP, with a CiA 402 drive in cyclic
//! synchronous torque mode and the simulated four-bar (`fourbar_core::Plant`) behind it, so
//! the master and the real-time loop run with no hardware. `fourbar virtual-drive --iface IF`
//! serves it on a network interface ([`run_virtual_drive`]).
//!
//! It is a crate of its own so that the EtherCAT master (`ethercat-drive`) does not depend
//! on the robot model: this crate builds on the master crate's CiA 402, error and packet
//! modules, not the other way round.
//!
//! Layers, bottom up:
//! - ESC model: 64 KiB ESC memory, datagram engine (APxx/FPxx/Bxx/Lxx/ARMW/FRMW,
//!   working counter rules, auto-increment addressing), FMMUs, SyncManagers with the mailbox
//!   full flag, optional distributed-clock registers;
//! - SII EEPROM image (identity, mailbox, Strings/General/FMMU/SyncManager categories);
//! - AL state machine INIT → PRE-OP → SAFE-OP → OP with refusals and AL status codes, and the
//!   SyncManager watchdog;
//! - CoE SDO server (expedited, normal, segmented, complete access, aborts) and SDO
//!   Information (OD list, object and entry descriptions) over the object dictionary
//!   (0x1000, 0x1008, 0x1018, 0x1C00, 0x1C12/0x1C13, PDO mappings, CiA 402 objects);
//! - the CiA 402 drive ([`ethercat_drive::cia402`] state machine) with a [`PlantModel`].
//!
//! Transports: [`inprocess`] (ethercrab's `PduTx`/`PduRx`, no privileges) and [`raw`]
//! (AF_PACKET socket on an interface, needs CAP_NET_RAW). Both share the drive through a
//! [`DriveHandle`]; [`VirtualDrive::process_frame`] is the transport-free entry point (and
//! what a bench measures).
//!
//! Behaviour a master can rely on (and that tests check):
//! - Identity: Elmo's vendor ID 0x9A with a product code of its own ([`Identity`]); no
//!   complete access advertised, so PDO assignment goes subindex by subindex. Entries of
//!   0x1C12/0x1C13 and of the mapping objects change only in PRE-OP and only while subindex 0
//!   is 0 (abort 0x08000022 otherwise); writing subindex 0 validates them.
//! - Process data: a frame reads the inputs sampled before its outputs are applied, so the
//!   feedback lags the command by one cycle, as on a real drive. With
//!   [`PlantClock::Lockstep`] the plant advances one step per complete SM2 write.
//! - Outputs count only in OP; leaving OP on request disables the power stage; the SM
//!   watchdog (0x0420 × (0x0400 + 2) × 40 ns, 100 ms by default) in OP gives SAFE-OP + error
//!   0x001B and a drive fault 0x8130 ([`ERROR_CODE_COMMUNICATION`]).
//! - Quick stop brakes with the torque limit 0x6072 until the motion reverses, then follows
//!   0x605A (default 2: switch on disabled). Only CST (mode 10) produces torque.
//! - No CoE emergency messages are sent (ethercrab 0.7 asserts on one in an SDO reply).
//!
//! ```
//! use virtual_drive::{DriveConfig, FrameOutcome, VirtualDrive};
//! use virtual_drive::testing::InertiaPlant;
//!
//! let mut drive = VirtualDrive::new(DriveConfig::default(), Box::new(InertiaPlant::new(1e-3, 4.0)))
//!     .unwrap();
//! // A BRD of register 0x0000 (ESC type), as every master sends first to count slaves.
//! let mut frame = vec![
//!     0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x88, 0xa4,
//!     0x0d, 0x10, // EtherCAT header: 13 bytes of datagrams, type 1
//!     0x07, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, // BRD, 1 byte
//!     0x00, // data
//!     0x00, 0x00, // working counter
//! ];
//! assert_eq!(drive.process_frame(&mut frame, 0), FrameOutcome::Reply);
//! assert_eq!(frame[26], 0x11); // ESC type
//! assert_eq!(frame[27], 1); // working counter: one slave read it
//! assert_eq!(frame[18], 1); // ADP incremented by the slave
//! assert_eq!(frame[6], 0x12); // source MAC with bit 0x02 set, as a real ESC does
//! ```

mod coe;
mod drive;
mod esc;
pub mod inprocess;
mod od;
pub mod raw;
mod sdo_info;
mod sii;
pub mod testing;

pub use drive::{
    DriveFeedback, ERROR_CODE_COMMUNICATION, ERROR_CODE_SIMULATION, PlantClock, PlantModel,
    TorqueBasis,
};
pub use esc::CommandCode;
pub use od::abort as sdo_abort;
pub use sii::Identity;

use core::fmt;
use drive::{Drive, DriveParams};
use esc::{Esc, reg};
use ethercat_drive::cia402::PowerState;
use ethercat_drive::error::{AlState, AlStatusCode};
use od::{Od, OdInit};
use sii::SmLayout;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Errors of the virtual drive and its transports. `Copy`, with the offending values.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SlaveError {
    /// A configuration value is out of range.
    // Callers name the virtual drive (their configuration error's origin).
    #[error("invalid setting {field} = {value}")]
    InvalidConfig {
        /// The [`DriveConfig`] field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The operation needs a privilege this process does not have (raw sockets need
    /// CAP_NET_RAW, i.e. root).
    #[error("virtual drive: not permitted to {what} (raw sockets need root or CAP_NET_RAW)")]
    NotPermitted {
        /// What was attempted.
        what: &'static str,
    },
    /// An operating-system call failed.
    #[error(
        "virtual drive: {what} failed: {}",
        std::io::Error::from_raw_os_error(*errno)
    )]
    Os {
        /// What was being done.
        what: &'static str,
        /// `errno`.
        errno: i32,
    },
    /// The network interface name is not valid or does not exist.
    #[error("virtual drive: no such network interface (name of {name_len} bytes)")]
    NoSuchInterface {
        /// Length of the name given (the name itself is not `Copy`).
        name_len: usize,
    },
    /// Another thread panicked while holding the drive.
    #[error("virtual drive: a thread panicked while holding it")]
    Poisoned,
    /// The ethercrab PDU loop rejected a frame.
    #[error("virtual drive: ethercrab PDU loop: {0}")]
    EtherCrab(ethercrab::error::Error),
    /// The robot parameters do not describe a valid four-bar.
    #[error("virtual drive: plant parameters: {0}")]
    Params(fourbar_core::ParamError),
    /// [`testing::bring_to_op_cst`]: the drive refused a bring-up step.
    #[error("virtual drive: bring-up step refused: {step}")]
    BringUp {
        /// The step.
        step: &'static str,
    },
}

/// Settings of the virtual drive. `Default` is an Elmo-like CST drive for the thesis robot.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveConfig {
    /// Identity in SII and 0x1018.
    pub identity: Identity,
    /// Device name (SII string, 0x1008).
    pub name: String,
    /// Configured station alias (SII word 4 → register 0x0012).
    pub station_alias: u16,
    /// Size of each mailbox (SM0, SM1) in bytes; 32..=1024.
    pub mailbox_bytes: u16,
    /// SII reads return 8 bytes (else 4) per request.
    pub sii_read_8_bytes: bool,
    /// Implement the distributed-clock registers (feature bit 0x0008.2).
    pub distributed_clocks: bool,
    /// Encoder counts per motor turn (4096 lines × 4 for quadrature = 16384).
    pub counts_per_motor_turn: u32,
    /// Position actual at θ₁ = 0, counts.
    pub zero_offset_counts: i32,
    /// Motor rated torque 0x6076, mN·m (128 mN·m nominal for the thesis motor, §5.1).
    pub rated_torque_mnm: u32,
    /// Motor rated current 0x6075, mA.
    pub rated_current_ma: u32,
    /// Initial max torque 0x6072, per mille.
    pub max_torque_per_mille: u16,
    /// What the per-mille torque objects refer to.
    pub torque_basis: TorqueBasis,
    /// How the plant advances in time.
    pub clock: PlantClock,
    /// How much faster the drive's own clock, and so its DC system time, runs than the host's,
    /// parts per million (a quartz is good to about ±100 ppm): a master in DC mode must
    /// follow it. Within ±10 000.
    pub clock_drift_ppm: f64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        Self {
            identity: Identity::VIRTUAL_ELMO,
            name: "fourbar virtual servo".to_string(),
            station_alias: 0,
            mailbox_bytes: 128,
            sii_read_8_bytes: true,
            distributed_clocks: true,
            counts_per_motor_turn: 4096,
            zero_offset_counts: 0,
            rated_torque_mnm: 128,
            rated_current_ma: 3000,
            max_torque_per_mille: 3000,
            torque_basis: TorqueBasis::RatedTorque,
            clock: PlantClock::Lockstep { dt_s: 1e-3 },
            clock_drift_ppm: 0.0,
        }
    }
}

impl DriveConfig {
    fn validate(&self) -> Result<(), SlaveError> {
        let bad = |field, value: f64| Err(SlaveError::InvalidConfig { field, value });
        if !(32..=1024).contains(&self.mailbox_bytes) {
            return bad("mailbox_bytes", f64::from(self.mailbox_bytes));
        }
        if self.counts_per_motor_turn == 0 {
            return bad("counts_per_motor_turn", 0.0);
        }
        if self.rated_torque_mnm == 0 {
            return bad("rated_torque_mnm", 0.0);
        }
        if self.clock_drift_ppm.is_nan() || self.clock_drift_ppm.abs() > 1e4 {
            return bad("clock_drift_ppm", self.clock_drift_ppm);
        }
        match self.clock {
            PlantClock::Lockstep { dt_s } if !(dt_s.is_finite() && dt_s > 0.0) => {
                return bad("clock.dt_s", dt_s);
            }
            PlantClock::RealTime { max_step_s }
                if !(max_step_s.is_finite() && max_step_s > 0.0) =>
            {
                return bad("clock.max_step_s", max_step_s);
            }
            _ => {}
        }
        if let TorqueBasis::RatedCurrent {
            torque_constant_nm_per_a: k,
        } = self.torque_basis
        {
            if !(k.is_finite() && k > 0.0) {
                return bad("torque_basis.torque_constant_nm_per_a", k);
            }
        }
        Ok(())
    }
}

/// Faults a test can inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The drive detects a fault with this 0x603F error code (fault reaction, then fault).
    Drive {
        /// Error code 0x603F.
        error_code: u16,
    },
    /// The next `frames` frames are lost before they reach the drive.
    DropFrames {
        /// How many.
        frames: u32,
    },
    /// The next `frames` frames are processed but the replies are lost.
    DropReplies {
        /// How many.
        frames: u32,
    },
    /// The next `frames` replies carry working counters without this drive's contribution.
    CorruptWorkingCounter {
        /// How many.
        frames: u32,
    },
    /// The cable is unplugged: no frame reaches the drive until [`Fault::LinkUp`].
    LinkDown,
    /// The cable is plugged back in.
    LinkUp,
}

/// What [`VirtualDrive::process_frame`] did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameOutcome {
    /// The frame was processed in place; send it back.
    Reply,
    /// The frame was consumed (fault injection or link down): send nothing.
    Dropped,
    /// Not an EtherCAT frame (wrong EtherType or malformed): send nothing.
    Ignored,
}

/// Counters since power-on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// EtherCAT frames processed.
    pub frames: u64,
    /// Datagrams processed.
    pub datagrams: u64,
    /// Frames dropped by fault injection or link down.
    pub dropped: u64,
    /// Process-data cycles (complete SM2 writes).
    pub cycles: u64,
    /// SDO requests served.
    pub mailbox_requests: u64,
    /// SM watchdog expiries.
    pub watchdog_trips: u64,
}

/// A snapshot of the drive for tests and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStatus {
    /// AL state (0x0130 bits 0–3).
    pub al_state: AlState,
    /// AL error indication (0x0130 bit 4).
    pub al_error: bool,
    /// AL status code 0x0134.
    pub al_status_code: AlStatusCode,
    /// Configured station address 0x0010.
    pub station_address: u16,
    /// CiA 402 power state.
    pub power_state: PowerState,
    /// Feedback in drive units.
    pub feedback: DriveFeedback,
    /// Link-1 angle of the plant, rad.
    pub theta1_rad: f64,
    /// Link-1 velocity of the plant, rad/s.
    pub theta1d_rad_s: f64,
    /// Link torque applied in the last step, N·m.
    pub tau_link_nm: f64,
    /// Counters.
    pub stats: Stats,
}

/// Everything behind the ESC (the "PDI side").
struct App {
    eeprom: Vec<u8>,
    od: Od,
    coe: coe::CoeServer,
    drive: Drive,
    layout: SmLayout,
    read8: bool,
    clock: PlantClock,
    al: AlState,
    outbox: VecDeque<Vec<u8>>,
    last_reply: Option<Vec<u8>>,
    rx_map: Vec<(Option<usize>, usize)>,
    tx_map: Vec<(Option<usize>, usize)>,
    rx_bytes: usize,
    tx_bytes: usize,
    last_output_ns: u64,
    last_step_ns: Option<u64>,
    now_ns: u64,
    stats: Stats,
    /// Devices after this one on the cable.
    downstream: usize,
}

/// The virtual servo drive: ESC + application + drive + plant.
pub struct VirtualDrive {
    esc: Esc,
    app: App,
    drop_frames: u32,
    drop_replies: u32,
    corrupt_wkc: u32,
    link_down: bool,
    /// [`DriveConfig::clock_drift_ppm`] × 1e-6.
    clock_drift: f64,
}

impl fmt::Debug for VirtualDrive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VirtualDrive")
            .field("al", &self.app.al)
            .field("power_state", &self.app.drive.state)
            .field("stats", &self.app.stats)
            .finish()
    }
}

impl VirtualDrive {
    /// Powers on a drive with `plant` behind it.
    ///
    /// # Errors
    /// [`SlaveError::InvalidConfig`] for an out-of-range setting.
    pub fn new(config: DriveConfig, plant: Box<dyn PlantModel>) -> Result<Self, SlaveError> {
        config.validate()?;
        let ratio = plant.transmission_ratio();
        if !(ratio.is_finite() && ratio > 0.0) {
            return Err(SlaveError::InvalidConfig {
                field: "plant.transmission_ratio",
                value: ratio,
            });
        }
        let layout = SmLayout::new(config.mailbox_bytes);
        let eeprom = sii::build_image(
            &config.identity,
            &layout,
            config.station_alias,
            &config.name,
        );
        let mut esc = Esc::new(config.distributed_clocks);
        esc.set_u16(reg::STATION_ALIAS, config.station_alias);
        if !config.sii_read_8_bytes {
            esc.set_u16(reg::SII_CONTROL, 0);
        }
        let gear = if (ratio - ratio.round()).abs() < 1e-9 {
            (ratio.round() as u32, 1)
        } else {
            ((ratio * 1000.0).round() as u32, 1000)
        };
        let mut od = Od::new(&OdInit {
            identity: config.identity,
            name: &config.name,
            rated_current_ma: config.rated_current_ma,
            rated_torque_mnm: config.rated_torque_mnm,
            max_torque_per_mille: config.max_torque_per_mille,
            counts_per_motor_turn: config.counts_per_motor_turn,
            gear,
        });
        let drive = Drive::new(
            plant,
            DriveParams {
                counts_per_motor_turn: f64::from(config.counts_per_motor_turn),
                zero_offset_counts: i64::from(config.zero_offset_counts),
                torque_basis: config.torque_basis,
            },
        );
        drive.publish_initial(&mut od);
        let mut vd = Self {
            esc,
            app: App {
                eeprom,
                od,
                coe: coe::CoeServer::new(),
                drive,
                layout,
                read8: config.sii_read_8_bytes,
                clock: config.clock,
                al: AlState::Init,
                outbox: VecDeque::new(),
                last_reply: None,
                rx_map: Vec::new(),
                tx_map: Vec::new(),
                rx_bytes: 0,
                tx_bytes: 0,
                last_output_ns: 0,
                last_step_ns: None,
                now_ns: 0,
                stats: Stats::default(),
                downstream: 0,
            },
            drop_frames: 0,
            drop_replies: 0,
            corrupt_wkc: 0,
            link_down: false,
            clock_drift: config.clock_drift_ppm * 1e-6,
        };
        vd.app.enter_init(&mut vd.esc);
        Ok(vd)
    }

    /// The ESC's own clock at host time `now_ns` (DC local time: drifts by
    /// [`DriveConfig::clock_drift_ppm`]).
    fn local_time_ns(&self, now_ns: u64) -> u64 {
        if self.clock_drift == 0.0 {
            return now_ns;
        }
        (now_ns as f64 * (1.0 + self.clock_drift)) as u64
    }

    /// Processes one Ethernet frame in place at local time `now_ns` (monotonic ns, any
    /// origin). On [`FrameOutcome::Reply`] the buffer holds the reply to send back.
    pub fn process_frame(&mut self, frame: &mut [u8], now_ns: u64) -> FrameOutcome {
        if frame.len() < 16 || frame[12] != 0x88 || frame[13] != 0xA4 {
            return FrameOutcome::Ignored;
        }
        if self.link_down {
            self.app.stats.dropped += 1;
            self.tick(now_ns);
            return FrameOutcome::Dropped;
        }
        if self.drop_frames > 0 {
            self.drop_frames -= 1;
            self.app.stats.dropped += 1;
            self.tick(now_ns);
            return FrameOutcome::Dropped;
        }
        self.esc.local_time_ns = self.local_time_ns(now_ns);
        self.app.now_ns = now_ns;
        let original = if self.corrupt_wkc > 0 {
            Some(frame.to_vec())
        } else {
            None
        };
        let app = &mut self.app;
        let Some(n) =
            esc::process_datagrams(&mut self.esc, &mut frame[14..], |esc| app.service(esc))
        else {
            return FrameOutcome::Ignored;
        };
        self.app.stats.frames += 1;
        self.app.stats.datagrams += n as u64;
        self.app.background(&mut self.esc);
        if let Some(orig) = original {
            self.corrupt_wkc -= 1;
            restore_wkc(&orig[14..], &mut frame[14..]);
        }
        // A real ESC sets the locally administered bit of the source MAC on the way back.
        frame[6] |= 0x02;
        if self.drop_replies > 0 {
            self.drop_replies -= 1;
            self.app.stats.dropped += 1;
            return FrameOutcome::Dropped;
        }
        FrameOutcome::Reply
    }

    /// Lets time pass without a frame: the SM watchdog and a real-time plant advance.
    pub fn tick(&mut self, now_ns: u64) {
        self.esc.local_time_ns = self.local_time_ns(now_ns);
        self.app.now_ns = now_ns;
        self.app.background(&mut self.esc);
    }

    /// Injects a fault.
    pub fn inject(&mut self, fault: Fault) {
        match fault {
            Fault::Drive { error_code } => self.app.drive.inject_fault(error_code),
            Fault::DropFrames { frames } => self.drop_frames = frames,
            Fault::DropReplies { frames } => self.drop_replies = frames,
            Fault::CorruptWorkingCounter { frames } => self.corrupt_wkc = frames,
            Fault::LinkDown => self.link_down = true,
            Fault::LinkUp => self.link_down = false,
        }
    }

    /// A snapshot of the drive.
    pub fn status(&self) -> DriveStatus {
        let al_raw = self.esc.mem[usize::from(reg::AL_STATUS)];
        let torque = self.app.od.get_i16(od::idx::TORQUE_ACTUAL);
        DriveStatus {
            al_state: AlState::from_raw(al_raw),
            al_error: al_raw & 0x10 != 0,
            al_status_code: AlStatusCode(self.esc.u16_at(reg::AL_STATUS_CODE)),
            station_address: self.esc.station_address(),
            power_state: self.app.drive.state,
            feedback: self.app.drive.feedback(torque, &self.app.od),
            theta1_rad: self.app.drive.plant.theta1_rad(),
            theta1d_rad_s: self.app.drive.plant.theta1d_rad_s(),
            tau_link_nm: self.app.drive.tau_link_nm,
            stats: self.app.stats,
        }
    }

    /// Reads an object as the drive's own firmware would (no mailbox), for tests.
    ///
    /// # Errors
    /// The SDO abort code a master would get.
    pub fn read_object(&self, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
        self.app.od.read(index, sub)
    }

    /// The SII EEPROM image (2 KiB).
    pub fn eeprom(&self) -> &[u8] {
        &self.app.eeprom
    }

    /// Tells the drive how many devices follow it on the cable (0 = last). A device with
    /// devices behind it reports a link and communication on port 1 in DL status 0x0110,
    /// which masters use to work out the topology, and latches a DC receive time on port 1
    /// that is 1 µs per following device later than on port 0 (the frame's way there and
    /// back). The transports call this from the order of the drives they are given.
    pub fn set_downstream_devices(&mut self, devices: usize) {
        self.app.downstream = devices;
        let mut dl = esc::DL_STATUS_LAST;
        if devices > 0 {
            // Port 1: link (bit 5), loop open (bit 10 clear), communication (bit 11).
            dl = (dl | 0x0020 | 0x0800) & !0x0400;
        }
        self.esc.set_u16(reg::DL_STATUS, dl);
    }
}

/// Puts the incoming working counters back, removing this drive's contribution.
fn restore_wkc(orig: &[u8], frame: &mut [u8]) {
    let mut pos = 2;
    let end = 2 + usize::from(u16::from_le_bytes([orig[0], orig[1]]) & 0x07FF);
    while pos + 12 <= end {
        let len_field = u16::from_le_bytes([orig[pos + 6], orig[pos + 7]]);
        let wkc_pos = pos + 10 + usize::from(len_field & 0x07FF);
        if wkc_pos + 2 > end {
            break;
        }
        frame[wkc_pos..wkc_pos + 2].copy_from_slice(&orig[wkc_pos..wkc_pos + 2]);
        pos = wkc_pos + 2;
        if len_field & 0x8000 == 0 {
            break;
        }
    }
}

impl App {
    /// Reacts to what the last datagram did, as the PDI side of an ESC does.
    fn service(&mut self, esc: &mut Esc) {
        let ev = core::mem::take(&mut esc.events);
        if ev.sii_control {
            sii::handle_control(esc, &mut self.eeprom, self.read8);
        }
        if ev.sm_config != 0 {
            self.sm_config_changed(esc, ev.sm_config);
        }
        if ev.al_control {
            self.al_request(esc);
        }
        if ev.dc_latch {
            let t = esc.local_time_ns;
            // Port 0 receives; port 1 sees the frame come back from the devices behind.
            let back = t.wrapping_add(1000 * self.downstream as u64);
            esc.set_u32(reg::DC_RECV_TIME_P0, t as u32);
            esc.set_u32(reg::DC_RECV_TIME_P0 + 4, back as u32);
            esc.set_u32(reg::DC_RECV_TIME_P0 + 8, 0);
            esc.set_u32(reg::DC_RECV_TIME_P0 + 12, 0);
            esc.set_u64(reg::DC_RECV_TIME_ECAT, t);
        }
        if let Some(written) = ev.dc_system_time_write {
            // Reference clock: no correction, but report the difference like an ESC does.
            let own = esc
                .local_time_ns
                .wrapping_add(esc.u64_at(reg::DC_SYSTEM_OFFSET));
            let diff = written.wrapping_sub(own) as i64;
            let mag = diff.unsigned_abs().min(0x7FFF_FFFF) as u32;
            esc.set_u32(
                reg::DC_SYSTEM_DIFF,
                if diff < 0 { mag | 0x8000_0000 } else { mag },
            );
            esc.set_u64(reg::DC_SYSTEM_TIME, own);
        }
        if ev.mailbox_written & 0x01 != 0 {
            self.mailbox_request(esc);
        }
        if ev.mailbox_read & 0x02 != 0 {
            self.post_mailbox(esc);
        }
        if ev.buffer_written & 0x04 != 0 {
            self.process_data_cycle(esc);
        }
    }

    /// Work that does not need a datagram: watchdog and the real-time plant.
    fn background(&mut self, esc: &mut Esc) {
        self.check_watchdog(esc);
        if let PlantClock::RealTime { max_step_s } = self.clock {
            let now = self.now_ns;
            let last = *self.last_step_ns.get_or_insert(now);
            let mut left = now.saturating_sub(last) as f64 * 1e-9;
            self.last_step_ns = Some(now);
            let valid = self.al == AlState::Op;
            while left > 0.0 {
                let h = left.min(max_step_s);
                self.drive.cycle(&mut self.od, h, valid);
                left -= h;
            }
            self.write_inputs(esc);
        }
    }

    fn set_al(&mut self, esc: &mut Esc, state: AlState, error: Option<AlStatusCode>) {
        self.al = state;
        let mut raw = state.raw();
        match error {
            Some(code) => {
                raw |= 0x10;
                esc.set_u16(reg::AL_STATUS_CODE, code.0);
            }
            None => {
                // Keep a pending error indication until it is acknowledged.
                raw |= esc.mem[usize::from(reg::AL_STATUS)] & 0x10;
            }
        }
        esc.mem[usize::from(reg::AL_STATUS)] = raw;
    }

    fn enter_init(&mut self, esc: &mut Esc) {
        for n in 0..4 {
            esc.set_pdi_deactivated(n, true);
        }
        esc.clear_mailboxes();
        self.coe.reset();
        self.outbox.clear();
        self.last_reply = None;
        self.drive.disable(&mut self.od);
        self.set_al(esc, AlState::Init, None);
    }

    fn leave_safe_op(&mut self, esc: &mut Esc) {
        esc.set_pdi_deactivated(2, true);
        esc.set_pdi_deactivated(3, true);
        self.drive.disable(&mut self.od);
    }

    /// A write to AL control 0x0120 (ETG.1000.6 §6.4.1, Table 99 for the codes).
    fn al_request(&mut self, esc: &mut Esc) {
        let ctl = esc.u16_at(reg::AL_CONTROL);
        let requested = (ctl & 0x0F) as u8;
        let ack = ctl & 0x10 != 0;
        let current = self.al;
        let error = esc.mem[usize::from(reg::AL_STATUS)] & 0x10 != 0;
        if ack {
            esc.mem[usize::from(reg::AL_STATUS)] &= !0x10;
            esc.set_u16(reg::AL_STATUS_CODE, 0);
        }
        let target = AlState::from_raw(requested);
        let rank = |s: AlState| match s {
            AlState::Init => 1,
            AlState::PreOp | AlState::Bootstrap => 2,
            AlState::SafeOp => 3,
            AlState::Op => 4,
            AlState::Unknown(_) => 0,
        };
        if let AlState::Unknown(_) = target {
            return self.set_al(esc, current, Some(AlStatusCode::UNKNOWN_STATE));
        }
        if target == current {
            return;
        }
        let up = rank(target) > rank(current);
        if up && error && !ack {
            // A set error indication blocks upward transitions until it is acknowledged.
            return;
        }
        if target == AlState::Bootstrap {
            return self.set_al(esc, current, Some(AlStatusCode(0x0013)));
        }
        if !up {
            match target {
                AlState::Init => self.enter_init(esc),
                AlState::PreOp => {
                    self.leave_safe_op(esc);
                    self.set_al(esc, AlState::PreOp, None);
                }
                _ => {
                    // OP → SAFE-OP
                    self.drive.disable(&mut self.od);
                    self.set_al(esc, AlState::SafeOp, None);
                }
            }
            return;
        }
        match (current, target) {
            (AlState::Init, AlState::PreOp) => match self.check_mailbox_sms(esc) {
                Ok(()) => {
                    esc.set_pdi_deactivated(0, false);
                    esc.set_pdi_deactivated(1, false);
                    self.set_al(esc, AlState::PreOp, None);
                }
                Err(code) => self.set_al(esc, current, Some(code)),
            },
            (AlState::PreOp, AlState::SafeOp) => match self.check_process_data_sms(esc) {
                Ok(()) => {
                    esc.set_pdi_deactivated(2, false);
                    esc.set_pdi_deactivated(3, false);
                    self.drive.publish_initial(&mut self.od);
                    self.set_al(esc, AlState::SafeOp, None);
                    self.write_inputs(esc);
                }
                Err(code) => self.set_al(esc, current, Some(code)),
            },
            (AlState::SafeOp, AlState::Op) => {
                // The watchdog starts now: the master must send outputs within its time.
                self.last_output_ns = self.now_ns;
                esc.set_u16(reg::WD_STATUS_PD, 1);
                self.set_al(esc, AlState::Op, None);
            }
            _ => self.set_al(esc, current, Some(AlStatusCode::INVALID_STATE_CHANGE)),
        }
    }

    /// INIT → PRE-OP needs SM0/SM1 as the SII describes them.
    fn check_mailbox_sms(&self, esc: &Esc) -> Result<(), AlStatusCode> {
        let out = esc.sm(0);
        let inp = esc.sm(1);
        let l = &self.layout;
        let ok_out = out.start == l.mbx_out
            && (32..=l.mbx_len).contains(&out.len)
            && out.control & 0x0F == 0x06
            && out.activate & 0x01 != 0;
        let ok_in = inp.start == l.mbx_in
            && (32..=l.mbx_len).contains(&inp.len)
            && inp.control & 0x0F == 0x02
            && inp.activate & 0x01 != 0;
        if ok_out && ok_in {
            Ok(())
        } else {
            Err(AlStatusCode::INVALID_MAILBOX_CONFIG)
        }
    }

    /// PRE-OP → SAFE-OP needs SM2/SM3 sized for the assigned PDOs (0x1C12/0x1C13).
    fn check_process_data_sms(&mut self, esc: &Esc) -> Result<(), AlStatusCode> {
        self.rx_map = self.od.layout(0x1C12);
        self.tx_map = self.od.layout(0x1C13);
        self.rx_bytes = self.rx_map.iter().map(|(_, n)| n).sum();
        self.tx_bytes = self.tx_map.iter().map(|(_, n)| n).sum();
        let check = |sm: esc::SmConfig, start: u16, bytes: usize, control: u8| {
            if bytes == 0 {
                sm.activate & 0x01 == 0 || sm.len == 0
            } else {
                sm.start == start
                    && usize::from(sm.len) == bytes
                    && sm.control & 0x0F == control
                    && sm.activate & 0x01 != 0
            }
        };
        if !check(esc.sm(2), self.layout.outputs, self.rx_bytes, 0x04) {
            return Err(AlStatusCode::INVALID_OUTPUT_CONFIG);
        }
        if !check(esc.sm(3), self.layout.inputs, self.tx_bytes, 0x00) {
            return Err(AlStatusCode::INVALID_INPUT_CONFIG);
        }
        // DC SYNC0 (0x0981 bits 0 and 1) needs a cycle time the drive can follow.
        if esc.dc && esc.mem[0x0981] & 0x03 == 0x03 {
            let cycle = esc.u32_at(0x09A0);
            if cycle == 0 {
                return Err(AlStatusCode::INVALID_DC_SYNC_CONFIG);
            }
            if cycle < od::MIN_CYCLE_NS {
                return Err(AlStatusCode(0x0036)); // DC SYNC0 cycle time
            }
        }
        Ok(())
    }

    fn sm_config_changed(&mut self, esc: &mut Esc, changed: u8) {
        for n in 0..2 {
            if changed & (1 << n) == 0 {
                continue;
            }
            let sm = esc.sm(n);
            if sm.activate & 0x01 == 0 {
                esc.set_mailbox_full(n, false);
                if n == 1 {
                    self.outbox.clear();
                }
            }
            // Mailbox repeat (ETG.1000.4 §6.7.2): the master lost a reply; post it again.
            // A disabled channel only acknowledges the toggle (nothing to post it into).
            if n == 1 && sm.activate & 0x01 == 0 {
                esc.ack_repeat(1);
            } else if n == 1 && (sm.activate ^ sm.pdi_control) & 0x02 != 0 {
                if let Some(last) = self.last_reply.clone() {
                    self.write_mailbox(esc, &last);
                }
                esc.ack_repeat(1);
            }
        }
    }

    fn mailbox_request(&mut self, esc: &mut Esc) {
        let sm0 = esc.sm(0);
        let mut req = vec![0u8; usize::from(sm0.len)];
        esc.pdi_read(sm0.start, &mut req);
        esc.set_mailbox_full(0, false); // the PDI has read the buffer
        self.stats.mailbox_requests += 1;
        let mbx_len = usize::from(esc.sm(1).len);
        let pre_op = self.al == AlState::PreOp;
        let replies = self.coe.handle(&mut self.od, &req, mbx_len, pre_op);
        self.outbox.extend(replies);
        self.post_mailbox(esc);
    }

    fn post_mailbox(&mut self, esc: &mut Esc) {
        if esc.mailbox_full(1) {
            return;
        }
        if let Some(msg) = self.outbox.pop_front() {
            self.write_mailbox(esc, &msg);
            self.last_reply = Some(msg);
        }
    }

    fn write_mailbox(&mut self, esc: &mut Esc, msg: &[u8]) {
        let sm1 = esc.sm(1);
        let mut buf = vec![0u8; usize::from(sm1.len)];
        let n = msg.len().min(buf.len());
        buf[..n].copy_from_slice(&msg[..n]);
        esc.set_bytes(sm1.start, &buf);
        esc.set_mailbox_full(1, true);
    }

    /// A complete SM2 write: take the outputs, run a lock-step drive cycle, refresh inputs.
    fn process_data_cycle(&mut self, esc: &mut Esc) {
        self.stats.cycles += 1;
        self.last_output_ns = self.now_ns;
        esc.set_u16(reg::WD_STATUS_PD, 1);
        // The PDI reads the buffer: clear the write event.
        let status = usize::from(reg::SM0) + 2 * 8 + 5;
        esc.mem[status] &= !0x01;
        let valid = self.al == AlState::Op;
        if valid {
            let mut addr = self.layout.outputs;
            let mut buf = [0u8; 8];
            for &(slot, n) in &self.rx_map {
                if let Some(slot) = slot {
                    esc.pdi_read(addr, &mut buf[..n.min(8)]);
                    self.od.set_slot(slot, &buf[..n.min(8)]);
                }
                addr = addr.wrapping_add(n as u16);
            }
        }
        if let PlantClock::Lockstep { dt_s } = self.clock {
            if matches!(self.al, AlState::SafeOp | AlState::Op) {
                self.drive.cycle(&mut self.od, dt_s, valid);
            }
            self.write_inputs(esc);
        }
    }

    fn write_inputs(&mut self, esc: &mut Esc) {
        if !matches!(self.al, AlState::SafeOp | AlState::Op) {
            return;
        }
        let mut addr = self.layout.inputs;
        for &(slot, n) in &self.tx_map {
            match slot {
                Some(slot) => {
                    let v = self.od.slot_value(slot);
                    let k = n.min(v.len());
                    let mut tmp = [0u8; 8];
                    tmp[..k].copy_from_slice(&v[..k]);
                    esc.set_bytes(addr, &tmp[..n.min(8)]);
                }
                None => esc.set_bytes(addr, &[0u8; 8][..n.min(8)]),
            }
            addr = addr.wrapping_add(n as u16);
        }
    }

    /// SM watchdog (ETG.1000.4 §6.3): no complete SM2 write within the watchdog time in OP
    /// → SAFE-OP with error 0x001B, power stage off.
    fn check_watchdog(&mut self, esc: &mut Esc) {
        if self.al != AlState::Op || self.rx_bytes == 0 || !esc.sm(2).watchdog() {
            return;
        }
        let divider = u64::from(esc.u16_at(reg::WD_DIVIDER));
        let ticks = u64::from(esc.u16_at(reg::WD_TIME_PD));
        if ticks == 0 {
            return; // watchdog disabled
        }
        let timeout_ns = ticks * (divider + 2) * 40;
        if self.now_ns.saturating_sub(self.last_output_ns) <= timeout_ns {
            return;
        }
        self.stats.watchdog_trips += 1;
        esc.set_u16(reg::WD_STATUS_PD, 0);
        let c = usize::from(reg::WD_COUNTER_PD);
        esc.mem[c] = esc.mem[c].saturating_add(1);
        if self.drive.state.torque_possible() {
            self.drive.fault_now(&mut self.od, ERROR_CODE_COMMUNICATION);
        } else {
            self.drive.disable(&mut self.od);
        }
        self.set_al(esc, AlState::SafeOp, Some(AlStatusCode::SM_WATCHDOG));
        self.write_inputs(esc);
    }
}

struct Shared {
    drive: Mutex<VirtualDrive>,
    stop: AtomicBool,
    origin: Instant,
}

/// A virtual drive shared between a transport thread and the test or application that
/// watches it and injects faults. Cloning gives another handle to the same drive. Time is
/// the monotonic clock since the handle was made.
#[derive(Clone)]
pub struct DriveHandle {
    shared: Arc<Shared>,
}

impl fmt::Debug for DriveHandle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DriveHandle")
            .field("stop", &self.stop_requested())
            .finish_non_exhaustive()
    }
}

impl DriveHandle {
    /// Wraps a drive.
    pub fn new(drive: VirtualDrive) -> Self {
        Self {
            shared: Arc::new(Shared {
                drive: Mutex::new(drive),
                stop: AtomicBool::new(false),
                origin: Instant::now(),
            }),
        }
    }

    /// Nanoseconds since the handle was made.
    pub fn now_ns(&self) -> u64 {
        u64::try_from(self.shared.origin.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    /// Runs `f` with the drive locked.
    ///
    /// # Errors
    /// [`SlaveError::Poisoned`] if another holder panicked.
    pub fn with<R>(&self, f: impl FnOnce(&mut VirtualDrive) -> R) -> Result<R, SlaveError> {
        let mut guard = self.shared.drive.lock().map_err(|_| SlaveError::Poisoned)?;
        Ok(f(&mut guard))
    }

    /// Processes a frame at the current time.
    ///
    /// # Errors
    /// [`SlaveError::Poisoned`].
    pub fn process_frame(&self, frame: &mut [u8]) -> Result<FrameOutcome, SlaveError> {
        let now = self.now_ns();
        self.with(|d| d.process_frame(frame, now))
    }

    /// Lets the drive see the current time without a frame.
    ///
    /// # Errors
    /// [`SlaveError::Poisoned`].
    pub fn tick(&self) -> Result<(), SlaveError> {
        let now = self.now_ns();
        self.with(|d| d.tick(now))
    }

    /// Injects a fault.
    ///
    /// # Errors
    /// [`SlaveError::Poisoned`].
    pub fn inject(&self, fault: Fault) -> Result<(), SlaveError> {
        self.with(|d| d.inject(fault))
    }

    /// A snapshot of the drive.
    ///
    /// # Errors
    /// [`SlaveError::Poisoned`].
    pub fn status(&self) -> Result<DriveStatus, SlaveError> {
        self.with(|d| d.status())
    }

    /// Asks the transport loops serving this drive to return.
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::Release);
    }

    /// Whether [`DriveHandle::stop`] was called.
    pub fn stop_requested(&self) -> bool {
        self.shared.stop.load(Ordering::Acquire)
    }
}

/// Runs `drive` on the network interface `iface` until its handle is stopped: what
/// `fourbar virtual-drive --iface IF` does. The socket is opened first, so a missing
/// privilege is reported before anything else; `on_start` receives the handle (to install a
/// Ctrl-C handler that calls [`DriveHandle::stop`], or to watch the drive). Returns the
/// drive's final status.
///
/// # Errors
/// [`SlaveError::NotPermitted`] without CAP_NET_RAW, [`SlaveError::NoSuchInterface`], other
/// socket errors.
pub fn run_virtual_drive(
    iface: &str,
    drive: VirtualDrive,
    on_start: impl FnOnce(&DriveHandle),
) -> Result<DriveStatus, SlaveError> {
    let socket = raw::RawSocket::open(iface)?;
    let handle = DriveHandle::new(drive);
    on_start(&handle);
    raw::serve_socket(&socket, std::slice::from_ref(&handle))?;
    handle.status()
}

/// The four-bar of `params` as the drive's plant, at rest at `theta1_rad`, integrated with
/// `integrator` (the same plant the offline simulation uses).
///
/// # Errors
/// [`SlaveError::Params`] when the parameters do not describe a valid four-bar.
pub fn four_bar_plant(
    params: fourbar_core::RobotParams,
    theta1_rad: f64,
    integrator: fourbar_core::Integrator,
) -> Result<Box<dyn PlantModel>, SlaveError> {
    let model = fourbar_core::FourBarModel::new(params).map_err(SlaveError::Params)?;
    Ok(Box::new(fourbar_core::Plant::new(
        model, theta1_rad, integrator,
    )))
}
