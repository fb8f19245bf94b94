//! Process data layout for an Elmo drive in cyclic synchronous torque (CST) mode, and the
//! CoE PDO mapping encoding (ETG.1000.6 §5.6.7.4, CiA 301 §7.5.2.36).
//!
//! Packing is hand-written little-endian (`to_le_bytes` at fixed offsets) rather than derived
//! with `ethercrab-wire`: the layout is two small fixed structs, hand packing keeps these
//! modules free of any dependency (so the virtual drive, the master and a microcontroller
//! share them), and each offset is visible next to the object it carries, which is what the
//! golden-byte tests check.
//!
//! ```
//! use ethercat_drive::cia402::{Controlword, ModeOfOperation};
//! use ethercat_drive::pdo::CstOutputs;
//! let out = CstOutputs {
//!     target_torque_per_mille: -300,
//!     controlword: Controlword::ENABLE_OPERATION_CMD,
//!     mode: ModeOfOperation::CyclicSyncTorque,
//! };
//! let mut buf = [0u8; CstOutputs::LEN];
//! out.pack(&mut buf).unwrap();
//! assert_eq!(buf, [0xD4, 0xFE, 0x0F, 0x00, 0x0A, 0x00]);
//! assert_eq!(CstOutputs::unpack(&buf).unwrap(), out);
//! ```

use crate::cia402::{Controlword, ModeOfOperation, Statusword, object};
use crate::error::Error;

/// One entry of a PDO mapping object (0x1600…/0x1A00…): the mapped object and its size.
///
/// Encoded as the u32 `index << 16 | subindex << 8 | bit_length` (CiA 301 §7.5.2.36). A padding
/// entry maps index 0x0000 subindex 0 (a "gap"), as Elmo's 0x160B/0x1A02 do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoEntry {
    /// Object index (0 for padding).
    pub index: u16,
    /// Object subindex.
    pub subindex: u8,
    /// Length in bits.
    pub bits: u8,
}

impl PdoEntry {
    /// An entry mapping `index:subindex` with `bits` bits.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        Self {
            index,
            subindex,
            bits,
        }
    }

    /// A padding entry of `bits` bits.
    pub const fn pad(bits: u8) -> Self {
        Self::new(0, 0, bits)
    }

    /// The u32 written to the mapping object's subindex.
    pub const fn encode(self) -> u32 {
        (self.index as u32) << 16 | (self.subindex as u32) << 8 | self.bits as u32
    }

    /// Decodes the u32 of a mapping object's subindex.
    pub const fn decode(raw: u32) -> Self {
        Self {
            index: (raw >> 16) as u16,
            subindex: (raw >> 8) as u8,
            bits: raw as u8,
        }
    }
}

/// A PDO mapping object: its index and its entries in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pdo {
    /// Mapping object index, 0x1600–0x17FF (RxPDO) or 0x1A00–0x1BFF (TxPDO).
    pub index: u16,
    /// The mapped entries, in process-image order.
    pub entries: &'static [PdoEntry],
}

impl Pdo {
    /// Total length in bits.
    pub const fn bits(&self) -> u32 {
        let mut sum = 0u32;
        let mut rest = self.entries;
        while let [entry, tail @ ..] = rest {
            sum += entry.bits as u32;
            rest = tail;
        }
        sum
    }
}

/// RxPDO 0x1602 (master → drive): target torque 0x6071 (i16), controlword 0x6040 (u16).
pub const RXPDO_1602: Pdo = Pdo {
    index: 0x1602,
    entries: &[
        PdoEntry::new(object::TARGET_TORQUE, 0, 16),
        PdoEntry::new(object::CONTROLWORD, 0, 16),
    ],
};

/// RxPDO 0x160B: modes of operation 0x6060 (i8) plus 8 bits of padding.
pub const RXPDO_160B: Pdo = Pdo {
    index: 0x160B,
    entries: &[
        PdoEntry::new(object::MODES_OF_OPERATION, 0, 8),
        PdoEntry::pad(8),
    ],
};

