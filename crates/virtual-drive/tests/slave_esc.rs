//! The virtual drive's ESC layer against hand-built frames: golden bytes, working counter
//! per command (ETG.1000.4 §5.4), FMMUs, SII EEPROM, AL state machine and refusal codes,
//! SM watchdog.
#![cfg(test)]

mod slave_common;
use slave_common::*;
use virtual_drive::{DriveConfig, FrameOutcome, Identity};

#[test]
fn golden_reply_of_a_three_datagram_frame() {
    let mut b = Bench::new(DriveConfig::default());
    #[rustfmt::skip]
    let mut frame = vec![
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x88, 0xa4,
        0x29, 0x10,
        // APWR position 0, 0x0010 ← 0x1001 (more follows)
        0x02, 0x42, 0x00, 0x00, 0x10, 0x00, 0x02, 0x80, 0x00, 0x00, 0x01, 0x10, 0x00, 0x00,
        // FPRD 0x1001, 0x0130, 2 bytes (more follows)
        0x04, 0x42, 0x01, 0x10, 0x30, 0x01, 0x02, 0x80, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        // BRD 0x0000, 1 byte (last)
        0x07, 0x42, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00,
    ];
    #[rustfmt::skip]
    let expected = vec![
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x12, 0x10, 0x10, 0x10, 0x10, 0x10, 0x88, 0xa4,
        0x29, 0x10,
        // ADP incremented, data echoed, WKC 1
        0x02, 0x42, 0x01, 0x00, 0x10, 0x00, 0x02, 0x80, 0x00, 0x00, 0x01, 0x10, 0x01, 0x00,
        // AL status INIT (0x01), WKC 1: the new address from the first datagram applies
        0x04, 0x42, 0x01, 0x10, 0x30, 0x01, 0x02, 0x80, 0x00, 0x00, 0x01, 0x00, 0x01, 0x00,
        // ESC type 0x11, ADP incremented, WKC 1
        0x07, 0x42, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x11, 0x01, 0x00,
        0x00, 0x00, 0x00,
    ];
    assert_eq!(b.drive.process_frame(&mut frame, 1000), FrameOutcome::Reply);
    assert_eq!(frame, expected);
}

#[test]
fn non_ethercat_and_malformed_frames_are_ignored() {
    let mut b = Bench::new(DriveConfig::default());
    let mut ip = frame(&[Dg::phys(BRD, 0, 0, vec![0])]);
    ip[12] = 0x08;
    ip[13] = 0x00;
    assert_eq!(b.drive.process_frame(&mut ip, 0), FrameOutcome::Ignored);
    let mut short = frame(&[Dg::phys(BRD, 0, 0, vec![0; 4])]);
    short[14] = 0xFF; // length beyond the frame
    short[15] = 0x17;
    assert_eq!(b.drive.process_frame(&mut short, 0), FrameOutcome::Ignored);
}

