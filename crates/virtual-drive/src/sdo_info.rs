//! CoE SDO Information service (ETG.1000.6 §5.6.3): the object dictionary list, object
//! descriptions and entry descriptions, built from the dictionary itself so they always
//! describe the objects the drive has.
//!
//! Layout after the 6-byte mailbox header: CoE header (u16, service 8 in bits 12–15), SDO
//! Information header (opcode in bits 0–6 and "incomplete" in bit 7, a reserved byte,
//! fragments left u16), then the service data. A response longer than one mailbox goes out
//! in fragments, each with "incomplete" set but the last, that the master reads one after
//! the other without asking again.

use crate::od::{Access, DataType, Entry, Mappable, Od, abort};

/// CoE service number of SDO Information (ETG.1000.6 Table 29).
pub(crate) const SERVICE_SDO_INFO: u16 = 8;

/// SDO Information opcodes (ETG.1000.6 Table 43).
pub(crate) mod opcode {
    pub const OD_LIST_REQ: u8 = 1;
    pub const OD_LIST_RESP: u8 = 2;
    pub const OBJ_DESC_REQ: u8 = 3;
    pub const OBJ_DESC_RESP: u8 = 4;
    pub const ENTRY_DESC_REQ: u8 = 5;
    pub const ENTRY_DESC_RESP: u8 = 6;
    pub const ERROR_REQ: u8 = 7;
}

/// CoE header + SDO Information header.
const HEADERS: usize = 2 + 4;

/// Object codes (ETG.1000.6 Table 62).
const OBJECT_VAR: u8 = 7;
const OBJECT_ARRAY: u8 = 8;
const OBJECT_RECORD: u8 = 9;

/// Basic data type indices (ETG.1000.6 Table 63/64).
fn data_type_code(t: DataType) -> u16 {
    match t {
        DataType::I8 => 0x0002,
        DataType::I16 => 0x0003,
        DataType::I32 => 0x0004,
        DataType::U8 => 0x0005,
        DataType::U16 => 0x0006,
        DataType::U32 => 0x0007,
        DataType::Str(_) => 0x0009,
    }
}

/// Object access bits of an entry description (ETG.1000.6 Table 46): read in PRE-OP,
/// SAFE-OP, OP (bits 0–2), write in them (bits 3–5), RxPDO / TxPDO mappable (bits 6, 7).
fn access_bits(e: &Entry) -> u16 {
    let rw = match e.access {
        Access::Ro => 0x0007,
        Access::Rw => 0x003F,
        Access::RwPreOp => 0x000F,
    };
    let map = match e.mappable {
        Mappable::No => 0,
        Mappable::Rx => 0x0040,
        Mappable::Tx => 0x0080,
    };
    rw | map
}

/// Object names (CiA 301, ETG.1000.6, CiA 402 where the object comes from).
fn object_name(index: u16) -> &'static str {
    match index {
        0x1000 => "Device type",
        0x1001 => "Error register",
        0x1008 => "Manufacturer device name",
        0x1009 => "Manufacturer hardware version",
        0x100A => "Manufacturer software version",
        0x1018 => "Identity object",
        0x1600..=0x17FF => "RxPDO mapping",
        0x1A00..=0x1BFF => "TxPDO mapping",
        0x1C00 => "Sync manager communication type",
        0x1C12 => "Sync manager 2 PDO assignment",
        0x1C13 => "Sync manager 3 PDO assignment",
        0x1C32 => "Sync manager 2 synchronisation",
        0x1C33 => "Sync manager 3 synchronisation",
        0x603F => "Error code",
        0x6040 => "Controlword",
        0x6041 => "Statusword",
        0x605A => "Quick stop option code",
        0x6060 => "Modes of operation",
        0x6061 => "Modes of operation display",
        0x6064 => "Position actual value",
        0x606C => "Velocity actual value",
        0x6071 => "Target torque",
        0x6072 => "Max torque",
        0x6075 => "Motor rated current",
        0x6076 => "Motor rated torque",
        0x6077 => "Torque actual value",
        0x607A => "Target position",
        0x608F => "Position encoder resolution",
        0x6091 => "Gear ratio",
        0x60FD => "Digital inputs",
        0x6502 => "Supported drive modes",
        _ => "",
    }
}

