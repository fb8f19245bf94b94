//! The EtherCAT master for one CiA 402 servo drive in cyclic synchronous torque, on `ethercrab`.
//!
//! [`Master::start`] brings the bus up and the drive to "operation enabled":
//!
//! 1. INIT → PRE-OP (ethercrab: addresses, SII, mailboxes), exactly one device expected;
//! 2. in PRE-OP, by SDO, subindex by subindex (Elmo drives do not support complete access):
//!    optionally the mapping objects 0x1602/0x160B/0x1A02/0x1A11, then the assignments
//!    0x1C12 = {0x1602, 0x160B} and 0x1C13 = {0x1A02, 0x1A11} (sub 0 = 0, entries, sub 0 = n);
//!    modes of operation 0x6060 = 10 (CST); rated torque 0x6076 read into the torque scale;
//!    optionally max torque 0x6072 = the master's limit;
//! 3. optional distributed clocks (SYNC0 at the cycle period), PRE-OP → SAFE-OP, then OP while
//!    already exchanging process data (so the drive's SM watchdog never sees a gap);
//! 4. CiA 402: shutdown → switch on → enable operation (fault reset first if needed), until the
//!    statusword says "operation enabled" and 0x6061 displays CST.
//!
//! [`Master::cycle`] then exchanges one frame per period: it converts and clips the link torque,
//! checks the AL state, the working counter and the statusword, and applies the
//! [`FaultPolicy`]. With distributed clocks every frame also reads the drive's DC system time
//! (ethercrab's `tx_rx_dc`), and [`Feedback::dc`] says where the frame fell in the SYNC0 period
//! and when the next cycle should start to stay there: a caller that schedules its cycles by it
//! runs on the drive's clock (the real-time loop does). [`Master::stop`] is the orderly stop
//! used on every exit path (end of run, Ctrl-C, fault): quick stop with zero torque, disable
//! voltage (fault reset first if the drive is faulted), OP → SAFE-OP → PRE-OP → INIT, release
//! of the PDU loop.
//!
//! The async ethercrab API is driven with `futures_lite::future::block_on` from the calling
//! thread; frames are sent by a [`Transport`] thread.

mod policy;
mod transport;

pub use policy::{BadCycle, BadCycleKind, Counters, FaultPolicy};
pub use transport::{Transport, TxRxFn};

use crate::cia402::{
    Cia402Master, Controlword, ErrorCode, ModeOfOperation, PowerState, Target, object,
};
use crate::error::{AlState, AlStatusCode, Error};
use crate::pdo::{
    CST_RX_ASSIGN, CST_TX_ASSIGN, CstInputs, CstOutputs, Pdo, SM2_ASSIGN_INDEX, SM3_ASSIGN_INDEX,
};
use crate::units::{DriveUnits, TorqueCommand};
use ethercrab::subdevice_group::{DcConfiguration, HasDc, NoDc, Op, PreOpPdi};
use ethercrab::{
    DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, SubDeviceGroup,
    SubDeviceRef, SubDeviceState, Timeouts,
};
use futures_lite::future::block_on;
use std::time::{Duration, Instant};
use transport::TxRxThread;

/// Devices a group can hold (one drive; ethercrab wants room for more than one).
const MAX_SUBDEVICES: usize = 2;
/// Process image bytes: 6 out + 14 in, with room to spare.
const MAX_PDI: usize = 64;
/// Frames in flight.
const MAX_FRAMES: usize = 16;
/// Payload bytes per frame.
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

type Storage = PduStorage<MAX_FRAMES, MAX_PDU_DATA>;
type Group<S, DC> = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, DefaultLock, S, DC>;

/// Master settings. Every field has a default suited to the thesis robot at 1 kHz.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct MasterConfig {
    /// Process-data cycle period, s (1 ms default; 0.25 ms for 4 kHz).
    pub cycle_period_s: f64,
    /// Unit conversions between the controller and the drive.
    pub units: DriveUnits,
    /// Read the motor rated torque 0x6076 and use it as the torque scale (`units.torque_basis_mnm`).
    pub read_rated_torque: bool,
    /// Master-side torque limit, per mille of the torque basis: every command is clipped to it.
    pub torque_limit_per_mille: u16,
    /// Also write the limit to the drive's max torque 0x6072.
    pub write_max_torque: bool,
    /// Write the contents of the mapping objects, not only their assignment (for drives whose
    /// 0x1602/0x160B/0x1A02/0x1A11 are configurable rather than fixed).
    pub write_pdo_mapping: bool,
    /// Bad cycles (lost frame, wrong working counter) tolerated in a row; one more stops.
    pub max_consecutive_bad_cycles: u32,
    /// Configure distributed clocks: SYNC0 at the cycle period.
    pub distributed_clocks: bool,
    /// SYNC0 shift relative to the cycle start, s.
    pub sync0_shift_s: f64,
    /// How long a frame of the bring-up and stop sequences (SII, mailbox, AL) may take to
    /// come back, s: generous, for a loaded machine.
    pub pdu_timeout_s: f64,
    /// Deadline of a process-data frame in the cyclic exchange, s: a frame not back by then
    /// is a lost frame (a bad cycle) and is given up, so one loss delays a cycle by at most
    /// this much.
    pub cycle_timeout_s: f64,
    /// AL state transition timeout, s.
    pub state_timeout_s: f64,
    /// Mailbox (SDO) response timeout, s.
    pub mailbox_timeout_s: f64,
    /// Time allowed for the CiA 402 enable sequence, s.
    pub enable_timeout_s: f64,
    /// Time allowed for the quick stop + disable sequence, s.
    pub stop_timeout_s: f64,
    /// Expected vendor id (SII/0x1018:01), if it must be checked.
    pub expected_vendor_id: Option<u32>,
    /// Expected product code (SII/0x1018:02), if it must be checked.
    pub expected_product_code: Option<u32>,
}

