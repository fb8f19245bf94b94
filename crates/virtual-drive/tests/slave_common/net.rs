//! A veth pair with one end in a network namespace made by the test, and the virtual drive
//! served on that end from a thread that joined the namespace.
#![allow(dead_code)]

use std::process::Command;
use virtual_drive::{DriveHandle, raw};

/// Runs a command, true on success.
pub fn sh(args: &[&str]) -> bool {
    Command::new(args[0])
        .args(&args[1..])
        .status()
        .is_ok_and(|s| s.success())
}

/// Why a veth test cannot run here, if it cannot (needs root and `ip`).
pub fn veth_skip_reason() -> Option<&'static str> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Some("not root (veth and raw sockets need CAP_NET_ADMIN/CAP_NET_RAW)");
    }
    if !sh(&["ip", "-V"]) {
        return Some("the `ip` tool is missing");
    }
    None
}

/// A veth pair with one end in a fresh namespace; removed on drop.
pub struct Veth {
    pub ns: String,
    pub master_end: String,
    pub drive_end: String,
}

impl Veth {
    pub fn new(tag: &str) -> Option<Self> {
        let id = std::process::id() % 100_000;
        let v = Self {
            ns: format!("fbecat{tag}{id}"),
            master_end: format!("fbm{tag}{id}"),
            drive_end: format!("fbd{tag}{id}"),
        };
        let ok = sh(&["ip", "netns", "add", &v.ns])
            && sh(&[
                "ip",
                "link",
                "add",
                &v.master_end,
                "type",
                "veth",
                "peer",
                "name",
                &v.drive_end,
            ])
            && sh(&["ip", "link", "set", &v.drive_end, "netns", &v.ns])
            && sh(&["ip", "link", "set", &v.master_end, "up"])
            && sh(&[
                "ip",
                "netns",
                "exec",
                &v.ns,
                "ip",
                "link",
                "set",
                &v.drive_end,
                "up",
            ]);
        if ok { Some(v) } else { None }
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        sh(&["ip", "link", "del", &self.master_end]);
        sh(&["ip", "netns", "del", &self.ns]);
    }
}

/// Serves `drive` on the namespace's veth end from a thread that joined the namespace.
/// Returns once the socket is open, so the master's first frame is not lost.
pub fn serve_in_namespace(
    veth: &Veth,
    drive: DriveHandle,
) -> std::thread::JoinHandle<Result<u64, String>> {
    let ns_path = format!("/var/run/netns/{}", veth.ns);
    let iface = veth.drive_end.clone();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    let handle = std::thread::spawn(move || {
        let f = std::fs::File::open(&ns_path).map_err(|e| format!("open {ns_path}: {e}"))?;
        // SAFETY: setns on a valid namespace fd; affects only this thread.
        let rc = unsafe { libc::setns(std::os::fd::AsRawFd::as_raw_fd(&f), libc::CLONE_NEWNET) };
        if rc != 0 {
            return Err(format!("setns: {}", std::io::Error::last_os_error()));
        }
        // SOEM waits only 2 ms for most replies; on a loaded machine the server thread must
        // not queue behind compilers. Best effort: ignore a refusal.
        let param = libc::sched_param { sched_priority: 20 };
        // SAFETY: valid policy and parameter for the calling thread.
        let _ =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        let socket = raw::RawSocket::open(&iface).map_err(|e| e.to_string())?;
        let _ = ready_tx.send(());
        raw::serve_socket(&socket, &[drive]).map_err(|e| e.to_string())
    });
    // An error before "ready" drops the sender; `join` then reports it.
    let _ = ready_rx.recv();
    handle
}