/// Names of the entries of records; `None` for an array element.
fn record_entry_name(index: u16, sub: u8) -> Option<&'static str> {
    Some(match (index, sub) {
        (0x1018, 1) => "Vendor ID",
        (0x1018, 2) => "Product code",
        (0x1018, 3) => "Revision number",
        (0x1018, 4) => "Serial number",
        (0x1C32 | 0x1C33, 1) => "Synchronization type",
        (0x1C32 | 0x1C33, 2) => "Cycle time",
        (0x1C32 | 0x1C33, 3) => "Shift time",
        (0x1C32 | 0x1C33, 4) => "Synchronization types supported",
        (0x1C32 | 0x1C33, 5) => "Minimum cycle time",
        (0x1C32 | 0x1C33, 6) => "Calc and copy time",
        (0x1C32 | 0x1C33, 9) => "Delay time",
        (0x1C32 | 0x1C33, 10) => "Sync0 cycle time",
        (0x1C32 | 0x1C33, 11) => "SM event missed",
        (0x1C32 | 0x1C33, 12) => "Cycle time too small",
        (0x1C32 | 0x1C33, 32) => "Sync error",
        (0x608F, 1) => "Encoder increments",
        (0x608F, 2) => "Motor revolutions",
        (0x6091, 1) => "Motor revolutions",
        (0x6091, 2) => "Shaft revolutions",
        _ => return None,
    })
}

/// How an object presents itself: object code, data type, highest subindex.
fn object_kind(od: &Od, index: u16) -> Option<(u8, u16, u8)> {
    let mut entries = od.subindices(index).peekable();
    let first: &Entry = entries.peek()?;
    let rest: Vec<&Entry> = entries.filter(|e| e.sub > 0).collect();
    let Some(last) = rest.last() else {
        return Some((OBJECT_VAR, data_type_code(first.dtype), 0));
    };
    let max_sub = last.sub;
    let uniform = rest
        .iter()
        .all(|e| data_type_code(e.dtype) == data_type_code(rest[0].dtype));
    let is_record = !uniform || (0..=max_sub).any(|s| record_entry_name(index, s).is_some());
    if is_record {
        // ETG.1000.6 Table 63: 0x0021 PDO mapping, 0x0023 identity, 0x0029 SM synchronisation.
        let ty = match index {
            0x1018 => 0x0023,
            0x1C32 | 0x1C33 => 0x0029,
            _ => 0x0000,
        };
        Some((OBJECT_RECORD, ty, max_sub))
    } else {
        Some((OBJECT_ARRAY, data_type_code(rest[0].dtype), max_sub))
    }
}

fn entry_name(od: &Od, e: &Entry) -> String {
    let multi = od.subindices(e.index).any(|x| x.sub > 0);
    if !multi {
        return object_name(e.index).to_string();
    }
    if e.sub == 0 {
        return "Number of entries".to_string();
    }
    match record_entry_name(e.index, e.sub) {
        Some(n) => n.to_string(),
        None => format!("SubIndex {:03}", e.sub),
    }
}

/// Which objects an OD list of `list_type` holds (ETG.1000.6 Table 44): 1 all, 2 RxPDO
/// mappable, 3 TxPDO mappable, 4 backup, 5 settings (none of ours are either).
fn list(od: &Od, list_type: u16) -> Vec<u16> {
    let mut out: Vec<u16> = Vec::new();
    for index in od.indices() {
        let keep = match list_type {
            1 => true,
            2 => od.subindices(index).any(|e| e.mappable == Mappable::Rx),
            3 => od.subindices(index).any(|e| e.mappable == Mappable::Tx),
            _ => false,
        };
        if keep {
            out.push(index);
        }
    }
    out
}