#[test]
fn working_counter_per_command() {
    let mut b = Bench::new(DriveConfig::default());
    // Auto-increment: addressed at position 0 only; ADP is incremented either way.
    let r = b.one(Dg::phys(APRD, 0, 0x0000, vec![0]));
    assert_eq!((r.wkc, r.adp(), r.data[0]), (1, 1, 0x11));
    let r = b.one(Dg::phys(APRD, 0xFFFF, 0x0000, vec![0]));
    assert_eq!((r.wkc, r.adp(), r.data[0]), (0, 0, 0));
    assert_eq!(b.one(Dg::phys(APWR, 0, 0x0010, vec![0x01, 0x10])).wkc, 1);
    // Read-write: +1 read, +2 write; the old value comes back.
    let r = b.one(Dg::phys(APRW, 0, 0x0010, vec![0x01, 0x10]));
    assert_eq!((r.wkc, r.data.clone()), (3, vec![0x01, 0x10]));
    // Configured address.
    assert_eq!(b.one(Dg::phys(FPRD, STATION, 0x0010, vec![0; 2])).wkc, 1);
    assert_eq!(b.one(Dg::phys(FPRD, 0x2222, 0x0010, vec![0; 2])).wkc, 0);
    assert_eq!(
        b.one(Dg::phys(FPWR, STATION, 0x0420, vec![0xE8, 0x03])).wkc,
        1
    );
    let r = b.one(Dg::phys(FPRW, STATION, 0x0420, vec![0xD0, 0x07]));
    assert_eq!((r.wkc, r.data.clone()), (3, vec![0xE8, 0x03]));
    assert_eq!(b.fprd_u16(0x0420), 0x07D0);
    // Broadcast: reads OR into the datagram.
    let r = b.one(Dg::phys(BRD, 0, 0x0000, vec![0x80]));
    assert_eq!((r.wkc, r.data[0], r.adp()), (1, 0x91, 1));
    assert_eq!(b.one(Dg::phys(BWR, 0, 0x0420, vec![0xE8, 0x03])).wkc, 1);
    assert_eq!(b.one(Dg::phys(BRW, 0, 0x0420, vec![0xE8, 0x03])).wkc, 3);
    // Read-multiple-write: the addressed device reads, the others write.
    let r = b.one(Dg::phys(ARMW, 0, 0x0010, vec![0; 2]));
    assert_eq!((r.wkc, r.data.clone()), (1, STATION.to_le_bytes().to_vec()));
    let r = b.one(Dg::phys(FRMW, STATION, 0x0910, vec![0; 8]));
    assert_eq!(r.wkc, 1);
    let r = b.one(Dg::phys(FRMW, 0x7777, 0x0920, vec![5, 0, 0, 0, 0, 0, 0, 0]));
    assert_eq!(r.wkc, 1, "not the reference: writes");
    let (d, _) = b.fprd(0x0920, 8);
    assert_eq!(d[0], 5);
    // Read-only register: the write is counted, the value stays.
    assert_eq!(b.fpwr(0x0000, &[0x55]), 1);
    assert_eq!(b.fprd(0x0000, 1).0, vec![0x11]);
    // NOP: nothing.
    assert_eq!(b.one(Dg::phys(0, 0, 0x0000, vec![0])).wkc, 0);
}

#[test]
fn dc_registers_absent_without_dc() {
    let mut b = Bench::new(DriveConfig {
        distributed_clocks: false,
        ..DriveConfig::default()
    });
    // ethercrab latches DC receive times with a BWR to 0x0900 expecting WKC = #DC devices.
    assert_eq!(b.one(Dg::phys(BWR, 0, 0x0900, vec![0; 4])).wkc, 0);
    assert_eq!(b.one(Dg::phys(BRD, 0, 0x0910, vec![0; 8])).wkc, 0);
    assert_eq!(b.one(Dg::phys(BRD, 0, 0x0008, vec![0; 2])).data, vec![0, 0]);

    let mut b = Bench::new(DriveConfig::default());
    assert_eq!(
        b.one(Dg::phys(BRD, 0, 0x0008, vec![0; 2])).data,
        vec![0x0C, 0x01]
    );
    assert_eq!(b.one(Dg::phys(BWR, 0, 0x0900, vec![0; 4])).wkc, 1);
    b.assign_address();
    // System time = local time + offset 0x0920, and advances with the local clock.
    b.fpwr(0x0920, &1_000_000_000u64.to_le_bytes());
    let (t1, _) = b.fprd(0x0910, 8);
    let (t2, _) = b.fprd(0x0910, 8);
    let t1 = u64::from_le_bytes(t1.try_into().unwrap());
    let t2 = u64::from_le_bytes(t2.try_into().unwrap());
    assert_eq!(t2 - t1, 10_000, "Bench advances 10 µs per frame");
    assert_eq!(t1, 1_000_000_000 + b.now_ns - 10_000);
}

#[test]
fn lrd_lwr_lrw_through_fmmus() {
    let mut b = Bench::new(DriveConfig::default());
    b.assign_address();
    // Plain RAM, no SyncManager in front of it.
    b.fpwr(0x1E00, &[1, 2, 3, 4]);
    b.write_fmmu(0, 0x0001_0000, 4, 0x1E00, 0x01); // read
    b.write_fmmu(1, 0x0001_0004, 4, 0x1F00, 0x02); // write
    let r = b.one(Dg::logical(LRW, 0x0001_0000, vec![0, 0, 0, 0, 9, 8, 7, 6]));
    assert_eq!((r.wkc, r.data.clone()), (3, vec![1, 2, 3, 4, 9, 8, 7, 6]));
    assert_eq!(b.fprd(0x1F00, 4).0, vec![9, 8, 7, 6]);
    let r = b.one(Dg::logical(LRD, 0x0001_0000, vec![0xAA; 8]));
    assert_eq!(
        (r.wkc, r.data.clone()),
        (1, vec![1, 2, 3, 4, 0xAA, 0xAA, 0xAA, 0xAA])
    );
    let r = b.one(Dg::logical(LWR, 0x0001_0002, vec![5, 5, 5, 5]));
    assert_eq!(r.wkc, 1, "LWR counts +1 per write");
    assert_eq!(b.fprd(0x1F00, 4).0, vec![5, 5, 7, 6]);
    assert_eq!(
        b.fprd(0x1E00, 4).0,
        vec![1, 2, 3, 4],
        "read FMMU is not written"
    );
    // Outside every FMMU: untouched, not counted.
    let r = b.one(Dg::logical(LRW, 0x0002_0000, vec![7; 4]));
    assert_eq!((r.wkc, r.data.clone()), (0, vec![7; 4]));
}

