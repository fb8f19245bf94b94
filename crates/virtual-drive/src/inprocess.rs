//! In-process transport: the virtual drive answers ethercrab's frames straight from its
//! `PduTx`/`PduRx` pair, with no socket and no privileges.
//!
//! ```no_run
//! use virtual_drive::{DriveConfig, DriveHandle, VirtualDrive, inprocess};
//! use virtual_drive::testing::InertiaPlant;
//! use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, Timeouts};
//!
//! static PDU_STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();
//! let (tx, rx, pdu_loop) = PDU_STORAGE.try_split().unwrap();
//! let plant = Box::new(InertiaPlant::new(1e-3, 4.0));
//! let drive = DriveHandle::new(VirtualDrive::new(DriveConfig::default(), plant).unwrap());
//! let bus = inprocess::spawn(tx, rx, vec![drive.clone()]).unwrap();
//! let maindevice = MainDevice::new(pdu_loop, Timeouts::default(), MainDeviceConfig::default());
//! // … maindevice.init_single_group(…), SDOs, into_op, tx_rx …
//! drive.stop();
//! let _ = bus.join();
//! ```
//!
//! [`run_replies`] is the same loop for a master's
//! [`Transport::custom`](ethercat_drive::master::Transport::custom), with a [`Faults`] plan that drops, delays, duplicates,
//! reorders and corrupts replies as a bad network would: every reply that comes back, in time
//! or not, goes to [`Replies::deliver`], which counts what no frame in flight awaits — a late
//! reply is never dropped silently.

use crate::{DriveHandle, FrameOutcome, SlaveError};
use ethercat_drive::master::{Replies, take_in_queued_order};
use ethercrab::{PduRx, PduTx};
use std::sync::Arc;
use std::task::{Wake, Waker};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

/// How long the loop sleeps when ethercrab has nothing to send; the drive's watchdog and
/// real-time plant are serviced at least this often.
const IDLE_PARK: Duration = Duration::from_micros(200);

struct Unpark(Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
    fn wake_by_ref(self: &Arc<Self>) {
        self.0.unpark();
    }
}

/// Result of the loop: the PDU halves handed back for reuse.
pub type Released<'sto> = (PduTx<'sto>, PduRx<'sto>);

/// EtherCAT command code of LRW, the cyclic process-data datagram.
const LRW: u8 = 0x0C;
/// Offset of the first PDU's command in an Ethernet frame carrying EtherCAT.
const FIRST_PDU_COMMAND: usize = 16;

/// A plan of network faults for the replies (the drive still sees every frame the master
/// sent; what it sends back is lost, delayed, doubled, reordered or corrupted). Probabilities
/// are per reply, drawn from a generator seeded with `seed`, so a plan repeats exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    /// Probability that a reply is lost.
    pub loss: f64,
    /// Delay added to every reply, s.
    pub delay_s: f64,
    /// Uniform jitter around `delay_s`, s (the delay is `delay_s ± jitter_s`, at least 0).
    pub jitter_s: f64,
    /// Probability that a reply arrives twice.
    pub duplicate: f64,
    /// Probability that a reply is held back and arrives after the next one.
    pub reorder: f64,
    /// Probability that a byte of the reply's EtherCAT header or working counter is flipped
    /// (the bytes a receiver can check; veth frames carry no FCS, and a corrupted payload on a
    /// real wire is dropped by the NIC's FCS check, i.e. it is a loss).
    pub corrupt: f64,
    /// Replies number `from..to` (counted among the replies the plan applies to, from 0) are
    /// all lost: a burst.
    pub blackout: Option<(u64, u64)>,
    /// From this faulted reply on, every reply is lost (link down for good).
    pub link_down_after: Option<u64>,
    /// The plan starts with this faulted reply (earlier ones pass untouched): lets a run come
    /// up before its network turns bad.
    pub from_frame: u64,
    /// Apply the plan to the cyclic process data only (LRW frames), so the bring-up, whose
    /// frames ethercrab does not resend, is not the thing under test.
    pub process_data_only: bool,
    /// Seed of the generator.
    pub seed: u64,
}

impl Default for Faults {
    /// No faults.
    fn default() -> Self {
        Self {
            loss: 0.0,
            delay_s: 0.0,
            jitter_s: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
            corrupt: 0.0,
            blackout: None,
            link_down_after: None,
            from_frame: 0,
            process_data_only: true,
            seed: 1,
        }
    }
}

