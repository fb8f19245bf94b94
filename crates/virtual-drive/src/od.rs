//! The CoE object dictionary of the virtual drive (ETG.1000.6 §5.6.7, CiA 402 objects).
//!
//! Every value lives here, including the live CiA 402 variables: the drive logic reads its
//! commands from the dictionary and writes its feedback back after each cycle, so an SDO
//! upload and a PDO always see the same value.

use crate::sii::Identity;

/// SDO abort codes (ETG.1000.6 Table 41).
pub mod abort {
    /// Toggle bit not changed.
    pub const TOGGLE: u32 = 0x0503_0000;
    /// Client/server command specifier not valid or unknown.
    pub const COMMAND: u32 = 0x0504_0001;
    /// Unsupported access to an object (e.g. complete access).
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// The object does not exist in the object dictionary.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// The object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Subindex does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded (only for write access).
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    /// Value of parameter written too high.
    pub const VALUE_TOO_HIGH: u32 = 0x0609_0031;
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

/// CoE data types (ETG.1000.6 Table 64).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum DataType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    /// VISIBLE_STRING with its maximum length in bytes.
    Str(usize),
}

impl DataType {
    /// Size in bytes (a string's maximum length).
    pub(crate) fn len(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 => 4,
            Self::Str(n) => n,
        }
    }
}

/// Access rights of an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Access {
    /// Read only.
    Ro,
    /// Read-write in every state.
    Rw,
    /// Writable in PRE-OP only (PDO assignment and mapping, ETG.1000.6 §5.6.7.4).
    RwPreOp,
}

/// Which PDO direction an entry may be mapped into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mappable {
    No,
    /// RxPDO: master → drive (outputs).
    Rx,
    /// TxPDO: drive → master (inputs).
    Tx,
}

/// One subindex.
#[derive(Debug, Clone)]
pub(crate) struct Entry {
    pub index: u16,
    pub sub: u8,
    pub dtype: DataType,
    pub access: Access,
    pub mappable: Mappable,
    pub value: Vec<u8>,
}

/// Kinds of PDO-related objects whose writes are validated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Special {
    None,
    RxMapping,
    TxMapping,
    RxAssign,
    TxAssign,
}

fn special(index: u16) -> Special {
    match index {
        0x1600..=0x17FF => Special::RxMapping,
        0x1A00..=0x1BFF => Special::TxMapping,
        0x1C12 => Special::RxAssign,
        0x1C13 => Special::TxAssign,
        _ => Special::None,
    }
}

/// Shortest process-data cycle the drive accepts (0x1C32:05), ns: 250 µs = 4 kHz.
pub(crate) const MIN_CYCLE_NS: u32 = 250_000;

/// Maximum number of entries in one PDO mapping object.
const MAX_MAPPING_ENTRIES: u8 = 8;
/// Maximum number of PDOs assigned to one SM.
const MAX_ASSIGN_ENTRIES: u8 = 4;

/// Indexes of the CiA 402 objects the drive logic uses (CiA 402-2 §6).
pub(crate) mod idx {
    pub const ERROR_CODE: u16 = 0x603F;
    pub const CONTROLWORD: u16 = 0x6040;
    pub const STATUSWORD: u16 = 0x6041;
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    pub const MODES: u16 = 0x6060;
    pub const MODES_DISPLAY: u16 = 0x6061;
    pub const POSITION_ACTUAL: u16 = 0x6064;
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    pub const TARGET_TORQUE: u16 = 0x6071;
    pub const MAX_TORQUE: u16 = 0x6072;
    pub const RATED_CURRENT: u16 = 0x6075;
    pub const RATED_TORQUE: u16 = 0x6076;
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    pub const TARGET_POSITION: u16 = 0x607A;
    pub const DIGITAL_INPUTS: u16 = 0x60FD;
}

/// The dictionary: entries sorted by (index, subindex).
#[derive(Debug, Clone)]
pub(crate) struct Od {
    entries: Vec<Entry>,
}

/// Values the dictionary is built from.
#[derive(Debug, Clone)]
pub(crate) struct OdInit<'a> {
    pub identity: Identity,
    pub name: &'a str,
    pub rated_current_ma: u32,
    pub rated_torque_mnm: u32,
    pub max_torque_per_mille: u16,
    pub counts_per_motor_turn: u32,
    /// Gear ratio 0x6091 as motor revolutions : shaft revolutions.
    pub gear: (u32, u32),
}

fn mapping(index: u16, sub: u8, bits: u8) -> u32 {
    (u32::from(index) << 16) | (u32::from(sub) << 8) | u32::from(bits)
}