impl Default for MasterConfig {
    fn default() -> Self {
        Self {
            cycle_period_s: 0.001,
            units: DriveUnits::default(),
            read_rated_torque: true,
            torque_limit_per_mille: 1000,
            write_max_torque: true,
            write_pdo_mapping: false,
            max_consecutive_bad_cycles: 5,
            distributed_clocks: false,
            sync0_shift_s: 0.0,
            pdu_timeout_s: 0.1,
            cycle_timeout_s: 0.005,
            state_timeout_s: 5.0,
            mailbox_timeout_s: 1.0,
            enable_timeout_s: 2.0,
            stop_timeout_s: 1.0,
            expected_vendor_id: None,
            expected_product_code: None,
        }
    }
}

impl MasterConfig {
    /// Checks ranges: period 50 µs … 100 ms, positive timeouts, valid units.
    pub fn validate(&self) -> Result<(), Error> {
        self.units.validate()?;
        let p = self.cycle_period_s;
        if !(p.is_finite() && (50e-6..=0.1).contains(&p)) {
            return Err(Error::InvalidConfig {
                field: "cycle_period_s",
                value: p,
            });
        }
        for (field, value) in [
            ("pdu_timeout_s", self.pdu_timeout_s),
            ("cycle_timeout_s", self.cycle_timeout_s),
            ("state_timeout_s", self.state_timeout_s),
            ("mailbox_timeout_s", self.mailbox_timeout_s),
            ("enable_timeout_s", self.enable_timeout_s),
            ("stop_timeout_s", self.stop_timeout_s),
        ] {
            if !(value.is_finite() && value > 0.0 && value < 3600.0) {
                return Err(Error::InvalidConfig { field, value });
            }
        }
        if !(self.sync0_shift_s.is_finite() && self.sync0_shift_s.abs() < p) {
            return Err(Error::InvalidConfig {
                field: "sync0_shift_s",
                value: self.sync0_shift_s,
            });
        }
        if self.torque_limit_per_mille == 0 || self.torque_limit_per_mille > i16::MAX as u16 {
            return Err(Error::InvalidConfig {
                field: "torque_limit_per_mille",
                value: f64::from(self.torque_limit_per_mille),
            });
        }
        Ok(())
    }

    fn period(&self) -> Duration {
        Duration::from_secs_f64(self.cycle_period_s)
    }
}

/// What the drive told about itself during bring-up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DriveInfo {
    /// Device name from the SII.
    pub name: String,
    /// Vendor id.
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
    /// Revision.
    pub revision: u32,
    /// Serial number.
    pub serial: u32,
    /// Motor rated torque 0x6076, mN·m, when read.
    pub rated_torque_mnm: Option<u32>,
    /// Motor rated current 0x6075, mA, when readable.
    pub rated_current_ma: Option<u32>,
    /// Whether distributed clocks are active.
    pub distributed_clocks: bool,
}

/// Where one cycle's frame fell on the distributed clock (DC mode only), from the DC system
/// time the frame read on its way through the reference clock (the drive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DcCycle {
    /// DC system time when the frame passed the reference clock, ns.
    pub system_time_ns: u64,
    /// How long after the last SYNC0 pulse that was, ns (0 … cycle period).
    pub sync0_offset_ns: u64,
    /// How long from then until the next cycle should start to keep the frames at the same
    /// place in the SYNC0 period (the next pulse plus [`MasterConfig::sync0_shift_s`]), ns.
    pub next_cycle_in_ns: u64,
}

/// One cycle's feedback, converted to link-side SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedback {
    /// Link angle, rad.
    pub theta_rad: f64,
    /// Link angular velocity, rad/s.
    pub theta_rad_s: f64,
    /// Torque actual 0x6077 at the link, N·m.
    pub torque_actual_link_nm: f64,
    /// The raw inputs.
    pub inputs: CstInputs,
    /// Power state from the statusword.
    pub state: PowerState,
    /// False when this cycle's frame was lost and the values are the last good ones.
    pub fresh: bool,
    /// The torque command sent this cycle, after clipping.
    pub command: TorqueCommand,
    /// This cycle's place on the distributed clock (DC mode, frame answered), else `None`.
    pub dc: Option<DcCycle>,
}

