//! CoE SDO Information (ETG.1000.6 §5.6.3) through the mailbox, byte by byte: OD list
//! (with fragments), object description, entry description, SDO Information errors, and
//! the SII CoE details that advertise it.
#![cfg(test)]

mod slave_common;
use slave_common::*;
use virtual_drive::DriveConfig;

/// A mailbox message: header (CoE, counter 1), CoE header service 8, SDO Information header
/// with `opcode`, then `data`.
fn info_request(opcode: u8, data: &[u8]) -> Vec<u8> {
    let mut body = vec![0x00, 0x80, opcode, 0x00, 0x00, 0x00];
    body.extend_from_slice(data);
    let mut m = (body.len() as u16).to_le_bytes().to_vec();
    m.extend_from_slice(&[0, 0, 0, 0x13]);
    m.extend_from_slice(&body);
    m
}

/// One SDO Information response: (opcode, incomplete, fragments left, data).
fn decode(m: &[u8]) -> (u8, bool, u16, Vec<u8>) {
    let len = usize::from(u16::from_le_bytes([m[0], m[1]]));
    assert_eq!(m[5] & 0x0F, 3, "CoE");
    assert_eq!(
        u16::from_le_bytes([m[6], m[7]]) >> 12,
        8,
        "service SDO Information"
    );
    (
        m[8] & 0x7F,
        m[8] & 0x80 != 0,
        u16::from_le_bytes([m[10], m[11]]),
        m[12..6 + len].to_vec(),
    )
}

/// Sends a request and collects every fragment of the answer.
fn exchange(b: &mut Bench, mbx: u16, opcode: u8, data: &[u8]) -> Vec<(u8, bool, u16, Vec<u8>)> {
    let mut out = vec![decode(&b.mailbox(&info_request(opcode, data), mbx))];
    while out.last().unwrap().1 {
        let (st, _) = b.fprd(0x080D, 1);
        assert_eq!(st[0] & 0x08, 0x08, "next fragment waiting in SM1");
        let (m, wkc) = b.fprd(0x1000 + mbx, usize::from(mbx));
        assert_eq!(wkc, 1);
        out.push(decode(&m));
        assert!(out.len() < 100, "fragments never end");
    }
    out
}

fn pre_op(mbx: u16) -> Bench {
    let mut b = Bench::new(DriveConfig {
        mailbox_bytes: mbx,
        ..DriveConfig::default()
    });
    b.enter_pre_op(mbx);
    b
}

fn u16s(d: &[u8]) -> Vec<u16> {
    d.chunks(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect()
}

/// Every object the dictionary answers an SDO upload of subindex 0 or 1 for.
fn uploadable(b: &mut Bench, index: u16) -> bool {
    (0..=1).any(|s| b.drive.read_object(index, s).is_ok())
}

#[test]
fn od_list_in_fragments_matches_the_dictionary() {
    for mbx in [32u16, 128] {
        let mut b = pre_op(mbx);
        let frags = exchange(&mut b, mbx, 0x01, &1u16.to_le_bytes());
        // Fragments count down to 0; all but the last say "incomplete".
        let n = frags.len();
        for (i, (op, incomplete, left, _)) in frags.iter().enumerate() {
            assert_eq!(*op, 0x02, "Get OD List response");
            assert_eq!(*left as usize, n - 1 - i);
            assert_eq!(*incomplete, i + 1 < n);
        }
        let mut data: Vec<u8> = frags.iter().flat_map(|f| f.3.clone()).collect();
        assert_eq!(
            u16::from_le_bytes([data[0], data[1]]),
            1,
            "list type echoed"
        );
        let list = u16s(&data.split_off(2));
        assert!(list.windows(2).all(|w| w[0] < w[1]), "ascending: {list:x?}");
        for want in [
            0x1000u16, 0x1018, 0x1C12, 0x1C13, 0x6040, 0x6041, 0x6071, 0x6077,
        ] {
            assert!(list.contains(&want), "{want:#06x} in {list:x?}");
        }
        for &i in &list {
            assert!(uploadable(&mut b, i), "{i:#06x} listed but not uploadable");
        }
        if mbx == 32 {
            // 32 − 6 mailbox − 6 CoE/info headers = 20 bytes per fragment.
            assert!(n > 3, "{n} fragments");
            assert!(frags[..n - 1].iter().all(|f| f.3.len() == 20));
        }

        // List type 0: the lengths of the lists 1–5.
        let counts = exchange(&mut b, mbx, 0x01, &0u16.to_le_bytes());
        assert_eq!(counts.len(), 1);
        let c = u16s(&counts[0].3);
        assert_eq!(c[0], 0, "list type 0 echoed");
        assert_eq!(usize::from(c[1]), list.len());
        // RxPDO mappable: controlword, modes, target torque, max torque, target position.
        let rx = exchange(&mut b, mbx, 0x01, &2u16.to_le_bytes());
        let rx = u16s(&rx.iter().flat_map(|f| f.3.clone()).collect::<Vec<_>>()[2..]);
        assert_eq!(rx, [0x6040, 0x6060, 0x6071, 0x6072, 0x607A]);
        assert_eq!(usize::from(c[2]), rx.len());
        assert_eq!(&c[4..], [0, 0], "nothing for backup or settings");
    }
}

#[test]
fn object_descriptions() {
    let mut b = pre_op(128);
    let desc = |b: &mut Bench, index: u16| {
        let r = exchange(b, 128, 0x03, &index.to_le_bytes());
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].0, 0x04, "Get Object Description response");
        let d = r[0].3.clone();
        (
            u16::from_le_bytes([d[0], d[1]]),
            u16::from_le_bytes([d[2], d[3]]),
            d[4],
            d[5],
            String::from_utf8(d[6..].to_vec()).unwrap(),
        )
    };
    // (index, data type, max subindex, object code, name)
    assert_eq!(
        desc(&mut b, 0x6041),
        (0x6041, 0x0006, 0, 7, "Statusword".into())
    );
    assert_eq!(
        desc(&mut b, 0x1018),
        (0x1018, 0x0023, 4, 9, "Identity object".into())
    );
    // PDO assignment: an array of UNSIGNED16 with room for 4 PDOs.
    let (i, ty, max, code, name) = desc(&mut b, 0x1C12);
    assert_eq!((i, ty, code), (0x1C12, 0x0006, 8));
    assert!(max >= 2, "{max}");
    assert_eq!(name, "Sync manager 2 PDO assignment");
    assert_eq!(
        desc(&mut b, 0x1008),
        (0x1008, 0x0009, 0, 7, "Manufacturer device name".into())
    );
}

