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
//! [`Master::cycle`] then sends one frame per period: it converts and clips the link torque,
//! checks the working counter and the statusword, and applies the [`FaultPolicy`].
//!
//! The cyclic frame is an LRW of this master's own over the drive's logical process image
//! (read from its FMMUs at bring-up), sent through ethercrab's PDU loop with `Command::lrw`,
//! not the group's `tx_rx`: `tx_rx` holds the process image's lock until its reply comes, so
//! only one frame could be in flight, and a cycle would have to wait for its reply however late
//! it is. Here a cycle never waits longer than half a period: frames stay in flight until their
//! deadline ([`MasterConfig::cycle_timeout_s`]), the newest reply that came back is the
//! feedback (`fresh` when it is new this cycle), and a frame whose reply has not come by its
//! deadline is given up — one bad cycle; its reply, should it still come, is counted late by
//! the transport and discarded. A lost, late, duplicated or corrupted frame is thus one bad
//! cycle; more than [`MasterConfig::max_consecutive_bad_cycles`] in a row stop the run.
//!
//! With distributed clocks every frame also reads the drive's DC system time (ethercrab's
//! `tx_rx_dc`, one frame in flight, bounded by the same deadline), and [`Feedback::dc`] says
//! where the frame fell in the SYNC0 period and when the next cycle should start to stay there:
//! a caller that schedules its cycles by it runs on the drive's clock (the real-time loop does).
//!
//! [`Master::stop`] is the orderly stop used on every exit path (end of run, Ctrl-C, fault):
//! quick stop with zero torque, disable voltage (fault reset first if the drive is faulted),
//! each confirmed by the statusword, then OP → SAFE-OP → PRE-OP → INIT and the end of the
//! TX/RX thread. When the drive no longer answers (link lost) the report says so: the drive's
//! SM watchdog, which the master sets to [`MasterConfig::sm_watchdog_s`] (100 ms by default)
//! in PRE-OP, is then what takes its outputs to the safe state.
//!
//! The async ethercrab API is driven with `futures_lite::future::block_on` from the calling
//! thread; frames are sent by a [`Transport`] thread that no frame can block or end.

mod policy;
mod transport;

pub use policy::{BadCycle, BadCycleKind, Counters, FaultPolicy};
pub use transport::{
    FrameCounts, RTT_BUCKETS_US, Replies, ReplyKind, Transport, TxRxFn, take_in_queued_order,
};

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
use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll, Wake, Waker};
use std::time::{Duration, Instant};
use transport::TxRxThread;