impl Od {
    /// The dictionary of an Elmo-like CST servo drive.
    pub fn new(init: &OdInit<'_>) -> Self {
        use Access::{Ro, Rw, RwPreOp};
        use DataType as T;
        use Mappable as M;
        let mut od = Self {
            entries: Vec::with_capacity(128),
        };
        let mut var = |index: u16, sub: u8, dtype: DataType, access, mappable, value: Vec<u8>| {
            od.entries.push(Entry {
                index,
                sub,
                dtype,
                access,
                mappable,
                value,
            });
        };
        let name = init.name.as_bytes().to_vec();
        var(
            0x1000,
            0,
            T::U32,
            Ro,
            M::No,
            0x0002_0192u32.to_le_bytes().to_vec(),
        );
        var(0x1001, 0, T::U8, Ro, M::No, vec![0]);
        var(0x1008, 0, T::Str(name.len()), Ro, M::No, name);
        var(0x1009, 0, T::Str(3), Ro, M::No, b"1.0".to_vec());
        let version = env_version();
        var(0x100A, 0, T::Str(version.len()), Ro, M::No, version);
        let id = init.identity;
        var(0x1018, 0, T::U8, Ro, M::No, vec![4]);
        var(
            0x1018,
            1,
            T::U32,
            Ro,
            M::No,
            id.vendor_id.to_le_bytes().to_vec(),
        );
        var(
            0x1018,
            2,
            T::U32,
            Ro,
            M::No,
            id.product_code.to_le_bytes().to_vec(),
        );
        var(
            0x1018,
            3,
            T::U32,
            Ro,
            M::No,
            id.revision.to_le_bytes().to_vec(),
        );
        var(
            0x1018,
            4,
            T::U32,
            Ro,
            M::No,
            id.serial.to_le_bytes().to_vec(),
        );

        // PDO mappings. Defaults as on Elmo drives: 0x1600/0x1A00 for position mode, the CST
        // set 0x1602 + 0x160B / 0x1A02 + 0x1A11 (docs/ethercat.md).
        let rx: [(u16, &[u32]); 5] = [
            (0x1600, &[mapping(0x607A, 0, 32), mapping(0x6040, 0, 16)]),
            (
                0x1601,
                &[
                    mapping(0x6040, 0, 16),
                    mapping(0x6060, 0, 8),
                    mapping(0, 0, 8),
                ],
            ),
            (0x1602, &[mapping(0x6071, 0, 16), mapping(0x6040, 0, 16)]),
            (0x1603, &[mapping(0x6072, 0, 16)]),
            (0x160B, &[mapping(0x6060, 0, 8), mapping(0, 0, 8)]),
        ];
        let tx: [(u16, &[u32]); 4] = [
            (
                0x1A00,
                &[
                    mapping(0x6064, 0, 32),
                    mapping(0x60FD, 0, 32),
                    mapping(0x6041, 0, 16),
                ],
            ),
            (
                0x1A02,
                &[
                    mapping(0x6064, 0, 32),
                    mapping(0x6077, 0, 16),
                    mapping(0x6041, 0, 16),
                    mapping(0x6061, 0, 8),
                    mapping(0, 0, 8),
                ],
            ),
            (0x1A03, &[mapping(0x603F, 0, 16)]),
            (0x1A11, &[mapping(0x606C, 0, 32)]),
        ];
        for (index, list) in rx.iter().chain(tx.iter()) {
            var(*index, 0, T::U8, RwPreOp, M::No, vec![list.len() as u8]);
            for s in 1..=MAX_MAPPING_ENTRIES {
                let v = list.get(usize::from(s) - 1).copied().unwrap_or(0);
                var(*index, s, T::U32, RwPreOp, M::No, v.to_le_bytes().to_vec());
            }
        }
        // 0x1C00: SM communication types (1 mailbox out, 2 mailbox in, 3 outputs, 4 inputs).
        var(0x1C00, 0, T::U8, Ro, M::No, vec![4]);
        for (s, ty) in [(1u8, 1u8), (2, 2), (3, 3), (4, 4)] {
            var(0x1C00, s, T::U8, Ro, M::No, vec![ty]);
        }
        for (index, default) in [(0x1C12u16, 0x1600u16), (0x1C13, 0x1A00)] {
            var(index, 0, T::U8, RwPreOp, M::No, vec![1]);
            for s in 1..=MAX_ASSIGN_ENTRIES {
                let v = if s == 1 { default } else { 0 };
                var(index, s, T::U16, RwPreOp, M::No, v.to_le_bytes().to_vec());
            }
        }

        // 0x1C32 / 0x1C33: SM2 / SM3 synchronisation parameters (ETG.1020 §21.1): free run,
        // SM2 event and DC SYNC0 supported, 250 µs minimum cycle (4 kHz).
        for index in [0x1C32u16, 0x1C33] {
            var(index, 0, T::U8, Ro, M::No, vec![32]);
            var(index, 1, T::U16, Rw, M::No, 1u16.to_le_bytes().to_vec()); // sync type
            var(
                index,
                2,
                T::U32,
                Rw,
                M::No,
                1_000_000u32.to_le_bytes().to_vec(),
            ); // cycle ns
            var(index, 3, T::U32, Rw, M::No, 0u32.to_le_bytes().to_vec()); // shift ns
            var(
                index,
                4,
                T::U16,
                Ro,
                M::No,
                0x0007u16.to_le_bytes().to_vec(),
            ); // supported
            var(
                index,
                5,
                T::U32,
                Ro,
                M::No,
                MIN_CYCLE_NS.to_le_bytes().to_vec(),
            );
            var(
                index,
                6,
                T::U32,
                Ro,
                M::No,
                10_000u32.to_le_bytes().to_vec(),
            ); // copy ns
            var(index, 9, T::U32, Ro, M::No, 0u32.to_le_bytes().to_vec()); // delay ns
            var(index, 10, T::U32, Rw, M::No, 0u32.to_le_bytes().to_vec()); // SYNC0 cycle
            var(index, 11, T::U16, Ro, M::No, 0u16.to_le_bytes().to_vec()); // SM events missed
            var(index, 12, T::U16, Ro, M::No, 0u16.to_le_bytes().to_vec()); // cycle too small
            var(index, 32, T::U8, Ro, M::No, vec![0]); // sync error
        }

        var(idx::ERROR_CODE, 0, T::U16, Ro, M::Tx, vec![0, 0]);
        var(idx::CONTROLWORD, 0, T::U16, Rw, M::Rx, vec![0, 0]);
        var(idx::STATUSWORD, 0, T::U16, Ro, M::Tx, vec![0, 0]);
        var(
            idx::QUICK_STOP_OPTION,
            0,
            T::I16,
            Rw,
            M::No,
            2i16.to_le_bytes().to_vec(),
        );
        var(idx::MODES, 0, T::I8, Rw, M::Rx, vec![0]);
        var(idx::MODES_DISPLAY, 0, T::I8, Ro, M::Tx, vec![0]);
        var(idx::POSITION_ACTUAL, 0, T::I32, Ro, M::Tx, vec![0; 4]);
        var(idx::VELOCITY_ACTUAL, 0, T::I32, Ro, M::Tx, vec![0; 4]);
        var(idx::TARGET_TORQUE, 0, T::I16, Rw, M::Rx, vec![0; 2]);
        let max = init.max_torque_per_mille.to_le_bytes().to_vec();
        var(idx::MAX_TORQUE, 0, T::U16, Rw, M::Rx, max);
        let rc = init.rated_current_ma.to_le_bytes().to_vec();
        var(idx::RATED_CURRENT, 0, T::U32, Rw, M::No, rc);
        let rt = init.rated_torque_mnm.to_le_bytes().to_vec();
        var(idx::RATED_TORQUE, 0, T::U32, Rw, M::No, rt);
        var(idx::TORQUE_ACTUAL, 0, T::I16, Ro, M::Tx, vec![0; 2]);
        var(idx::TARGET_POSITION, 0, T::I32, Rw, M::Rx, vec![0; 4]);
        // 0x608F position encoder resolution: increments per motor revolution.
        var(0x608F, 0, T::U8, Ro, M::No, vec![2]);
        let cpr = init.counts_per_motor_turn.to_le_bytes().to_vec();
        var(0x608F, 1, T::U32, Ro, M::No, cpr);
        var(0x608F, 2, T::U32, Ro, M::No, 1u32.to_le_bytes().to_vec());
        // 0x6091 gear ratio: motor revolutions per driving-shaft (link) revolutions.
        var(0x6091, 0, T::U8, Ro, M::No, vec![2]);
        var(
            0x6091,
            1,
            T::U32,
            Ro,
            M::No,
            init.gear.0.to_le_bytes().to_vec(),
        );
        var(
            0x6091,
            2,
            T::U32,
            Ro,
            M::No,
            init.gear.1.to_le_bytes().to_vec(),
        );
        var(idx::DIGITAL_INPUTS, 0, T::U32, Ro, M::Tx, vec![0; 4]);
        // 0x6502 supported drive modes: bit 7 CSP, bit 8 CSV, bit 9 CST. Only CST drives torque.
        var(
            0x6502,
            0,
            T::U32,
            Ro,
            M::No,
            (1u32 << 9).to_le_bytes().to_vec(),
        );
        od.entries.sort_by_key(|e| (e.index, e.sub));
        od
    }