#[test]
fn entry_descriptions() {
    let mut b = pre_op(128);
    let entry = |b: &mut Bench, index: u16, sub: u8| {
        let mut req = index.to_le_bytes().to_vec();
        req.extend_from_slice(&[sub, 0x7F]); // ask for all value info
        let r = exchange(b, 128, 0x05, &req);
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].0, 0x06, "Get Entry Description response");
        let d = r[0].3.clone();
        assert_eq!(u16::from_le_bytes([d[0], d[1]]), index);
        assert_eq!(d[2], sub);
        assert_eq!(d[3], 0, "no unit, default, minimum or maximum follow");
        (
            u16::from_le_bytes([d[4], d[5]]),
            u16::from_le_bytes([d[6], d[7]]),
            u16::from_le_bytes([d[8], d[9]]),
            String::from_utf8(d[10..].to_vec()).unwrap(),
        )
    };
    // (data type, bit length, access, name); access: read PRE-OP/SAFE-OP/OP = 0x07, write
    // in all three = 0x38, RxPDO 0x40, TxPDO 0x80.
    assert_eq!(
        entry(&mut b, 0x6041, 0),
        (0x0006, 16, 0x0087, "Statusword".into())
    );
    assert_eq!(
        entry(&mut b, 0x6071, 0),
        (0x0003, 16, 0x007F, "Target torque".into())
    );
    assert_eq!(
        entry(&mut b, 0x6060, 0),
        (0x0002, 8, 0x007F, "Modes of operation".into())
    );
    assert_eq!(
        entry(&mut b, 0x1018, 1),
        (0x0007, 32, 0x0007, "Vendor ID".into())
    );
    // PDO assignment: writable in PRE-OP only.
    assert_eq!(
        entry(&mut b, 0x1C12, 0),
        (0x0005, 8, 0x000F, "Number of entries".into())
    );
    assert_eq!(
        entry(&mut b, 0x1C12, 1),
        (0x0006, 16, 0x000F, "SubIndex 001".into())
    );
}

#[test]
fn unknown_objects_and_opcodes_get_an_sdo_information_error() {
    let mut b = pre_op(128);
    let err = |r: Vec<(u8, bool, u16, Vec<u8>)>| {
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].0, 0x07, "SDO Info Error request");
        u32::from_le_bytes(r[0].3[..4].try_into().unwrap())
    };
    assert_eq!(
        err(exchange(&mut b, 128, 0x03, &0x2345u16.to_le_bytes())),
        0x0602_0000
    );
    assert_eq!(
        err(exchange(&mut b, 128, 0x05, &[0x41, 0x60, 0x05, 0x00])),
        0x0609_0011
    );
    assert_eq!(
        err(exchange(&mut b, 128, 0x01, &9u16.to_le_bytes())),
        0x0609_0030
    );
    assert_eq!(err(exchange(&mut b, 128, 0x09, &[])), 0x0504_0001);
    // The SDO server still works after them.
    let r = b.mailbox(&Bench::sdo_request(0x40, 0x6076, 0, &[]), 128);
    assert_eq!(sdo_reply(&r).3[..4], 128u32.to_le_bytes());
}

#[test]
fn sii_advertises_sdo_information() {
    let b = Bench::new(DriveConfig::default());
    let e = b.drive.eeprom();
    // Walk the categories from word 0x40 to General (30); CoE details are its byte 5.
    let mut w = 0x40usize;
    loop {
        let ty = u16::from_le_bytes([e[2 * w], e[2 * w + 1]]);
        let len = usize::from(u16::from_le_bytes([e[2 * w + 2], e[2 * w + 3]]));
        assert_ne!(ty, 0xFFFF, "no General category");
        if ty == 30 {
            let coe = e[2 * (w + 2) + 5];
            assert_eq!(coe & 0x03, 0x03, "SDO and SDO Information: {coe:#04x}");
            assert_eq!(coe & 0x20, 0, "no complete access");
            break;
        }
        w += 2 + len;
    }
}