/// CRC-8 as ETG.2010 §2.1 defines it (x⁸+x²+x+1, init 0xFF, MSB first), written separately
/// from the drive's.
fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        for i in (0..8).rev() {
            let bit = ((b >> i) & 1) ^ (crc >> 7);
            crc <<= 1;
            if bit == 1 {
                crc ^= 0x07;
            }
        }
    }
    crc
}

#[test]
fn sii_image_layout() {
    // Check value of this CRC-8 variant for "123456789", from a separate Python bit loop.
    assert_eq!(crc8(b"123456789"), 0xFB);
    let b = Bench::new(DriveConfig::default());
    let e = b.drive.eeprom();
    let word = |w: usize| u16::from_le_bytes([e[2 * w], e[2 * w + 1]]);
    assert_eq!(e.len(), 2048);
    assert_eq!(word(7) as u8, crc8(&e[..14]));
    let id = Identity::VIRTUAL_ELMO;
    assert_eq!(u32::from(word(8)) | u32::from(word(9)) << 16, id.vendor_id);
    assert_eq!(
        u32::from(word(10)) | u32::from(word(11)) << 16,
        id.product_code
    );
    // Standard mailbox: receive 0x1000/128, send 0x1080/128, CoE.
    assert_eq!(
        [word(0x18), word(0x19), word(0x1A), word(0x1B), word(0x1C)],
        [0x1000, 128, 0x1080, 128, 0x0004]
    );
    assert_eq!(word(0x3E), 0x000F);
    // Walk the categories.
    let mut w = 0x40;
    let mut seen = Vec::new();
    let mut strings = Vec::new();
    let mut general = Vec::new();
    loop {
        let ty = word(w);
        if ty == 0xFFFF {
            break;
        }
        let len = usize::from(word(w + 1));
        let data = &e[2 * (w + 2)..2 * (w + 2 + len)];
        seen.push(ty);
        match ty {
            10 => {
                let mut p = 1;
                for _ in 0..data[0] {
                    let n = usize::from(data[p]);
                    strings.push(String::from_utf8(data[p + 1..p + 1 + n].to_vec()).unwrap());
                    p += 1 + n;
                }
            }
            30 => general = data.to_vec(),
            40 => assert_eq!(&data[..3], &[1, 2, 3]),
            41 => {
                let sms: Vec<(u16, u8, u8)> = data
                    .chunks(8)
                    .map(|c| (u16::from_le_bytes([c[0], c[1]]), c[4], c[7]))
                    .collect();
                assert_eq!(
                    sms,
                    vec![
                        (0x1000, 0x26, 1),
                        (0x1080, 0x22, 2),
                        (0x1100, 0x64, 3),
                        (0x1200, 0x20, 4)
                    ]
                );
            }
            other => panic!("unexpected category {other}"),
        }
        w += 2 + len;
    }
    assert_eq!(seen, vec![10, 30, 40, 41]);
    assert_eq!(general.len(), 32);
    assert_eq!(
        strings[usize::from(general[3]) - 1],
        "fourbar virtual servo"
    );
    assert_eq!(
        general[5] & 0x20,
        0,
        "complete access not advertised, as on Elmo"
    );
}

