//! `fourbar run` over real Ethernet frames: the master's raw socket on one end of a veth pair,
//! the virtual drive (AF_PACKET) on the other end inside a network namespace the test makes
//! and removes. Real-time loop at 1 kHz, ILC iterations, tracking compared with the pure
//! simulation within quantisation; then the `fourbar run` and `fourbar virtual-drive`
//! commands with their defaults through a fault-injecting relay (loss, delay with jitter,
//! duplicates, reordering, corruption, a 50-ms blackout, link loss). Needs root and `ip`;
//! otherwise the tests print why they are skipped.
#![cfg(test)]

#[path = "../crates/virtual-drive/tests/slave_common/net.rs"]
mod net;
#[path = "../crates/virtual-drive/tests/slave_common/relay.rs"]
mod relay;
#[path = "common/replay.rs"]
mod replay;

use ethercat_drive::master::{Master, MasterConfig, Transport};
use fourbar::config::Config;
use fourbar_cli::rt::{EthercatDrive, RtOptions, SimDrive, controller_for, run_loop};
use fourbar_core::Plant;
use replay::{Recording, Replaying, run_offline};
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};

#[test]
fn ilc_run_over_veth_matches_the_simulation() {
    on_veth(false, false);
}

/// The same with distributed clocks and a drive whose clock runs 500 ppm fast: the loop runs
/// on the drive's SYNC0 over real frames, and the learning is the same.
#[test]
fn dc_ilc_run_over_veth_follows_the_drive_clock() {
    on_veth(true, false);
}

/// The norm-optimal law over real frames: five iterations learn as the simulated drive that
/// quantises like the virtual one, within the quantisation, down to its floor (q/√12).
#[test]
fn norm_optimal_over_veth_learns_as_in_simulation() {
    on_veth(false, true);
}

/// One real-time run at a time: two in parallel on a 2-core machine would make each other's
/// cycles late, which is not what these tests look at.
fn realtime_turn() -> std::sync::MutexGuard<'static, ()> {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn on_veth(dc: bool, norm_optimal: bool) {
    if let Some(why) = net::veth_skip_reason() {
        eprintln!("SKIPPED rt_veth: {why}");
        return;
    }
    let _turn = realtime_turn();
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(1 << 20)
            .spawn_scoped(s, move || run(dc, norm_optimal))
            .unwrap()
            .join()
            .unwrap();
    });
}