/// Why the master stopped, and in what state it left the drive.
#[derive(Debug, Clone, PartialEq)]
pub struct StopReport {
    /// The error that caused the stop (`None`: stop requested — end of run or Ctrl-C).
    pub reason: Option<Error>,
    /// Whether the quick stop was acknowledged (or the drive was already not enabled).
    pub quick_stopped: bool,
    /// Whether the drive reached "switch on disabled" (power stage off).
    pub disabled: bool,
    /// Last CiA 402 state seen.
    pub final_power_state: PowerState,
    /// AL state reached at the end (`None` when the bus did not answer).
    pub final_al_state: Option<AlState>,
    /// Counters of the whole run, including the stop sequence.
    pub counters: Counters,
    /// Errors met during the stop sequence itself (a dead link makes every step fail).
    pub stop_errors: Vec<Error>,
    /// Whether the TX/RX thread ended.
    pub transport_ended: bool,
    /// The TX/RX thread's own message, if it failed.
    pub transport_message: Option<String>,
}

impl StopReport {
    /// The drive is in a safe state: power stage off or at least quick-stopped.
    pub fn safe(&self) -> bool {
        // Below OP a drive keeps its outputs in the safe state (ETG.1000.6 §6.4.1): no torque
        // whatever the CiA 402 state.
        let below_op = matches!(
            self.final_al_state,
            Some(AlState::Init | AlState::PreOp | AlState::SafeOp)
        );
        self.disabled || below_op || !self.final_power_state.torque_possible()
    }
}

impl core::fmt::Display for StopReport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match &self.reason {
            None => writeln!(f, "stopped on request")?,
            Some(e) => writeln!(f, "stopped because: {e}")?,
        }
        writeln!(
            f,
            "  quick stop: {}, power stage disabled: {}, last CiA 402 state: {}, AL state: {}",
            if self.quick_stopped {
                "done"
            } else {
                "not confirmed"
            },
            if self.disabled {
                "yes"
            } else {
                "not confirmed"
            },
            self.final_power_state,
            self.final_al_state
                .map_or_else(|| "no answer".to_owned(), |s| s.to_string())
        )?;
        let c = &self.counters;
        write!(
            f,
            "  cycles: {}, lost frames: {}, wrong working counter: {}, longest bad run: {}, torque clipped: {}",
            c.cycles, c.lost_frames, c.wkc_errors, c.max_consecutive_bad, c.torque_limited
        )?;
        for e in &self.stop_errors {
            write!(f, "\n  during stop: {e}")?;
        }
        if let Some(m) = &self.transport_message {
            write!(f, "\n  transport: {m}")?;
        }
        Ok(())
    }
}

/// What one frame brought back ([`Master::exchange`]).
struct Exchanged {
    al: AlState,
    inputs: Result<CstInputs, BadCycle>,
    dc: Option<DcCycle>,
}

impl Exchanged {
    /// A frame that did not come back (or not in time).
    fn no_answer(e: Error) -> Self {
        Self {
            al: AlState::Unknown(0),
            inputs: Err(BadCycle::NoAnswer(e)),
            dc: None,
        }
    }
}

/// `fut`'s output, or `None` once `deadline` has passed: the future is then dropped, which
/// releases ethercrab's frame slot, and a late reply is discarded like a lost one.
fn within<T>(deadline: Duration, fut: impl core::future::Future<Output = T>) -> Option<T> {
    block_on(futures_lite::future::or(async { Some(fut.await) }, async {
        async_io::Timer::after(deadline).await;
        None
    }))
}

/// ethercrab's account of a DC cycle in this crate's terms.
fn dc_cycle(c: &ethercrab::subdevice_group::CycleInfo) -> DcCycle {
    let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
    DcCycle {
        system_time_ns: c.dc_system_time,
        sync0_offset_ns: ns(c.cycle_start_offset),
        next_cycle_in_ns: ns(c.next_cycle_wait),
    }
}

enum OpGroup {
    Plain(Group<Op, NoDc>),
    Dc(Group<Op, HasDc>),
}

/// Applies `$body` to the group whichever DC variant it is.
macro_rules! with_group {
    ($group:expr, $g:ident => $body:expr) => {
        match $group {
            OpGroup::Plain($g) => $body,
            OpGroup::Dc($g) => $body,
        }
    };
}

/// A running master with one drive in OP and operation enabled.
pub struct Master {
    config: MasterConfig,
    units: DriveUnits,
    info: DriveInfo,
    maindevice: Option<MainDevice<'static>>,
    group: Option<OpGroup>,
    txrx: Option<TxRxThread>,
    cia: Cia402Master,
    policy: FaultPolicy,
    expected_wkc: u16,
    station: u16,
    last: Feedback,
    stopped: bool,
}

impl core::fmt::Debug for Master {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Master")
            .field("info", &self.info)
            .field("counters", &self.policy.counters())
            .finish_non_exhaustive()
    }
}

fn sdo(index: u16, subindex: u8) -> impl FnOnce(ethercrab::error::Error) -> Error {
    move |error| Error::Sdo {
        index,
        subindex,
        error,
    }
}

