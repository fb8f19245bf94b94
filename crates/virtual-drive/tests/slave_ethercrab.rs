//! ethercrab as master against the virtual drive, in process (no privileges): a minimal
//! master loop written here with `PduStorage`/`PduTx`/`PduRx` directly — init, identity,
//! SDO reads, PDO assignment subindex by subindex in PRE-OP, OP, process data, CiA 402
//! enable and torque in CST.
#![cfg(test)]

use ethercrab::std::ethercat_now;
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use futures_lite::future::block_on;
use std::time::Duration;
use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, DriveHandle, Fault, Identity, VirtualDrive, inprocess};

const MAX_FRAMES: usize = 16;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

static PDU_STORAGE: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();

/// ethercrab's defaults (PDU 30 ms, EEPROM 10 ms) assume a master thread that is never
/// descheduled for long; CI machines running many test binaries on 2 cores break that even
/// in process. The drive answers at once; only the master side needs the slack.
fn test_timeouts() -> Timeouts {
    Timeouts {
        wait_loop_delay: Duration::from_millis(1),
        pdu: Duration::from_millis(500),
        eeprom: Duration::from_millis(500),
        ..Timeouts::default()
    }
}

/// Link inertia of the test plant, kg·m².
const J: f64 = 2e-3;
/// Pulley ratio.
const RATIO: f64 = 4.0;

