//! Recovery as a real ESC recovers: whatever a peer wrote into the SyncManager, FMMU,
//! SII-interface and AL-control registers, a master's standard reset and init (ethercrab's:
//! AL control INIT + acknowledge, FMMUs, SMs and DC blanked, then the usual bring-up) brings
//! the drive to OP and cyclic process data again, in process; and SOEM's init over a veth
//! pair (skipped, saying why, without root, `ip` or `pysoem`).
#![cfg(test)]

mod slave_common;
use ethercat_drive::error::AlState;
use ethercrab::std::ethercat_now;
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use futures_lite::future::block_on;
use slave_common::net::{Veth, serve_in_namespace, sh, veth_skip_reason};
use std::time::Duration;
use virtual_drive::testing::{
    InertiaPlant, bring_to_op_cst, build_frame, physical, working_counter,
};
use virtual_drive::{CommandCode, DriveConfig, DriveHandle, PlantClock, VirtualDrive, inprocess};

const MAX_FRAMES: usize = 16;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

/// Register regions a peer scribbles into: (start, end exclusive).
const REGIONS: [(u16, u16); 4] = [
    (0x0120, 0x0122), // AL control
    (0x0500, 0x0510), // SII interface
    (0x0600, 0x0700), // FMMUs
    (0x0800, 0x0880), // SyncManagers
];

/// xorshift64*: a deterministic, seedable stream (the seed is printed on failure).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// `writes` random writes (broadcast, 1–16 bytes, random data) into [`REGIONS`], each in a
/// frame of its own as a peer on the segment would send them. Only EEPROM writes are left
/// out (see below).
fn scribble(drive: &mut VirtualDrive, seed: u64, writes: usize, now_ns: &mut u64) {
    scribble_with(drive, seed, writes, now_ns, false);
}

/// [`scribble`]; with `any_command`, each write is one of BWR, APWR, FPWR, BRW or ARMW
/// anywhere in the registers or the first KiB of process RAM, or an LWR/LRW at a logical
/// address near the process image.
fn scribble_with(
    drive: &mut VirtualDrive,
    seed: u64,
    writes: usize,
    now_ns: &mut u64,
    any_command: bool,
) {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    for _ in 0..writes {
        let (start, end) = if any_command {
            (0x0000, 0x1400)
        } else {
            REGIONS[rng.below(REGIONS.len() as u64) as usize]
        };
        let addr = start + rng.below(u64::from(end - start)) as u16;
        let len = 1 + rng.below(16) as usize;
        let mut data: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        // EEPROM write enable (0x0502 bit 0) off: with it, a write command really rewrites
        // the EEPROM, on a real ESC as here, and no reset can undo that.
        if let Some(b) = data.get_mut(usize::from(0x0502u16.wrapping_sub(addr))) {
            *b &= !0x01;
        }
        let (cmd, address) = if any_command {
            match rng.below(7) {
                0 => (CommandCode::Bwr, physical(0, addr)),
                1 => (CommandCode::Apwr, physical(0, addr)),
                2 => (CommandCode::Fpwr, physical(0x1000, addr)),
                3 => (CommandCode::Brw, physical(0, addr)),
                4 => (CommandCode::Armw, physical(0, addr)),
                5 => (CommandCode::Lwr, (rng.below(64) as u32).to_le_bytes()),
                _ => (CommandCode::Lrw, (rng.below(64) as u32).to_le_bytes()),
            }
        } else {
            (CommandCode::Bwr, physical(0, addr))
        };
        let mut f = build_frame(&[(cmd, address, &data)]);
        *now_ns += 20_000;
        let _ = drive.process_frame(&mut f, *now_ns);
    }
}

fn timeouts() -> Timeouts {
    Timeouts {
        wait_loop_delay: Duration::from_millis(1),
        pdu: Duration::from_millis(500),
        eeprom: Duration::from_millis(500),
        state_transition: Duration::from_secs(2),
        ..Timeouts::default()
    }
}

