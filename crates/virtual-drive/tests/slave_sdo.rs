//! CoE SDO server of the virtual drive through its mailbox SyncManagers, with requests built
//! byte by byte from ETG.1000.6 §5.6.2: expedited, normal and segmented transfers, complete
//! access, PDO assignment rules and abort codes.
#![cfg(test)]

mod slave_common;
use slave_common::*;
use virtual_drive::{DriveConfig, sdo_abort};

const NAME: &str = "fourbar virtual servo"; // 21 bytes

fn pre_op(mbx: u16) -> Bench {
    let mut b = Bench::new(DriveConfig {
        mailbox_bytes: mbx,
        ..DriveConfig::default()
    });
    b.enter_pre_op(mbx);
    b
}

/// Expedited upload request (ccs = 2).
fn upload(b: &mut Bench, mbx: u16, index: u16, sub: u8) -> Vec<u8> {
    b.mailbox(&Bench::sdo_request(0x40, index, sub, &[]), mbx)
}

#[test]
fn mailbox_sync_manager_rules() {
    let mut b = pre_op(128);
    // Reading the empty slave→master mailbox is refused (WKC 0).
    assert_eq!(b.fprd(0x1080, 128).1, 0);
    // The master cannot write into the slave→master mailbox.
    assert_eq!(b.fpwr(0x1080, &[0; 128]), 0);
    // A request fills SM1; reading it out empties it.
    let req = Bench::sdo_request(0x40, 0x1000, 0, &[]);
    let mut buf = req.clone();
    buf.resize(128, 0);
    assert_eq!(b.fpwr(0x1000, &buf), 1);
    assert_eq!(b.fprd(0x080D, 1).0[0] & 0x08, 0x08);
    // A second request while the first answer waits is accepted (SM0 is empty again) and
    // its answer is queued.
    assert_eq!(b.fpwr(0x1000, &buf), 1);
    assert_eq!(b.fprd(0x1080, 128).1, 1);
    assert_eq!(b.fprd(0x080D, 1).0[0] & 0x08, 0x08, "queued answer posted");
    assert_eq!(b.fprd(0x1080, 128).1, 1);
    assert_eq!(b.fprd(0x080D, 1).0[0] & 0x08, 0);
}

#[test]
fn expedited_upload_and_download() {
    let mut b = pre_op(128);
    let r = upload(&mut b, 128, 0x1018, 1);
    // scs = 2, expedited, size indicated, n = 0 → 0x43; data = vendor ID.
    assert_eq!(sdo_reply(&r), (0x43, 0x1018, 1, vec![0x9A, 0, 0, 0]));
    let r = upload(&mut b, 128, 0x6061, 0);
    // One byte: n = 3 unused → 0x4F.
    assert_eq!(sdo_reply(&r).0, 0x4F);
    // Download 0x6072 = 1500 ‰: ccs = 1, expedited, size indicated, n = 2 → 0x2B.
    let r = b.mailbox(&Bench::sdo_request(0x2B, 0x6072, 0, &[0xDC, 0x05]), 128);
    assert_eq!(sdo_reply(&r).0, 0x60);
    assert_eq!(b.drive.read_object(0x6072, 0).unwrap(), vec![0xDC, 0x05]);
    // Wrong length for a u16 (4 bytes, n = 0): abort 0x06070010.
    let r = b.mailbox(&Bench::sdo_request(0x23, 0x6072, 0, &[1, 2, 3, 4]), 128);
    assert_eq!(abort_code(&r), Some(sdo_abort::LENGTH));
}

#[test]
fn abort_codes() {
    let mut b = pre_op(128);
    let cases: [(Vec<u8>, u32); 5] = [
        (Bench::sdo_request(0x40, 0x2345, 0, &[]), 0x0602_0000),
        (Bench::sdo_request(0x40, 0x1018, 9, &[]), 0x0609_0011),
        (Bench::sdo_request(0x2B, 0x6041, 0, &[0, 0]), 0x0601_0002),
        // PDO assignment entry while subindex 0 is not 0.
        (
            Bench::sdo_request(0x2B, 0x1C12, 1, &[0x02, 0x16]),
            0x0800_0022,
        ),
        // Unknown command specifier (ccs = 7).
        (Bench::sdo_request(0xE0, 0x1000, 0, &[]), 0x0504_0001),
    ];
    for (req, code) in cases {
        let r = b.mailbox(&req, 128);
        let (cmd, index, sub, _) = sdo_reply(&r);
        assert_eq!(cmd, 0x80);
        assert_eq!(abort_code(&r), Some(code), "request {:02x?}", &req[8..12]);
        assert_eq!(
            (index, sub),
            (u16::from_le_bytes([req[9], req[10]]), req[11])
        );
    }
}