impl Faults {
    /// Whether the plan changes anything.
    pub fn is_none(&self) -> bool {
        *self
            == Self {
                seed: self.seed,
                process_data_only: self.process_data_only,
                ..Self::default()
            }
    }
}

/// What an [`Injector`] did, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Injected {
    /// Replies the plan applied to (from `from_frame` on).
    pub frames: u64,
    /// Lost (by probability, blackout or link down).
    pub lost: u64,
    /// Sent twice.
    pub duplicated: u64,
    /// Held back behind the next reply.
    pub reordered: u64,
    /// With a flipped header or working-counter byte.
    pub corrupted: u64,
}

/// Applies a [`Faults`] plan frame by frame: the in-process bus and the test relay between
/// two veth pairs share it.
#[derive(Debug)]
pub struct Injector {
    faults: Faults,
    rng: fastrand::Rng,
    held: Option<(Instant, Vec<u8>)>,
    seen: u64,
    injected: Injected,
}

impl Injector {
    /// An injector for `faults`.
    pub fn new(faults: Faults) -> Self {
        Self {
            faults,
            rng: fastrand::Rng::with_seed(faults.seed),
            held: None,
            seen: 0,
            injected: Injected::default(),
        }
    }

    /// What it did so far.
    pub fn injected(&self) -> Injected {
        self.injected
    }

    /// Decides the fate of `frame`, received at `now`: pushes each copy to send, with the
    /// time it is due, onto `out` (none when lost).
    pub fn inject(&mut self, frame: &[u8], now: Instant, out: &mut Vec<(Instant, Vec<u8>)>) {
        let f = self.faults;
        if f.process_data_only && frame.get(FIRST_PDU_COMMAND) != Some(&LRW) {
            out.push((now, frame.to_vec()));
            return;
        }
        let n = self.seen;
        self.seen += 1;
        if n < f.from_frame {
            out.push((now, frame.to_vec()));
            return;
        }
        let n = n - f.from_frame;
        self.injected.frames += 1;
        let blackout = f.blackout.is_some_and(|(a, b)| (a..b).contains(&n));
        let down = f.link_down_after.is_some_and(|a| n >= a);
        if blackout || down || self.chance(f.loss) {
            self.injected.lost += 1;
            return;
        }
        let jitter = if f.jitter_s > 0.0 {
            (self.rng.f64() * 2.0 - 1.0) * f.jitter_s
        } else {
            0.0
        };
        let due = now + Duration::from_secs_f64((f.delay_s + jitter).max(0.0));
        let mut copy = frame.to_vec();
        if self.chance(f.corrupt) {
            self.corrupt(&mut copy);
            self.injected.corrupted += 1;
        }
        let twice = self.chance(f.duplicate);
        if self.held.is_none() && self.chance(f.reorder) {
            self.injected.reordered += 1;
            self.held = Some((due, copy));
            return;
        }
        if twice {
            self.injected.duplicated += 1;
            out.push((due, copy.clone()));
        }
        out.push((due, copy));
        // A held reply goes out right after the one that overtook it.
        if let Some((held_due, held)) = self.held.take() {
            out.push((held_due.max(due), held));
        }
    }

    /// Releases a held-back reply once no other reply has overtaken it within `max_hold`
    /// (so a reorder with nothing behind it becomes a delay, not a loss).
    pub fn release_held(
        &mut self,
        now: Instant,
        max_hold: Duration,
        out: &mut Vec<(Instant, Vec<u8>)>,
    ) {
        if self
            .held
            .as_ref()
            .is_some_and(|(due, _)| now >= *due + max_hold)
        {
            if let Some(h) = self.held.take() {
                out.push((now, h.1));
            }
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.f64() < p
    }

    /// Flips one bit a receiver can check: in the EtherCAT header (length, type) or the
    /// first PDU's command, index or length.
    fn corrupt(&mut self, frame: &mut [u8]) {
        const CHECKED: [usize; 6] = [14, 15, 16, 17, 22, 23];
        let at = CHECKED[self.rng.usize(..CHECKED.len())];
        if let Some(b) = frame.get_mut(at) {
            *b ^= 1 << self.rng.u8(0..8);
        }
    }
}

/// Runs the bus in the calling thread until [`DriveHandle::stop`] is called on the first
/// drive or the master releases the PDU loop (`MainDevice::release_all`). Frames pass
/// through `drives` in order, as along a cable (first = closest to the master).
///
/// # Errors
/// [`SlaveError::Poisoned`] if a drive's lock was poisoned; [`SlaveError::EtherCrab`] if
/// ethercrab refuses to hand over a frame.
pub fn run<'sto>(
    tx: PduTx<'sto>,
    rx: PduRx<'sto>,
    drives: &[DriveHandle],
) -> Result<Released<'sto>, SlaveError> {
    let (tx, replies, _) = run_replies(tx, Replies::new(rx), drives, Faults::default())?;
    Ok((tx, replies.release()))
}