#[test]
fn sii_reads_of_8_and_4_bytes_and_alias_write() {
    for (read8, n) in [(true, 8usize), (false, 4)] {
        let mut b = Bench::new(DriveConfig {
            sii_read_8_bytes: read8,
            ..DriveConfig::default()
        });
        b.assign_address();
        // Read request for word 0x08 (vendor ID): control byte 1 bit 0, address 0x0008.
        assert_eq!(b.fpwr(0x0502, &[0x00, 0x01, 0x08, 0x00, 0x00, 0x00]), 1);
        let ctl = b.fprd_u16(0x0502);
        assert_eq!(ctl & 0x8000, 0, "not busy");
        assert_eq!(ctl & 0x0040 != 0, read8, "read size bit");
        let (d, _) = b.fprd(0x0508, 8);
        let mut want = vec![0x9A, 0, 0, 0, 0x02, 0x04, 0xF0, 0x00];
        want.truncate(n);
        assert_eq!(&d[..n], &want[..]);
        let _ = b.drive.eeprom();
    }
    let mut b = Bench::new(DriveConfig::default());
    b.assign_address();
    // Write word 4 (alias) = 0x1234, then reload: register 0x0012 takes it.
    b.fpwr(0x0508, &[0x34, 0x12]);
    b.fpwr(0x0502, &[0x01, 0x02, 0x04, 0x00, 0x00, 0x00]);
    assert_eq!(b.fprd_u16(0x0502) & 0x2000, 0, "no command error");
    b.fpwr(0x0502, &[0x00, 0x04, 0x00, 0x00, 0x00, 0x00]);
    assert_eq!(b.fprd_u16(0x0012), 0x1234);
    // Write without the write-enable bit: command error.
    b.fpwr(0x0502, &[0x00, 0x02, 0x04, 0x00, 0x00, 0x00]);
    assert_ne!(b.fprd_u16(0x0502) & 0x2000, 0);
}

#[test]
fn al_state_machine_and_refusal_codes() {
    let mut b = Bench::new(DriveConfig::default());
    b.assign_address();
    assert_eq!(b.al(), (1, false, 0));
    // INIT → OP is not a valid transition.
    assert_eq!(b.request_state(0x08), (1, true, 0x0011));
    // The error blocks upward requests until acknowledged.
    b.configure_mailbox(128);
    assert_eq!(b.request_state(0x02), (1, true, 0x0011));
    // Unknown state / bootstrap.
    assert_eq!(b.request_state(0x15), (1, true, 0x0012));
    assert_eq!(b.request_state(0x13), (1, true, 0x0013));
    // Mailbox SM of the wrong size: invalid mailbox configuration.
    b.write_sm(0, 0x1000, 16, 0x26, true);
    assert_eq!(b.request_state(0x12), (1, true, 0x0016));
    b.configure_mailbox(128);
    assert_eq!(b.request_state(0x12), (2, false, 0));
    // PRE-OP → OP skips SAFE-OP.
    assert_eq!(b.request_state(0x08), (2, true, 0x0011));
    // Default PDOs: 0x1600 = 6 bytes out, 0x1A00 = 10 bytes in.
    b.write_sm(2, 0x1100, 5, 0x64, true);
    b.write_sm(3, 0x1200, 10, 0x20, true);
    assert_eq!(b.request_state(0x14), (2, true, 0x001D));
    b.write_sm(2, 0x1100, 6, 0x64, true);
    b.write_sm(3, 0x1200, 14, 0x20, true);
    assert_eq!(b.request_state(0x14), (2, true, 0x001E));
    b.write_sm(3, 0x1200, 10, 0x20, true);
    assert_eq!(b.request_state(0x14), (4, false, 0));
    assert_eq!(b.request_state(0x08), (8, false, 0));
    // Down to INIT: mailbox closed.
    assert_eq!(b.request_state(0x01), (1, false, 0));
    assert_eq!(b.fpwr(0x1000, &[0; 128]), 0, "SM0 deactivated in INIT");
}

/// OP with the default PDOs mapped by FMMU0 (outputs, logical 0..6) and FMMU1 (inputs,
/// logical 6..16).
fn to_op(b: &mut Bench) {
    b.enter_pre_op(128);
    b.write_sm(2, 0x1100, 6, 0x64, true);
    b.write_sm(3, 0x1200, 10, 0x20, true);
    b.write_fmmu(0, 0, 6, 0x1100, 0x02);
    b.write_fmmu(1, 6, 10, 0x1200, 0x01);
    let r = b.one(Dg::logical(LRW, 0, vec![0; 16]));
    assert_eq!(r.wkc, 0, "process data SMs closed in PRE-OP");
    assert_eq!(b.request_state(0x04), (4, false, 0));
    assert_eq!(b.request_state(0x08), (8, false, 0));
}

/// Two LRW cycles with controlword `cw`; returns the statusword from the second reply (the
/// inputs a frame reads were sampled before its outputs were applied: one cycle of lag).
fn cycle(b: &mut Bench, cw: u16) -> u16 {
    one_cycle(b, cw);
    one_cycle(b, cw)
}