/// TxPDO 0x1A02 (drive → master): position 0x6064 (i32), torque 0x6077 (i16),
/// statusword 0x6041 (u16), modes of operation display 0x6061 (i8) plus 8 bits of padding.
pub const TXPDO_1A02: Pdo = Pdo {
    index: 0x1A02,
    entries: &[
        PdoEntry::new(object::POSITION_ACTUAL, 0, 32),
        PdoEntry::new(object::TORQUE_ACTUAL, 0, 16),
        PdoEntry::new(object::STATUSWORD, 0, 16),
        PdoEntry::new(object::MODES_OF_OPERATION_DISPLAY, 0, 8),
        PdoEntry::pad(8),
    ],
};

/// TxPDO 0x1A11: velocity actual value 0x606C (i32).
pub const TXPDO_1A11: Pdo = Pdo {
    index: 0x1A11,
    entries: &[PdoEntry::new(object::VELOCITY_ACTUAL, 0, 32)],
};

/// SM2 (outputs) PDO assignment, object 0x1C12.
pub const SM2_ASSIGN_INDEX: u16 = 0x1C12;
/// SM3 (inputs) PDO assignment, object 0x1C13.
pub const SM3_ASSIGN_INDEX: u16 = 0x1C13;

/// The Elmo CST RxPDO assignment written to 0x1C12, in order.
pub const CST_RX_ASSIGN: [Pdo; 2] = [RXPDO_1602, RXPDO_160B];
/// The Elmo CST TxPDO assignment written to 0x1C13, in order.
pub const CST_TX_ASSIGN: [Pdo; 2] = [TXPDO_1A02, TXPDO_1A11];

/// The mapping object with this index among the CST layout's PDOs.
pub fn cst_pdo(index: u16) -> Option<Pdo> {
    CST_RX_ASSIGN
        .iter()
        .chain(CST_TX_ASSIGN.iter())
        .find(|p| p.index == index)
        .copied()
}

/// The first `N` bytes of a process-data image, or [`Error::BufferTooShort`].
fn image<const N: usize>(buf: &[u8]) -> Result<&[u8; N], Error> {
    buf.get(..N)
        .and_then(|s| s.try_into().ok())
        .ok_or(Error::BufferTooShort {
            needed: N,
            got: buf.len(),
        })
}

/// The first `N` bytes of a process-data image to write, or [`Error::BufferTooShort`].
fn image_mut<const N: usize>(buf: &mut [u8]) -> Result<&mut [u8; N], Error> {
    let got = buf.len();
    buf.get_mut(..N)
        .and_then(|s| s.try_into().ok())
        .ok_or(Error::BufferTooShort { needed: N, got })
}

/// Process data master → drive in CST (SM2, 6 bytes): 0x1602 then 0x160B.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CstOutputs {
    /// Target torque 0x6071, per mille of the drive's rated torque (0x6076).
    pub target_torque_per_mille: i16,
    /// Controlword 0x6040.
    pub controlword: Controlword,
    /// Modes of operation 0x6060.
    pub mode: ModeOfOperation,
}

impl Default for CstOutputs {
    /// Zero torque, "disable voltage", CST mode requested.
    fn default() -> Self {
        Self {
            target_torque_per_mille: 0,
            controlword: Controlword::DISABLE_VOLTAGE,
            mode: ModeOfOperation::CyclicSyncTorque,
        }
    }
}

impl CstOutputs {
    /// Length of the output image in bytes.
    pub const LEN: usize = 6;

    /// Writes the image into `buf[..6]`: bytes 0–1 0x6071, 2–3 0x6040, 4 0x6060, 5 padding (0).
    pub fn pack(&self, buf: &mut [u8]) -> Result<(), Error> {
        let buf = image_mut::<{ Self::LEN }>(buf)?;
        buf[0..2].copy_from_slice(&self.target_torque_per_mille.to_le_bytes());
        buf[2..4].copy_from_slice(&self.controlword.0.to_le_bytes());
        buf[4] = self.mode.raw().to_le_bytes()[0];
        buf[5] = 0;
        Ok(())
    }

