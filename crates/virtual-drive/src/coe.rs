//! CoE (CANopen over EtherCAT) SDO server on the mailbox (ETG.1000.6 §5.6.2): expedited,
//! normal and segmented upload and download, complete access, SDO abort; SDO Information
//! is in [`crate::sdo_info`].

use crate::od::{Od, abort};
use crate::sdo_info;

/// The SDO Information part of a well-formed CoE mailbox message of service 8 (after the
/// CoE header), or `None` for anything else.
fn sdo_info_request(req: &[u8]) -> Option<&[u8]> {
    let len = usize::from(u16::from_le_bytes([*req.first()?, *req.get(1)?]));
    if req.get(5)? & 0x0F != MBX_TYPE_COE || len < 2 {
        return None;
    }
    let body = req.get(MBX_HEADER..MBX_HEADER + len)?;
    let service = u16::from_le_bytes([body[0], body[1]]) >> 12;
    (service == sdo_info::SERVICE_SDO_INFO).then(|| &body[2..])
}

/// Mailbox header length: length u16, address u16, channel/priority u8, type/counter u8.
pub(crate) const MBX_HEADER: usize = 6;
/// Mailbox type CoE (ETG.1000.4 Table 29).
const MBX_TYPE_COE: u8 = 0x03;
/// Mailbox type "error" (ETG.1000.4 §5.6).
const MBX_TYPE_ERR: u8 = 0x00;
/// CoE service: SDO request / SDO response (ETG.1000.6 Table 29).
const SERVICE_SDO_REQUEST: u16 = 2;
const SERVICE_SDO_RESPONSE: u16 = 3;

/// Mailbox error detail codes (ETG.1000.4 Table 30).
mod mbx_error {
    pub const UNSUPPORTED_PROTOCOL: u16 = 0x0002;
    pub const SERVICE_NOT_SUPPORTED: u16 = 0x0004;
    pub const SIZE_TOO_SHORT: u16 = 0x0006;
}

/// A transfer that spans several mailbox messages.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Transfer {
    Idle,
    Download {
        index: u16,
        sub: u8,
        complete_access: bool,
        size: usize,
        data: Vec<u8>,
        toggle: bool,
    },
    Upload {
        index: u16,
        sub: u8,
        data: Vec<u8>,
        offset: usize,
        toggle: bool,
    },
}

/// The SDO server state.
#[derive(Debug, Clone)]
pub(crate) struct CoeServer {
    transfer: Transfer,
    counter: u8,
}

impl CoeServer {
    pub fn new() -> Self {
        Self {
            transfer: Transfer::Idle,
            counter: 0,
        }
    }

    /// Forgets a transfer in progress (mailbox reset on INIT).
    pub fn reset(&mut self) {
        self.transfer = Transfer::Idle;
    }

    /// Next mailbox counter, cycling 1..=7 (0 is reserved).
    fn next_counter(&mut self) -> u8 {
        self.counter = if self.counter >= 7 {
            1
        } else {
            self.counter + 1
        };
        self.counter
    }

    fn message(&mut self, ty: u8, body: &[u8]) -> Vec<u8> {
        let mut m = Vec::with_capacity(MBX_HEADER + body.len());
        m.extend_from_slice(&(body.len() as u16).to_le_bytes());
        m.extend_from_slice(&[0, 0, 0]);
        m.push(ty | (self.next_counter() << 4));
        m.extend_from_slice(body);
        m
    }

    fn mailbox_error(&mut self, detail: u16) -> Vec<u8> {
        let mut body = 0x0001u16.to_le_bytes().to_vec();
        body.extend_from_slice(&detail.to_le_bytes());
        self.message(MBX_TYPE_ERR, &body)
    }

    fn sdo(&mut self, cmd: u8, index: u16, sub: u8, payload: &[u8]) -> Vec<u8> {
        // An abort is an "Abort SDO Transfer *Request*" (ETG.1000.6 §5.6.2.7.1): CoE service
        // 2 even from the server. SOEM relies on it; ethercrab only looks at the command.
        let service = if cmd == 0x80 {
            SERVICE_SDO_REQUEST
        } else {
            SERVICE_SDO_RESPONSE
        };
        let mut body = (service << 12).to_le_bytes().to_vec();
        body.push(cmd);
        body.extend_from_slice(&index.to_le_bytes());
        body.push(sub);
        body.extend_from_slice(payload);
        while body.len() < 10 {
            body.push(0);
        }
        self.message(MBX_TYPE_COE, &body)
    }

    fn abort(&mut self, index: u16, sub: u8, code: u32) -> Vec<u8> {
        self.transfer = Transfer::Idle;
        self.sdo(0x80, index, sub, &code.to_le_bytes())
    }

