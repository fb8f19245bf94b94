//! Where the master's frames go: a raw AF_PACKET socket on a network interface (ethercrab's
//! io_uring or blocking std loop), or a caller-supplied loop over ethercrab's public
//! `PduTx`/`PduRx` (the virtual drive in-process, with no socket and no privileges).

use crate::error::Error;
use ethercrab::{PduRx, PduTx};
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

/// A TX/RX loop supplied by the caller (e.g. the virtual drive's in-process bus,
/// `slave::inprocess::run`). It must return once `PduTx::should_exit` is true.
pub type TxRxFn = Box<dyn FnOnce(PduTx<'static>, PduRx<'static>) -> Result<(), String> + Send>;

enum Kind {
    RawSocket { interface: String, io_uring: bool },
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
            Kind::RawSocket {
                interface,
                io_uring,
            } => write!(f, "raw socket on {interface} (io_uring: {io_uring})"),
            Kind::Custom(_) => f.write_str("caller-supplied TX/RX loop"),
        }
    }
}

impl Transport {
    /// Raw EtherType 0x88A4 socket on `interface`, sent and received by ethercrab's blocking
    /// io_uring loop in its own thread. Needs CAP_NET_RAW.
    pub fn raw_socket(interface: &str) -> Self {
        Self {
            kind: Kind::RawSocket {
                interface: interface.to_owned(),
                io_uring: true,
            },
            fifo_priority: None,
        }
    }

    /// Like [`Transport::raw_socket`] with ethercrab's portable std loop instead of io_uring
    /// (for kernels or sandboxes without io_uring).
    pub fn raw_socket_without_io_uring(interface: &str) -> Self {
        Self {
            kind: Kind::RawSocket {
                interface: interface.to_owned(),
                io_uring: false,
            },
            fifo_priority: None,
        }
    }

    /// A caller-supplied TX/RX loop, run in the TX/RX thread (see [`TxRxFn`]): the in-process
    /// virtual drive is `Transport::custom(move |tx, rx| inprocess::run(tx, rx, &drives)…)`.
    pub fn custom(
        f: impl FnOnce(PduTx<'static>, PduRx<'static>) -> Result<(), String> + Send + 'static,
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

    /// Checks what can be checked before starting (interface exists, raw socket permitted).
    fn preflight(&self) -> Result<(), Error> {
        match &self.kind {
            Kind::RawSocket { interface, .. } => check_raw_socket(interface),
            Kind::Custom(_) => Ok(()),
        }
    }

    /// Starts the TX/RX thread. It ends when the master releases the PDU loop.
    pub(crate) fn spawn(self, tx: PduTx<'static>, rx: PduRx<'static>) -> Result<TxRxThread, Error> {
        self.preflight()?;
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
            Kind::RawSocket {
                interface,
                io_uring: true,
            } => builder.spawn(move || {
                set_priority();
                let r = ethercrab::std::tx_rx_task_io_uring(&interface, tx, rx)
                    .map(|_| ())
                    .map_err(|e| format!("io_uring TX/RX on {interface}: {e}"));
                let _ = done_tx.send(r);
            }),
            Kind::RawSocket {
                interface,
                io_uring: false,
            } => builder.spawn(move || {
                set_priority();
                let r = match ethercrab::std::tx_rx_task(&interface, tx, rx) {
                    Ok(fut) => futures_lite::future::block_on(fut)
                        .map(|_| ())
                        .map_err(|e| format!("TX/RX on {interface}: {e}")),
                    Err(e) => Err(format!("TX/RX on {interface}: {e}")),
                };
                let _ = done_tx.send(r);
            }),
            Kind::Custom(f) => builder.spawn(move || {
                set_priority();
                let r = f(tx, rx);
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
}

impl TxRxThread {
    /// The thread's result if it has already ended: `Some(Ok)` after a clean release,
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

    /// Waits up to `timeout` for the thread to end after the PDU loop was released: `Ok` when
    /// it ended cleanly, `Err(Some(message))` when it failed, `Err(None)` when it did not end
    /// in time — a thread blocked on a frame that never comes back (link loss) is left
    /// detached — it holds only leaked, static storage.
    pub(crate) fn join(mut self, timeout: Duration) -> Result<(), Option<String>> {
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

/// Opens and closes a raw 0x88A4 socket bound to `interface`, so a missing interface or a
/// missing CAP_NET_RAW is reported clearly before the bus is touched.
fn check_raw_socket(interface: &str) -> Result<(), Error> {
    let name = std::ffi::CString::new(interface).map_err(|_| Error::InvalidInterface {
        reason: "interface name contains a NUL byte",
    })?;
    // SAFETY: `name` is a valid NUL-terminated string for the duration of the call.
    let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
    if index == 0 {
        return Err(Error::InvalidInterface {
            reason: "no network interface with this name",
        });
    }
    let proto = (0x88A4u16).to_be() as libc::c_int;
    // SAFETY: plain socket(2) call; the returned descriptor is closed below.
    let fd = unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW, proto) };
    if fd < 0 {
        let err = std::io::Error::last_os_error();
        return Err(Error::Os {
            what: "opening a raw EtherCAT socket (needs root or CAP_NET_RAW)",
            kind: err.kind(),
        });
    }
    // SAFETY: `fd` is a descriptor this function owns.
    unsafe { libc::close(fd) };
    Ok(())
}