    /// Reads an image packed by [`CstOutputs::pack`] (the padding byte is ignored).
    pub fn unpack(buf: &[u8]) -> Result<Self, Error> {
        let b = image::<{ Self::LEN }>(buf)?;
        Ok(Self {
            target_torque_per_mille: i16::from_le_bytes([b[0], b[1]]),
            controlword: Controlword(u16::from_le_bytes([b[2], b[3]])),
            mode: ModeOfOperation::from_raw(i8::from_le_bytes([b[4]])),
        })
    }
}

/// Process data drive → master in CST (SM3, 14 bytes): 0x1A02 then 0x1A11.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CstInputs {
    /// Position actual value 0x6064, encoder counts (motor side).
    pub position_counts: i32,
    /// Torque actual value 0x6077, per mille of rated torque.
    pub torque_actual_per_mille: i16,
    /// Statusword 0x6041.
    pub statusword: Statusword,
    /// Modes of operation display 0x6061.
    pub mode_display: ModeOfOperation,
    /// Velocity actual value 0x606C, encoder counts per second (motor side).
    pub velocity_counts_per_s: i32,
}

impl Default for CstInputs {
    fn default() -> Self {
        Self {
            position_counts: 0,
            torque_actual_per_mille: 0,
            statusword: Statusword(0),
            mode_display: ModeOfOperation::NoMode,
            velocity_counts_per_s: 0,
        }
    }
}

impl CstInputs {
    /// Length of the input image in bytes.
    pub const LEN: usize = 14;

    /// Writes the image into `buf[..14]`: bytes 0–3 0x6064, 4–5 0x6077, 6–7 0x6041, 8 0x6061,
    /// 9 padding (0), 10–13 0x606C.
    pub fn pack(&self, buf: &mut [u8]) -> Result<(), Error> {
        let buf = image_mut::<{ Self::LEN }>(buf)?;
        buf[0..4].copy_from_slice(&self.position_counts.to_le_bytes());
        buf[4..6].copy_from_slice(&self.torque_actual_per_mille.to_le_bytes());
        buf[6..8].copy_from_slice(&self.statusword.0.to_le_bytes());
        buf[8] = self.mode_display.raw().to_le_bytes()[0];
        buf[9] = 0;
        buf[10..14].copy_from_slice(&self.velocity_counts_per_s.to_le_bytes());
        Ok(())
    }