    fn position(&self, index: u16, sub: u8) -> Result<usize, u32> {
        match self
            .entries
            .binary_search_by_key(&(index, sub), |e| (e.index, e.sub))
        {
            Ok(p) => Ok(p),
            Err(_) if self.has_object(index) => Err(abort::NO_SUBINDEX),
            Err(_) => Err(abort::NO_OBJECT),
        }
    }

    /// Whether any subindex of `index` exists.
    pub fn has_object(&self, index: u16) -> bool {
        let p = self.entries.partition_point(|e| e.index < index);
        self.entries.get(p).is_some_and(|e| e.index == index)
    }

    /// The entry at `(index, sub)`.
    pub fn entry(&self, index: u16, sub: u8) -> Result<&Entry, u32> {
        self.position(index, sub).map(|p| &self.entries[p])
    }

    /// Position of an entry, for fast process-data access.
    pub fn slot(&self, index: u16, sub: u8) -> Result<usize, u32> {
        self.position(index, sub)
    }

    /// The value bytes of the entry at a slot.
    pub fn slot_value(&self, slot: usize) -> &[u8] {
        &self.entries[slot].value
    }

    /// Overwrites the value at a slot (PDI side: no access check), keeping its length.
    pub fn set_slot(&mut self, slot: usize, data: &[u8]) {
        let v = &mut self.entries[slot].value;
        let n = v.len().min(data.len());
        v[..n].copy_from_slice(&data[..n]);
    }