/// ethercrab's standard init of the drive to OP with the Elmo CST mapping, and 20 cycles of
/// process data; `Err` says which step failed.
fn ethercrab_to_op(drive: &DriveHandle) -> Result<(), String> {
    let storage: &'static PduStorage<MAX_FRAMES, MAX_PDU_DATA> =
        Box::leak(Box::new(PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().expect("split once");
    let bus = inprocess::spawn(tx, rx, vec![drive.clone()]).unwrap();
    let maindevice = MainDevice::new(
        pdu_loop,
        timeouts(),
        MainDeviceConfig {
            dc_static_sync_iterations: 10,
            retry_behaviour: RetryBehaviour::Count(3),
        },
    );
    let result = block_on(async {
        let group = maindevice
            .init_single_group::<2, 64>(ethercat_now)
            .await
            .map_err(|e| format!("init: {e}"))?;
        let sd = group
            .subdevice(&maindevice, 0)
            .map_err(|e| format!("subdevice: {e}"))?;
        for (index, pdos) in [(0x1C12u16, [0x1602u16, 0x160B]), (0x1C13, [0x1A02, 0x1A11])] {
            sd.sdo_write(index, 0, 0u8)
                .await
                .map_err(|e| format!("SDO {index:#06x}:0 = 0: {e}"))?;
            for (i, pdo) in pdos.iter().enumerate() {
                sd.sdo_write(index, i as u8 + 1, *pdo)
                    .await
                    .map_err(|e| format!("SDO {index:#06x}:{}: {e}", i + 1))?;
            }
            sd.sdo_write(index, 0, 2u8)
                .await
                .map_err(|e| format!("SDO {index:#06x}:0 = 2: {e}"))?;
        }
        let group = group
            .into_op(&maindevice)
            .await
            .map_err(|e| format!("into OP: {e}"))?;
        let mut good = 0;
        for _ in 0..20 {
            let r = group
                .tx_rx(&maindevice)
                .await
                .map_err(|e| format!("tx_rx: {e}"))?;
            if r.working_counter == 3 {
                good += 1;
            }
        }
        if good < 19 {
            return Err(format!("LRW working counter 3 in {good} of 20 cycles"));
        }
        let st = drive.status().map_err(|e| e.to_string())?;
        if st.al_state != AlState::Op {
            return Err(format!("drive in {:?}", st.al_state));
        }
        Ok(())
    });
    drive.stop();
    let _ = bus.join();
    result
}

fn drive_in_op() -> VirtualDrive {
    let mut d = VirtualDrive::new(
        DriveConfig::default(),
        Box::new(InertiaPlant::new(2e-3, 4.0)),
    )
    .unwrap();
    bring_to_op_cst(&mut d, 0).unwrap();
    d
}

/// Seeds to try: `SLAVE_RECOVERY_SEEDS` widens the search outside the test command.
fn seeds() -> u64 {
    std::env::var("SLAVE_RECOVERY_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12)
}

#[test]
fn ethercrab_init_recovers_after_random_register_writes() {
    let mut failures = Vec::new();
    for seed in 0..seeds() {
        let mut d = drive_in_op();
        let mut now = 1_000_000;
        scribble(&mut d, seed, 4000, &mut now);
        let handle = DriveHandle::new(d);
        if let Err(e) = ethercrab_to_op(&handle) {
            failures.push(format!("seed {seed}: {e}; drive {:?}", handle.status()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn ethercrab_init_recovers_after_random_writes_of_any_command_anywhere() {
    let mut failures = Vec::new();
    for seed in 0..seeds() {
        let mut d = drive_in_op();
        let mut now = 1_000_000;
        scribble_with(&mut d, 500 + seed, 4000, &mut now, true);
        let handle = DriveHandle::new(d);
        if let Err(e) = ethercrab_to_op(&handle) {
            failures.push(format!("seed {seed}: {e}; drive {:?}", handle.status()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The write that used to leave the drive unreachable: a SyncManager whose buffer lies over
/// the register space (here SM4 over the SM registers themselves, master-read direction)
/// refused every later write there, so no master could blank it. A real ESC's SyncManagers
/// guard process RAM only.
#[test]
fn a_sync_manager_over_registers_does_not_lock_them() {
    let mut d = drive_in_op();
    let mut sm4 = 0x0800u16.to_le_bytes().to_vec();
    sm4.extend_from_slice(&0x0080u16.to_le_bytes());
    sm4.extend_from_slice(&[0x00, 0x00, 0x01, 0x00]); // buffered, master reads, enabled
    let mut f = build_frame(&[(CommandCode::Bwr, physical(0, 0x0820), &sm4)]);
    d.process_frame(&mut f, 1_000_000);
    // ethercrab's blanking of SM4, then a read of the blanked registers.
    let mut f = build_frame(&[(CommandCode::Bwr, physical(0, 0x0820), &[0u8; 8])]);
    d.process_frame(&mut f, 1_010_000);
    assert_eq!(working_counter(&f, 0), Some(1), "blanking write accepted");
    let mut f = build_frame(&[(CommandCode::Brd, physical(0, 0x0820), &[0u8; 8])]);
    d.process_frame(&mut f, 1_020_000);
    assert_eq!(working_counter(&f, 0), Some(1));
    // Status byte (+5) and PDI control (+7) are not written by the master.
    assert_eq!(f[26..32], [0u8; 6], "SM4 blanked");
}

/// SOEM's `config_init` (its reset blanks FMMUs, SMs, DC activation and hands the EEPROM to
/// the master), mapping, SAFE-OP, OP and CST (tests/slave_soem.py) after the same writes.
#[test]
fn soem_init_recovers_after_random_register_writes() {
    if let Some(why) = veth_skip_reason() {
        eprintln!("SKIPPED soem recovery: {why}");
        return;
    }
    if !sh(&["python3", "-c", "import pysoem"]) {
        eprintln!("SKIPPED soem recovery: python3 with pysoem is missing (pip install pysoem)");
        return;
    }
    let veth = Veth::new("r").expect("create veth pair and namespace");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/slave_soem.py");
    for seed in 0..3 {
        let config = DriveConfig {
            clock: PlantClock::RealTime { max_step_s: 1e-3 },
            distributed_clocks: false,
            ..DriveConfig::default()
        };
        let mut d = VirtualDrive::new(config, Box::new(InertiaPlant::new(2e-3, 4.0))).unwrap();
        bring_to_op_cst(&mut d, 0).unwrap();
        let mut now = 1_000_000;
        scribble(&mut d, 1000 + seed, 4000, &mut now);
        let drive = DriveHandle::new(d);
        let server = serve_in_namespace(&veth, drive.clone());
        let out = std::process::Command::new("python3")
            .arg(script)
            .arg(&veth.master_end)
            .output()
            .expect("run python3");
        drive.stop();
        let _ = server.join();
        assert!(
            out.status.success(),
            "seed {seed}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// A repeat request toggled while SM1 is disabled (as a blanking of the SM registers can do)
/// only acknowledges it: posting the last reply into a disabled channel left "mailbox
/// full" set with a stale reply, which the next master read as the answer to its request.
#[test]
fn a_repeat_request_on_a_disabled_mailbox_posts_nothing() {
    let mut d = drive_in_op(); // its bring-up exchanged SDOs: there is a last reply
    let mut now = 1_000_000;
    let mut send = |d: &mut VirtualDrive, cmd, ado: u16, data: &[u8]| {
        let mut f = build_frame(&[(cmd, physical(0, ado), data)]);
        now += 10_000;
        d.process_frame(&mut f, now);
        f
    };
    // SM1 activate: disabled, repeat bit toggled.
    send(&mut d, CommandCode::Bwr, 0x080E, &[0x02]);
    let f = send(&mut d, CommandCode::Brd, 0x080D, &[0]);
    assert_eq!(f[26] & 0x08, 0, "SM1 not full while disabled");
    // Enabled again with the same repeat bit: no repeat pending, still nothing to read.
    send(&mut d, CommandCode::Bwr, 0x080E, &[0x03]);
    let f = send(&mut d, CommandCode::Brd, 0x080D, &[0]);
    assert_eq!(f[26] & 0x08, 0, "no stale reply in SM1");
    let f = send(&mut d, CommandCode::Brd, 0x080F, &[0]);
    assert_eq!(f[26] & 0x02, 0x02, "repeat acknowledged");
}
