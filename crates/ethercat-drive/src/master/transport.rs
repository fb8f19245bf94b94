//! Where the master's frames go: a raw AF_PACKET socket on a network interface, or a
//! caller-supplied loop over ethercrab's public `PduTx` and this module's [`Replies`] (the
//! virtual drive in process, with no socket and no privileges).
//!
//! Hand-written TX/RX loop, not ethercrab's `tx_rx_task_io_uring` or `tx_rx_task`: both end on
//! the first reply ethercrab refuses (`receive_frame` answers `PduError::InvalidIndex` for a
//! reply whose slot the master already released at its deadline, `PduError::Decode` for an
//! index no slot holds), and the io_uring loop also blocks in `submit_and_wait` until every
//! frame it sent has an answer — so one lost or late frame ends the bus and leaves the master
//! unable to send the stop sequence. This loop never waits for a reply: it polls the socket
//! and an eventfd (ethercrab's TX waker) with a short timeout, hands each reply to
//! [`Replies::deliver`], which sorts what ethercrab refuses into late, duplicated, foreign
//! and malformed frames and counts each kind, and keeps running until the master tells it
//! to end. Frames that waited together leave in the order they were queued
//! ([`take_in_queued_order`]). A failed send (link down) is counted and the frame lost (the
//! master gives it up at its deadline); sending resumes after a pause, never fatal.

use crate::error::Error;
use crate::packet::{OpenError, PacketSocket, Received};
use ethercrab::{PduRx, PduTx};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::task::{Wake, Waker};
use std::thread;
use std::time::{Duration, Instant};

/// A TX/RX loop supplied by the caller (e.g. the virtual drive's in-process bus,
/// `virtual_drive::inprocess::run_replies`). It must return once `PduTx::should_exit` or
/// [`Replies::exit_requested`] is true, and hand every frame that comes back to
/// [`Replies::deliver`].
pub type TxRxFn = Box<dyn FnOnce(PduTx<'static>, Replies<'static>) -> Result<(), String> + Send>;

/// Upper bounds of the reply round-trip histogram in [`FrameCounts::rtt_hist`], µs (the last
/// bucket holds everything slower).
pub const RTT_BUCKETS_US: [u64; 8] = [250, 500, 1000, 2000, 5000, 10_000, 20_000, u64::MAX];

/// What the TX/RX loop saw, frame by frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameCounts {
    /// Frames sent.
    pub sent: u64,
    /// Replies matched to a frame in flight.
    pub replies: u64,
    /// Replies to a frame the master had already given up (past its deadline), discarded.
    pub late: u64,
    /// Second and further replies to a frame already answered, discarded.
    pub duplicates: u64,
    /// EtherCAT frames matching no frame this master sent, discarded.
    pub foreign: u64,
    /// Frames that could not be parsed as an EtherCAT reply (corrupted, truncated), discarded.
    pub malformed: u64,
    /// Sends the interface refused (link down, interface gone).
    pub send_errors: u64,
    /// Receive errors of the socket.
    pub receive_errors: u64,
    /// Longest round trip of a matched reply, µs (sent by this loop → received by it).
    pub rtt_max_us: u64,
    /// Matched replies by round trip, bucket `i` up to [`RTT_BUCKETS_US`]`[i]`.
    pub rtt_hist: [u64; 8],
}

impl FrameCounts {
    /// Replies discarded for any reason.
    pub const fn discarded(&self) -> u64 {
        self.late + self.duplicates + self.foreign + self.malformed
    }
}

/// The counters shared between the TX/RX thread and the master.
#[derive(Debug, Default)]
pub(crate) struct Shared {
    exit: AtomicBool,
    sent: AtomicU64,
    replies: AtomicU64,
    late: AtomicU64,
    duplicates: AtomicU64,
    foreign: AtomicU64,
    malformed: AtomicU64,
    send_errors: AtomicU64,
    receive_errors: AtomicU64,
    rtt_max_us: AtomicU64,
    rtt_hist: [AtomicU64; 8],
}