fn run(dc: bool, norm_optimal: bool) {
    let mut cfg = Config::default();
    // FOURBAR_VETH_ITERATIONS=20 runs 20 full thesis cycles (60 s at 1 kHz) for the timing
    // figures; by default two shortened cycles (1.2 s each) keep the test near 3 s.
    let long: Option<u32> = std::env::var("FOURBAR_VETH_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok());
    cfg.simulation.iterations = long.unwrap_or(if norm_optimal { 5 } else { 2 });
    if long.is_none() {
        cfg.trajectory.dwell_s = 0.1;
        cfg.trajectory.move_s = 0.4;
    }
    if norm_optimal {
        cfg.ilc.law = fourbar::config::LawKind::NormOptimal;
        cfg.ilc.injection = fourbar::config::Injection::SerialPosition;
    }
    // Built (its loop linearised) before the bus runs, as `fourbar run` does.
    let ctrl = controller_for(&cfg).unwrap();
    // The loop's defaults (SCHED_FIFO at the default priority when permitted), as `fourbar
    // run`; FOURBAR_VETH_PRIORITY=N sets another priority, 0 normal scheduling.
    let opts = match std::env::var("FOURBAR_VETH_PRIORITY")
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    {
        Some(p) => RtOptions {
            fifo_priority: (p > 0).then_some(p),
            ..RtOptions::default()
        },
        None => RtOptions::default(),
    };
    let model = fourbar::runner::plant_model(&cfg).unwrap();
    let drive = DriveHandle::new(
        VirtualDrive::new(
            DriveConfig {
                clock: PlantClock::Lockstep {
                    dt_s: cfg.simulation.period_s,
                },
                clock_drift_ppm: if dc { 500.0 } else { 0.0 },
                ..DriveConfig::default()
            },
            Box::new(Plant::new(
                model,
                cfg.trajectory.theta0_rad,
                cfg.simulation.integrator,
            )),
        )
        .unwrap(),
    );
    let tag = match (dc, norm_optimal) {
        (true, _) => "rd",
        (false, true) => "rn",
        (false, false) => "r",
    };
    let veth = net::Veth::new(tag).expect("create the veth pair and namespace");
    let server = net::serve_in_namespace(&veth, drive.clone());
    let master_cfg = MasterConfig {
        distributed_clocks: dc,
        ..MasterConfig::default()
    };
    let mut transport = Transport::raw_socket(&veth.master_end);
    if let Some(p) = opts.fifo_priority {
        transport = transport.with_fifo_priority(p);
    }
    let master = Master::start(master_cfg, transport).expect("bring-up over veth");
    let q = master.units().position_quantum_rad();
    let mut d = Recording::new(EthercatDrive::new(master));
    let ec = run_loop(&cfg, ctrl, &mut d, &opts, None, None).unwrap();
    drive.stop();
    let _ = server.join();
    drop(veth);
    eprintln!("rt_veth: {ec}");
    assert!(ec.stop_reason.is_none(), "{ec}");
    assert!(ec.drive_safe, "{ec}");
    let report = d.inner.report().unwrap();
    assert_eq!(
        report.final_al_state,
        Some(ethercat_drive::error::AlState::Init)
    );
    // The plant steps once per frame: the same run as in process, so the same comparison
    // (for the norm-optimal law, whose learning reaches the quantisation, against the
    // simulated drive that quantises as the virtual one does). A cycle waits half a period for
    // its reply; one that comes later (a busy host stalls the loop or the drive for
    // milliseconds) leaves the controller an older measurement, which the loop predicts
    // forward. The simulation answers each cycle with a measurement exactly as old as the
    // veth run's was: whatever the host did, the two runs then agree within quantisation.
    let mut sim = Replaying::new(
        SimDrive::new(&cfg, norm_optimal.then_some(&master_cfg)).unwrap(),
        &d,
    );
    let pure = run_offline(&cfg, &mut sim);
    assert_eq!(ec.iterations.len(), cfg.simulation.iterations as usize);
    // Every answered frame read the drive's clock, and its place in the SYNC0 period.
    match ec.sync0_offset {
        Some(o) if dc => {
            assert_eq!(o.cycles, ec.cycles - ec.stale_cycles, "{ec}");
            assert!(o.max_ns < 1_000_000, "{ec}");
        }
        None if !dc => {}
        other => panic!("DC {dc}, SYNC0 offsets {other:?}"),
    }
    assert_eq!(pure.stale_cycles, ec.stale_cycles, "{ec}");
    // One thing the replay cannot know: a reply overtaken by a newer one means two frames
    // reached the drive swapped (frames waiting together leave in order; a few runs in twenty
    // still show one, cause not found). The runs then agree within 25 % and the learning must
    // still have cut the error; otherwise within quantisation.
    let reordered = d.inner.report().map_or(0, |r| r.counters.reordered);
    let slack = if reordered > 0 { 0.25 } else { 0.0 };
    if slack > 0.0 {
        let (first, last) = (
            ec.iterations[0].rms_rad,
            ec.iterations.last().unwrap().rms_rad,
        );
        assert!(last < 0.8 * first, "{ec}");
    }
    for (e, p) in ec.iterations.iter().zip(&pure.iterations) {
        assert!(
            (e.rms_rad - p.rms_rad).abs() <= q / 12f64.sqrt() + slack * p.rms_rad,
            "iteration {}: veth {} vs simulation {} ({} old measurements): {ec}\nsimulation: \
             {pure}",
            e.iteration,
            e.rms_rad,
            p.rms_rad,
            ec.stale_cycles,
        );
    }
    if norm_optimal {
        // The law learns down to the quantisation floor (q/√12) from measurements on time: the
        // same simulation without the late replies. Each late reply costs some of that (the
        // prediction is only as good as the model, and the torque computed from it acts on the
        // plant), in the veth run as in its replay above.
        let mut on_time = SimDrive::new(&cfg, Some(&master_cfg)).unwrap();
        let learned = run_offline(&cfg, &mut on_time);
        let floor = q / 12f64.sqrt();
        let first = learned.iterations[0].rms_rad;
        let last = learned.iterations.last().unwrap().rms_rad;
        assert!(first > 100.0 * floor, "{learned}");
        assert!(
            last <= 2.0 * floor,
            "RMS {last} at the end, floor {floor}: {learned}"
        );
        eprintln!(
            "rt_veth: norm-optimal, last RMS {:.3e} with {} late replies, {last:.3e} without (floor {floor:.3e})",
            ec.iterations.last().unwrap().rms_rad,
            ec.stale_cycles
        );
    }
    // Over a veth pair no frame is lost; a loaded machine can delay one (counted as late).
    assert_eq!(report.counters.lost_frames, 0, "{report}");
    assert_eq!(report.counters.wkc_errors, 0, "{report}");
}

/// What one `fourbar run` through the relay gave.
struct CliRun {
    rc: i32,
    stdout: String,
    stderr: String,
    injected: virtual_drive::inprocess::Injected,
    rms: Vec<f64>,
    log: std::path::PathBuf,
}

impl CliRun {
    /// A counter from the stop report: `name: N`.
    fn count(&self, name: &str) -> u64 {
        let key = format!("{name}: ");
        let at = self
            .stdout
            .find(&key)
            .unwrap_or_else(|| panic!("no '{name}' in:\n{}", self.stdout));
        self.stdout[at + key.len()..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap()
    }
}

impl std::fmt::Display for CliRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "rc {}; relay: {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.rc, self.injected, self.stdout, self.stderr
        )
    }
}