    /// Handles one mailbox message from SM0 and returns the messages for SM1, in order (none
    /// for an abort sent by the master, which gets no answer; several for the fragments of a
    /// long SDO Information response). `mbx_len` is the SM1 size; `pre_op`
    /// whether the AL state is PRE-OP.
    pub fn handle(
        &mut self,
        od: &mut Od,
        req: &[u8],
        mbx_len: usize,
        pre_op: bool,
    ) -> Vec<Vec<u8>> {
        if let Some(info) = sdo_info_request(req) {
            let bodies = sdo_info::handle(od, info, mbx_len);
            return bodies
                .iter()
                .map(|b| self.message(MBX_TYPE_COE, b))
                .collect();
        }
        let m = self.handle_inner(od, req, mbx_len, pre_op);
        if m.is_empty() { Vec::new() } else { vec![m] }
    }

    fn handle_inner(&mut self, od: &mut Od, req: &[u8], mbx_len: usize, pre_op: bool) -> Vec<u8> {
        if req.len() < MBX_HEADER + 2 {
            return self.mailbox_error(mbx_error::SIZE_TOO_SHORT);
        }
        let len = usize::from(u16::from_le_bytes([req[0], req[1]]));
        let ty = req[5] & 0x0F;
        if len < 2 || MBX_HEADER + len > req.len() {
            return self.mailbox_error(mbx_error::SIZE_TOO_SHORT);
        }
        if ty != MBX_TYPE_COE {
            return self.mailbox_error(mbx_error::UNSUPPORTED_PROTOCOL);
        }
        let body = &req[MBX_HEADER..MBX_HEADER + len];
        let service = u16::from_le_bytes([body[0], body[1]]) >> 12;
        if service != SERVICE_SDO_REQUEST || body.len() < 3 {
            return self.mailbox_error(mbx_error::SERVICE_NOT_SUPPORTED);
        }
        let sdo = &body[2..];
        let cmd = sdo[0];
        let (index, sub) = if sdo.len() >= 4 {
            (u16::from_le_bytes([sdo[1], sdo[2]]), sdo[3])
        } else {
            (0, 0)
        };
        // Largest segment payload: mailbox minus header, CoE header and command byte.
        let max_seg = mbx_len.saturating_sub(MBX_HEADER + 3);
        match cmd >> 5 {
            1 if sdo.len() >= 8 => self.download_initiate(od, sdo, pre_op),
            0 => self.download_segment(od, sdo, pre_op),
            2 if sdo.len() >= 4 => self.upload_initiate(od, cmd, index, sub, mbx_len),
            3 => self.upload_segment(cmd, max_seg),
            4 => {
                // Abort from the master: drop the transfer; no answer is expected.
                self.transfer = Transfer::Idle;
                Vec::new()
            }
            _ => self.abort(index, sub, abort::COMMAND),
        }
    }

    fn write_value(
        od: &mut Od,
        index: u16,
        sub: u8,
        complete_access: bool,
        data: &[u8],
        pre_op: bool,
    ) -> Result<(), u32> {
        if !complete_access {
            return od.write(index, sub, data, pre_op);
        }
        // Complete access: subindex 0 (u8 padded to 16 bits, when included) then each entry.
        if sub > 1 {
            return Err(abort::UNSUPPORTED_ACCESS);
        }
        let entries: Vec<(u8, usize)> = od
            .subindices(index)
            .map(|e| (e.sub, e.value.len()))
            .collect();
        if entries.is_empty() {
            return Err(abort::NO_OBJECT);
        }
        let mut pos = 0;
        let mut count = None;
        if sub == 0 {
            count = Some(*data.first().ok_or(abort::LENGTH)?);
            pos = 2;
            od.write(index, 0, &[0], pre_op)?;
        }
        for &(s, n) in entries.iter().filter(|(s, _)| *s >= 1) {
            if pos >= data.len() {
                break;
            }
            let chunk = data.get(pos..pos + n).ok_or(abort::LENGTH)?;
            od.write(index, s, chunk, pre_op)?;
            pos += n;
        }
        if let Some(c) = count {
            od.write(index, 0, &[c], pre_op)?;
        }
        Ok(())
    }

    fn download_initiate(&mut self, od: &mut Od, sdo: &[u8], pre_op: bool) -> Vec<u8> {
        let cmd = sdo[0];
        let index = u16::from_le_bytes([sdo[1], sdo[2]]);
        let sub = sdo[3];
        let complete_access = cmd & 0x10 != 0;
        let expedited = cmd & 0x02 != 0;
        let size_indicated = cmd & 0x01 != 0;
        self.transfer = Transfer::Idle;
        if expedited {
            let n = if size_indicated {
                4 - usize::from((cmd >> 2) & 0x03)
            } else {
                od.entry(index, sub)
                    .map(|e| e.value.len().min(4))
                    .unwrap_or(4)
            };
            let result = Self::write_value(od, index, sub, complete_access, &sdo[4..4 + n], pre_op);
            return match result {
                Ok(()) => self.sdo(0x60, index, sub, &[0; 4]),
                Err(code) => self.abort(index, sub, code),
            };
        }
        let size = u32::from_le_bytes([sdo[4], sdo[5], sdo[6], sdo[7]]) as usize;
        let data = sdo[8..].to_vec();
        if data.len() >= size {
            let result = Self::write_value(od, index, sub, complete_access, &data[..size], pre_op);
            return match result {
                Ok(()) => self.sdo(0x60, index, sub, &[0; 4]),
                Err(code) => self.abort(index, sub, code),
            };
        }
        self.transfer = Transfer::Download {
            index,
            sub,
            complete_access,
            size,
            data,
            toggle: false,
        };
        self.sdo(0x60, index, sub, &[0; 4])
    }