/// Devices a group can hold (one drive; ethercrab wants room for more than one).
const MAX_SUBDEVICES: usize = 2;
/// Process image bytes: 6 out + 14 in, with room to spare.
const MAX_PDI: usize = 64;
/// Frame slots: the cyclic frames in flight until their deadline (100 at the default 100 ms
/// and 1 kHz; more are given up early), plus the others; at most 255 (ethercrab's PDU index is a
/// byte, and each slot's frames must keep distinct indices).
const MAX_FRAMES: usize = 128;
/// Bytes of the cyclic LRW: the drive's inputs, then its outputs (ethercrab maps all read
/// FMMUs first).
const PD_LEN: usize = CstInputs::LEN + CstOutputs::LEN;
/// How often the cyclic exchange reads the drive's AL status on the side: the LRW's working
/// counter does not change when the drive drops to SAFE-OP (its ESC still maps the
/// process data), so this is how a watchdog expiry or a refused state shows.
const AL_CHECK_EVERY: Duration = Duration::from_millis(10);
/// Cyclic frames kept in flight at most; one more is given up at once (the others wait for
/// their deadline).
const MAX_IN_FLIGHT: usize = MAX_FRAMES - 4;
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
    /// Bad cycles (lost, late or corrupted frame, wrong working counter) tolerated in a row,
    /// each holding the last command; one more stops.
    pub max_consecutive_bad_cycles: u32,
    /// SM watchdog time written to the drive (0x0400/0x0420), s: with no process data for
    /// this long the drive leaves OP and switches its outputs off by itself, whatever the
    /// master does (link lost). 0.1 ms resolution, 6.5 s at most.
    pub sm_watchdog_s: f64,
    /// Configure distributed clocks: SYNC0 at the cycle period.
    pub distributed_clocks: bool,
    /// SYNC0 shift relative to the cycle start, s.
    pub sync0_shift_s: f64,
    /// How long a frame of the bring-up and stop sequences (SII, mailbox, AL) may take to
    /// come back, s: generous, for a loaded machine.
    pub pdu_timeout_s: f64,
    /// Deadline of a process-data frame in the cyclic exchange, s: a frame not back by then
    /// is given up (a bad cycle) and its reply, if it still comes, is discarded as late. A
    /// cycle itself never waits for its frame longer than half a period (see the module docs),
    /// so this bounds how old the feedback may be, not how long a cycle takes. The default,
    /// 100 ms, matches the drive's SM watchdog: on a loaded 2-core VM round trips of 76–99 ms
    /// were measured (with and without SCHED_FIFO), so a shorter deadline stops runs there
    /// that the drive itself would still have carried on.
    pub cycle_timeout_s: f64,
    /// A cycle waits for its own frame's reply up to the frame deadline instead of half a
    /// period: for lock-step use (a drive whose plant steps once per frame, no real-time
    /// loop), where a reply one cycle late would shift the whole run by a sample.
    pub wait_for_reply: bool,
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
            max_consecutive_bad_cycles: 10,
            sm_watchdog_s: 0.1,
            distributed_clocks: false,
            sync0_shift_s: 0.0,
            pdu_timeout_s: 0.1,
            cycle_timeout_s: 0.1,
            wait_for_reply: false,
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
            ("sm_watchdog_s", self.sm_watchdog_s),
        ] {
            if !(value.is_finite() && value > 0.0 && value < 3600.0) {
                return Err(Error::InvalidConfig { field, value });
            }
        }
        if !(1e-4..=6.5).contains(&self.sm_watchdog_s) || self.sm_watchdog_s <= p {
            return Err(Error::InvalidConfig {
                field: "sm_watchdog_s",
                value: self.sm_watchdog_s,
            });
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
    /// How many cycles before this one the frame was sent whose reply these values are: 0 for
    /// this cycle's own frame; 1 or more for a reply that came late (in this cycle, for an
    /// earlier frame) or for the last good values repeated (`fresh = false`). The drive
    /// latched them when that frame passed, so they are this many periods old.
    pub age_cycles: u32,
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
    /// Whether the drive still answered during the stop sequence (false: link lost; its SM
    /// watchdog, `sm_watchdog_s` after the last frame it got, takes its outputs off).
    pub drive_answered: bool,
    /// The SM watchdog time configured in the drive, s.
    pub sm_watchdog_s: f64,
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
        if !self.drive_answered {
            writeln!(
                f,
                "  the drive no longer answers: its SM watchdog ({:.0} ms after the last frame \
                 it received) leaves OP and switches its outputs off",
                self.sm_watchdog_s * 1e3
            )?;
        }
        let c = &self.counters;
        let fr = &c.frames;
        writeln!(
            f,
            "  cycles: {}, lost frames: {}, wrong working counter: {}, longest bad run: {}, \
             torque clipped: {}, reordered: {}, unanswered at the stop: {}",
            c.cycles,
            c.lost_frames,
            c.wkc_errors,
            c.max_consecutive_bad,
            c.torque_limited,
            c.reordered,
            c.unanswered_at_stop
        )?;
        write!(
            f,
            "  frames sent: {}, replies: {}, late: {}, duplicated: {}, foreign: {}, \
             malformed: {}, send errors: {}, longest round trip: {:.2} ms",
            fr.sent,
            fr.replies,
            fr.late,
            fr.duplicates,
            fr.foreign,
            fr.malformed,
            fr.send_errors,
            fr.rtt_max_us as f64 / 1e3
        )?;
        write!(f, "\n  round trips:")?;
        for (ub, n) in RTT_BUCKETS_US.iter().zip(fr.rtt_hist) {
            if *ub == u64::MAX {
                write!(f, " longer {n}")?;
            } else {
                write!(f, " ≤{} ms {n},", *ub as f64 / 1e3)?;
            }
        }
        for e in &self.stop_errors {
            write!(f, "\n  during stop: {e}")?;
        }
        if let Some(m) = &self.transport_message {
            write!(f, "\n  transport: {m}")?;
        }
        Ok(())
    }
}

