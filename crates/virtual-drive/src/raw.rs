//! Raw-socket transport: the virtual drive on a Linux network interface (AF_PACKET,
//! EtherType 0x88A4), answering a master on the other end of a cable, a veth pair or a
//! bridge. Needs CAP_NET_RAW (root); without it [`RawSocket::open`] returns
//! [`SlaveError::NotPermitted`] so callers can skip with a clear message.

use crate::{DriveHandle, FrameOutcome, SlaveError};
use ethercat_drive::packet::{OpenError, PacketSocket, Received};

/// How long one receive waits before the drive is ticked (watchdog, real-time plant), ms.
const POLL_MS: i32 = 1;

fn os_error(what: &'static str, e: &std::io::Error) -> SlaveError {
    match e.raw_os_error().unwrap_or(0) {
        libc::EPERM | libc::EACCES => SlaveError::NotPermitted { what },
        errno => SlaveError::Os { what, errno },
    }
}

/// An AF_PACKET socket bound to one interface for EtherCAT frames.
#[derive(Debug)]
pub struct RawSocket(PacketSocket);

impl RawSocket {
    /// Opens a raw socket on `iface`.
    ///
    /// # Errors
    /// [`SlaveError::NotPermitted`] without CAP_NET_RAW, [`SlaveError::NoSuchInterface`] for
    /// an unknown interface, [`SlaveError::Os`] otherwise.
    pub fn open(iface: &str) -> Result<Self, SlaveError> {
        PacketSocket::open(iface, false)
            .map(Self)
            .map_err(|e| match e {
                OpenError::NoSuchInterface => SlaveError::NoSuchInterface {
                    name_len: iface.len(),
                },
                OpenError::Socket(e) => os_error("open an AF_PACKET socket", &e),
                OpenError::Bind(e) => os_error("bind the AF_PACKET socket", &e),
            })
    }

    /// Waits up to `timeout_ms` for an incoming frame (frames this host sent are skipped).
    ///
    /// # Errors
    /// [`SlaveError::Os`] if poll or recvfrom fails (EINTR is reported as no frame).
    pub fn recv(&self, buf: &mut [u8], timeout_ms: i32) -> Result<Option<usize>, SlaveError> {
        let mut pfd = libc::pollfd {
            fd: self.0.raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let n = unsafe { libc::poll(&raw mut pfd, 1, timeout_ms) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            return if e.kind() == std::io::ErrorKind::Interrupted {
                Ok(None)
            } else {
                Err(os_error("poll the raw socket", &e))
            };
        }
        if n == 0 {
            return Ok(None);
        }
        match self.0.recv(buf, false) {
            Ok(Received::Frame(n)) => Ok(Some(n)),
            Ok(Received::Nothing | Received::Own) => Ok(None),
            Err(e) => Err(os_error("receive from the raw socket", &e)),
        }
    }

    /// Sends one complete Ethernet frame.
    ///
    /// # Errors
    /// [`SlaveError::Os`] if the kernel refuses it.
    pub fn send(&self, frame: &[u8]) -> Result<(), SlaveError> {
        self.0
            .send(frame, false)
            .map_err(|e| os_error("send on the raw socket", &e))
    }
}

/// Serves `drives` (in cable order) on `iface` until [`DriveHandle::stop`] is called on the
/// first one. Returns the number of frames answered.
///
/// # Errors
/// Socket errors as [`RawSocket::open`]/[`RawSocket::recv`]/[`RawSocket::send`];
/// [`SlaveError::Poisoned`].
pub fn serve(iface: &str, drives: &[DriveHandle]) -> Result<u64, SlaveError> {
    let socket = RawSocket::open(iface)?;
    serve_socket(&socket, drives)
}

/// [`serve`] on an already opened socket.
///
/// # Errors
/// As [`serve`].
pub fn serve_socket(socket: &RawSocket, drives: &[DriveHandle]) -> Result<u64, SlaveError> {
    for (i, d) in drives.iter().enumerate() {
        d.with(|v| v.set_downstream_devices(drives.len() - 1 - i))?;
    }
    let mut buf = vec![0u8; 9018];
    let mut answered = 0u64;
    loop {
        if drives.first().is_none_or(DriveHandle::stop_requested) {
            return Ok(answered);
        }
        let Some(n) = socket.recv(&mut buf, POLL_MS)? else {
            for d in drives {
                d.tick()?;
            }
            continue;
        };
        let frame = &mut buf[..n];
        let mut outcome = FrameOutcome::Reply;
        for d in drives {
            outcome = d.process_frame(frame)?;
            if outcome != FrameOutcome::Reply {
                break;
            }
        }
        if outcome == FrameOutcome::Reply {
            socket.send(frame)?;
            answered += 1;
        }
    }
}
