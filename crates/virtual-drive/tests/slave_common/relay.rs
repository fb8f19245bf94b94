//! A fault-injecting frame relay between two veth pairs, for tests over real frames on a
//! kernel without `netem`: master namespace ↔ relay namespace ↔ drive namespace, all made by
//! the test and removed on drop. Frames from the master pass to the drive unchanged; the
//! drive's replies go through an [`Injector`] (the in-process bus's fault plan: loss, delay
//! with jitter, duplicates, reordering, corruption, blackouts) before they reach the master.
#![allow(dead_code)]

use super::net::sh;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use virtual_drive::inprocess::{Faults, Injected, Injector};
use virtual_drive::raw::RawSocket;

/// Three namespaces joined by two veth pairs: `master_if` (in `ns_master`) ↔ `relay_m`,
/// `relay_d` (both in `ns_relay`) ↔ `drive_if` (in `ns_drive`).
pub struct Chain {
    pub ns_master: String,
    pub ns_relay: String,
    pub ns_drive: String,
    pub master_if: String,
    pub relay_m: String,
    pub relay_d: String,
    pub drive_if: String,
}

impl Chain {
    pub fn new(tag: &str) -> Option<Self> {
        let id = std::process::id() % 100_000;
        let c = Self {
            ns_master: format!("fbrm{tag}{id}"),
            ns_relay: format!("fbrr{tag}{id}"),
            ns_drive: format!("fbrd{tag}{id}"),
            master_if: format!("fm{tag}{id}"),
            relay_m: format!("frm{tag}{id}"),
            relay_d: format!("frd{tag}{id}"),
            drive_if: format!("fd{tag}{id}"),
        };
        let ip = |ns: &str, args: &[&str]| {
            let mut v = vec!["ip", "netns", "exec", ns, "ip"];
            v.extend_from_slice(args);
            sh(&v)
        };
        let ok = sh(&["ip", "netns", "add", &c.ns_master])
            && sh(&["ip", "netns", "add", &c.ns_relay])
            && sh(&["ip", "netns", "add", &c.ns_drive])
            && sh(&[
                "ip",
                "link",
                "add",
                &c.master_if,
                "netns",
                &c.ns_master,
                "type",
                "veth",
                "peer",
                "name",
                &c.relay_m,
                "netns",
                &c.ns_relay,
            ])
            && sh(&[
                "ip",
                "link",
                "add",
                &c.relay_d,
                "netns",
                &c.ns_relay,
                "type",
                "veth",
                "peer",
                "name",
                &c.drive_if,
                "netns",
                &c.ns_drive,
            ])
            && ip(&c.ns_master, &["link", "set", &c.master_if, "up"])
            && ip(&c.ns_relay, &["link", "set", &c.relay_m, "up"])
            && ip(&c.ns_relay, &["link", "set", &c.relay_d, "up"])
            && ip(&c.ns_drive, &["link", "set", &c.drive_if, "up"]);
        if ok { Some(c) } else { None }
    }

    /// Takes the relay's master-side link down: the master's frames go nowhere.
    pub fn cut(&self) -> bool {
        sh(&[
            "ip",
            "netns",
            "exec",
            &self.ns_relay,
            "ip",
            "link",
            "set",
            &self.relay_m,
            "down",
        ])
    }
}

impl Drop for Chain {
    fn drop(&mut self) {
        // Removing a namespace removes the veth ends in it, and with them their peers.
        for ns in [&self.ns_master, &self.ns_relay, &self.ns_drive] {
            sh(&["ip", "netns", "del", ns]);
        }
    }
}

/// The relay's two threads; [`Relay::finish`] stops them and returns what the plan did.
pub struct Relay {
    stop: Arc<AtomicBool>,
    forward: JoinHandle<Result<(), String>>,
    back: JoinHandle<Result<Injected, String>>,
}

fn join_ns(ns: &str) -> Result<(), String> {
    let path = format!("/var/run/netns/{ns}");
    let f = std::fs::File::open(&path).map_err(|e| format!("open {path}: {e}"))?;
    // SAFETY: setns on a valid namespace fd; affects only the calling thread.
    let rc = unsafe { libc::setns(std::os::fd::AsRawFd::as_raw_fd(&f), libc::CLONE_NEWNET) };
    if rc != 0 {
        return Err(format!("setns: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

impl Relay {
    /// Starts relaying on `chain` with `faults` on the replies. Returns once both sockets
    /// are open.
    pub fn start(chain: &Chain, faults: Faults) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
        let spawn_sockets =
            |ns: String, a: String, b: String| -> Result<(RawSocket, RawSocket), String> {
                join_ns(&ns)?;
                let ra = RawSocket::open(&a).map_err(|e| e.to_string())?;
                let rb = RawSocket::open(&b).map_err(|e| e.to_string())?;
                Ok((ra, rb))
            };
        let (ns, m, d) = (
            chain.ns_relay.clone(),
            chain.relay_m.clone(),
            chain.relay_d.clone(),
        );
        let s = Arc::clone(&stop);
        let ready = ready_tx.clone();
        let forward = std::thread::spawn(move || {
            let (from_master, to_drive) = spawn_sockets(ns, m, d)?;
            let _ = ready.send(());
            let mut buf = [0u8; 1600];
            while !s.load(Ordering::Relaxed) {
                // Errors while a link is down are expected in the link-loss test.
                if let Ok(Some(n)) = from_master.recv(&mut buf, 1) {
                    let _ = to_drive.send(&buf[..n]);
                }
            }
            Ok(())
        });
        let (ns, m, d) = (
            chain.ns_relay.clone(),
            chain.relay_m.clone(),
            chain.relay_d.clone(),
        );
        let s = Arc::clone(&stop);
        let back = std::thread::spawn(move || {
            let (to_master, from_drive) = spawn_sockets(ns, m, d)?;
            let _ = ready_tx.send(());
            // Delays of a few ms must hold to a fraction of a ms on a loaded machine.
            let param = libc::sched_param { sched_priority: 20 };
            // SAFETY: valid policy and parameter for the calling thread; a refusal is fine.
            let _ = unsafe {
                libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
            };
            let mut injector = Injector::new(faults);
            let mut pending: Vec<(Instant, Vec<u8>)> = Vec::new();
            let mut buf = [0u8; 1600];
            while !s.load(Ordering::Relaxed) {
                let wait = if pending.is_empty() { 1 } else { 0 };
                if let Ok(Some(n)) = from_drive.recv(&mut buf, wait) {
                    injector.inject(&buf[..n], Instant::now(), &mut pending);
                }
                let now = Instant::now();
                injector.release_held(now, Duration::from_millis(5), &mut pending);
                pending.sort_by_key(|(due, _)| *due);
                let due = pending.iter().take_while(|(d, _)| *d <= now).count();
                for (_, frame) in pending.drain(..due) {
                    let _ = to_master.send(&frame);
                }
                if !pending.is_empty() {
                    std::thread::sleep(Duration::from_micros(50));
                }
            }
            Ok(injector.injected())
        });
        let _ = ready_rx.recv();
        let _ = ready_rx.recv();
        Self {
            stop,
            forward,
            back,
        }
    }

    /// Stops both threads; what the fault plan did.
    pub fn finish(self) -> Injected {
        self.stop.store(true, Ordering::Relaxed);
        self.forward.join().unwrap().unwrap();
        self.back.join().unwrap().unwrap()
    }
}