/// What one cycle's exchange brought ([`Master::exchange`]).
struct Exchanged {
    /// The drive's AL state: OP when a reply had the full working counter, read from the
    /// drive after a wrong one, `Unknown(0)` when nothing came back.
    al: AlState,
    /// The newest inputs, if a reply newer than the last one came this cycle.
    inputs: Option<CstInputs>,
    /// The last bad frame resolved this cycle, if any.
    bad: Option<BadCycle>,
    /// The fault policy's verdict when a bad frame was one too many.
    tripped: Option<Error>,
    /// An AL state other than OP read on the side this cycle.
    al_seen: Option<AlState>,
    dc: Option<DcCycle>,
}

impl Exchanged {
    /// Nothing came back (yet).
    const fn none() -> Self {
        Self {
            al: AlState::Unknown(0),
            inputs: None,
            bad: None,
            tripped: None,
            al_seen: None,
            dc: None,
        }
    }
}

/// A cyclic frame's reply: the process image bytes (inputs, then outputs).
type ReplyFuture =
    Pin<Box<dyn Future<Output = Result<[u8; PD_LEN], ethercrab::error::Error>> + Send>>;

/// A read of the AL status register on its way.
type AlFuture = Pin<Box<dyn Future<Output = Result<u8, ethercrab::error::Error>> + Send>>;

/// A cyclic frame on its way.
struct InFlight {
    seq: u64,
    sent_at: Instant,
    /// `None` once answered or given up.
    reply: Option<ReplyFuture>,
    /// Answered (`Ok`) or bad, waiting for the frames before it to be resolved.
    outcome: Option<Result<(), BadCycle>>,
}

/// Where the drive's process data sits in the logical address space (from its FMMUs).
#[derive(Debug, Clone, Copy)]
struct PdLayout {
    /// Logical address of the first byte (the inputs).
    start: u32,
}

/// Wakes the master's thread when ethercrab has a reply for it.
struct Unpark(std::thread::Thread);