/// Writes a PDO assignment object subindex by subindex: sub 0 = 0, entries, sub 0 = n.
async fn write_assignment<S>(
    sd: &SubDeviceRef<'_, S>,
    index: u16,
    pdos: &[Pdo],
) -> Result<(), Error>
where
    S: core::ops::Deref<Target = ethercrab::SubDevice>,
{
    sd.sdo_write(index, 0, 0u8).await.map_err(sdo(index, 0))?;
    let mut n = 0u8;
    for pdo in pdos {
        n += 1;
        sd.sdo_write(index, n, pdo.index)
            .await
            .map_err(sdo(index, n))?;
    }
    sd.sdo_write(index, 0, n).await.map_err(sdo(index, 0))
}

/// Writes a PDO mapping object subindex by subindex.
async fn write_mapping<S>(sd: &SubDeviceRef<'_, S>, pdo: &Pdo) -> Result<(), Error>
where
    S: core::ops::Deref<Target = ethercrab::SubDevice>,
{
    sd.sdo_write(pdo.index, 0, 0u8)
        .await
        .map_err(sdo(pdo.index, 0))?;
    let mut n = 0u8;
    for entry in pdo.entries {
        n += 1;
        sd.sdo_write(pdo.index, n, entry.encode())
            .await
            .map_err(sdo(pdo.index, n))?;
    }
    sd.sdo_write(pdo.index, 0, n)
        .await
        .map_err(sdo(pdo.index, 0))
}

/// AL status 0x0130 and AL status code 0x0134 of the device at `station`, read directly
/// (ETG.1000.6 §6.4); `Unknown(0)` / 0 when the bus does not answer.
fn read_al(md: &MainDevice<'_>, station: u16) -> (AlState, AlStatusCode) {
    let state = block_on(ethercrab::Command::fprd(station, 0x0130).receive::<u8>(md))
        .map_or(AlState::Unknown(0), AlState::from_raw);
    let code = block_on(ethercrab::Command::fprd(station, 0x0134).receive::<u16>(md))
        .map_or(AlStatusCode(0), AlStatusCode);
    (state, code)
}

fn al_state_of(s: SubDeviceState) -> AlState {
    AlState::from_raw(u8::from(s))
}

impl Master {
    /// Brings the bus up and the drive to operation enabled in CST (see the module docs).
    ///
    /// On failure after the bus came up, the drive is taken back to a safe state before the
    /// error is returned.
    pub fn start(config: MasterConfig, transport: Transport) -> Result<Self, Error> {
        config.validate()?;
        // The PDU storage must outlive the TX/RX thread, which may stay blocked on a frame
        // that never returns (link loss): leaking ~18 KiB per bring-up makes it 'static.
        let storage: &'static Storage = Box::leak(Box::new(Storage::new()));
        let (tx, rx, pdu_loop) = storage
            .try_split()
            .map_err(|()| Error::EtherCat(ethercrab::error::Error::Internal))?;
        let txrx = transport.spawn(tx, rx)?;
        let timeouts = Timeouts {
            state_transition: Duration::from_secs_f64(config.state_timeout_s),
            pdu: Duration::from_secs_f64(config.pdu_timeout_s),
            // ethercrab's 10 ms EEPROM default is too short for a loaded machine.
            eeprom: Duration::from_secs_f64(config.pdu_timeout_s),
            mailbox_response: Duration::from_secs_f64(config.mailbox_timeout_s),
            ..Timeouts::default()
        };
        let md_config = MainDeviceConfig {
            // Static drift compensation only when DC is wanted: it costs thousands of frames.
            dc_static_sync_iterations: if config.distributed_clocks { 1000 } else { 0 },
            // No resends: a resent process-data frame would arrive late; the cyclic exchange
            // counts a lost frame and applies its own policy instead.
            retry_behaviour: RetryBehaviour::None,
        };
        let maindevice = MainDevice::new(pdu_loop, timeouts, md_config);
        let mut master = Self {
            config,
            units: config.units,
            info: DriveInfo {
                name: String::new(),
                vendor_id: 0,
                product_code: 0,
                revision: 0,
                serial: 0,
                rated_torque_mnm: None,
                rated_current_ma: None,
                distributed_clocks: config.distributed_clocks,
            },
            maindevice: Some(maindevice),
            group: None,
            txrx: Some(txrx),
            cia: Cia402Master::new(),
            policy: FaultPolicy::new(config.max_consecutive_bad_cycles),
            expected_wkc: 3,
            station: 0,
            last: Feedback {
                theta_rad: 0.0,
                theta_rad_s: 0.0,
                torque_actual_link_nm: 0.0,
                inputs: CstInputs::default(),
                state: PowerState::NotReadyToSwitchOn,
                fresh: false,
                command: TorqueCommand {
                    per_mille: 0,
                    saturated: false,
                },
                dc: None,
            },
            stopped: false,
        };
        match master.bring_up() {
            Ok(()) => Ok(master),
            Err(e) => {
                let report = master.stop_with(Some(e));
                Err(report.reason.unwrap_or(e))
            }
        }
    }

    fn md(&self) -> Result<&MainDevice<'static>, Error> {
        self.maindevice.as_ref().ok_or(Error::TransportEnded)
    }

    fn bring_up(&mut self) -> Result<(), Error> {
        let cfg = self.config;
        let md = self.md()?;
        let mut group =
            block_on(md.init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercrab::std::ethercat_now))
                .map_err(|e| self.explain_transport(e))?;
        if group.len() != 1 {
            return Err(Error::DeviceCount {
                expected: 1,
                found: group.len(),
            });
        }
        let mut info = self.info.clone();
        let mut units = self.units;
        let station;
        {
            let sd = group.subdevice(md, 0)?;
            station = sd.configured_address();
            let id = sd.identity();
            info.name = sd.name().to_owned();
            info.vendor_id = id.vendor_id;
            info.product_code = id.product_id;
            info.revision = id.revision;
            info.serial = id.serial;
            if let Some(v) = cfg.expected_vendor_id {
                if v != id.vendor_id {
                    return Err(Error::Identity {
                        field: "vendor id",
                        expected: v,
                        found: id.vendor_id,
                    });
                }
            }
            if let Some(p) = cfg.expected_product_code {
                if p != id.product_id {
                    return Err(Error::Identity {
                        field: "product code",
                        expected: p,
                        found: id.product_id,
                    });
                }
            }
            block_on(async {
                if cfg.write_pdo_mapping {
                    for pdo in CST_RX_ASSIGN.iter().chain(CST_TX_ASSIGN.iter()) {
                        write_mapping(&sd, pdo).await?;
                    }
                }
                write_assignment(&sd, SM2_ASSIGN_INDEX, &CST_RX_ASSIGN).await?;
                write_assignment(&sd, SM3_ASSIGN_INDEX, &CST_TX_ASSIGN).await?;
                let mode = ModeOfOperation::CyclicSyncTorque.raw();
                sd.sdo_write(object::MODES_OF_OPERATION, 0, mode)
                    .await
                    .map_err(sdo(object::MODES_OF_OPERATION, 0))?;
                if cfg.read_rated_torque {
                    let rated: u32 = sd
                        .sdo_read(object::MOTOR_RATED_TORQUE, 0)
                        .await
                        .map_err(sdo(object::MOTOR_RATED_TORQUE, 0))?;
                    if rated == 0 {
                        return Err(Error::InvalidUnits {
                            field: "rated torque 0x6076 read from the drive",
                            value: 0.0,
                        });
                    }
                    info.rated_torque_mnm = Some(rated);
                    units.torque_basis_mnm = f64::from(rated);
                }
                // Informative only: not every drive has it.
                info.rated_current_ma = sd
                    .sdo_read::<u32>(object::MOTOR_RATED_CURRENT, 0)
                    .await
                    .ok();
                if cfg.write_max_torque {
                    sd.sdo_write(object::MAX_TORQUE, 0, cfg.torque_limit_per_mille)
                        .await
                        .map_err(sdo(object::MAX_TORQUE, 0))?;
                }
                Ok::<(), Error>(())
            })?;
        }
        let period = cfg.period();
        // A refused transition shows in ethercrab only as a timeout: read why from the drive.
        let refused = |wanted: AlState| {
            move |e: ethercrab::error::Error| match e {
                ethercrab::error::Error::Timeout(_) => {
                    let (actual, code) = read_al(md, station);
                    Error::AlState {
                        expected: wanted,
                        actual,
                        code,
                    }
                }
                other => Error::EtherCat(other),
            }
        };
        let op = if cfg.distributed_clocks {
            for mut sd in group.iter_mut(md) {
                sd.set_dc_sync(DcSync::Sync0);
            }
            // FMMUs first: configure_dc_sync only relabels the group state, it does not map
            // the process data (ethercrab's own DC example does the same order).
            let group = block_on(group.into_pre_op_pdi(md))?;
            let g: Group<PreOpPdi, HasDc> = block_on(group.configure_dc_sync(
                md,
                DcConfiguration {
                    start_delay: Duration::from_millis(100),
                    sync0_period: period,
                    sync0_shift: Duration::from_secs_f64(cfg.sync0_shift_s.max(0.0)),
                },
            ))?;
            let g = block_on(g.into_safe_op(md)).map_err(refused(AlState::SafeOp))?;
            OpGroup::Dc(block_on(g.request_into_op(md)).map_err(refused(AlState::Op))?)
        } else {
            let g = block_on(group.into_pre_op_pdi(md))?;
            let g = block_on(g.into_safe_op(md)).map_err(refused(AlState::SafeOp))?;
            OpGroup::Plain(block_on(g.request_into_op(md)).map_err(refused(AlState::Op))?)
        };
        // Process image must be exactly the CST layout.
        let (inputs, outputs) = with_group!(&op, g => {
            let sd = g.subdevice(md, 0)?;
            let i = sd.inputs_raw().len();
            let o = sd.outputs_raw().len();
            (i, o)
        });
        self.info = info;
        self.units = units;
        self.station = station;
        self.group = Some(op);
        if inputs != CstInputs::LEN || outputs != CstOutputs::LEN {
            return Err(Error::ProcessImageSize { outputs, inputs });
        }
        // LRW: +1 for the read FMMU, +2 for the write FMMU (ETG.1000.4 working counter rules).
        self.expected_wkc = 3;
        self.wait_for_op()?;
        self.enable()
    }

    /// The ethercrab error, or the TX/RX thread's failure when that is what caused it.
    fn explain_transport(&self, e: ethercrab::error::Error) -> Error {
        match self.txrx.as_ref().and_then(TxRxThread::early_error) {
            Some(_) => Error::TransportEnded,
            None => Error::EtherCat(e),
        }
    }

    /// Exchanges one frame. Returns the AL state of the drive, the inputs if the working
    /// counter was right, and in DC mode where the frame fell on the distributed clock.
    fn exchange(&mut self, out: &CstOutputs) -> Result<Exchanged, Error> {
        let md = self.maindevice.as_ref().ok_or(Error::TransportEnded)?;
        let group = self.group.as_ref().ok_or(Error::TransportEnded)?;
        let expected = self.expected_wkc;
        let deadline = Duration::from_secs_f64(self.config.cycle_timeout_s);
        with_group!(group, g => {
            let sd = g.subdevice(md, 0)?;
            out.pack(&mut sd.outputs_raw_mut())?;
        });
        // In DC mode the frame also reads the drive's DC system time (ethercrab's `tx_rx_dc`).
        let resp = match group {
            OpGroup::Plain(g) => within(deadline, g.tx_rx(md))
                .map(|r| r.map(|r| (r.working_counter, r.subdevice_states.first().copied(), None))),
            OpGroup::Dc(g) => within(deadline, g.tx_rx_dc(md)).map(|r| {
                r.map(|r| {
                    let dc = dc_cycle(&r.extra);
                    (
                        r.working_counter,
                        r.subdevice_states.first().copied(),
                        Some(dc),
                    )
                })
            }),
        };
        let (wkc, state, dc) = match resp {
            None => {
                return Ok(Exchanged::no_answer(Error::FrameTimeout {
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    timeout_us: (self.config.cycle_timeout_s * 1e6) as u32,
                }));
            }
            Some(Err(e)) => return Ok(Exchanged::no_answer(Error::EtherCat(e))),
            Some(Ok(r)) => r,
        };
        let al = state.map_or(AlState::Unknown(0), al_state_of);
        let inputs = if wkc == expected {
            with_group!(group, g => {
                let sd = g.subdevice(md, 0)?;
                CstInputs::unpack(&sd.inputs_raw()).map_err(BadCycle::NoAnswer)
            })
        } else {
            Err(BadCycle::WorkingCounter {
                expected,
                received: wkc,
            })
        };
        Ok(Exchanged { al, inputs, dc })
    }

    fn al_status_code(&self) -> AlStatusCode {
        self.maindevice
            .as_ref()
            .map_or(AlStatusCode(0), |md| read_al(md, self.station).1)
    }

    fn read_error_code(&self) -> ErrorCode {
        let (Some(md), Some(group)) = (self.maindevice.as_ref(), self.group.as_ref()) else {
            return ErrorCode(0);
        };
        with_group!(group, g => {
            g.subdevice(md, 0)
                .ok()
                .and_then(|sd| block_on(sd.sdo_read::<u16>(object::ERROR_CODE, 0)).ok())
                .map_or(ErrorCode(0), ErrorCode)
        })
    }

    /// A tolerated bad cycle: the last good values again, marked stale, with this cycle's
    /// command and, if the frame came back at all, its place on the distributed clock.
    fn stale(&mut self, command: TorqueCommand, dc: Option<DcCycle>) -> Feedback {
        self.last.fresh = false;
        self.last.command = command;
        self.last.dc = dc;
        self.last
    }

    fn feedback_of(
        &self,
        inputs: CstInputs,
        command: TorqueCommand,
        dc: Option<DcCycle>,
    ) -> Feedback {
        let u = &self.units;
        Feedback {
            dc,
            theta_rad: u.counts_to_link_rad(inputs.position_counts),
            theta_rad_s: u.counts_per_s_to_link_rad_s(inputs.velocity_counts_per_s),
            torque_actual_link_nm: u.per_mille_to_link_nm(inputs.torque_actual_per_mille),
            inputs,
            state: inputs.statusword.state(),
            fresh: true,
            command,
        }
    }

    /// Cycles zero-torque frames at the cycle period until the drive is in OP.
    fn wait_for_op(&mut self) -> Result<(), Error> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.config.state_timeout_s);
        let out = CstOutputs::default();
        loop {
            let Exchanged { al, inputs, dc } = self.exchange(&out)?;
            if al == AlState::Op {
                if let Ok(i) = inputs {
                    self.last = self.feedback_of(i, self.last.command, dc);
                    return Ok(());
                }
            }
            if Instant::now() > deadline {
                return Err(Error::AlState {
                    expected: AlState::Op,
                    actual: al,
                    code: self.al_status_code(),
                });
            }
            std::thread::sleep(self.config.period());
        }
    }

    /// Runs the CiA 402 enable sequence at the cycle period with zero torque.
    fn enable(&mut self) -> Result<(), Error> {
        let timeout = Duration::from_secs_f64(self.config.enable_timeout_s);
        let start = Instant::now();
        let mut cycles = 0u32;
        loop {
            let state = self.last.state;
            let mode = self.last.inputs.mode_display;
            if state == PowerState::OperationEnabled && mode == ModeOfOperation::CyclicSyncTorque {
                return Ok(());
            }
            if start.elapsed() > timeout {
                if state == PowerState::OperationEnabled {
                    return Err(Error::WrongMode {
                        requested: ModeOfOperation::CyclicSyncTorque.raw(),
                        displayed: mode.raw(),
                    });
                }
                if state.is_fault() {
                    return Err(Error::DriveFault {
                        code: self.read_error_code(),
                        statusword: self.last.inputs.statusword.bits(),
                    });
                }
                return Err(Error::PowerStateTimeout {
                    wanted: PowerState::OperationEnabled,
                    last: state,
                    cycles,
                });
            }
            let cw = self.cia.step(state, Target::OperationEnabled);
            let out = CstOutputs {
                target_torque_per_mille: 0,
                controlword: cw,
                mode: ModeOfOperation::CyclicSyncTorque,
            };
            let Exchanged { al, inputs, dc } = self.exchange(&out)?;
            if al != AlState::Op {
                return Err(Error::AlState {
                    expected: AlState::Op,
                    actual: al,
                    code: self.al_status_code(),
                });
            }
            if let Ok(i) = inputs {
                self.last = self.feedback_of(i, self.last.command, dc);
            }
            cycles += 1;
            std::thread::sleep(self.config.period());
        }
    }

    /// Whether the TX/RX thread runs at the SCHED_FIFO priority its [`Transport`] asked for
    /// (false also when none was asked for).
    pub fn txrx_priority_granted(&self) -> bool {
        self.txrx.as_ref().is_some_and(|t| t.fifo_granted)
    }

    /// The drive's identity and ratings.
    pub fn info(&self) -> &DriveInfo {
        &self.info
    }

    /// The unit conversions in use (with the rated torque read from the drive).
    pub fn units(&self) -> &DriveUnits {
        &self.units
    }

    /// The configuration.
    pub fn config(&self) -> &MasterConfig {
        &self.config
    }

    /// Counters so far.
    pub fn counters(&self) -> Counters {
        self.policy.counters()
    }

    /// The last good feedback (from the bring-up's last frame before the first cycle).
    pub fn last_feedback(&self) -> Feedback {
        self.last
    }

    /// One process-data cycle: sends `tau_link_nm` (converted, clipped to the master's limit)
    /// with "enable operation", receives the drive's feedback.
    ///
    /// A lost frame or a wrong working counter is tolerated up to the fault policy's limit: the
    /// last good feedback is returned with `fresh = false`. `Err` means the caller must stop
    /// (call [`Master::stop`] with the error): too many bad cycles, the drive left OP (the AL
    /// status code says why, e.g. its SM watchdog), a drive fault (0x603F read and decoded), the
    /// drive left operation enabled, or a non-finite torque.
    pub fn cycle(&mut self, tau_link_nm: f64) -> Result<Feedback, Error> {
        let command = self
            .units
            .link_nm_to_command(tau_link_nm, self.config.torque_limit_per_mille)?;
        if command.saturated {
            self.policy.torque_limited();
        }
        let out = CstOutputs {
            target_torque_per_mille: command.per_mille,
            controlword: Controlword::ENABLE_OPERATION_CMD,
            mode: ModeOfOperation::CyclicSyncTorque,
        };
        let Exchanged { al, inputs, dc } = self.exchange(&out)?;
        match inputs {
            Err(BadCycle::NoAnswer(e)) => {
                self.policy.bad(BadCycle::NoAnswer(e))?;
                Ok(self.stale(command, dc))
            }
            Err(bad @ BadCycle::WorkingCounter { .. }) => {
                // A wrong working counter with the drive out of OP is the drive's doing
                // (watchdog, refusal): stop at once with its AL status code.
                if !matches!(al, AlState::Op | AlState::Unknown(0)) {
                    return Err(Error::AlState {
                        expected: AlState::Op,
                        actual: al,
                        code: self.al_status_code(),
                    });
                }
                self.policy.bad(bad)?;
                Ok(self.stale(command, dc))
            }
            Ok(i) => {
                if al != AlState::Op {
                    return Err(Error::AlState {
                        expected: AlState::Op,
                        actual: al,
                        code: self.al_status_code(),
                    });
                }
                self.policy.good();
                let fb = self.feedback_of(i, command, dc);
                self.last = fb;
                match fb.state {
                    PowerState::OperationEnabled => Ok(fb),
                    s if s.is_fault() => Err(Error::DriveFault {
                        code: self.read_error_code(),
                        statusword: i.statusword.bits(),
                    }),
                    state => Err(Error::PowerStateLost {
                        state,
                        statusword: i.statusword.bits(),
                    }),
                }
            }
        }
    }

    /// The orderly stop (see the module docs). `reason`: the error that caused it, `None` for a
    /// requested stop. Idempotent; also run on drop.
    pub fn stop(mut self, reason: Option<Error>) -> StopReport {
        self.stop_with(reason)
    }

    fn stop_with(&mut self, reason: Option<Error>) -> StopReport {
        let mut report = StopReport {
            reason,
            quick_stopped: false,
            disabled: false,
            final_power_state: self.last.state,
            final_al_state: None,
            counters: self.policy.counters(),
            stop_errors: Vec::new(),
            transport_ended: false,
            transport_message: None,
        };
        if self.stopped {
            return report;
        }
        self.stopped = true;
        let period = self.config.period();
        let deadline = Instant::now() + Duration::from_secs_f64(self.config.stop_timeout_s);
        let link_dead_after = self.config.max_consecutive_bad_cycles.max(3);
        let mut no_answer = 0u32;
        let mut last_al = None;
        if self.group.is_some() {
            // CiA 402: quick stop from operation enabled, then disable voltage; a faulted
            // drive gets its fault reset edge first so it ends in "switch on disabled".
            let mut phase_disable = !self.last.state.torque_possible();
            report.quick_stopped = phase_disable;
            while Instant::now() < deadline {
                let state = self.last.state;
                if phase_disable && state == PowerState::SwitchOnDisabled && self.last.fresh {
                    report.disabled = true;
                    break;
                }
                let cw = if !phase_disable {
                    if state == PowerState::QuickStopActive || !state.torque_possible() {
                        phase_disable = true;
                        report.quick_stopped = true;
                        Cia402Master::command_for(state, Target::Disabled, self.cia.last())
                    } else {
                        self.cia.step(state, Target::QuickStop)
                    }
                } else if state == PowerState::Fault {
                    self.cia.step(state, Target::OperationEnabled) // fault reset edge
                } else {
                    self.cia.step(state, Target::Disabled)
                };
                let out = CstOutputs {
                    target_torque_per_mille: 0,
                    controlword: cw,
                    mode: ModeOfOperation::CyclicSyncTorque,
                };
                match self.exchange(&out).map(|x| (x.al, x.inputs)) {
                    Ok((al, Ok(i))) => {
                        no_answer = 0;
                        last_al = Some(al);
                        self.policy.good();
                        self.last = self.feedback_of(
                            i,
                            TorqueCommand {
                                per_mille: 0,
                                saturated: false,
                            },
                            None,
                        );
                    }
                    Ok((al, Err(bad))) => {
                        if !matches!(al, AlState::Unknown(0)) {
                            last_al = Some(al);
                            // Out of OP the drive's outputs are off already (SAFE-OP keeps
                            // outputs in their safe state), so the working counter cannot
                            // confirm anything more: go on with the AL stop.
                            if al != AlState::Op {
                                break;
                            }
                        }
                        let _ = self.policy.bad(bad);
                        self.last.fresh = false;
                        no_answer += 1;
                        if no_answer > link_dead_after {
                            report.stop_errors.push(bad.error());
                            break;
                        }
                    }
                    Err(e) => {
                        report.stop_errors.push(e);
                        break;
                    }
                }
                std::thread::sleep(period);
            }
            report.final_power_state = self.last.state;
            if !report.disabled && Instant::now() >= deadline {
                report.stop_errors.push(Error::PowerStateTimeout {
                    wanted: PowerState::SwitchOnDisabled,
                    last: self.last.state,
                    cycles: 0,
                });
            }
        }
        // AL: OP → SAFE-OP → PRE-OP → INIT. Each step fails fast when the link is dead.
        let link_dead = no_answer > link_dead_after;
        if let (Some(md), Some(group)) = (self.maindevice.as_ref(), self.group.take()) {
            if !link_dead {
                let r = with_group!(group, g => {
                    block_on(async {
                        let g = g.into_safe_op(md).await?;
                        let g = g.into_pre_op(md).await?;
                        // The statusword by SDO: after a watchdog expiry the process data
                        // could not confirm the drive's state.
                        let sw = match g.subdevice(md, 0) {
                            Ok(sd) => sd.sdo_read::<u16>(object::STATUSWORD, 0).await.ok(),
                            Err(_) => None,
                        };
                        g.into_init(md).await.map(|_| sw)
                    })
                });
                match r {
                    Ok(sw) => {
                        last_al = Some(AlState::Init);
                        if let Some(sw) = sw {
                            report.final_power_state = crate::cia402::Statusword(sw).state();
                            report.disabled |=
                                report.final_power_state == PowerState::SwitchOnDisabled;
                        }
                    }
                    Err(e) => report.stop_errors.push(Error::EtherCat(e)),
                }
            }
        }
        report.final_al_state = if link_dead { None } else { last_al };
        // Release the PDU loop so the TX/RX thread ends.
        if let Some(md) = self.maindevice.take() {
            // SAFETY: every group created from this MainDevice has been dropped above (the
            // only one is `self.group`, taken and consumed), so nothing uses the PDU loop any
            // more; the returned loop is dropped, its storage is leaked and 'static.
            let _pdu_loop = unsafe { md.release_all() };
        }
        if let Some(t) = self.txrx.take() {
            match t.join(Duration::from_millis(200)) {
                Ok(()) => report.transport_ended = true,
                Err(Some(m)) => {
                    report.transport_ended = true;
                    report.transport_message = Some(m);
                }
                Err(None) => {
                    report.transport_message =
                        Some("the TX/RX thread did not end (blocked on a lost frame)".into());
                }
            }
        }
        report.counters = self.policy.counters();
        report
    }
}

impl Drop for Master {
    fn drop(&mut self) {
        if !self.stopped {
            let _ = self.stop_with(None);
        }
    }
}