impl Shared {
    pub(crate) fn snapshot(&self) -> FrameCounts {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        FrameCounts {
            sent: l(&self.sent),
            replies: l(&self.replies),
            late: l(&self.late),
            duplicates: l(&self.duplicates),
            foreign: l(&self.foreign),
            malformed: l(&self.malformed),
            send_errors: l(&self.send_errors),
            receive_errors: l(&self.receive_errors),
            rtt_max_us: l(&self.rtt_max_us),
            rtt_hist: core::array::from_fn(|i| l(&self.rtt_hist[i])),
        }
    }

    pub(crate) fn request_exit(&self) {
        self.exit.store(true, Ordering::Release);
    }
}

fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// What [`Replies::deliver`] made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyKind {
    /// Matched to a frame in flight and handed to ethercrab.
    Matched,
    /// A reply to a frame the master gave up at its deadline.
    Late,
    /// A further reply to a frame already answered.
    Duplicate,
    /// Not a reply to anything this master sent (or a frame it sent itself, seen again).
    Foreign,
    /// Not parseable as an EtherCAT frame.
    Malformed,
}

/// Per PDU index (the EtherCAT datagram index ethercrab gives each frame's first PDU): never
/// sent, sent and awaited, answered.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Slot {
    Never,
    Awaiting(Instant),
    Answered,
}

/// ethercrab's `PduRx` with the bookkeeping that tells a late reply from a duplicate or a
/// foreign frame, and the counters of every kind.
pub struct Replies<'sto> {
    rx: PduRx<'sto>,
    slots: [Slot; 256],
    shared: Arc<Shared>,
}

/// Offset of the first PDU's index in an Ethernet II frame carrying EtherCAT (14 bytes of
/// Ethernet header, 2 of EtherCAT header, 1 of command).
const FIRST_PDU_INDEX: usize = 17;

impl<'sto> Replies<'sto> {
    /// Wraps `rx` with fresh counters.
    pub fn new(rx: PduRx<'sto>) -> Self {
        Self::with_shared(rx, Arc::default())
    }

    pub(crate) fn with_shared(rx: PduRx<'sto>, shared: Arc<Shared>) -> Self {
        Self {
            rx,
            slots: [Slot::Never; 256],
            shared,
        }
    }

    /// Records that `frame` (a complete Ethernet frame from `SendableFrame::send_blocking`)
    /// is on its way.
    pub fn sent(&mut self, frame: &[u8]) {
        bump(&self.shared.sent);
        if let Some(&i) = frame.get(FIRST_PDU_INDEX) {
            self.slots[usize::from(i)] = Slot::Awaiting(Instant::now());
        }
    }

    /// Records a send the interface refused.
    pub fn send_failed(&mut self) {
        bump(&self.shared.send_errors);
    }

    /// Records a receive error of the socket.
    pub fn receive_failed(&mut self) {
        bump(&self.shared.receive_errors);
    }

    /// Hands a received Ethernet frame to ethercrab; one that no frame in flight awaits is
    /// discarded and counted by kind. Never fails: nothing a peer sends can end the loop.
    pub fn deliver(&mut self, frame: &[u8]) -> ReplyKind {
        use ethercrab::error::{Error as E, PduError};
        let index = frame.get(FIRST_PDU_INDEX).copied();
        let kind = match self.rx.receive_frame(frame) {
            Ok(ethercrab::ReceiveAction::Processed) => {
                if let Some(i) = index {
                    if let Slot::Awaiting(t) = self.slots[usize::from(i)] {
                        self.record_rtt(t.elapsed());
                    }
                    self.slots[usize::from(i)] = Slot::Answered;
                }
                ReplyKind::Matched
            }
            Ok(ethercrab::ReceiveAction::Ignored) => ReplyKind::Foreign,
            // No slot awaits this index (Decode: no slot holds it; InvalidIndex: its slot was
            // released at the deadline or already answered).
            Err(E::Pdu(PduError::Decode | PduError::InvalidIndex(_))) => {
                match index.map(|i| self.slots[usize::from(i)]) {
                    Some(Slot::Answered) => ReplyKind::Duplicate,
                    Some(Slot::Awaiting(_)) => {
                        // Answered now, if late: a second copy is a duplicate.
                        if let Some(i) = index {
                            self.slots[usize::from(i)] = Slot::Answered;
                        }
                        ReplyKind::Late
                    }
                    _ => ReplyKind::Foreign,
                }
            }
            Err(_) => ReplyKind::Malformed,
        };
        bump(match kind {
            ReplyKind::Matched => &self.shared.replies,
            ReplyKind::Late => &self.shared.late,
            ReplyKind::Duplicate => &self.shared.duplicates,
            ReplyKind::Foreign => &self.shared.foreign,
            ReplyKind::Malformed => &self.shared.malformed,
        });
        kind
    }