impl Wake for Unpark {
    fn wake(self: std::sync::Arc<Self>) {
        self.0.unpark();
    }
    fn wake_by_ref(self: &std::sync::Arc<Self>) {
        self.0.unpark();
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
    maindevice: Option<&'static MainDevice<'static>>,
    group: Option<OpGroup>,
    layout: Option<PdLayout>,
    in_flight: VecDeque<InFlight>,
    seq: u64,
    newest_answered: Option<u64>,
    last_answer: Instant,
    waker: Option<(std::thread::ThreadId, Waker)>,
    al_check: Option<(Instant, AlFuture)>,
    al_checked_at: Instant,
    /// The command held during a run of bad cycles.
    held: TorqueCommand,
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

/// The logical address of the drive's process image: the lowest logical start of its active
/// FMMUs (registers 0x0600 + 16·n: logical start u32, …, type at 11, activate at 12).
fn read_layout(md: &MainDevice<'_>, station: u16) -> Result<PdLayout, Error> {
    let raw = block_on(ethercrab::Command::fprd(station, 0x0600).receive::<[u8; 48]>(md))?;
    let start = raw
        .chunks_exact(16)
        .filter(|f| f[12] & 1 == 1 && matches!(f[11], 1 | 2))
        .map(|f| u32::from_le_bytes([f[0], f[1], f[2], f[3]]))
        .min()
        .ok_or(Error::ProcessImageSize {
            outputs: 0,
            inputs: 0,
        })?;
    Ok(PdLayout { start })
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
        // Leaked like the storage: the cyclic frames in flight borrow it for 'static, and the
        // TX/RX thread is ended by the master's own request, not by `release_all`.
        let maindevice: &'static MainDevice<'static> =
            Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, md_config)));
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
            layout: None,
            in_flight: VecDeque::with_capacity(MAX_FRAMES),
            seq: 0,
            newest_answered: None,
            last_answer: Instant::now(),
            waker: None,
            al_check: None,
            al_checked_at: Instant::now(),
            held: TorqueCommand {
                per_mille: 0,
                saturated: false,
            },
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
                age_cycles: 0,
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

    fn md(&self) -> Result<&'static MainDevice<'static>, Error> {
        self.maindevice.ok_or(Error::TransportEnded)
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
                // SM watchdog: divider 2498 → (2498 + 2) × 40 ns = 100 µs per count.
                let counts = (cfg.sm_watchdog_s * 1e4).round().clamp(1.0, 65535.0) as u16;
                ethercrab::Command::fpwr(station, 0x0400)
                    .send(md, 2498u16)
                    .await?;
                ethercrab::Command::fpwr(station, 0x0420)
                    .send(md, counts)
                    .await?;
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
        self.layout = Some(read_layout(md, station)?);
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

    /// One cycle's exchange: sends `out` and waits at most half a period for its reply (see
    /// the module docs), resolving every frame in flight that was answered or passed its
    /// deadline, and applying the fault policy to each in order.
    fn exchange(&mut self, out: &CstOutputs) -> Result<Exchanged, Error> {
        if matches!(self.group, Some(OpGroup::Dc(_))) {
            return self.exchange_dc(out);
        }
        let md = self.md()?;
        let layout = self.layout.ok_or(Error::TransportEnded)?;
        let mut data = [0u8; PD_LEN];
        out.pack(&mut data[CstInputs::LEN..])?;
        let seq = self.seq;
        self.seq += 1;
        let expected = self.expected_wkc;
        let mut x = Exchanged::none();
        if self.in_flight.len() >= MAX_IN_FLIGHT {
            // Every slot is waiting for a late reply: give up the oldest now.
            self.apply_front(&mut x);
        }
        let reply: ReplyFuture = Box::pin(async move {
            let pdu = ethercrab::Command::lrw(layout.start)
                .with_wkc(expected)
                .send_receive_slice(md, data)
                .await?;
            let mut r = [0u8; PD_LEN];
            let n = pdu.len().min(PD_LEN);
            r[..n].copy_from_slice(&pdu[..n]);
            Ok(r)
        });
        let now = Instant::now();
        self.in_flight.push_back(InFlight {
            seq,
            sent_at: now,
            reply: Some(reply),
            outcome: None,
        });
        if self.al_check.is_none() && self.al_checked_at.elapsed() >= AL_CHECK_EVERY {
            let station = self.station;
            let read: AlFuture =
                Box::pin(ethercrab::Command::fprd(station, 0x0130).receive::<u8>(md));
            self.al_check = Some((now, read));
        }
        let waker = self.waker();
        let deadline = Duration::from_secs_f64(self.config.cycle_timeout_s);
        let wait_until = if self.config.wait_for_reply {
            now + deadline
        } else {
            now + (self.config.period() / 2).min(deadline)
        };
        loop {
            self.poll_in_flight(&waker, deadline, &mut x);
            let own_done = self
                .in_flight
                .back()
                .is_none_or(|f| f.seq != seq || f.outcome.is_some());
            let now = Instant::now();
            if own_done || now >= wait_until {
                break;
            }
            std::thread::park_timeout((wait_until - now).min(Duration::from_micros(100)));
        }
        if let Some(al) = x.al_seen {
            x.al = al;
        } else if matches!(x.bad, Some(BadCycle::WorkingCounter { .. })) && x.inputs.is_none() {
            // A wrong working counter is the drive's doing (left OP: watchdog, refusal) or a
            // corrupted frame: the AL state tells which.
            x.al = self.read_al_bounded();
        }
        Ok(x)
    }

    /// Polls every cyclic frame in flight once: the newest answer becomes the feedback at
    /// once, ones past their deadline are given up, and the fault policy takes the outcomes
    /// in the order the frames were sent (so answers that overtake a lost frame do not hide
    /// it, and a blackout is one run of bad cycles however its deadlines interleave with the
    /// answers after it).
    fn poll_in_flight(&mut self, waker: &Waker, deadline: Duration, x: &mut Exchanged) {
        let mut cx = Context::from_waker(waker);
        if let Some((sent_at, read)) = self.al_check.as_mut() {
            let done = match read.as_mut().poll(&mut cx) {
                Poll::Ready(Ok(raw)) => {
                    let al = AlState::from_raw(raw);
                    if al != AlState::Op {
                        x.al_seen = Some(al);
                    }
                    true
                }
                // A lost side read is not a bad cycle: the next one is due soon.
                Poll::Ready(Err(_)) => true,
                Poll::Pending => sent_at.elapsed() > deadline,
            };
            if done {
                self.al_check = None;
                self.al_checked_at = Instant::now();
            }
        }
        let timeout = self.frame_timeout();
        let mut newest = self.newest_answered;
        let mut fresh: Option<[u8; PD_LEN]> = None;
        let mut reordered = 0u64;
        for f in &mut self.in_flight {
            let Some(reply) = f.reply.as_mut() else {
                continue;
            };
            let r = match reply.as_mut().poll(&mut cx) {
                Poll::Ready(Ok(data)) => Ok(data),
                Poll::Ready(Err(ethercrab::error::Error::WorkingCounter {
                    expected,
                    received,
                })) => Err(BadCycle::WorkingCounter { expected, received }),
                Poll::Ready(Err(e)) => Err(BadCycle::NoAnswer(Error::EtherCat(e))),
                Poll::Pending if f.sent_at.elapsed() > deadline => Err(BadCycle::NoAnswer(timeout)),
                Poll::Pending => continue,
            };
            // Dropping the future releases its frame slot; a reply still to come is late.
            f.reply = None;
            f.outcome = Some(r.map(|data| {
                if newest.is_some_and(|s| s > f.seq) {
                    reordered += 1;
                } else {
                    newest = Some(f.seq);
                    fresh = Some(data);
                }
            }));
        }
        for _ in 0..reordered {
            self.policy.reordered();
        }
        if let Some(data) = fresh {
            self.newest_answered = newest;
            self.last_answer = Instant::now();
            x.al = AlState::Op;
            match CstInputs::unpack(&data[..CstInputs::LEN]) {
                Ok(i) => x.inputs = Some(i),
                Err(e) => x.bad = Some(BadCycle::NoAnswer(e)),
            }
        }
        while self.in_flight.front().is_some_and(|f| f.outcome.is_some()) {
            self.apply_front(x);
        }
    }

    /// Takes the oldest frame in flight off the queue and gives its outcome to the fault
    /// policy (a frame still unanswered is given up).
    fn apply_front(&mut self, x: &mut Exchanged) {
        let Some(f) = self.in_flight.pop_front() else {
            return;
        };
        match f.outcome {
            Some(Ok(())) => self.policy.good(),
            Some(Err(bad)) => self.resolve_bad(x, bad),
            None => self.resolve_bad(x, BadCycle::NoAnswer(self.frame_timeout())),
        }
    }

    fn resolve_bad(&mut self, x: &mut Exchanged, bad: BadCycle) {
        x.bad = Some(bad);
        if let Err(e) = self.policy.bad(bad) {
            x.tripped.get_or_insert(e);
        }
    }

    fn frame_timeout(&self) -> Error {
        Error::FrameTimeout {
            timeout_us: (self.config.cycle_timeout_s * 1e6) as u32,
        }
    }

    /// A waker for the calling thread (made once per thread).
    fn waker(&mut self) -> Waker {
        let me = std::thread::current();
        match &self.waker {
            Some((id, w)) if *id == me.id() => w.clone(),
            _ => {
                let w = Waker::from(std::sync::Arc::new(Unpark(me.clone())));
                self.waker = Some((me.id(), w.clone()));
                w
            }
        }
    }

    /// The drive's AL state, read directly, waiting no longer than a frame deadline.
    fn read_al_bounded(&self) -> AlState {
        let Some(md) = self.maindevice else {
            return AlState::Unknown(0);
        };
        let deadline = Duration::from_secs_f64(self.config.cycle_timeout_s);
        within(
            deadline,
            ethercrab::Command::fprd(self.station, 0x0130).receive::<u8>(md),
        )
        .and_then(Result::ok)
        .map_or(AlState::Unknown(0), AlState::from_raw)
    }

    /// The DC variant: ethercrab's `tx_rx_dc` (one frame, which also reads the DC system
    /// time), bounded by the frame deadline.
    fn exchange_dc(&mut self, out: &CstOutputs) -> Result<Exchanged, Error> {
        let md = self.md()?;
        let Some(OpGroup::Dc(g)) = self.group.as_ref() else {
            return Err(Error::TransportEnded);
        };
        let expected = self.expected_wkc;
        let deadline = Duration::from_secs_f64(self.config.cycle_timeout_s);
        let sd = g.subdevice(md, 0)?;
        out.pack(&mut sd.outputs_raw_mut())?;
        let seq = self.seq;
        self.seq += 1;
        let resp = within(deadline, g.tx_rx_dc(md));
        let mut x = Exchanged::none();
        let bad = match resp {
            None => BadCycle::NoAnswer(self.frame_timeout()),
            Some(Err(e)) => BadCycle::NoAnswer(Error::EtherCat(e)),
            Some(Ok(r)) => {
                x.dc = Some(dc_cycle(&r.extra));
                x.al = r
                    .subdevice_states
                    .first()
                    .copied()
                    .map_or(AlState::Unknown(0), al_state_of);
                if r.working_counter == expected {
                    let sd = g.subdevice(md, 0)?;
                    match CstInputs::unpack(&sd.inputs_raw()) {
                        Ok(i) => {
                            self.policy.good();
                            self.newest_answered = Some(seq);
                            self.last_answer = Instant::now();
                            x.inputs = Some(i);
                            return Ok(x);
                        }
                        Err(e) => BadCycle::NoAnswer(e),
                    }
                } else {
                    BadCycle::WorkingCounter {
                        expected,
                        received: r.working_counter,
                    }
                }
            }
        };
        self.resolve_bad(&mut x, bad);
        Ok(x)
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
        self.last.age_cycles = self.age_of_newest();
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
            age_cycles: self.age_of_newest(),
            command,
        }
    }

    /// Cycles between the newest frame sent and the newest frame answered (0: the same).
    fn age_of_newest(&self) -> u32 {
        let sent = self.seq.saturating_sub(1);
        self.newest_answered.map_or(0, |answered| {
            u32::try_from(sent.saturating_sub(answered)).unwrap_or(u32::MAX)
        })
    }

    /// Cycles zero-torque frames at the cycle period until the drive is in OP.
    fn wait_for_op(&mut self) -> Result<(), Error> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.config.state_timeout_s);
        let out = CstOutputs::default();
        loop {
            let Exchanged { al, inputs, dc, .. } = self.exchange(&out)?;
            if al == AlState::Op {
                if let Some(i) = inputs {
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
            let Exchanged { al, inputs, dc, .. } = self.exchange(&out)?;
            // Unknown: nothing came back this cycle (tolerated here, the timeout bounds it).
            if !matches!(al, AlState::Op | AlState::Unknown(0)) {
                return Err(Error::AlState {
                    expected: AlState::Op,
                    actual: al,
                    code: self.al_status_code(),
                });
            }
            if let Some(i) = inputs {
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

    /// Counters so far, with the transport's frame counts.
    pub fn counters(&self) -> Counters {
        let mut c = self.policy.counters();
        if let Some(t) = &self.txrx {
            c.frames = t.counts();
        }
        c
    }

    /// The last good feedback (from the bring-up's last frame before the first cycle).
    pub fn last_feedback(&self) -> Feedback {
        self.last
    }

    /// One process-data cycle: sends `tau_link_nm` (converted, clipped to the master's limit)
    /// with "enable operation", receives the drive's feedback.
    ///
    /// The feedback is the newest reply that came back (`fresh` when it is new this cycle; else
    /// the last one again, `fresh = false`). A frame lost, late past its deadline, corrupted
    /// or with a wrong working counter is a bad cycle, tolerated up to the fault policy's
    /// limit with the last command held (clipped). `Err` means the caller must stop
    /// (call [`Master::stop`] with the error): too many bad cycles, the drive left OP (the AL
    /// status code says why, e.g. its SM watchdog), a drive fault (0x603F read and decoded), the
    /// drive left operation enabled, or a non-finite torque.
    pub fn cycle(&mut self, tau_link_nm: f64) -> Result<Feedback, Error> {
        let computed = self
            .units
            .link_nm_to_command(tau_link_nm, self.config.torque_limit_per_mille)?;
        // In a run of bad cycles the controller works from stale feedback: the drive keeps
        // the last command sent before the run began.
        let command = if self.policy.consecutive() > 0 {
            self.held
        } else {
            if computed.saturated {
                self.policy.torque_limited();
            }
            self.held = computed;
            computed
        };
        let out = CstOutputs {
            target_torque_per_mille: command.per_mille,
            controlword: Controlword::ENABLE_OPERATION_CMD,
            mode: ModeOfOperation::CyclicSyncTorque,
        };
        let x = self.exchange(&out)?;
        // A wrong working counter with the drive out of OP is the drive's doing (watchdog,
        // refusal): stop at once with its AL status code.
        if !matches!(x.al, AlState::Op | AlState::Unknown(0)) {
            return Err(Error::AlState {
                expected: AlState::Op,
                actual: x.al,
                code: self.al_status_code(),
            });
        }
        if let Some(e) = x.tripped {
            return Err(e);
        }
        let Some(i) = x.inputs else {
            return Ok(self.stale(command, x.dc));
        };
        let fb = self.feedback_of(i, command, x.dc);
        self.last = fb;
        if fb.state != PowerState::OperationEnabled {
            // The drive may have left OP (watchdog, refusal), which says more than its
            // CiA 402 state.
            let al = self.read_al_bounded();
            if !matches!(al, AlState::Op | AlState::Unknown(0)) {
                return Err(Error::AlState {
                    expected: AlState::Op,
                    actual: al,
                    code: self.al_status_code(),
                });
            }
        }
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
            counters: self.counters(),
            stop_errors: Vec::new(),
            drive_answered: true,
            sm_watchdog_s: self.config.sm_watchdog_s,
            transport_ended: false,
            transport_message: None,
        };
        if self.stopped {
            return report;
        }
        self.stopped = true;
        let period = self.config.period();
        let deadline = Instant::now() + Duration::from_secs_f64(self.config.stop_timeout_s);
        // The link is gone when more frames in a row than the cyclic policy tolerates (at least
        // 3) went unanswered — counted in frames, as in the cyclic exchange, not in time: one
        // lost frame costs a whole frame deadline, and a host that stalls stretches any time
        // window. The time bound is a backstop for frames that are never resolved at all.
        let tolerated = self.config.max_consecutive_bad_cycles.max(3);
        let silence =
            (Duration::from_secs_f64(self.config.cycle_timeout_s) + period) * (2 * (tolerated + 1));
        let tolerated = u64::from(tolerated);
        let mut lost_at_last_answer = self.counters().lost_frames;
        let stop_started = Instant::now();
        let mut link_dead = false;
        let mut last_al = None;
        if self.group.is_some() {
            // CiA 402: quick stop from operation enabled, then disable voltage; a faulted
            // drive gets its fault reset edge first so it ends in "switch on disabled".
            let mut phase_disable = !self.last.state.torque_possible();
            report.quick_stopped = phase_disable;
            // The statusword confirms a step only from a reply to a frame sent in this
            // sequence, not from an older one still on its way.
            let mut confirmed = false;
            let first_seq = self.seq;
            while Instant::now() < deadline {
                let state = self.last.state;
                if phase_disable && state == PowerState::SwitchOnDisabled && confirmed {
                    report.disabled = true;
                    break;
                }
                let cw = if !phase_disable {
                    if confirmed
                        && (state == PowerState::QuickStopActive || !state.torque_possible())
                    {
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
                let sent_at = Instant::now();
                match self.exchange(&out) {
                    Ok(x) => {
                        if x.inputs.is_some() || !matches!(x.al, AlState::Unknown(0)) {
                            lost_at_last_answer = self.counters().lost_frames;
                        }
                        if let Some(i) = x.inputs {
                            last_al = Some(x.al);
                            confirmed |= self.newest_answered.is_some_and(|s| s >= first_seq);
                            self.last = self.feedback_of(
                                i,
                                TorqueCommand {
                                    per_mille: 0,
                                    saturated: false,
                                },
                                None,
                            );
                        } else if !matches!(x.al, AlState::Unknown(0)) {
                            last_al = Some(x.al);
                            // Out of OP the drive's outputs are off already (SAFE-OP keeps
                            // outputs in their safe state), so the working counter cannot
                            // confirm anything more: go on with the AL stop.
                            if x.al != AlState::Op {
                                break;
                            }
                        }
                        self.last.fresh = x.inputs.is_some();
                        let lost_in_a_row = self.counters().lost_frames - lost_at_last_answer;
                        if lost_in_a_row > tolerated
                            || self.last_answer.max(stop_started).elapsed() > silence
                        {
                            link_dead = true;
                            report
                                .stop_errors
                                .push(x.bad.map_or(self.frame_timeout(), BadCycle::error));
                            break;
                        }
                    }
                    Err(e) => {
                        report.stop_errors.push(e);
                        break;
                    }
                }
                std::thread::sleep(period.saturating_sub(sent_at.elapsed()));
            }
            report.final_power_state = self.last.state;
            if !report.disabled && !link_dead && Instant::now() >= deadline {
                report.stop_errors.push(Error::PowerStateTimeout {
                    wanted: PowerState::SwitchOnDisabled,
                    last: self.last.state,
                    cycles: 0,
                });
            }
        }
        // Frames still on their way are given up: answered ones resolved as in a cycle, the
        // others counted as unanswered at the stop (a reply that still comes is counted late).
        let mut x = Exchanged::none();
        while let Some(f) = self.in_flight.front() {
            if f.outcome.is_some() {
                self.apply_front(&mut x);
            } else {
                self.in_flight.pop_front();
                self.policy.unanswered_at_stop();
            }
        }
        self.al_check = None;
        // AL: OP → SAFE-OP → PRE-OP → INIT. Skipped when the link is dead: each step would
        // only wait for its timeout.
        if let (Some(md), Some(group)) = (self.maindevice, self.group.take()) {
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
        report.drive_answered = !link_dead;
        report.final_al_state = if link_dead { None } else { last_al };
        self.maindevice = None;
        report.counters = self.counters();
        // End the TX/RX thread.
        if let Some(t) = self.txrx.take() {
            match t.join(Duration::from_millis(200)) {
                Ok(()) => report.transport_ended = true,
                Err(Some(m)) => {
                    report.transport_ended = true;
                    report.transport_message = Some(m);
                }
                Err(None) => {
                    report.transport_message = Some("the TX/RX thread did not end".into());
                }
            }
        }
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