#[test]
fn ethercrab_brings_virtual_drive_to_op_and_runs_cst() {
    let (tx, rx, pdu_loop) = PDU_STORAGE.try_split().expect("split once");
    let config = DriveConfig {
        counts_per_motor_turn: 16384,
        ..DriveConfig::default()
    };
    let drive =
        DriveHandle::new(VirtualDrive::new(config, Box::new(InertiaPlant::new(J, RATIO))).unwrap());
    let bus = inprocess::spawn(tx, rx, vec![drive.clone()]).unwrap();
    let maindevice = MainDevice::new(
        pdu_loop,
        test_timeouts(),
        MainDeviceConfig {
            dc_static_sync_iterations: 200,
            retry_behaviour: RetryBehaviour::Count(3),
        },
    );

    block_on(async {
        let group = maindevice
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .expect("init");
        assert_eq!(group.len(), 1);
        let sd = group.subdevice(&maindevice, 0).unwrap();
        let id = sd.identity();
        let want = Identity::VIRTUAL_ELMO;
        assert_eq!(
            (id.vendor_id, id.product_id, id.revision, id.serial),
            (
                want.vendor_id,
                want.product_code,
                want.revision,
                want.serial
            )
        );
        assert_eq!(sd.name(), "fourbar virtual servo");
        assert_eq!(sd.configured_address(), 0x1000);
        assert!(sd.dc_support().any());

        // SDO uploads: device type (CiA 402 servo), identity object, rated torque.
        assert_eq!(sd.sdo_read::<u32>(0x1000, 0).await.unwrap(), 0x0002_0192);
        assert_eq!(sd.sdo_read::<u32>(0x1018, 1).await.unwrap(), want.vendor_id);
        assert_eq!(sd.sdo_read::<u32>(0x6076, 0).await.unwrap(), 128);
        assert_eq!(sd.sdo_read::<u8>(0x1C00, 3).await.unwrap(), 3);
        // An object that does not exist is aborted with 0x06020000.
        let err = sd.sdo_read::<u32>(0x2345, 0).await.unwrap_err();
        assert_eq!(
            err,
            ethercrab::error::Error::Mailbox(ethercrab::error::MailboxError::Aborted {
                code: ethercrab::error::CoeAbortCode::NotFound,
                address: 0x2345,
                sub_index: 0,
            })
        );

        // PDO assignment for CST, subindex by subindex (Elmo: no complete access).
        sd.sdo_write(0x1C12, 0, 0u8).await.unwrap();
        sd.sdo_write(0x1C12, 1, 0x1602u16).await.unwrap();
        sd.sdo_write(0x1C12, 2, 0x160Bu16).await.unwrap();
        sd.sdo_write(0x1C12, 0, 2u8).await.unwrap();
        sd.sdo_write(0x1C13, 0, 0u8).await.unwrap();
        sd.sdo_write(0x1C13, 1, 0x1A02u16).await.unwrap();
        sd.sdo_write(0x1C13, 2, 0x1A11u16).await.unwrap();
        sd.sdo_write(0x1C13, 0, 2u8).await.unwrap();

        let group = group.into_op(&maindevice).await.expect("into OP");
        {
            let sd = group.subdevice(&maindevice, 0).unwrap();
            let io = sd.io_raw();
            assert_eq!(io.outputs().len(), 6, "Elmo CST outputs");
            assert_eq!(io.inputs().len(), 14, "Elmo CST inputs");
        }
        assert_eq!(
            drive.status().unwrap().al_state,
            ethercat_drive::error::AlState::Op
        );

        // CiA 402: shutdown, switch on, enable operation, in CST (mode 10).
        let mut statusword = 0u16;
        let mut torque_cycles = 0;
        let target_per_mille: i16 = 500;
        let mut wkc_ok = 0;
        for cycle in 0..200 {
            let resp = group.tx_rx(&maindevice).await.expect("tx_rx");
            if resp.working_counter == 3 {
                wkc_ok += 1;
            }
            let sd = group.subdevice(&maindevice, 0).unwrap();
            let mut io = sd.io_raw_mut();
            let inputs = io.inputs().to_vec();
            statusword = u16::from_le_bytes([inputs[6], inputs[7]]);
            let cw: u16 = match statusword & 0x006F {
                0x0040 | 0x0060 => 0x0006,
                0x0021 => 0x0007,
                0x0023 => 0x000F,
                _ => 0x000F,
            };
            let enabled = statusword & 0x006F == 0x0027;
            let torque = if enabled { target_per_mille } else { 0 };
            if enabled {
                torque_cycles += 1;
            }
            let out = io.outputs();
            out[0..2].copy_from_slice(&torque.to_le_bytes());
            out[2..4].copy_from_slice(&cw.to_le_bytes());
            out[4] = 10; // CST
            out[5] = 0;
            let _ = cycle;
        }
        assert!(
            wkc_ok >= 199,
            "LRW working counter 3 in {wkc_ok} of 200 cycles"
        );
        assert_eq!(statusword & 0x006F, 0x0027, "operation enabled");
        assert!(torque_cycles > 150);

        // The plant saw 500 ‰ of 128 mN·m at the motor = 0.064 N·m, ×4 = 0.256 N·m on the
        // link, for a number of 1 ms lock-step cycles; check velocity = τ/J · t by hand.
        let st = drive.status().unwrap();
        assert_eq!(st.feedback.mode_display, 10);
        assert!((st.tau_link_nm - 0.256).abs() < 1e-12, "{}", st.tau_link_nm);
        let steps = st.stats.cycles;
        assert!(steps >= 200);
        // Velocity after n torque steps of 1 ms: ω = 0.256 / 2e-3 · n · 1e-3 = 0.128·n rad/s.
        let n = (st.theta1d_rad_s / 0.128).round();
        assert!((st.theta1d_rad_s - 0.128 * n).abs() < 1e-9);
        assert!((150.0..=200.0).contains(&n), "{n}");
        // Reported velocity in counts/s = ω·ratio/2π·16384.
        let sd = group.subdevice(&maindevice, 0).unwrap();
        let inputs = sd.io_raw().inputs().to_vec();
        let vel = i32::from_le_bytes(inputs[10..14].try_into().unwrap());
        let torque_actual = i16::from_le_bytes([inputs[4], inputs[5]]);
        assert_eq!(torque_actual, 500);
        assert_eq!(inputs[8], 10, "mode display in the TxPDO");
        // The inputs lag the drive by one cycle at most (n or n−1 torque steps).
        let expect = |k: f64| (0.128 * k * RATIO / std::f64::consts::TAU * 16384.0).round() as i32;
        assert!(
            vel == expect(n) || vel == expect(n - 1.0),
            "{vel} vs {}",
            expect(n)
        );

        // Drive fault injected: statusword shows fault, 0x603F readable by SDO.
        drive.inject(Fault::Drive { error_code: 0x2310 }).unwrap();
        for _ in 0..5 {
            group.tx_rx(&maindevice).await.unwrap();
        }
        let sd = group.subdevice(&maindevice, 0).unwrap();
        let sw = u16::from_le_bytes(sd.io_raw().inputs()[6..8].try_into().unwrap());
        assert_eq!(sw & 0x004F, 0x0008, "fault, statusword {sw:#06x}");
        assert_eq!(sd.sdo_read::<u16>(0x603F, 0).await.unwrap(), 0x2310);

        let group = group.into_safe_op(&maindevice).await.expect("OP → SAFE-OP");
        let group = group.into_pre_op(&maindevice).await.expect("→ PRE-OP");
        let _group = group.into_init(&maindevice).await.expect("→ INIT");
    });
    assert_eq!(
        drive.status().unwrap().al_state,
        ethercat_drive::error::AlState::Init
    );
    drive.stop();
    bus.join().unwrap().unwrap();
}

static PDU_STORAGE_DC: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();