    fn record_rtt(&self, rtt: Duration) {
        let us = u64::try_from(rtt.as_micros()).unwrap_or(u64::MAX);
        self.shared.rtt_max_us.fetch_max(us, Ordering::Relaxed);
        let b = RTT_BUCKETS_US.iter().position(|&ub| us <= ub).unwrap_or(7);
        bump(&self.shared.rtt_hist[b]);
    }

    /// Whether the master asked the loop to end (it has stopped and needs no more frames).
    pub fn exit_requested(&self) -> bool {
        self.shared.exit.load(Ordering::Acquire) || self.rx.should_exit()
    }

    /// The counters so far.
    pub fn counts(&self) -> FrameCounts {
        self.shared.snapshot()
    }

    /// Gives back the `PduRx` (released for reuse).
    pub fn release(self) -> PduRx<'sto> {
        self.rx.release()
    }
}

enum Kind {
    RawSocket { interface: String },
    Custom(TxRxFn),
}

/// The frame transport of a [`super::Master`].
pub struct Transport {
    kind: Kind,
    fifo_priority: Option<i32>,
}

impl core::fmt::Debug for Transport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match &self.kind {
            Kind::RawSocket { interface } => write!(f, "raw socket on {interface}"),
            Kind::Custom(_) => f.write_str("caller-supplied TX/RX loop"),
        }
    }
}

impl Transport {
    /// Raw EtherType 0x88A4 socket on `interface`, sent and received by this module's loop in
    /// its own thread (see the module docs). Needs CAP_NET_RAW.
    pub fn raw_socket(interface: &str) -> Self {
        Self {
            kind: Kind::RawSocket {
                interface: interface.to_owned(),
            },
            fifo_priority: None,
        }
    }

    /// A caller-supplied TX/RX loop, run in the TX/RX thread (see [`TxRxFn`]): the in-process
    /// virtual drive is
    /// `Transport::custom(move |tx, replies| inprocess::run_replies(tx, replies, &drives, faults)…)`.
    pub fn custom(
        f: impl FnOnce(PduTx<'static>, Replies<'static>) -> Result<(), String> + Send + 'static,
    ) -> Self {
        Self {
            kind: Kind::Custom(Box::new(f)),
            fifo_priority: None,
        }
    }

    /// Runs the TX/RX thread at SCHED_FIFO `priority` (1–99) when permitted: a frame must not
    /// wait behind ordinary threads any more than the loop that sends it. Not permitted → the
    /// thread runs normally ([`super::Master::txrx_priority_granted`] tells).
    #[must_use]
    pub fn with_fifo_priority(mut self, priority: i32) -> Self {
        self.fifo_priority = Some(priority.clamp(1, 99));
        self
    }

    /// Checks what can be checked before starting (interface exists, raw socket permitted),
    /// so that a mistyped interface is reported before anything else is set up.
    ///
    /// # Errors
    /// [`Error::InvalidInterface`] or the OS error of opening the socket.
    pub fn preflight(&self) -> Result<(), Error> {
        match &self.kind {
            Kind::RawSocket { interface } => open_socket(interface).map(drop),
            Kind::Custom(_) => Ok(()),
        }
    }

