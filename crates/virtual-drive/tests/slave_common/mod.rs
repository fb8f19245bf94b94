//! A hand-written EtherCAT test master for the virtual drive's unit tests: builds frames
//! byte by byte from ETG.1000.4 (independently of the drive's parser) and reads replies.
#![allow(dead_code)]

pub mod net;

use virtual_drive::testing::InertiaPlant;
use virtual_drive::{DriveConfig, FrameOutcome, VirtualDrive};

/// Command codes, ETG.1000.4 Table 22.
pub const APRD: u8 = 1;
pub const APWR: u8 = 2;
pub const APRW: u8 = 3;
pub const FPRD: u8 = 4;
pub const FPWR: u8 = 5;
pub const FPRW: u8 = 6;
pub const BRD: u8 = 7;
pub const BWR: u8 = 8;
pub const BRW: u8 = 9;
pub const LRD: u8 = 10;
pub const LWR: u8 = 11;
pub const LRW: u8 = 12;
pub const ARMW: u8 = 13;
pub const FRMW: u8 = 14;

/// Station address the tests assign.
pub const STATION: u16 = 0x1001;

/// One datagram.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dg {
    pub cmd: u8,
    pub idx: u8,
    pub address: [u8; 4],
    pub data: Vec<u8>,
    pub wkc: u16,
}

impl Dg {
    /// Physical addressing: position/station `adp`, register `ado`.
    pub fn phys(cmd: u8, adp: u16, ado: u16, data: Vec<u8>) -> Self {
        let a = adp.to_le_bytes();
        let o = ado.to_le_bytes();
        Self {
            cmd,
            idx: 0x42,
            address: [a[0], a[1], o[0], o[1]],
            data,
            wkc: 0,
        }
    }
    /// Logical addressing.
    pub fn logical(cmd: u8, addr: u32, data: Vec<u8>) -> Self {
        Self {
            cmd,
            idx: 0x43,
            address: addr.to_le_bytes(),
            data,
            wkc: 0,
        }
    }
    pub fn adp(&self) -> u16 {
        u16::from_le_bytes([self.address[0], self.address[1]])
    }
}

