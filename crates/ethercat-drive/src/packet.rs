//! The raw AF_PACKET socket for EtherCAT frames (EtherType 0x88A4) that both the master's
//! TX/RX loop and the virtual drive use. Hand-written on `libc`: no crate offers a bound
//! AF_PACKET socket for one EtherType with the outgoing-frame filter both ends need.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// EtherCAT EtherType.
pub const ETHERTYPE_ETHERCAT: u16 = 0x88A4;

/// Why [`PacketSocket::open`] failed.
#[derive(Debug)]
pub enum OpenError {
    /// No interface of this name (or a name with a NUL byte).
    NoSuchInterface,
    /// socket(2) failed (without CAP_NET_RAW: EPERM).
    Socket(std::io::Error),
    /// bind(2) failed.
    Bind(std::io::Error),
}

/// What one receive got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// Nothing waiting (non-blocking) or interrupted by a signal.
    Nothing,
    /// A frame this host sent itself, seen on the way out.
    Own,
    /// A frame of this many bytes in the buffer.
    Frame(usize),
}

/// An AF_PACKET socket bound to one interface for EtherCAT frames.
#[derive(Debug)]
pub struct PacketSocket {
    fd: OwnedFd,
    ifindex: i32,
}

impl PacketSocket {
    /// Opens a socket bound to `interface`, non-blocking if asked.
    pub fn open(interface: &str, nonblocking: bool) -> Result<Self, OpenError> {
        let name = std::ffi::CString::new(interface).map_err(|_| OpenError::NoSuchInterface)?;
        // SAFETY: `name` is a valid NUL-terminated string for the duration of the call.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            return Err(OpenError::NoSuchInterface);
        }
        let proto = ETHERTYPE_ETHERCAT.to_be();
        let flags =
            libc::SOCK_RAW | libc::SOCK_CLOEXEC | if nonblocking { libc::SOCK_NONBLOCK } else { 0 };
        // SAFETY: plain socket(2) call; the result is checked before use.
        let raw = unsafe { libc::socket(libc::AF_PACKET, flags, i32::from(proto)) };
        if raw < 0 {
            return Err(OpenError::Socket(std::io::Error::last_os_error()));
        }
        // SAFETY: `raw` is a fresh, valid descriptor that nothing else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let ifindex = ifindex as i32;
        // SAFETY: sockaddr_ll is plain data; all-zero is a valid starting value.
        let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = proto;
        addr.sll_ifindex = ifindex;
        // SAFETY: `addr` is a valid sockaddr_ll and the length matches it.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&raw const addr).cast::<libc::sockaddr>(),
                std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(OpenError::Bind(std::io::Error::last_os_error()));
        }
        Ok(Self { fd, ifindex })
    }

    /// The descriptor, for poll(2).
    pub fn raw_fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }

    /// Receives one frame into `buf` without waiting beyond what the socket's mode says
    /// (`MSG_DONTWAIT` when `dont_wait`).
    pub fn recv(&self, buf: &mut [u8], dont_wait: bool) -> std::io::Result<Received> {
        // SAFETY: zeroed sockaddr_ll is valid; recvfrom writes at most `len` bytes.
        let mut from: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        let mut len = std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t;
        // SAFETY: `buf` is valid for `buf.len()` bytes, `from`/`len` describe a valid address.
        let got = unsafe {
            libc::recvfrom(
                self.fd.as_raw_fd(),
                buf.as_mut_ptr().cast(),
                buf.len(),
                if dont_wait { libc::MSG_DONTWAIT } else { 0 },
                (&raw mut from).cast::<libc::sockaddr>(),
                &raw mut len,
            )
        };
        if got < 0 {
            let e = std::io::Error::last_os_error();
            return match e.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted => {
                    Ok(Received::Nothing)
                }
                _ => Err(e),
            };
        }
        if from.sll_pkttype == libc::PACKET_OUTGOING {
            return Ok(Received::Own);
        }
        Ok(Received::Frame(got as usize))
    }

    /// Sends one complete Ethernet frame to the destination MAC its first six bytes name.
    pub fn send(&self, frame: &[u8], dont_wait: bool) -> std::io::Result<()> {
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
                if dont_wait { libc::MSG_DONTWAIT } else { 0 },
                (&raw const to).cast::<libc::sockaddr>(),
                std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }
}
