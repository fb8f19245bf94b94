//! Writes the seed corpora that come from running code: every frame ethercrab sends to the
//! virtual drive during a standard bring-up to OP and 50 CST cycles (captured on a bus loop
//! of its own, the in-process transport's loop with a recorder), the input images the drive
//! answered with, `fourbar config`'s output and the default EtherCAT configuration.
//!
//! Usage: make_seeds OUT_DIR (scripts/fuzz runs it; it writes OUT_DIR/<target>/<name>).

use ethercat_drive::master::MasterConfig;
use ethercrab::std::ethercat_now;
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use fourbar_fuzz::entry::{ETHERNET_HEADER, encode_frames, mode};
use futures_lite::future::block_on;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, FrameOutcome, VirtualDrive};

static STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();

/// (sent by the master, answered by the drive), in order.
type Frames = Vec<(Vec<u8>, Vec<u8>)>;
type Capture = Arc<Mutex<Frames>>;

fn write(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).expect("create seed directory");
    std::fs::write(d.join(name), bytes).expect("write seed");
}

fn capture(dc: bool) -> (Frames, usize) {
    let (mut tx, mut rx, pdu_loop) = STORAGE.try_split().expect("split once");
    let config = DriveConfig {
        distributed_clocks: dc,
        ..DriveConfig::default()
    };
    let mut drive =
        VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))).expect("drive");
    let frames: Capture = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let (f2, s2) = (frames.clone(), stop.clone());
    let bus = std::thread::spawn(move || {
        let origin = Instant::now();
        let mut buf = Vec::new();
        while !s2.load(Ordering::Acquire) {
            let mut sent = false;
            while let Some(frame) = tx.next_sendable_frame() {
                sent = true;
                let _ = frame.send_blocking(|data| {
                    buf.clear();
                    buf.extend_from_slice(data);
                    Ok(data.len())
                });
                let sent_bytes = buf.clone();
                let now = origin.elapsed().as_nanos() as u64;
                if drive.process_frame(&mut buf, now) == FrameOutcome::Reply {
                    f2.lock().expect("lock").push((sent_bytes, buf.clone()));
                    for _ in 0..50 {
                        if rx.receive_frame(&buf).is_ok() {
                            break;
                        }
                        std::thread::yield_now();
                    }
                }
            }
            if !sent {
                std::thread::sleep(Duration::from_micros(100));
            }
        }
    });
    let md = MainDevice::new(
        pdu_loop,
        Timeouts {
            wait_loop_delay: Duration::from_millis(1),
            pdu: Duration::from_millis(500),
            eeprom: Duration::from_millis(500),
            ..Timeouts::default()
        },
        MainDeviceConfig {
            dc_static_sync_iterations: 20,
            retry_behaviour: RetryBehaviour::Count(3),
        },
    );
    let op_at = block_on(async {
        let group = md
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .expect("init");
        let sd = group.subdevice(&md, 0).expect("subdevice");
        let _ = sd.sdo_read::<u32>(0x1000, 0).await;
        let _ = sd.sdo_read::<u32>(0x1018, 1).await;
        for (index, pdos) in [(0x1C12u16, [0x1602u16, 0x160B]), (0x1C13, [0x1A02, 0x1A11])] {
            sd.sdo_write(index, 0, 0u8).await.expect("sdo");
            for (i, p) in pdos.iter().enumerate() {
                sd.sdo_write(index, i as u8 + 1, *p).await.expect("sdo");
            }
            sd.sdo_write(index, 0, 2u8).await.expect("sdo");
        }
        let group = group.into_op(&md).await.expect("OP");
        let op_at = frames.lock().expect("lock").len();
        for k in 0..50u16 {
            {
                let sd = group.subdevice(&md, 0).expect("subdevice");
                let mut io = sd.io_raw_mut();
                let cw: u16 = [0x06, 0x07, 0x0F][usize::from(k.min(2))];
                io.outputs()[0..2].copy_from_slice(&(k as i16 * 10).to_le_bytes());
                io.outputs()[2..4].copy_from_slice(&cw.to_le_bytes());
                io.outputs()[4] = 10;
            }
            group.tx_rx(&md).await.expect("tx_rx");
        }
        op_at
    });
    stop.store(true, Ordering::Release);
    bus.join().expect("bus thread");
    let out = frames.lock().expect("lock").clone();
    (out, op_at)
}

fn main() {
    let dir = PathBuf::from(std::env::args().nth(1).expect("usage: make_seeds OUT_DIR"));
    let (frames, op_at) = capture(true);
    let payload = |f: &Vec<u8>| f[ETHERNET_HEADER.len()..].to_vec();
    let bring_up: Vec<(u8, Vec<u8>)> = frames[..op_at]
        .iter()
        .map(|(s, _)| (1, payload(s)))
        .collect();
    let cycles: Vec<(u8, Vec<u8>)> = frames[op_at..]
        .iter()
        .map(|(s, _)| (32, payload(s)))
        .collect();
    write(
        &dir,
        "drive_frames",
        "ethercrab_bring_up_dc",
        &encode_frames(mode::DC, &bring_up),
    );
    write(
        &dir,
        "drive_frames",
        "ethercrab_bring_up_small_mailbox",
        &encode_frames(mode::SMALL_MAILBOX, &bring_up),
    );
    write(
        &dir,
        "drive_frames",
        "ethercrab_cst_cycles",
        &encode_frames(mode::START_IN_OP, &cycles),
    );
    // Each frame alone too: short inputs the fuzzer mutates quickly.
    for (i, (s, _)) in frames.iter().enumerate().step_by(7) {
        let m = if i >= op_at { mode::START_IN_OP } else { 0 };
        write(
            &dir,
            "drive_frames",
            &format!("frame_{i:04}"),
            &encode_frames(m, &[(1, payload(s))]),
        );
    }
    // Input images the drive answered in OP: the LRW's data, first datagram (header at 16,
    // data at 26: 6 output bytes, then 14 input bytes), with the default units behind them.
    let units = ethercat_drive::units::DriveUnits::default();
    for (i, (_, reply)) in frames[op_at..].iter().enumerate().step_by(10) {
        let Some(img) = reply.get(26..46) else {
            continue;
        };
        let mut seed = img[6..20].to_vec();
        seed.extend_from_slice(&img[0..6]);
        seed.push(0);
        for x in [
            units.transmission_ratio,
            units.counts_per_motor_turn,
            units.torque_basis_mnm,
            0.0,
            0.25,
        ] {
            seed.extend_from_slice(&x.to_le_bytes());
        }
        write(&dir, "master_inputs", &format!("cst_inputs_{i:02}"), &seed);
    }
    write(
        &dir,
        "config_toml",
        "fourbar_config",
        fourbar::Config::default_commented_toml().as_bytes(),
    );
    let ecfg = toml::to_string(&MasterConfig::default()).expect("serialize");
    write(&dir, "ethercat_config_toml", "default", ecfg.as_bytes());
    println!("{} frames captured ({} in bring-up)", frames.len(), op_at);
}