#[test]
fn normal_upload_fits_in_one_mailbox() {
    let mut b = pre_op(128);
    let r = upload(&mut b, 128, 0x1008, 0);
    let (cmd, _, _, rest) = sdo_reply(&r);
    assert_eq!(cmd, 0x41, "normal upload, size indicated");
    assert_eq!(u32::from_le_bytes(rest[..4].try_into().unwrap()), 21);
    assert_eq!(&rest[4..25], NAME.as_bytes());
}

#[test]
fn segmented_upload_with_a_small_mailbox() {
    // 32-byte mailbox: 32 − 6 − 2 − 8 = 16 data bytes in the initiate response, then
    // segments of up to 32 − 6 − 3 = 23 bytes.
    let mut b = pre_op(32);
    let r = upload(&mut b, 32, 0x1008, 0);
    let (cmd, _, _, rest) = sdo_reply(&r);
    assert_eq!(cmd, 0x41);
    assert_eq!(u32::from_le_bytes(rest[..4].try_into().unwrap()), 21);
    let mut got = rest[4..20].to_vec();
    // Upload segment request, toggle 0 (ccs = 3 → 0x60).
    let r = b.mailbox(&Bench::segment_request(0x60, &[0; 7]), 32);
    let len = usize::from(u16::from_le_bytes([r[0], r[1]]));
    let seg_cmd = r[8];
    // 5 bytes left: toggle 0, n = 7 − 5 = 2 unused, last → 0b000_0_010_1.
    assert_eq!(seg_cmd, 0x05);
    assert_eq!(len, 3 + 7);
    got.extend_from_slice(&r[9..14]);
    assert_eq!(got, NAME.as_bytes());
    // No transfer left: another segment request is an error.
    let r = b.mailbox(&Bench::segment_request(0x70, &[0; 7]), 32);
    assert_eq!(abort_code(&r), Some(sdo_abort::COMMAND));
}

#[test]
fn segmented_download_with_toggle_check() {
    // Complete-access download of the whole 0x1600 mapping (sub 0 padded to 16 bits + 8 × u32
    // = 34 bytes) through a 32-byte mailbox: normal initiate with 16 bytes, then segments.
    let mut b = pre_op(32);
    let mut data = vec![2u8, 0];
    for raw in [0x6071_0010u32, 0x6040_0010, 0, 0, 0, 0, 0, 0] {
        data.extend_from_slice(&raw.to_le_bytes());
    }
    assert_eq!(data.len(), 34);
    // ccs = 1, complete access (0x10), size indicated → 0x31; size, then 16 data bytes.
    let mut init = (data.len() as u32).to_le_bytes().to_vec();
    init.extend_from_slice(&data[..16]);
    let mut req = Bench::sdo_request(0x31, 0x1600, 0, &[]);
    req.truncate(12);
    req.extend_from_slice(&init);
    let body_len = (req.len() - 6) as u16;
    req[..2].copy_from_slice(&body_len.to_le_bytes());
    let r = b.mailbox(&req, 32);
    assert_eq!(sdo_reply(&r).0, 0x60);
    // Segment 1 (toggle 0), 16 bytes, not last.
    let r = b.mailbox(&Bench::segment_request(0x00, &data[16..32]), 32);
    assert_eq!(r[8], 0x20);
    // Repeating toggle 0 is a toggle error.
    let r = b.mailbox(&Bench::segment_request(0x01, &data[32..]), 32);
    assert_eq!(abort_code(&r), Some(sdo_abort::TOGGLE));
    // Again, properly: initiate, segment toggle 0, last segment toggle 1 with 2 bytes
    // (n = 5 unused, c = 1 → 0x10 | 0x0A | 0x01 = 0x1B).
    b.mailbox(&req, 32);
    b.mailbox(&Bench::segment_request(0x00, &data[16..32]), 32);
    let r = b.mailbox(
        &Bench::segment_request(0x1B, &[data[32], data[33], 0, 0, 0, 0, 0]),
        32,
    );
    assert_eq!(r[8], 0x30);
    // 0x1600 now maps target torque + controlword.
    assert_eq!(b.drive.read_object(0x1600, 0).unwrap(), vec![2]);
    assert_eq!(
        b.drive.read_object(0x1600, 1).unwrap(),
        0x6071_0010u32.to_le_bytes().to_vec()
    );
}