/// Ethernet II + EtherCAT header + datagrams.
pub fn frame(dgs: &[Dg]) -> Vec<u8> {
    let mut f = vec![0xFF; 6];
    f.extend_from_slice(&[0x10; 6]);
    f.extend_from_slice(&[0x88, 0xA4]);
    let total: usize = dgs.iter().map(|d| 12 + d.data.len()).sum();
    f.extend_from_slice(&((total as u16) | 0x1000).to_le_bytes());
    for (i, d) in dgs.iter().enumerate() {
        f.push(d.cmd);
        f.push(d.idx);
        f.extend_from_slice(&d.address);
        let more = if i + 1 < dgs.len() { 0x8000 } else { 0 };
        f.extend_from_slice(&((d.data.len() as u16) | more).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(&d.data);
        f.extend_from_slice(&d.wkc.to_le_bytes());
    }
    while f.len() < 60 {
        f.push(0);
    }
    f
}

/// Splits a reply into datagrams.
pub fn parse(f: &[u8]) -> Vec<Dg> {
    let mut out = Vec::new();
    let mut p = 16;
    loop {
        let cmd = f[p];
        let idx = f[p + 1];
        let address = [f[p + 2], f[p + 3], f[p + 4], f[p + 5]];
        let lf = u16::from_le_bytes([f[p + 6], f[p + 7]]);
        let n = usize::from(lf & 0x07FF);
        let data = f[p + 10..p + 10 + n].to_vec();
        let wkc = u16::from_le_bytes([f[p + 10 + n], f[p + 11 + n]]);
        out.push(Dg {
            cmd,
            idx,
            address,
            data,
            wkc,
        });
        p += 12 + n;
        if lf & 0x8000 == 0 {
            return out;
        }
    }
}

/// A drive plus a clock.
pub struct Bench {
    pub drive: VirtualDrive,
    pub now_ns: u64,
}

impl Bench {
    pub fn new(config: DriveConfig) -> Self {
        let plant = Box::new(InertiaPlant::new(2e-3, 4.0));
        Self {
            drive: VirtualDrive::new(config, plant).unwrap(),
            now_ns: 1_000_000,
        }
    }

    /// Sends datagrams in one frame, returns the reply's datagrams.
    pub fn send(&mut self, dgs: &[Dg]) -> Vec<Dg> {
        let mut f = frame(dgs);
        self.now_ns += 10_000;
        assert_eq!(
            self.drive.process_frame(&mut f, self.now_ns),
            FrameOutcome::Reply
        );
        parse(&f)
    }

    pub fn one(&mut self, d: Dg) -> Dg {
        self.send(&[d]).pop().unwrap()
    }

    /// FPWR to the test station address; returns the WKC.
    pub fn fpwr(&mut self, ado: u16, data: &[u8]) -> u16 {
        self.one(Dg::phys(FPWR, STATION, ado, data.to_vec())).wkc
    }

    /// FPRD from the test station address.
    pub fn fprd(&mut self, ado: u16, len: usize) -> (Vec<u8>, u16) {
        let d = self.one(Dg::phys(FPRD, STATION, ado, vec![0; len]));
        (d.data, d.wkc)
    }

    pub fn fprd_u16(&mut self, ado: u16) -> u16 {
        let (d, _) = self.fprd(ado, 2);
        u16::from_le_bytes([d[0], d[1]])
    }

    /// Assigns the station address by auto-increment position 0.
    pub fn assign_address(&mut self) {
        let r = self.one(Dg::phys(APWR, 0, 0x0010, STATION.to_le_bytes().to_vec()));
        assert_eq!(r.wkc, 1);
    }

    /// AL control write, then (state, error bit, AL status code).
    pub fn request_state(&mut self, state: u16) -> (u8, bool, u16) {
        self.fpwr(0x0120, &state.to_le_bytes());
        self.al()
    }

    pub fn al(&mut self) -> (u8, bool, u16) {
        let (s, _) = self.fprd(0x0130, 6);
        (
            s[0] & 0x0F,
            s[0] & 0x10 != 0,
            u16::from_le_bytes([s[4], s[5]]),
        )
    }

    /// Writes SM `n` registers: start, length, control, (status), activate, (pdi).
    pub fn write_sm(&mut self, n: u16, start: u16, len: u16, control: u8, enable: bool) {
        let mut b = start.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[control, 0, u8::from(enable), 0]);
        assert_eq!(self.fpwr(0x0800 + 8 * n, &b), 1);
    }

    /// Mailbox SMs as the SII describes them (128-byte mailboxes at 0x1000/0x1080).
    pub fn configure_mailbox(&mut self, len: u16) {
        self.write_sm(0, 0x1000, len, 0x26, true);
        self.write_sm(1, 0x1000 + len, len, 0x22, true);
    }

    /// FMMU `n`: logical start, length, physical start, type (1 read, 2 write).
    pub fn write_fmmu(&mut self, n: u16, logical: u32, len: u16, phys: u16, ty: u8) {
        let mut b = logical.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[0, 7]);
        b.extend_from_slice(&phys.to_le_bytes());
        b.extend_from_slice(&[0, ty, 1, 0, 0, 0]);
        assert_eq!(self.fpwr(0x0600 + 16 * n, &b), 1);
    }

    /// Moves the drive to PRE-OP with mailboxes of `len` bytes.
    pub fn enter_pre_op(&mut self, len: u16) {
        self.assign_address();
        self.configure_mailbox(len);
        assert_eq!(self.request_state(0x02), (0x02, false, 0));
    }

    /// Sends a mailbox message (header included) to SM0 and reads the answer from SM1.
    pub fn mailbox(&mut self, msg: &[u8], len: u16) -> Vec<u8> {
        let mut buf = msg.to_vec();
        buf.resize(usize::from(len), 0);
        assert_eq!(self.fpwr(0x1000, &buf), 1, "mailbox write accepted");
        let (st, _) = self.fprd(0x080D, 1);
        assert_eq!(st[0] & 0x08, 0x08, "reply waiting in SM1");
        let (reply, wkc) = self.fprd(0x1000 + len, usize::from(len));
        assert_eq!(wkc, 1);
        reply
    }

    /// A CoE SDO request: mailbox header + CoE header (service 2) + 8 SDO bytes + extra.
    pub fn sdo_request(cmd: u8, index: u16, sub: u8, data: &[u8]) -> Vec<u8> {
        let mut body = vec![0x00, 0x20, cmd];
        body.extend_from_slice(&index.to_le_bytes());
        body.push(sub);
        body.extend_from_slice(data);
        while body.len() < 10 {
            body.push(0);
        }
        let mut m = (body.len() as u16).to_le_bytes().to_vec();
        m.extend_from_slice(&[0, 0, 0, 0x13]); // type CoE (3), counter 1
        m.extend_from_slice(&body);
        m
    }

    /// A CoE segment request: mailbox header + CoE header + command byte + data (≥ 7 bytes).
    pub fn segment_request(cmd: u8, data: &[u8]) -> Vec<u8> {
        let mut body = vec![0x00, 0x20, cmd];
        body.extend_from_slice(data);
        while body.len() < 10 {
            body.push(0);
        }
        let mut m = (body.len() as u16).to_le_bytes().to_vec();
        m.extend_from_slice(&[0, 0, 0, 0x23]);
        m.extend_from_slice(&body);
        m
    }
}