    /// Starts the TX/RX thread. It ends when the master asks it to ([`TxRxThread::join`]).
    pub(crate) fn spawn(self, tx: PduTx<'static>, rx: PduRx<'static>) -> Result<TxRxThread, Error> {
        self.preflight()?;
        let shared = Arc::new(Shared::default());
        let replies = Replies::with_shared(rx, Arc::clone(&shared));
        let (done_tx, done_rx) = mpsc::channel::<Result<(), String>>();
        let (prio_tx, prio_rx) = mpsc::channel::<bool>();
        let priority = self.fifo_priority;
        let set_priority = move || {
            let granted = priority.is_some_and(|p| {
                let param = libc::sched_param { sched_priority: p };
                // SAFETY: valid policy and parameter; pid 0 is the calling thread.
                unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
            });
            let _ = prio_tx.send(granted);
        };
        let builder = thread::Builder::new().name("ethercat-txrx".into());
        let spawned = match self.kind {
            Kind::RawSocket { interface } => builder.spawn(move || {
                set_priority();
                let r = raw_loop(&interface, tx, replies)
                    .map_err(|e| format!("TX/RX on {interface}: {e}"));
                let _ = done_tx.send(r);
            }),
            Kind::Custom(f) => builder.spawn(move || {
                set_priority();
                let r = f(tx, replies);
                let _ = done_tx.send(r);
            }),
        };
        let handle = spawned.map_err(|e| Error::Os {
            what: "spawning the EtherCAT TX/RX thread",
            kind: e.kind(),
        })?;
        Ok(TxRxThread {
            handle: Some(handle),
            done: done_rx,
            fifo_granted: prio_rx.recv().unwrap_or(false),
            shared,
        })
    }
}

/// The running TX/RX thread.
#[derive(Debug)]
pub(crate) struct TxRxThread {
    handle: Option<thread::JoinHandle<()>>,
    done: mpsc::Receiver<Result<(), String>>,
    /// Whether the requested SCHED_FIFO priority was granted.
    pub(crate) fifo_granted: bool,
    shared: Arc<Shared>,
}

impl TxRxThread {
    /// The thread's result if it has already ended: `Some(Ok)` after a clean end,
    /// `Some(Err(message))` when it failed (socket could not be opened, …).
    pub(crate) fn poll(&self) -> Option<Result<(), String>> {
        self.done.try_recv().ok()
    }

    /// An early failure of the thread, if it already ended.
    pub(crate) fn early_error(&self) -> Option<String> {
        match self.poll() {
            Some(Err(e)) => Some(e),
            Some(Ok(())) => Some("the TX/RX thread ended".into()),
            None => None,
        }
    }

    /// The frame counters so far.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.shared.snapshot()
    }

    /// Asks the thread to end and waits up to `timeout`: `Ok` when it ended cleanly,
    /// `Err(Some(message))` when it failed, `Err(None)` when it did not end in time (it is
    /// left detached; it holds only leaked, static storage).
    pub(crate) fn join(mut self, timeout: Duration) -> Result<(), Option<String>> {
        self.shared.request_exit();
        let r = match self.done.recv_timeout(timeout) {
            Ok(r) => r.map_err(Some),
            Err(_) => return Err(None),
        };
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        r
    }
}

/// Longest wait of the loop in `poll`, so an exit request is seen promptly.
const POLL_MS: i32 = 2;
/// Pause after a refused send before frames are offered to the interface again.
const SEND_BACKOFF: Duration = Duration::from_millis(1);

/// Takes every frame ethercrab has waiting (marking each sent) and returns copies of them in
/// the order the master queued them, for a TX/RX loop to send (or, in process, to answer in
/// place; `outbox` keeps the buffers from one call to the next: no allocation once it has
/// grown).
///
/// ethercrab offers the frames waiting in its slots lowest slot first and reuses the slots
/// round-robin, so after the TX/RX thread was held up (a busy host) a newer frame can sit in a
/// lower slot than an older one and would leave first: the drive would apply an old torque
/// after a newer one. The copies are ordered by their first PDU's index, which ethercrab
/// numbers in sequence (a u8 that wraps; the frames in flight span far less than half its
/// range).
pub fn take_in_queued_order<'o>(
    tx: &mut PduTx<'_>,
    outbox: &'o mut Vec<Vec<u8>>,
) -> &'o mut [Vec<u8>] {
    let mut taken = 0;
    while let Some(frame) = tx.next_sendable_frame() {
        if outbox.len() == taken {
            outbox.push(Vec::with_capacity(128));
        }
        let copy = &mut outbox[taken];
        let r = frame.send_blocking(|data| {
            copy.clear();
            copy.extend_from_slice(data);
            Ok(data.len())
        });
        taken += usize::from(r.is_ok());
    }
    let ready = &mut outbox[..taken];
    let base = ready
        .first()
        .and_then(|f| f.get(FIRST_PDU_INDEX))
        .map_or(0, |&i| i.wrapping_sub(128));
    ready.sort_by_key(|f| f.get(FIRST_PDU_INDEX).map_or(0, |&i| i.wrapping_sub(base)));
    ready
}