/// The response data of one request, or the abort code for an SDO Information error.
fn respond(od: &Od, op: u8, data: &[u8]) -> Result<(u8, Vec<u8>), u32> {
    match op {
        opcode::OD_LIST_REQ => {
            let ty = u16::from_le_bytes([
                *data.first().ok_or(abort::LENGTH)?,
                *data.get(1).ok_or(abort::LENGTH)?,
            ]);
            let mut out = ty.to_le_bytes().to_vec();
            match ty {
                0 => {
                    for t in 1..=5 {
                        out.extend_from_slice(&(list(od, t).len() as u16).to_le_bytes());
                    }
                }
                1..=5 => {
                    for index in list(od, ty) {
                        out.extend_from_slice(&index.to_le_bytes());
                    }
                }
                _ => return Err(abort::VALUE_RANGE),
            }
            Ok((opcode::OD_LIST_RESP, out))
        }
        opcode::OBJ_DESC_REQ => {
            let index = u16::from_le_bytes([
                *data.first().ok_or(abort::LENGTH)?,
                *data.get(1).ok_or(abort::LENGTH)?,
            ]);
            let (code, ty, max_sub) = object_kind(od, index).ok_or(abort::NO_OBJECT)?;
            let mut out = index.to_le_bytes().to_vec();
            out.extend_from_slice(&ty.to_le_bytes());
            out.push(max_sub);
            out.push(code);
            out.extend_from_slice(object_name(index).as_bytes());
            Ok((opcode::OBJ_DESC_RESP, out))
        }
        opcode::ENTRY_DESC_REQ => {
            if data.len() < 4 {
                return Err(abort::LENGTH);
            }
            let index = u16::from_le_bytes([data[0], data[1]]);
            let sub = data[2];
            let e = od.entry(index, sub)?;
            let mut out = index.to_le_bytes().to_vec();
            out.push(sub);
            // Value info: none of unit, default, minimum, maximum follow.
            out.push(0);
            out.extend_from_slice(&data_type_code(e.dtype).to_le_bytes());
            let bits = (e.dtype.len() * 8) as u16;
            out.extend_from_slice(&bits.to_le_bytes());
            out.extend_from_slice(&access_bits(e).to_le_bytes());
            out.extend_from_slice(entry_name(od, e).as_bytes());
            Ok((opcode::ENTRY_DESC_RESP, out))
        }
        _ => Err(abort::COMMAND),
    }
}

/// CoE + SDO Information headers followed by `data`.
fn body(op: u8, incomplete: bool, fragments_left: u16, data: &[u8]) -> Vec<u8> {
    let mut b = (SERVICE_SDO_INFO << 12).to_le_bytes().to_vec();
    b.push(op | if incomplete { 0x80 } else { 0 });
    b.push(0);
    b.extend_from_slice(&fragments_left.to_le_bytes());
    b.extend_from_slice(data);
    b
}

/// Handles one SDO Information request (`info` = the mailbox data after the CoE header)
/// and returns the mailbox bodies (CoE header onwards) to send, in order: one for most
/// requests, several fragments for a long list. `mbx_len` is the SM1 mailbox size.
pub(crate) fn handle(od: &Od, info: &[u8], mbx_len: usize) -> Vec<Vec<u8>> {
    let op = info.first().map_or(0, |b| b & 0x7F);
    let data = info.get(4..).unwrap_or(&[]);
    match respond(od, op, data) {
        Ok((resp, out)) => {
            // Room per fragment; even, so an OD list never splits an index.
            let room = (mbx_len.saturating_sub(crate::coe::MBX_HEADER + HEADERS) & !1).max(2);
            let chunks: Vec<&[u8]> = out.chunks(room).collect();
            let n = chunks.len();
            chunks
                .iter()
                .enumerate()
                .map(|(i, c)| body(resp, i + 1 < n, (n - 1 - i) as u16, c))
                .collect()
        }
        Err(code) => vec![body(opcode::ERROR_REQ, false, 0, &code.to_le_bytes())],
    }
}