    /// SDO upload: the value bytes.
    pub fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
        Ok(self.entry(index, sub)?.value.clone())
    }

    /// Every object's index, ascending.
    pub fn indices(&self) -> impl Iterator<Item = u16> + '_ {
        let mut last = None;
        self.entries.iter().filter_map(move |e| {
            let new = last != Some(e.index);
            last = Some(e.index);
            new.then_some(e.index)
        })
    }

    /// All subindices of an object in order, for complete access.
    pub fn subindices(&self, index: u16) -> impl Iterator<Item = &Entry> {
        let p = self.entries.partition_point(|e| e.index < index);
        self.entries[p..]
            .iter()
            .take_while(move |e| e.index == index)
    }

    /// SDO download with the access and consistency checks of ETG.1000.6 §5.6.7.4.
    /// `pre_op`: whether the AL state is PRE-OP (PDO configuration is only changed there).
    pub fn write(&mut self, index: u16, sub: u8, data: &[u8], pre_op: bool) -> Result<(), u32> {
        let p = self.position(index, sub)?;
        let e = &self.entries[p];
        match e.access {
            Access::Ro => return Err(abort::READ_ONLY),
            Access::RwPreOp if !pre_op => return Err(abort::DEVICE_STATE),
            _ => {}
        }
        let value = match e.dtype {
            DataType::Str(n) => {
                if data.len() > n {
                    return Err(abort::LENGTH);
                }
                let mut v = data.to_vec();
                v.resize(n, 0);
                v
            }
            t if data.len() != t.len() => return Err(abort::LENGTH),
            _ => data.to_vec(),
        };
        match special(index) {
            Special::None => {}
            kind => self.check_pdo_write(kind, index, sub, &value)?,
        }
        self.entries[p].value = value;
        Ok(())
    }

    fn u8_at(&self, index: u16, sub: u8) -> u8 {
        self.entry(index, sub)
            .ok()
            .and_then(|e| e.value.first().copied())
            .unwrap_or(0)
    }

    fn u32_at(&self, index: u16, sub: u8) -> u32 {
        self.entry(index, sub)
            .ok()
            .and_then(|e| {
                e.value
                    .get(..4)
                    .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            })
            .unwrap_or(0)
    }

    fn u16_at(&self, index: u16, sub: u8) -> u16 {
        self.entry(index, sub)
            .ok()
            .and_then(|e| e.value.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]])))
            .unwrap_or(0)
    }

    /// CiA 301 rules: entries change only while subindex 0 is 0; writing subindex 0 = n
    /// validates entries 1..n.
    fn check_pdo_write(&self, kind: Special, index: u16, sub: u8, value: &[u8]) -> Result<(), u32> {
        let count = self.u8_at(index, 0);
        if sub != 0 {
            if count != 0 {
                return Err(abort::DEVICE_STATE);
            }
            return match kind {
                // A zero entry clears it; anything else must be valid now.
                Special::RxMapping | Special::TxMapping => {
                    let raw = u32::from_le_bytes([value[0], value[1], value[2], value[3]]);
                    if raw == 0 {
                        return Ok(());
                    }
                    self.check_mapping_entry(kind, raw)
                }
                _ => {
                    let pdo = u16::from_le_bytes([value[0], value[1]]);
                    if pdo == 0 {
                        return Ok(());
                    }
                    self.check_assign_entry(kind, pdo)
                }
            };
        }
        let n = value[0];
        let max = match kind {
            Special::RxMapping | Special::TxMapping => MAX_MAPPING_ENTRIES,
            _ => MAX_ASSIGN_ENTRIES,
        };
        if n > max {
            return Err(abort::VALUE_TOO_HIGH);
        }
        let mut bits = 0u32;
        for s in 1..=n {
            match kind {
                Special::RxMapping | Special::TxMapping => {
                    let raw = self.u32_at(index, s);
                    self.check_mapping_entry(kind, raw)?;
                    bits += raw & 0xFF;
                }
                _ => {
                    let pdo = self.u16_at(index, s);
                    self.check_assign_entry(kind, pdo)?;
                }
            }
        }
        if bits > 8 * 32 {
            return Err(abort::PDO_TOO_LONG);
        }
        Ok(())
    }

    fn check_mapping_entry(&self, kind: Special, raw: u32) -> Result<(), u32> {
        let index = (raw >> 16) as u16;
        let sub = (raw >> 8) as u8;
        let bits = raw as u8;
        if bits == 0 || bits % 8 != 0 {
            // Only byte-aligned mappings: the ESC's FMMUs are configured byte-wise.
            return Err(abort::NOT_MAPPABLE);
        }
        if index == 0 {
            return Ok(()); // gap (padding)
        }
        let e = self.entry(index, sub).map_err(|_| abort::NOT_MAPPABLE)?;
        let want = if kind == Special::RxMapping {
            Mappable::Rx
        } else {
            Mappable::Tx
        };
        if e.mappable != want || e.dtype.len() * 8 != usize::from(bits) {
            return Err(abort::NOT_MAPPABLE);
        }
        Ok(())
    }

    fn check_assign_entry(&self, kind: Special, pdo: u16) -> Result<(), u32> {
        let ok = match kind {
            Special::RxAssign => special(pdo) == Special::RxMapping,
            _ => special(pdo) == Special::TxMapping,
        };
        if ok && self.has_object(pdo) {
            Ok(())
        } else {
            Err(abort::VALUE_RANGE)
        }
    }

    /// The process-data layout of one direction from the assignment object 0x1C12 or 0x1C13:
    /// (slot or `None` for a gap, byte length) per mapped entry, in wire order.
    pub fn layout(&self, assign: u16) -> Vec<(Option<usize>, usize)> {
        let mut out = Vec::new();
        for s in 1..=self.u8_at(assign, 0) {
            let pdo = self.u16_at(assign, s);
            for m in 1..=self.u8_at(pdo, 0) {
                let raw = self.u32_at(pdo, m);
                let index = (raw >> 16) as u16;
                let sub = (raw >> 8) as u8;
                let bytes = usize::from(raw as u8) / 8;
                let slot = if index == 0 {
                    None
                } else {
                    self.slot(index, sub).ok()
                };
                out.push((slot, bytes));
            }
        }
        out
    }

    /// Typed accessors for the drive logic (PDI side).
    pub fn get_u16(&self, index: u16) -> u16 {
        self.u16_at(index, 0)
    }
    /// Signed 16-bit value of subindex 0.
    pub fn get_i16(&self, index: u16) -> i16 {
        self.u16_at(index, 0) as i16
    }
    /// Signed 8-bit value of subindex 0.
    pub fn get_i8(&self, index: u16) -> i8 {
        self.u8_at(index, 0) as i8
    }
    /// Unsigned 32-bit value of subindex 0.
    pub fn get_u32(&self, index: u16) -> u32 {
        self.u32_at(index, 0)
    }
    /// Sets subindex 0 (PDI side: no access check).
    pub fn set(&mut self, index: u16, data: &[u8]) {
        if let Ok(p) = self.position(index, 0) {
            self.set_slot(p, data);
        }
    }
}

/// Software version string 0x100A: the crate version.
fn env_version() -> Vec<u8> {
    env!("CARGO_PKG_VERSION").as_bytes().to_vec()
}