/// The non-blocking raw socket of the TX/RX loop, its failures as the master's errors.
fn open_socket(interface: &str) -> Result<PacketSocket, Error> {
    PacketSocket::open(interface, true).map_err(|e| match e {
        OpenError::NoSuchInterface => Error::InvalidInterface {
            reason: "no network interface with this name",
        },
        OpenError::Socket(e) => Error::Os {
            what: "opening a raw EtherCAT socket (needs root or CAP_NET_RAW)",
            kind: e.kind(),
        },
        OpenError::Bind(e) => Error::Os {
            what: "binding the raw EtherCAT socket",
            kind: e.kind(),
        },
    })
}

/// ethercrab's TX waker: makes the loop's eventfd readable so `poll` returns at once.
struct EventFdWake(OwnedFd);

impl Wake for EventFdWake {
    fn wake(self: Arc<Self>) {
        self.wake_by_ref();
    }
    fn wake_by_ref(self: &Arc<Self>) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to an eventfd this struct owns.
        let _ = unsafe { libc::write(self.0.as_raw_fd(), (&raw const one).cast(), 8) };
    }
}

/// The TX/RX loop on a raw socket (see the module docs).
fn raw_loop(
    interface: &str,
    mut tx: PduTx<'static>,
    mut replies: Replies<'static>,
) -> Result<(), String> {
    let socket = open_socket(interface).map_err(|e| e.to_string())?;
    // SAFETY: plain eventfd(2) call; the result is checked before use.
    let efd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
    if efd < 0 {
        return Err(format!("eventfd: {}", std::io::Error::last_os_error()));
    }
    // SAFETY: `efd` is a fresh descriptor nothing else owns.
    let wake = Arc::new(EventFdWake(unsafe { OwnedFd::from_raw_fd(efd) }));
    let waker = Waker::from(Arc::clone(&wake));
    let mut buf = [0u8; 1600];
    let mut send_paused_until: Option<Instant> = None;
    let mut outbox: Vec<Vec<u8>> = Vec::new();
    loop {
        tx.replace_waker(&waker);
        if tx.should_exit() || replies.exit_requested() {
            return Ok(());
        }
        if send_paused_until.is_none_or(|t| Instant::now() >= t) {
            send_paused_until = None;
            for frame in take_in_queued_order(&mut tx, &mut outbox).iter() {
                replies.sent(frame);
                if socket.send(frame, true).is_err() {
                    // The frame is lost (the master gives it up at its deadline); offering
                    // the next at once would spin while the link is down.
                    replies.send_failed();
                    send_paused_until = Some(Instant::now() + SEND_BACKOFF);
                    break;
                }
            }
        }
        let mut receive_error = false;
        loop {
            match socket.recv(&mut buf, true) {
                Ok(Received::Nothing) => break,
                Ok(Received::Own | Received::Frame(0)) => {}
                Ok(Received::Frame(n)) => {
                    replies.deliver(&buf[..n]);
                }
                Err(_) => {
                    replies.receive_failed();
                    receive_error = true;
                    break;
                }
            }
        }
        let mut fds = [
            libc::pollfd {
                fd: socket.raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            },
            libc::pollfd {
                fd: wake.0.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            },
        ];
        // A failing socket (interface down or gone) stays "ready": wait the full timeout.
        let timeout = if receive_error || send_paused_until.is_some() {
            1
        } else {
            POLL_MS
        };
        if receive_error {
            thread::sleep(Duration::from_millis(1));
        } else {
            // SAFETY: two valid pollfds.
            let _ = unsafe { libc::poll(fds.as_mut_ptr(), 2, timeout) };
        }
        if fds[1].revents & libc::POLLIN != 0 {
            let mut v: u64 = 0;
            // SAFETY: reads 8 bytes into a valid u64 from the eventfd.
            let _ = unsafe { libc::read(wake.0.as_raw_fd(), (&raw mut v).cast(), 8) };
        }
    }
}
