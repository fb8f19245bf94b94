//! ethercrab over real Ethernet frames: its raw-socket TX/RX task on one end of a veth pair,
//! the virtual drive (AF_PACKET transport) on the other end inside a namespace made by the
//! test. Brings the drive to OP and runs 1000 CST cycles at 1 kHz, reporting round-trip
//! times. Needs root and `ip`; otherwise the test says why it is skipped and passes.
#![cfg(test)]

mod slave_common;
use ethercrab::std::ethercat_now;
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use futures_lite::future::block_on;
use slave_common::net::{Veth, serve_in_namespace, veth_skip_reason};
use std::time::{Duration, Instant};
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, DriveHandle, PlantClock, VirtualDrive};

static PDU_STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();

#[test]
fn ethercrab_over_veth_reaches_op_and_cycles() {
    if let Some(why) = veth_skip_reason() {
        eprintln!("SKIPPED slave_veth: {why}");
        return;
    }
    let veth = Veth::new("e").expect("create veth pair and namespace");
    let drive = DriveHandle::new(
        VirtualDrive::new(
            DriveConfig {
                clock: PlantClock::RealTime { max_step_s: 1e-3 },
                ..DriveConfig::default()
            },
            Box::new(InertiaPlant::new(2e-3, 4.0)),
        )
        .unwrap(),
    );
    let server = serve_in_namespace(&veth, drive.clone());

    let (tx, rx, pdu_loop) = PDU_STORAGE.try_split().expect("split once");
    let iface = veth.master_end.clone();
    let txrx = std::thread::spawn(move || {
        // ethercrab's own blocking io_uring loop; returns when the MainDevice releases it.
        ethercrab::std::tx_rx_task_io_uring(&iface, tx, rx).map(|_| ())
    });
    let maindevice = MainDevice::new(
        pdu_loop,
        // Slack for a loaded CI machine (defaults: PDU 30 ms, EEPROM 10 ms).
        Timeouts {
            pdu: Duration::from_millis(500),
            eeprom: Duration::from_millis(500),
            ..Timeouts::default()
        },
        MainDeviceConfig {
            dc_static_sync_iterations: 100,
            retry_behaviour: RetryBehaviour::Count(3),
        },
    );
    let mut rtt_us = Vec::with_capacity(1000);
    let mut bad_wkc = 0;
    let mut statusword = 0u16;
    block_on(async {
        let group = maindevice
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .expect("init over veth");
        let sd = group.subdevice(&maindevice, 0).unwrap();
        assert_eq!(sd.name(), "fourbar virtual servo");
        for (index, pdos) in [(0x1C12u16, [0x1602u16, 0x160B]), (0x1C13, [0x1A02, 0x1A11])] {
            sd.sdo_write(index, 0, 0u8).await.unwrap();
            for (i, pdo) in pdos.iter().enumerate() {
                sd.sdo_write(index, i as u8 + 1, *pdo).await.unwrap();
            }
            sd.sdo_write(index, 0, 2u8).await.unwrap();
        }
        let group = group.into_op(&maindevice).await.expect("OP over veth");
        let start = Instant::now();
        for k in 0..1000u32 {
            // 1 kHz absolute deadlines.
            let deadline = start + Duration::from_millis(u64::from(k));
            if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let t0 = Instant::now();
            let resp = group.tx_rx(&maindevice).await.expect("tx_rx");
            rtt_us.push(t0.elapsed().as_micros() as u64);
            if resp.working_counter != 3 {
                bad_wkc += 1;
            }
            let sd = group.subdevice(&maindevice, 0).unwrap();
            let mut io = sd.io_raw_mut();
            statusword = u16::from_le_bytes([io.inputs()[6], io.inputs()[7]]);
            let cw: u16 = match statusword & 0x006F {
                0x0021 => 0x07,
                0x0023 | 0x0027 => 0x0F,
                _ => 0x06,
            };
            let torque: i16 = if statusword & 0x006F == 0x0027 {
                100
            } else {
                0
            };
            let out = io.outputs();
            out[0..2].copy_from_slice(&torque.to_le_bytes());
            out[2..4].copy_from_slice(&cw.to_le_bytes());
            out[4] = 10;
        }
        let group = group.into_safe_op(&maindevice).await.expect("SAFE-OP");
        let group = group.into_pre_op(&maindevice).await.expect("PRE-OP");
        group.into_init(&maindevice).await.expect("INIT");
    });
    // SAFETY: no group or SubDevice reference outlives this point.
    let _ = unsafe { maindevice.release_all() };
    drive.stop();
    let answered = server.join().unwrap().unwrap();
    let _ = txrx.join();
    rtt_us.sort_unstable();
    let p = |q: f64| rtt_us[((rtt_us.len() - 1) as f64 * q) as usize];
    eprintln!(
        "slave_veth: 1000 cycles at 1 kHz, bad WKC {bad_wkc}, round trip p50 {} µs, p99 {} µs, \
         max {} µs, frames answered {answered}",
        p(0.5),
        p(0.99),
        p(1.0)
    );
    assert_eq!(statusword & 0x006F, 0x0027, "operation enabled at the end");
    assert!(
        bad_wkc <= 10,
        "{bad_wkc} cycles with a wrong working counter"
    );
}
