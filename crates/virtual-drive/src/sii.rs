//! The Slave Information Interface: the EEPROM image a master reads through registers
//! 0x0500–0x050F (ETG.1000.4 §6.4, ETG.2010 for the layout and categories).

use crate::esc::{Esc, reg};

/// Identity of the device: SII words 0x08–0x0F and object 0x1018.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// Vendor ID (0x1018:01).
    pub vendor_id: u32,
    /// Product code (0x1018:02).
    pub product_code: u32,
    /// Revision number (0x1018:03).
    pub revision: u32,
    /// Serial number (0x1018:04).
    pub serial: u32,
}

impl Identity {
    /// The default identity: Elmo's vendor ID (0x0000009A) so masters configured for the
    /// thesis's Elmo drive accept the virtual one, with a product code (0x00F0_0402) that no
    /// real Elmo product uses, so a log always tells the virtual drive apart.
    pub const VIRTUAL_ELMO: Self = Self {
        vendor_id: 0x0000_009A,
        product_code: 0x00F0_0402,
        revision: 0x0001_0000,
        serial: 0x0000_0001,
    };
}

/// Where the SyncManagers sit in process RAM, derived from the mailbox size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct SmLayout {
    /// SM0 (mailbox master → slave) start address.
    pub mbx_out: u16,
    /// SM1 (mailbox slave → master) start address.
    pub mbx_in: u16,
    /// Mailbox size in bytes (both directions).
    pub mbx_len: u16,
    /// SM2 (outputs) start address.
    pub outputs: u16,
    /// SM3 (inputs) start address.
    pub inputs: u16,
}

impl SmLayout {
    /// The layout for a mailbox of `mbx_len` bytes: SM0 at 0x1000, SM1 right after it, the
    /// process-data SMs on the next 256-byte boundaries.
    pub fn new(mbx_len: u16) -> Self {
        let mbx_out = 0x1000u16;
        let mbx_in = mbx_out + mbx_len;
        let outputs = (mbx_in + mbx_len).div_ceil(0x100) * 0x100;
        Self {
            mbx_out,
            mbx_in,
            mbx_len,
            outputs,
            inputs: outputs + 0x100,
        }
    }
}

/// SII category types (ETG.2010 Table 3).
mod category {
    pub const STRINGS: u16 = 10;
    pub const GENERAL: u16 = 30;
    pub const FMMU: u16 = 40;
    pub const SYNC_MANAGER: u16 = 41;
    pub const END: u16 = 0xFFFF;
}

/// SyncManager control bytes as an Elmo ESI gives them (ETG.1000.4 Table 59): mailbox out
/// 0x26, mailbox in 0x22, outputs 0x64 (3-buffer, master writes, watchdog trigger), inputs 0x20.
pub(crate) const SM_CONTROL: [u8; 4] = [0x26, 0x22, 0x64, 0x20];

