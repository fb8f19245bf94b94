//! In-process transport: the virtual drive answers ethercrab's frames straight from its
//! `PduTx`/`PduRx` pair, with no socket and no privileges.
//!
//! ```no_run
//! use ethercat_drive::slave::{DriveConfig, DriveHandle, VirtualDrive, inprocess};
//! use ethercat_drive::slave::testing::InertiaPlant;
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

use super::{DriveHandle, FrameOutcome, SlaveError};
use ethercrab::{PduRx, PduTx};
use std::sync::Arc;
use std::task::{Wake, Waker};
use std::thread::{self, JoinHandle, Thread};
use std::time::Duration;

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

/// Runs the bus in the calling thread until [`DriveHandle::stop`] is called on the first
/// drive or the master releases the PDU loop (`MainDevice::release_all`). Frames pass
/// through `drives` in order, as along a cable (first = closest to the master).
///
/// # Errors
/// [`SlaveError::Poisoned`] if a drive's lock was poisoned; [`SlaveError::EtherCrab`] if
/// ethercrab refuses to hand over a frame.
pub fn run<'sto>(
    mut tx: PduTx<'sto>,
    mut rx: PduRx<'sto>,
    drives: &[DriveHandle],
) -> Result<Released<'sto>, SlaveError> {
    for (i, d) in drives.iter().enumerate() {
        d.with(|v| v.set_downstream_devices(drives.len() - 1 - i))?;
    }
    let waker = Waker::from(Arc::new(Unpark(thread::current())));
    let mut buf: Vec<u8> = Vec::with_capacity(1514);
    loop {
        tx.replace_waker(&waker);
        if tx.should_exit() || drives.first().is_none_or(DriveHandle::stop_requested) {
            return Ok((tx.release(), rx.release()));
        }
        let mut sent_any = false;
        while let Some(frame) = tx.next_sendable_frame() {
            sent_any = true;
            frame
                .send_blocking(|data| {
                    buf.clear();
                    buf.extend_from_slice(data);
                    Ok(data.len())
                })
                .map_err(SlaveError::EtherCrab)?;
            let mut outcome = FrameOutcome::Reply;
            for d in drives {
                outcome = d.process_frame(&mut buf)?;
                if outcome != FrameOutcome::Reply {
                    break;
                }
            }
            if outcome == FrameOutcome::Reply {
                deliver(&mut rx, &buf);
            }
        }
        if !sent_any {
            for d in drives {
                d.tick()?;
            }
            thread::park_timeout(IDLE_PARK);
        }
    }
}

/// Hands a reply to ethercrab. The frame is marked sent before `send_blocking` returns, so
/// normally the first attempt succeeds; a reply that races the "sent" mark, or arrives for
/// a frame ethercrab already timed out, is retried briefly and then dropped, as a late frame
/// on a wire would be.
fn deliver(rx: &mut PduRx<'_>, frame: &[u8]) {
    for _ in 0..50 {
        if rx.receive_frame(frame).is_ok() {
            return;
        }
        thread::yield_now();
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