    fn download_segment(&mut self, od: &mut Od, sdo: &[u8], pre_op: bool) -> Vec<u8> {
        let cmd = sdo[0];
        let Transfer::Download {
            index,
            sub,
            complete_access,
            size,
            mut data,
            toggle,
        } = core::mem::replace(&mut self.transfer, Transfer::Idle)
        else {
            return self.abort(0, 0, abort::COMMAND);
        };
        let t = cmd & 0x10 != 0;
        if t != toggle {
            return self.abort(index, sub, abort::TOGGLE);
        }
        let unused = usize::from((cmd >> 1) & 0x07);
        let seg = &sdo[1..];
        let n = if seg.len() <= 7 {
            seg.len().saturating_sub(unused)
        } else {
            seg.len()
        };
        data.extend_from_slice(&seg[..n]);
        let last = cmd & 0x01 != 0;
        let reply_cmd = 0x20 | (u8::from(t) << 4);
        if last || data.len() >= size {
            data.truncate(size);
            if data.len() != size {
                return self.abort(index, sub, abort::LENGTH);
            }
            return match Self::write_value(od, index, sub, complete_access, &data, pre_op) {
                Ok(()) => self.segment_ack(reply_cmd),
                Err(code) => self.abort(index, sub, code),
            };
        }
        self.transfer = Transfer::Download {
            index,
            sub,
            complete_access,
            size,
            data,
            toggle: !toggle,
        };
        self.segment_ack(reply_cmd)
    }

    fn segment_ack(&mut self, cmd: u8) -> Vec<u8> {
        let mut body = (SERVICE_SDO_RESPONSE << 12).to_le_bytes().to_vec();
        body.push(cmd);
        body.extend_from_slice(&[0; 7]);
        self.message(MBX_TYPE_COE, &body)
    }

    fn read_value(od: &Od, index: u16, sub: u8, complete_access: bool) -> Result<Vec<u8>, u32> {
        if !complete_access {
            return od.read(index, sub);
        }
        if sub > 1 {
            return Err(abort::UNSUPPORTED_ACCESS);
        }
        let mut out = Vec::new();
        let mut any = false;
        for e in od.subindices(index) {
            any = true;
            if e.sub == 0 {
                if sub == 0 {
                    out.push(e.value.first().copied().unwrap_or(0));
                    out.push(0); // subindex 0 is padded to 16 bits in complete access
                }
            } else {
                out.extend_from_slice(&e.value);
            }
        }
        if any { Ok(out) } else { Err(abort::NO_OBJECT) }
    }

    fn upload_initiate(
        &mut self,
        od: &Od,
        cmd: u8,
        index: u16,
        sub: u8,
        mbx_len: usize,
    ) -> Vec<u8> {
        self.transfer = Transfer::Idle;
        let data = match Self::read_value(od, index, sub, cmd & 0x10 != 0) {
            Ok(d) => d,
            Err(code) => return self.abort(index, sub, code),
        };
        if data.len() <= 4 && !data.is_empty() {
            let n = 4 - data.len() as u8;
            let mut payload = data.clone();
            payload.resize(4, 0);
            return self.sdo(0x43 | (n << 2), index, sub, &payload);
        }
        // Normal upload: complete size, then as much data as fits in this mailbox.
        let room = mbx_len.saturating_sub(MBX_HEADER + 2 + 8);
        let first = data.len().min(room);
        let mut payload = (data.len() as u32).to_le_bytes().to_vec();
        payload.extend_from_slice(&data[..first]);
        if first < data.len() {
            self.transfer = Transfer::Upload {
                index,
                sub,
                data,
                offset: first,
                toggle: false,
            };
        }
        self.sdo(0x41, index, sub, &payload)
    }

    fn upload_segment(&mut self, cmd: u8, max_seg: usize) -> Vec<u8> {
        let Transfer::Upload {
            index,
            sub,
            data,
            offset,
            toggle,
        } = core::mem::replace(&mut self.transfer, Transfer::Idle)
        else {
            return self.abort(0, 0, abort::COMMAND);
        };
        let t = cmd & 0x10 != 0;
        if t != toggle {
            return self.abort(index, sub, abort::TOGGLE);
        }
        let n = (data.len() - offset).min(max_seg);
        let last = offset + n >= data.len();
        let mut seg = data[offset..offset + n].to_vec();
        let unused = 7usize.saturating_sub(n) as u8;
        seg.resize(n.max(7), 0);
        let reply = (u8::from(t) << 4) | (unused << 1) | u8::from(last);
        let mut body = (SERVICE_SDO_RESPONSE << 12).to_le_bytes().to_vec();
        body.push(reply);
        body.extend_from_slice(&seg);
        if !last {
            self.transfer = Transfer::Upload {
                index,
                sub,
                data,
                offset: offset + n,
                toggle: !toggle,
            };
        }
        self.message(MBX_TYPE_COE, &body)
    }
}