/// [`run`] for a master's [`ethercat_drive::master::Transport::custom`]: replies go through
/// `faults`, then to [`Replies::deliver`] (which counts late, duplicated, foreign and
/// malformed ones). Also ends when [`Replies::exit_requested`]. Returns what the plan did.
///
/// # Errors
/// As [`run`].
pub fn run_replies<'sto>(
    mut tx: PduTx<'sto>,
    mut replies: Replies<'sto>,
    drives: &[DriveHandle],
    faults: Faults,
) -> Result<(PduTx<'sto>, Replies<'sto>, Injected), SlaveError> {
    for (i, d) in drives.iter().enumerate() {
        d.with(|v| v.set_downstream_devices(drives.len() - 1 - i))?;
    }
    let waker = Waker::from(Arc::new(Unpark(thread::current())));
    let mut outbox: Vec<Vec<u8>> = Vec::new();
    let mut injector = (!faults.is_none()).then(|| Injector::new(faults));
    // Replies on their way back, with the time each is due.
    let mut pending: Vec<(Instant, Vec<u8>)> = Vec::new();
    loop {
        tx.replace_waker(&waker);
        if tx.should_exit()
            || replies.exit_requested()
            || drives.first().is_none_or(DriveHandle::stop_requested)
        {
            let injected = injector
                .as_ref()
                .map(Injector::injected)
                .unwrap_or_default();
            return Ok((tx.release(), replies, injected));
        }
        let frames = take_in_queued_order(&mut tx, &mut outbox);
        let sent_any = !frames.is_empty();
        for frame in frames.iter_mut() {
            replies.sent(frame);
            let mut outcome = FrameOutcome::Reply;
            for d in drives {
                outcome = d.process_frame(frame)?;
                if outcome != FrameOutcome::Reply {
                    break;
                }
            }
            if outcome == FrameOutcome::Reply {
                match injector.as_mut() {
                    // The frame was marked sent when it was taken: it is awaited.
                    None => {
                        replies.deliver(frame);
                    }
                    Some(inj) => inj.inject(frame, Instant::now(), &mut pending),
                }
            }
        }
        let now = Instant::now();
        if let Some(inj) = injector.as_mut() {
            inj.release_held(now, Duration::from_millis(5), &mut pending);
        }
        // Due replies in the order they fall due (ties keep their order).
        pending.sort_by_key(|(due, _)| *due);
        let due = pending.iter().take_while(|(d, _)| *d <= now).count();
        for (_, frame) in pending.drain(..due) {
            replies.deliver(&frame);
        }
        if !sent_any {
            for d in drives {
                d.tick()?;
            }
            let park = pending.first().map_or(IDLE_PARK, |(d, _)| {
                d.saturating_duration_since(now).min(IDLE_PARK)
            });
            thread::park_timeout(park);
        }
    }
}

/// Spawns [`run`] in a thread named `virtual-ethercat-bus`.
///
/// # Errors
/// [`SlaveError::Os`] if the thread cannot be created.
pub fn spawn(
    tx: PduTx<'static>,
    rx: PduRx<'static>,
    drives: Vec<DriveHandle>,
) -> Result<JoinHandle<Result<Released<'static>, SlaveError>>, SlaveError> {
    thread::Builder::new()
        .name("virtual-ethercat-bus".into())
        .spawn(move || run(tx, rx, &drives))
        .map_err(|e| SlaveError::Os {
            what: "spawn the virtual bus thread",
            errno: e.raw_os_error().unwrap_or(0),
        })
}