/// Three shortened thesis cycles (0.9 s each at 1 kHz); the master and drive defaults.
const CLI_CONFIG: &str = "[trajectory]\ndwell_s = 0.1\nmove_s = 0.35\n";

/// How the virtual drive's plant keeps time.
#[derive(Clone, Copy, PartialEq)]
enum PlantTime {
    /// One period per frame received (`fourbar virtual-drive --lockstep`): what the faults on
    /// the bus do to the learning, apart from what the host's scheduling does to the loop.
    Lockstep,
    /// On the wall clock, as a real drive (the default).
    Wall,
}

/// `fourbar virtual-drive` in the drive namespace, the relay with `faults`, and
/// `fourbar run --drive ethercat` (3 iterations, log on) in the master namespace;
/// `cut_after`: take the relay's master-side link down that long after the run started.
///
/// A stalled master leaves a plant on the wall clock to coast on the held torque; a VM with
/// no real-time guarantees stalls a 1-kHz thread for 1–13 ms on 1–3 % of its cycles (a bare
/// C loop at SCHED_FIFO 80 measured so on the 2-core test VM), and in some runs on a third of
/// them. Those excursions are real errors that no learning law removes, so the tests that
/// judge the learning under bus faults run the plant in lock-step with the frames; the
/// timing of the stop (blackout, link loss) is judged on the wall clock.
fn cli_through_relay(
    tag: &str,
    faults: virtual_drive::inprocess::Faults,
    ethercat_toml: Option<&str>,
    cut_after: Option<std::time::Duration>,
    plant: PlantTime,
) -> Option<CliRun> {
    cli_run(tag, faults, ethercat_toml, cut_after, 3, CLI_CONFIG, plant)
}