/// CRC-8 over SII words 0–6 (polynomial x⁸+x²+x+1, initial value 0xFF), stored in word 7
/// (ETG.2010 §2.1).
pub(crate) fn sii_crc(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn push_u16(v: &mut Vec<u8>, x: u16) {
    v.extend_from_slice(&x.to_le_bytes());
}

fn push_category(v: &mut Vec<u8>, ty: u16, mut data: Vec<u8>) {
    if data.len() % 2 == 1 {
        data.push(0);
    }
    push_u16(v, ty);
    push_u16(v, (data.len() / 2) as u16);
    v.extend_from_slice(&data);
}

/// Builds the EEPROM image (2 KiB = 16 kbit).
pub(crate) fn build_image(id: &Identity, layout: &SmLayout, alias: u16, name: &str) -> Vec<u8> {
    let mut v = Vec::with_capacity(2048);
    // Words 0–3: PDI control (SPI), PDI config, sync impulse, extended PDI config.
    for w in [0x0005u16, 0x0000, 0x0000, 0x0000] {
        push_u16(&mut v, w);
    }
    push_u16(&mut v, alias); // word 4: configured station alias
    push_u16(&mut v, 0);
    push_u16(&mut v, 0);
    let crc = sii_crc(&v[..14]);
    push_u16(&mut v, u16::from(crc)); // word 7
    for x in [id.vendor_id, id.product_code, id.revision, id.serial] {
        v.extend_from_slice(&x.to_le_bytes()); // words 0x08–0x0F
    }
    // Words 0x10–0x17: delays and bootstrap mailbox (none).
    for _ in 0x10..0x18 {
        push_u16(&mut v, 0);
    }
    // Words 0x18–0x1C: standard mailbox (receive = SM0, send = SM1), protocols: bit 2 CoE.
    for w in [
        layout.mbx_out,
        layout.mbx_len,
        layout.mbx_in,
        layout.mbx_len,
        0x0004,
    ] {
        push_u16(&mut v, w);
    }
    while v.len() < 0x3E * 2 {
        push_u16(&mut v, 0);
    }
    push_u16(&mut v, 0x000F); // word 0x3E: size (0x0F + 1) kbit
    push_u16(&mut v, 0x0001); // word 0x3F: version

    // Strings: 1 = device name (also the order code: ethercrab shows the order string as the
    // device name, SOEM the name string), 2 = group.
    let strings = [name, "Drives"];
    let mut s = vec![strings.len() as u8];
    for st in strings {
        let b = st.as_bytes();
        let n = b.len().min(255);
        s.push(n as u8);
        s.extend_from_slice(&b[..n]);
    }
    push_category(&mut v, category::STRINGS, s);

    // General (ETG.2010 Table 7).
    let mut g = vec![0u8; 32];
    g[0] = 2; // group string
    g[1] = 0; // image string
    g[2] = 1; // order string
    g[3] = 1; // name string
    // CoE details: SDO, SDO Information, PDO assign, PDO configuration (no complete access).
    g[5] = 0x01 | 0x02 | 0x04 | 0x08;
    g[11] = 0x01; // flags: SAFE-OP enabled
    g[16] = 0x11; // physical ports 0 and 1: MII
    push_category(&mut v, category::GENERAL, g);

    // FMMU usage: 1 outputs, 2 inputs, 3 SM status.
    push_category(&mut v, category::FMMU, vec![1, 2, 3]);

    // SyncManagers: start, length, control, status, enable, type.
    let mut sm = Vec::new();
    let entries = [
        (layout.mbx_out, layout.mbx_len, SM_CONTROL[0], 1u8),
        (layout.mbx_in, layout.mbx_len, SM_CONTROL[1], 2),
        (layout.outputs, 0, SM_CONTROL[2], 3),
        (layout.inputs, 0, SM_CONTROL[3], 4),
    ];
    for (start, len, control, ty) in entries {
        sm.extend_from_slice(&start.to_le_bytes());
        sm.extend_from_slice(&len.to_le_bytes());
        sm.extend_from_slice(&[control, 0, 0x01, ty]);
    }
    push_category(&mut v, category::SYNC_MANAGER, sm);
    push_u16(&mut v, category::END);
    v.resize(2048, 0xFF);
    v
}

/// Executes a command written to SII control 0x0502 (read, write or reload), instantly:
/// the busy bit (15) is never seen set. `read8` is the read-only bit 6: 8 bytes per read
/// instead of 4.
pub(crate) fn handle_control(esc: &mut Esc, eeprom: &mut [u8], read8: bool) {
    let control = esc.u16_at(reg::SII_CONTROL);
    let word = esc.u32_at(reg::SII_ADDRESS) as usize;
    let cmd = (control >> 8) & 0x07;
    // Keep the static bits: 6 (8-byte reads) and 0 (write enable, cleared after a write).
    let mut status = if read8 { 0x0040 } else { 0 } | (control & 0x0001);
    match cmd {
        0 => {}
        0x01 => {
            let mut data = [0xFFu8; 8];
            let n = if read8 { 8 } else { 4 };
            for (i, d) in data.iter_mut().enumerate() {
                if let Some(&b) = eeprom.get(word * 2 + i) {
                    *d = b;
                }
            }
            esc.set_bytes(reg::SII_DATA, &data[..n]);
        }
        0x02 => {
            if control & 0x0001 == 0 || word * 2 + 1 >= eeprom.len() {
                status |= 1 << 13; // command error: write not enabled or out of range
            } else {
                let d = esc.u16_at(reg::SII_DATA).to_le_bytes();
                eeprom[word * 2] = d[0];
                eeprom[word * 2 + 1] = d[1];
                status &= !0x0001;
            }
        }
        0x04 => {
            let alias = u16::from_le_bytes([eeprom[8], eeprom[9]]);
            esc.set_u16(reg::STATION_ALIAS, alias);
        }
        _ => status |= 1 << 13, // more than one command bit
    }
    esc.set_u16(reg::SII_CONTROL, status);
}