fn one_cycle(b: &mut Bench, cw: u16) -> u16 {
    let mut out = vec![0u8; 16];
    out[4..6].copy_from_slice(&cw.to_le_bytes());
    let r = b.one(Dg::logical(LRW, 0, out));
    assert_eq!(r.wkc, 3);
    // 0x1A00: position (4), digital inputs (4), statusword (2).
    u16::from_le_bytes([r.data[14], r.data[15]])
}

#[test]
fn sm_watchdog_leaves_op_and_faults_the_drive() {
    let mut b = Bench::new(DriveConfig::default());
    to_op(&mut b);
    assert_eq!(
        one_cycle(&mut b, 0x0000) & 0x006F,
        0x0040,
        "switch on disabled at start"
    );
    assert_eq!(cycle(&mut b, 0x0006) & 0x006F, 0x0021);
    assert_eq!(cycle(&mut b, 0x0007) & 0x006F, 0x0023);
    assert_eq!(cycle(&mut b, 0x000F) & 0x006F, 0x0027);
    // Default watchdog: 1000 × (2498 + 2) × 40 ns = 100 ms.
    let t0 = b.now_ns;
    b.drive.tick(t0 + 99_000_000);
    assert_eq!(
        b.drive.status().al_state,
        ethercat_drive::error::AlState::Op
    );
    b.now_ns = t0 + 99_000_000;
    cycle(&mut b, 0x000F);
    let t1 = b.now_ns;
    b.drive.tick(t1 + 100_000_000);
    assert_eq!(
        b.drive.status().al_state,
        ethercat_drive::error::AlState::Op
    );
    b.drive.tick(t1 + 100_000_001);
    b.now_ns = t1 + 100_000_001;
    assert_eq!(b.al(), (4, true, 0x001B));
    assert_eq!(b.fprd_u16(0x0440) & 1, 0, "watchdog status: expired");
    let st = b.drive.status();
    assert_eq!(st.power_state, ethercat_drive::cia402::PowerState::Fault);
    assert_eq!(st.tau_link_nm, 0.0);
    assert_eq!(b.drive.read_object(0x603F, 0).unwrap(), vec![0x30, 0x81]);
    assert_eq!(st.stats.watchdog_trips, 1);
    // Recovery: acknowledge into SAFE-OP, back to OP, fault reset (rising edge of bit 7).
    assert_eq!(b.request_state(0x14), (4, false, 0));
    assert_eq!(b.request_state(0x08), (8, false, 0));
    assert_eq!(cycle(&mut b, 0x0000) & 0x004F, 0x0008);
    assert_eq!(cycle(&mut b, 0x0080) & 0x004F, 0x0040);
    assert_eq!(b.drive.read_object(0x603F, 0).unwrap(), vec![0, 0]);
}

#[test]
fn watchdog_disabled_by_zero_time() {
    let mut b = Bench::new(DriveConfig::default());
    to_op(&mut b);
    b.fpwr(0x0420, &[0, 0]);
    let t = b.now_ns;
    b.drive.tick(t + 10_000_000_000);
    assert_eq!(
        b.drive.status().al_state,
        ethercat_drive::error::AlState::Op
    );
}

mod robustness {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        /// Whatever a frame holds, the drive answers, drops or ignores it; it never panics,
        /// and a reply keeps the frame length.
        #[test]
        fn arbitrary_frames_never_panic(
            dgs in proptest::collection::vec(
                (0u8..16, any::<u16>(), 0u16..0x1400, proptest::collection::vec(any::<u8>(), 0..64)),
                1..6,
            ),
            garbage in proptest::collection::vec(any::<u8>(), 0..40),
            cut in 0usize..200,
        ) {
            let mut b = Bench::new(DriveConfig::default());
            let list: Vec<Dg> = dgs
                .into_iter()
                .map(|(cmd, adp, ado, data)| Dg::phys(cmd, adp, ado, data))
                .collect();
            let mut f = frame(&list);
            f.extend_from_slice(&garbage);
            let len = f.len();
            let _ = b.drive.process_frame(&mut f, 1);
            prop_assert_eq!(f.len(), len);
            // Truncated or corrupted headers are ignored, not trusted.
            let mut t = frame(&list);
            t.truncate(cut.min(t.len()));
            let _ = b.drive.process_frame(&mut t, 2);
            let mut g = frame(&list);
            if g.len() > 16 {
                g[14] = garbage.first().copied().unwrap_or(0xFF);
                g[15] = 0x17;
            }
            let _ = b.drive.process_frame(&mut g, 3);
        }
    }
}