/// Decoded SDO reply: (command byte, index, subindex, bytes after the subindex).
pub fn sdo_reply(m: &[u8]) -> (u8, u16, u8, Vec<u8>) {
    let len = usize::from(u16::from_le_bytes([m[0], m[1]]));
    assert_eq!(m[5] & 0x0F, 3, "CoE reply");
    // SDO response (3); an abort is sent as an abort *request* (service 2).
    let service = if m[8] == 0x80 { 2 } else { 3 };
    assert_eq!(
        u16::from_le_bytes([m[6], m[7]]) >> 12,
        service,
        "CoE service"
    );
    (
        m[8],
        u16::from_le_bytes([m[9], m[10]]),
        m[11],
        m[12..6 + len].to_vec(),
    )
}

/// The SDO abort code of a reply, if it is an abort.
pub fn abort_code(m: &[u8]) -> Option<u32> {
    let (cmd, _, _, rest) = sdo_reply(m);
    (cmd == 0x80).then(|| u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]))
}

/// The CST inputs (0x1A02 + 0x1A11), decoded by hand from the byte layout of docs/ethercat.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CstIn {
    pub position: i32,
    pub torque: i16,
    pub statusword: u16,
    pub mode: i8,
    pub velocity: i32,
}

impl Bench {
    /// SDO download, expedited, asserting success.
    pub fn sdo_write(&mut self, index: u16, sub: u8, data: &[u8]) {
        let n = data.len() as u8;
        let cmd = 0x23 | ((4 - n) << 2);
        let r = self.mailbox(&Self::sdo_request(cmd, index, sub, data), 128);
        assert_eq!(abort_code(&r), None, "SDO write {index:#06x}:{sub}");
    }

    /// PRE-OP → CST PDO assignment → SAFE-OP → OP, with FMMU0 outputs at logical 0..6 and
    /// FMMU1 inputs at logical 6..20.
    pub fn enter_op_cst(&mut self) {
        self.enter_pre_op(128);
        self.sdo_write(0x1C12, 0, &[0]);
        self.sdo_write(0x1C12, 1, &0x1602u16.to_le_bytes());
        self.sdo_write(0x1C12, 2, &0x160Bu16.to_le_bytes());
        self.sdo_write(0x1C12, 0, &[2]);
        self.sdo_write(0x1C13, 0, &[0]);
        self.sdo_write(0x1C13, 1, &0x1A02u16.to_le_bytes());
        self.sdo_write(0x1C13, 2, &0x1A11u16.to_le_bytes());
        self.sdo_write(0x1C13, 0, &[2]);
        self.write_sm(2, 0x1100, 6, 0x64, true);
        self.write_sm(3, 0x1200, 14, 0x20, true);
        self.write_fmmu(0, 0, 6, 0x1100, 0x02);
        self.write_fmmu(1, 6, 14, 0x1200, 0x01);
        assert_eq!(self.request_state(0x04), (4, false, 0));
        assert_eq!(self.request_state(0x08), (8, false, 0));
    }

    /// One LRW cycle: torque (‰), controlword, mode out; CST inputs back.
    pub fn cst(&mut self, torque: i16, cw: u16, mode: i8) -> CstIn {
        let mut d = vec![0u8; 20];
        d[0..2].copy_from_slice(&torque.to_le_bytes());
        d[2..4].copy_from_slice(&cw.to_le_bytes());
        d[4] = mode as u8;
        let r = self.one(Dg::logical(LRW, 0, d));
        assert_eq!(r.wkc, 3);
        let i = &r.data[6..];
        CstIn {
            position: i32::from_le_bytes([i[0], i[1], i[2], i[3]]),
            torque: i16::from_le_bytes([i[4], i[5]]),
            statusword: u16::from_le_bytes([i[6], i[7]]),
            mode: i[8] as i8,
            velocity: i32::from_le_bytes([i[10], i[11], i[12], i[13]]),
        }
    }

    /// Shutdown, switch on, enable operation in CST; returns after the drive reports
    /// operation enabled.
    pub fn enable_cst(&mut self) {
        for cw in [0x0006, 0x0007, 0x000F] {
            self.cst(0, cw, 10);
        }
        let s = self.cst(0, 0x000F, 10);
        assert_eq!(s.statusword & 0x006F, 0x0027, "operation enabled: {s:?}");
        assert_eq!(s.mode, 10);
    }
}