#[test]
fn complete_access_upload() {
    let mut b = pre_op(128);
    // ccs = 2 with complete access (0x10), subindex 0.
    let r = b.mailbox(&Bench::sdo_request(0x50, 0x1C13, 0, &[]), 128);
    let (cmd, _, _, rest) = sdo_reply(&r);
    assert_eq!(cmd, 0x41);
    // sub 0 (1, padded) + 4 × u16.
    assert_eq!(u32::from_le_bytes(rest[..4].try_into().unwrap()), 10);
    assert_eq!(&rest[4..14], &[1, 0, 0x00, 0x1A, 0, 0, 0, 0, 0, 0]);
}

#[test]
fn pdo_assignment_and_mapping_rules() {
    let mut b = pre_op(128);
    let w = |b: &mut Bench, cmd: u8, index: u16, sub: u8, data: &[u8]| {
        let r = b.mailbox(&Bench::sdo_request(cmd, index, sub, data), 128);
        abort_code(&r)
    };
    // The CST assignment, subindex by subindex.
    assert_eq!(w(&mut b, 0x2F, 0x1C12, 0, &[0]), None);
    assert_eq!(w(&mut b, 0x2B, 0x1C12, 1, &[0x02, 0x16]), None);
    assert_eq!(w(&mut b, 0x2B, 0x1C12, 2, &[0x0B, 0x16]), None);
    // A TxPDO in the RxPDO assignment is out of range.
    assert_eq!(
        w(&mut b, 0x2B, 0x1C12, 3, &[0x02, 0x1A]),
        Some(sdo_abort::VALUE_RANGE)
    );
    assert_eq!(w(&mut b, 0x2F, 0x1C12, 0, &[2]), None);
    // More entries than the object has: too high.
    assert_eq!(
        w(&mut b, 0x2F, 0x1C13, 0, &[9]),
        Some(sdo_abort::VALUE_TOO_HIGH)
    );
    // Mapping: 0x1000 is not mappable; 0x6041 is a TxPDO object, not for an RxPDO.
    assert_eq!(w(&mut b, 0x2F, 0x1603, 0, &[0]), None);
    let m = |raw: u32| raw.to_le_bytes();
    assert_eq!(
        w(&mut b, 0x23, 0x1603, 1, &m(0x1000_0020)),
        Some(sdo_abort::NOT_MAPPABLE)
    );
    assert_eq!(
        w(&mut b, 0x23, 0x1603, 1, &m(0x6041_0010)),
        Some(sdo_abort::NOT_MAPPABLE)
    );
    assert_eq!(w(&mut b, 0x23, 0x1603, 1, &m(0x6072_0010)), None);
    assert_eq!(w(&mut b, 0x2F, 0x1603, 0, &[1]), None);

    // SAFE-OP with 6 bytes out (0x1602 + 0x160B) and 10 bytes in (default 0x1A00).
    b.write_sm(2, 0x1100, 6, 0x64, true);
    b.write_sm(3, 0x1200, 10, 0x20, true);
    assert_eq!(b.request_state(0x04), (4, false, 0));
    // Outside PRE-OP the assignment cannot change.
    assert_eq!(
        w(&mut b, 0x2F, 0x1C12, 0, &[0]),
        Some(sdo_abort::DEVICE_STATE)
    );
    // But ordinary parameters can.
    assert_eq!(w(&mut b, 0x2B, 0x6072, 0, &[0xE8, 0x03]), None);
}

#[test]
fn mailbox_repeat_reposts_the_last_reply() {
    // SOEM's recovery when a mailbox read is lost (ETG.1000.4 §6.7.2): toggle the repeat
    // request (SM1 activate bit 1); the drive posts the last reply again and mirrors the bit
    // into the repeat acknowledge (SM1 PDI control bit 1).
    let mut b = pre_op(128);
    let first = upload(&mut b, 128, 0x1018, 2);
    assert_eq!(b.fprd(0x080D, 1).0[0] & 0x08, 0, "read out");
    assert_eq!(b.fpwr(0x080E, &[0x03]), 1);
    assert_eq!(b.fprd(0x080F, 1).0[0] & 0x02, 0x02, "repeat acknowledged");
    assert_eq!(b.fprd(0x080D, 1).0[0] & 0x08, 0x08, "reply posted again");
    let (again, wkc) = b.fprd(0x1080, 128);
    assert_eq!(wkc, 1);
    assert_eq!(again, first);
}