    /// Reads an image packed by [`CstInputs::pack`] (the padding byte is ignored).
    pub fn unpack(buf: &[u8]) -> Result<Self, Error> {
        let b = image::<{ Self::LEN }>(buf)?;
        Ok(Self {
            position_counts: i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            torque_actual_per_mille: i16::from_le_bytes([b[4], b[5]]),
            statusword: Statusword(u16::from_le_bytes([b[6], b[7]])),
            mode_display: ModeOfOperation::from_raw(i8::from_le_bytes([b[8]])),
            velocity_counts_per_s: i32::from_le_bytes([b[10], b[11], b[12], b[13]]),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn mapping_entry_encoding_golden() {
        // 0x6071:00, 16 bits → 0x60710010 (the value seen in Elmo ESI files).
        assert_eq!(RXPDO_1602.entries[0].encode(), 0x6071_0010);
        assert_eq!(RXPDO_1602.entries[1].encode(), 0x6040_0010);
        assert_eq!(RXPDO_160B.entries[0].encode(), 0x6060_0008);
        assert_eq!(RXPDO_160B.entries[1].encode(), 0x0000_0008);
        assert_eq!(TXPDO_1A02.entries[0].encode(), 0x6064_0020);
        assert_eq!(TXPDO_1A11.entries[0].encode(), 0x606C_0020);
        assert_eq!(PdoEntry::decode(0x1018_0220), PdoEntry::new(0x1018, 2, 32));
    }

    #[test]
    fn layout_lengths_match_the_structs() {
        let rx: u32 = CST_RX_ASSIGN.iter().map(Pdo::bits).sum();
        let tx: u32 = CST_TX_ASSIGN.iter().map(Pdo::bits).sum();
        assert_eq!(rx, 48);
        assert_eq!(tx, 112);
        assert_eq!(rx as usize / 8, CstOutputs::LEN);
        assert_eq!(tx as usize / 8, CstInputs::LEN);
        assert_eq!(cst_pdo(0x1A11), Some(TXPDO_1A11));
        assert_eq!(cst_pdo(0x1600), None);
    }

    #[test]
    fn outputs_golden_bytes() {
        let out = CstOutputs {
            target_torque_per_mille: 0x0123,
            controlword: Controlword(0x000F),
            mode: ModeOfOperation::CyclicSyncTorque,
        };
        let mut buf = [0xAAu8; 8];
        out.pack(&mut buf).unwrap();
        assert_eq!(buf, [0x23, 0x01, 0x0F, 0x00, 0x0A, 0x00, 0xAA, 0xAA]);
        let neg = CstOutputs {
            target_torque_per_mille: -1,
            controlword: Controlword(0x0080),
            mode: ModeOfOperation::CyclicSyncPosition,
        };
        neg.pack(&mut buf).unwrap();
        assert_eq!(&buf[..6], &[0xFF, 0xFF, 0x80, 0x00, 0x08, 0x00]);
    }

    #[test]
    fn inputs_golden_bytes() {
        let inp = CstInputs {
            position_counts: -2, // 0xFFFFFFFE
            torque_actual_per_mille: 0x0102,
            statusword: Statusword(0x1637),
            mode_display: ModeOfOperation::CyclicSyncTorque,
            velocity_counts_per_s: 0x0A0B_0C0D,
        };
        let mut buf = [0u8; 14];
        inp.pack(&mut buf).unwrap();
        assert_eq!(
            buf,
            [
                0xFE, 0xFF, 0xFF, 0xFF, 0x02, 0x01, 0x37, 0x16, 0x0A, 0x00, 0x0D, 0x0C, 0x0B, 0x0A
            ]
        );
        assert_eq!(CstInputs::unpack(&buf).unwrap(), inp);
    }

    #[test]
    fn short_buffers_are_errors() {
        assert_eq!(
            CstInputs::unpack(&[0; 13]),
            Err(Error::BufferTooShort {
                needed: 14,
                got: 13
            })
        );
        assert_eq!(
            CstOutputs::default().pack(&mut [0; 5]),
            Err(Error::BufferTooShort { needed: 6, got: 5 })
        );
    }

    proptest! {
        #[test]
        fn outputs_roundtrip(t in any::<i16>(), cw in any::<u16>(), m in any::<i8>()) {
            let out = CstOutputs {
                target_torque_per_mille: t,
                controlword: Controlword(cw),
                mode: ModeOfOperation::from_raw(m),
            };
            let mut buf = [0u8; CstOutputs::LEN];
            out.pack(&mut buf).unwrap();
            prop_assert_eq!(CstOutputs::unpack(&buf).unwrap(), out);
        }

        #[test]
        fn inputs_roundtrip(p in any::<i32>(), t in any::<i16>(), sw in any::<u16>(),
                            m in any::<i8>(), v in any::<i32>()) {
            let inp = CstInputs {
                position_counts: p,
                torque_actual_per_mille: t,
                statusword: Statusword(sw),
                mode_display: ModeOfOperation::from_raw(m),
                velocity_counts_per_s: v,
            };
            let mut buf = [0u8; CstInputs::LEN];
            inp.pack(&mut buf).unwrap();
            prop_assert_eq!(CstInputs::unpack(&buf).unwrap(), inp);
        }

        /// Unpack then pack reproduces any byte image except the padding byte.
        #[test]
        fn bytes_roundtrip(bytes in any::<[u8; 14]>()) {
            let mut again = [0u8; 14];
            CstInputs::unpack(&bytes).unwrap().pack(&mut again).unwrap();
            let mut want = bytes;
            want[9] = 0;
            prop_assert_eq!(again, want);
        }

        #[test]
        fn entry_roundtrip(raw in any::<u32>()) {
            prop_assert_eq!(PdoEntry::decode(raw).encode(), raw);
        }
    }
}