fn cli_run(
    tag: &str,
    faults: virtual_drive::inprocess::Faults,
    ethercat_toml: Option<&str>,
    cut_after: Option<std::time::Duration>,
    iterations: u32,
    config: &str,
    plant: PlantTime,
) -> Option<CliRun> {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    if let Some(why) = net::veth_skip_reason() {
        eprintln!("SKIPPED rt_veth relay {tag}: {why}");
        return None;
    }
    let _turn = realtime_turn();
    // The soak runs a release build of the commands.
    let exe_override = std::env::var("FOURBAR_EXE").ok();
    let exe = exe_override
        .as_deref()
        .unwrap_or(env!("CARGO_BIN_EXE_fourbar"));
    let chain = relay::Chain::new(tag).expect("create the namespaces and veth pairs");
    let dir = std::env::temp_dir().join(format!("fourbar-relay-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg_path = dir.join("run.toml");
    std::fs::write(&cfg_path, config).unwrap();
    let mut drive = Command::new("ip")
        // The virtual drive stands for a device with its own processor: at SCHED_FIFO it does
        // not queue behind this host's other work (the master runs with the defaults).
        .args([
            "netns",
            "exec",
            &chain.ns_drive,
            "chrt",
            "-f",
            "30",
            exe,
            "virtual-drive",
        ])
        .args(["--iface", &chain.drive_if, "--config"])
        .arg(&cfg_path)
        .args((plant == PlantTime::Lockstep).then_some("--lockstep"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut drive_err = std::io::BufReader::new(drive.stderr.take().unwrap());
    let mut first = String::new();
    drive_err.read_line(&mut first).unwrap();
    assert!(first.contains("waiting for a master"), "{first}");
    let relay = relay::Relay::start(&chain, faults);
    let log = dir.join("run.mcap");
    let mut cmd = Command::new("ip");
    cmd.args([
        "netns",
        "exec",
        &chain.ns_master,
        exe,
        "run",
        "--drive",
        "ethercat",
    ])
    .args(["--iface", &chain.master_if, "--iterations"])
    .arg(iterations.to_string())
    .arg("--config")
    .arg(&cfg_path)
    .arg("--log")
    .arg(&log);
    // scripts/soak can run the master at another priority, or at normal scheduling (0), to
    // compare with the default.
    match std::env::var("FOURBAR_SOAK_PRIORITY").as_deref() {
        Ok("0") => {
            cmd.arg("--normal-scheduling");
        }
        Ok(p) => {
            cmd.args(["--priority", p]);
        }
        Err(_) => {}
    }
    if let Some(t) = ethercat_toml {
        let p = dir.join("ethercat.toml");
        std::fs::write(&p, t).unwrap();
        cmd.arg("--ethercat-config").arg(p);
    }
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = std::thread::scope(|s| {
        if let Some(t) = cut_after {
            let chain = &chain;
            s.spawn(move || {
                std::thread::sleep(t);
                assert!(chain.cut(), "take the link down");
            });
        }
        child.wait_with_output().unwrap()
    });
    let injected = relay.finish();
    // SAFETY: plain kill(2) of our own child (the `ip netns exec` process execs the drive).
    unsafe { libc::kill(drive.id() as i32, libc::SIGINT) };
    let _ = drive.wait();
    drop(chain);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let rms = stdout
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f.len() == 4 && f[0].parse::<usize>().is_ok())
                .then(|| f[1].parse::<f64>().ok())
                .flatten()
        })
        .collect();
    Some(CliRun {
        rc: out.status.code().unwrap_or(-1),
        stdout,
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        injected,
        rms,
        log,
    })
}

/// The run completed with rc 0 and the ILC still learned: the third iteration's RMS below
/// 0.8 of the first's (≈0.25 measured).
fn assert_completed_and_learned(r: &CliRun) {
    eprintln!("rt_veth relay: rms {:?}; {:?}", r.rms, r.injected);
    assert_eq!(r.rc, 0, "{r}");
    assert_eq!(r.rms.len(), 3, "{r}");
    assert!(r.rms[2] < 0.8 * r.rms[0], "{r}");
    let _ = std::fs::remove_dir_all(r.log.parent().unwrap());
}

fn faults() -> virtual_drive::inprocess::Faults {
    virtual_drive::inprocess::Faults {
        seed: 11,
        ..Default::default()
    }
}

#[test]
fn relay_loss_1_percent() {
    let Some(r) = cli_through_relay(
        "l",
        virtual_drive::inprocess::Faults {
            loss: 0.01,
            ..faults()
        },
        None,
        None,
        PlantTime::Lockstep,
    ) else {
        return;
    };
    assert_completed_and_learned(&r);
    assert!(r.injected.lost > 10, "{r}");
    // Every lost reply is a frame given up at its deadline, or one still awaited when the
    // stop sequence released the bus (lost in the last deadline before the end).
    assert!(
        r.count("lost frames") + r.count("unanswered at the stop") >= r.injected.lost,
        "{r}"
    );
}

#[test]
fn relay_delay_3_ms_jitter_2_ms() {
    let Some(r) = cli_through_relay(
        "d",
        virtual_drive::inprocess::Faults {
            delay_s: 0.003,
            jitter_s: 0.002,
            ..faults()
        },
        None,
        None,
        PlantTime::Lockstep,
    ) else {
        return;
    };
    assert_completed_and_learned(&r);
    // Within the default deadline: nothing lost, and late only what was still on its way
    // when the stop sequence ended (each late reply is a frame given up at the stop); replies
    // overtaking each other are counted and their older data discarded.
    assert_eq!(r.count("lost frames"), 0, "{r}");
    assert!(r.count("late") <= r.count("unanswered at the stop"), "{r}");
    assert!(r.count("reordered") > 0, "{r}");
}

#[test]
fn relay_duplicate_1_percent() {
    let Some(r) = cli_through_relay(
        "u",
        virtual_drive::inprocess::Faults {
            duplicate: 0.01,
            ..faults()
        },
        None,
        None,
        PlantTime::Lockstep,
    ) else {
        return;
    };
    assert_completed_and_learned(&r);
    assert!(r.injected.duplicated > 10, "{r}");
    assert_eq!(r.count("duplicated"), r.injected.duplicated, "{r}");
}

#[test]
fn relay_reorder() {
    let Some(r) = cli_through_relay(
        "o",
        virtual_drive::inprocess::Faults {
            reorder: 0.02,
            ..faults()
        },
        None,
        None,
        PlantTime::Lockstep,
    ) else {
        return;
    };
    assert_completed_and_learned(&r);
    assert!(r.injected.reordered > 10, "{r}");
    // A held reply arrives after the next one: either discarded as older, or (when the
    // next cycle's own reply had not come yet) simply used a cycle late.
    assert!(r.count("reordered") > 0, "{r}");
}

#[test]
fn relay_corrupt_half_percent() {
    let Some(r) = cli_through_relay(
        "c",
        virtual_drive::inprocess::Faults {
            corrupt: 0.005,
            ..faults()
        },
        None,
        None,
        PlantTime::Lockstep,
    ) else {
        return;
    };
    assert_completed_and_learned(&r);
    assert!(r.injected.corrupted > 3, "{r}");
    // Each corrupted reply is refused somewhere: unparseable, naming no frame in flight, or
    // read with a wrong working counter (a flipped bit nobody checks passes as good).
    let refused = r.count("malformed")
        + r.count("foreign")
        + r.count("duplicated")
        + r.count("wrong working counter")
        + r.count("late");
    assert!(refused <= r.injected.corrupted, "{r}");
    assert!(
        r.count("lost frames") + r.count("wrong working counter") <= r.injected.corrupted,
        "{r}"
    );
}

/// 50 ms without replies mid-run: survived with a tolerance above 50 cycles; with the
/// default tolerance it ends in the stop sequence, which the drive confirms, rc 1.
#[test]
fn relay_blackout_50_ms() {
    let blackout = virtual_drive::inprocess::Faults {
        from_frame: 1000,
        blackout: Some((0, 50)),
        ..faults()
    };
    let tolerant = "max_consecutive_bad_cycles = 60\n";
    let Some(r) = cli_through_relay("bt", blackout, Some(tolerant), None, PlantTime::Lockstep)
    else {
        return;
    };
    assert_completed_and_learned(&r);
    assert_eq!(r.injected.lost, 50, "{r}");
    assert!(r.count("lost frames") >= 50, "{r}");
    let r = cli_through_relay("bd", blackout, None, None, PlantTime::Wall).unwrap();
    assert_eq!(r.rc, 1, "{r}");
    assert!(
        r.stderr
            .contains("11 consecutive bad process-data cycles (tolerated: 10)")
            || r.stdout
                .contains("11 consecutive bad process-data cycles (tolerated: 10)"),
        "{r}"
    );
    assert!(
        r.stdout
            .contains("quick stop: done, power stage disabled: yes"),
        "{r}"
    );
    let _ = std::fs::remove_dir_all(r.log.parent().unwrap());
}

/// The link goes down for good mid-run: the master stops (rc 1), says the drive no longer
/// answers and that its SM watchdog stops it, and the log is readable with the reason.
#[test]
fn relay_link_down_mid_run() {
    let Some(r) = cli_through_relay(
        "k",
        faults(),
        None,
        Some(std::time::Duration::from_secs(2)),
        PlantTime::Wall,
    ) else {
        return;
    };
    assert_eq!(r.rc, 1, "{r}");
    assert!(r.stdout.contains("the drive no longer answers"), "{r}");
    assert!(r.stdout.contains("SM watchdog (100 ms"), "{r}");
    let report = std::process::Command::new(env!("CARGO_BIN_EXE_fourbar"))
        .arg("report")
        .arg(&r.log)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&report.stdout);
    eprintln!("rt_veth link down: {r}\n--- fourbar report\n{text}");
    assert!(report.status.success(), "{text}");
    assert!(
        text.contains("consecutive bad process-data cycles"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(r.log.parent().unwrap());
}

/// The soak of `scripts/soak`: full thesis cycles (3 s each) for about 10 minutes through the
/// relay at loss 0.1 %, delay 1 ms ± 1 ms, with the defaults. Prints the whole summary
/// (per-iteration RMS, counters, round trips).
#[test]
#[ignore = "about 10 minutes: run by scripts/soak"]
fn soak_through_relay() {
    let iterations: u32 = std::env::var("FOURBAR_SOAK_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let faults = virtual_drive::inprocess::Faults {
        loss: 0.001,
        delay_s: 0.001,
        jitter_s: 0.001,
        seed: 5,
        ..Default::default()
    };
    let Some(r) = cli_run("s", faults, None, None, iterations, "", PlantTime::Wall) else {
        return;
    };
    println!("soak: relay {:?}\n{}\n{}", r.injected, r.stdout, r.stderr);
    assert_eq!(r.rc, 0, "{r}");
    assert_eq!(r.rms.len(), iterations as usize, "{r}");
    assert!(r.rms[r.rms.len() - 1] < 0.6 * r.rms[0], "{r}");
    let _ = std::fs::remove_dir_all(r.log.parent().unwrap());
}
