//! Raw-socket transport: the virtual drive on a Linux network interface (AF_PACKET,
//! EtherType 0x88A4), answering a master on the other end of a cable, a veth pair or a
//! bridge. Needs CAP_NET_RAW (root); without it [`RawSocket::open`] returns
//! [`SlaveError::NotPermitted`] so callers can skip with a clear message.

use super::{DriveHandle, FrameOutcome, SlaveError};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

/// EtherCAT EtherType.
const ETHERTYPE_ETHERCAT: u16 = 0x88A4;
/// How long one receive waits before the drive is ticked (watchdog, real-time plant), ms.
const POLL_MS: i32 = 1;

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

fn os_error(what: &'static str) -> SlaveError {
    match errno() {
        libc::EPERM | libc::EACCES => SlaveError::NotPermitted { what },
        e => SlaveError::Os { what, errno: e },
    }
}

/// An AF_PACKET socket bound to one interface for EtherCAT frames.
#[derive(Debug)]
pub struct RawSocket {
    fd: OwnedFd,
    ifindex: i32,
}

impl RawSocket {
    /// Opens a raw socket on `iface`.
    ///
    /// # Errors
    /// [`SlaveError::NotPermitted`] without CAP_NET_RAW, [`SlaveError::NoSuchInterface`] for
    /// an unknown interface, [`SlaveError::Os`] otherwise.
    pub fn open(iface: &str) -> Result<Self, SlaveError> {
        let name = std::ffi::CString::new(iface).map_err(|_| SlaveError::NoSuchInterface {
            name_len: iface.len(),
        })?;
        // SAFETY: `name` is a valid NUL-terminated string for the duration of the call.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            return Err(SlaveError::NoSuchInterface {
                name_len: iface.len(),
            });
        }
        let proto = ETHERTYPE_ETHERCAT.to_be();
        // SAFETY: plain socket(2) call; the result is checked before use.
        let raw = unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW, i32::from(proto)) };
        if raw < 0 {
            return Err(os_error("open an AF_PACKET socket"));
        }
        // SAFETY: `raw` is a fresh, valid descriptor that nothing else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: sockaddr_ll is plain data; all-zero is a valid starting value.
        let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = proto;
        addr.sll_ifindex = ifindex as i32;
        // SAFETY: `addr` is a valid sockaddr_ll and the length matches it.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&raw const addr).cast::<libc::sockaddr>(),
                std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(os_error("bind the AF_PACKET socket"));
        }
        Ok(Self {
            fd,
            ifindex: ifindex as i32,
        })
    }

    /// Waits up to `timeout_ms` for an incoming frame (frames this host sent are skipped).
    ///
    /// # Errors
    /// [`SlaveError::Os`] if poll or recvfrom fails (EINTR is reported as no frame).
    pub fn recv(&self, buf: &mut [u8], timeout_ms: i32) -> Result<Option<usize>, SlaveError> {
        let mut pfd = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let n = unsafe { libc::poll(&raw mut pfd, 1, timeout_ms) };
        if n < 0 {
            return if errno() == libc::EINTR {
                Ok(None)
            } else {
                Err(os_error("poll the raw socket"))
            };
        }
        if n == 0 {
            return Ok(None);
        }
        // SAFETY: zeroed sockaddr_ll is valid; recvfrom writes at most `len` bytes.
        let mut from: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        let mut len = std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t;
        // SAFETY: `buf` is valid for `buf.len()` bytes, `from`/`len` describe a valid address.
        let got = unsafe {
            libc::recvfrom(
                self.fd.as_raw_fd(),
                buf.as_mut_ptr().cast(),
                buf.len(),
                0,
                (&raw mut from).cast::<libc::sockaddr>(),
                &raw mut len,
            )
        };
        if got < 0 {
            return if errno() == libc::EINTR {
                Ok(None)
            } else {
                Err(os_error("receive from the raw socket"))
            };
        }
        if from.sll_pkttype == libc::PACKET_OUTGOING {
            return Ok(None);
        }
        Ok(Some(got as usize))
    }

    /// Sends one complete Ethernet frame.
    ///
    /// # Errors
    /// [`SlaveError::Os`] if the kernel refuses it.
    pub fn send(&self, frame: &[u8]) -> Result<(), SlaveError> {
        // SAFETY: zeroed sockaddr_ll is valid; fields set below.
        let mut to: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        to.sll_family = libc::AF_PACKET as u16;
        to.sll_protocol = ETHERTYPE_ETHERCAT.to_be();
        to.sll_ifindex = self.ifindex;
        to.sll_halen = 6;
        let k = frame.len().min(6);
        to.sll_addr[..k].copy_from_slice(&frame[..k]);
        // SAFETY: `frame` valid for its length; `to` is a valid sockaddr_ll.
        let rc = unsafe {
            libc::sendto(
                self.fd.as_raw_fd(),
                frame.as_ptr().cast(),
                frame.len(),
                0,
                (&raw const to).cast::<libc::sockaddr>(),
                std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(os_error("send on the raw socket"));
        }
        Ok(())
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