/// Distributed clocks: ethercrab's static drift compensation (FRMW 0x0910), SYNC0
/// configuration (0x0981/0x0990/0x09A0) and `tx_rx_dc` cycles against the virtual drive.
#[test]
fn ethercrab_with_dc_sync0() {
    use ethercrab::DcSync;
    use ethercrab::subdevice_group::DcConfiguration;
    let (tx, rx, pdu_loop) = PDU_STORAGE_DC.try_split().expect("split once");
    let drive = DriveHandle::new(
        VirtualDrive::new(
            DriveConfig::default(),
            Box::new(InertiaPlant::new(J, RATIO)),
        )
        .unwrap(),
    );
    let bus = inprocess::spawn(tx, rx, vec![drive.clone()]).unwrap();
    let maindevice = MainDevice::new(
        pdu_loop,
        test_timeouts(),
        MainDeviceConfig {
            dc_static_sync_iterations: 1000,
            retry_behaviour: RetryBehaviour::Count(3),
        },
    );
    block_on(async {
        let mut group = maindevice
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .expect("init");
        for mut sd in group.iter_mut(&maindevice) {
            assert_eq!(sd.sdo_read::<u32>(0x1C32, 5).await.unwrap(), 250_000);
            sd.sdo_write(0x1C32, 1, 2u16).await.unwrap(); // sync mode: DC SYNC0
            sd.sdo_write(0x1C32, 2, 1_000_000u32).await.unwrap();
            sd.set_dc_sync(DcSync::Sync0);
        }
        let group = group.into_pre_op_pdi(&maindevice).await.expect("PDI");
        // Drift compensation loop: the reference clock reports no difference.
        for _ in 0..10 {
            group.tx_rx_sync_system_time(&maindevice).await.unwrap();
        }
        let diff = group
            .subdevice(&maindevice, 0)
            .unwrap()
            .register_read::<u32>(0x092Cu16)
            .await
            .unwrap();
        assert_eq!(diff & 0x7FFF_FFFF, 0);
        let group = group
            .configure_dc_sync(
                &maindevice,
                DcConfiguration {
                    start_delay: Duration::from_millis(10),
                    sync0_period: Duration::from_millis(1),
                    sync0_shift: Duration::ZERO,
                },
            )
            .await
            .expect("DC sync");
        let group = group.into_safe_op(&maindevice).await.expect("SAFE-OP");
        let group = group
            .request_into_op(&maindevice)
            .await
            .expect("OP request");
        let mut op = false;
        let mut times = Vec::new();
        for _ in 0..100 {
            let resp = group.tx_rx_dc(&maindevice).await.expect("tx_rx_dc");
            times.push(resp.extra.dc_system_time);
            if resp.all_op() {
                op = true;
                break;
            }
        }
        assert!(op, "reached OP with DC");
        // The drive's system time advances between cycles.
        assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
        // SYNC0 registers as ethercrab wrote them: cyclic unit + SYNC0 active, 1 ms.
        let sd = group.subdevice(&maindevice, 0).unwrap();
        assert_eq!(sd.register_read::<u8>(0x0981u16).await.unwrap(), 0x03);
        assert_eq!(sd.register_read::<u32>(0x09A0u16).await.unwrap(), 1_000_000);
    });
    drive.stop();
    bus.join().unwrap().unwrap();
}

static PDU_STORAGE_CHAIN: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();

/// Two virtual drives on one in-process bus, with DC: ethercrab finds both in cable order,
/// works out the topology from DL status, and the LRW working counter is 3 per drive.
#[test]
fn ethercrab_two_drives_in_a_chain() {
    let (tx, rx, pdu_loop) = PDU_STORAGE_CHAIN.try_split().expect("split once");
    let make = |serial| {
        DriveHandle::new(
            VirtualDrive::new(
                DriveConfig {
                    identity: Identity {
                        serial,
                        ..Identity::VIRTUAL_ELMO
                    },
                    ..DriveConfig::default()
                },
                Box::new(InertiaPlant::new(J, RATIO)),
            )
            .unwrap(),
        )
    };
    let drives = vec![make(11), make(22)];
    let bus = inprocess::spawn(tx, rx, drives.clone()).unwrap();
    let maindevice = MainDevice::new(
        pdu_loop,
        test_timeouts(),
        MainDeviceConfig {
            dc_static_sync_iterations: 100,
            ..MainDeviceConfig::default()
        },
    );
    block_on(async {
        let group = maindevice
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .expect("init");
        assert_eq!(group.len(), 2);
        let serials: Vec<u32> = group
            .iter(&maindevice)
            .map(|s| s.identity().serial)
            .collect();
        assert_eq!(serials, vec![11, 22]);
        // Propagation delay of the second device: half of the 1 µs round trip behind the first.
        let delays: Vec<u32> = group
            .iter(&maindevice)
            .map(|s| s.propagation_delay())
            .collect();
        assert_eq!(delays, vec![0, 500]);
        let group = group.into_op(&maindevice).await.expect("OP");
        // Default PDOs: 6 bytes out, 10 in, per drive.
        let resp = group.tx_rx(&maindevice).await.unwrap();
        assert_eq!(resp.working_counter, 6);
    });
    assert_eq!(drives[0].status().unwrap().station_address, 0x1000);
    assert_eq!(drives[1].status().unwrap().station_address, 0x1001);
    drives[0].stop();
    bus.join().unwrap().unwrap();
}
