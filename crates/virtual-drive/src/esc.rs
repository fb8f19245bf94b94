//! The EtherCAT slave controller (ESC) model: 64 KiB of ESC memory (registers below 0x1000,
//! process RAM above), the datagram engine with its working-counter rules, FMMUs and
//! SyncManagers (ETG.1000.4 §5, Beckhoff ESC datasheet section I).
//!
//! This layer knows nothing about CoE or CiA 402: it reports what happened (mailbox written,
//! process data written, AL control written, …) as [`Events`] and lets the application layer
//! react, exactly like the PDI side of a real ESC.

/// Size of the modelled ESC address space: the whole 16-bit physical address range.
pub(crate) const MEM_SIZE: usize = 0x1_0000;

/// First address of process RAM; below it, registers.
pub(crate) const PROCESS_RAM: u32 = 0x1000;

/// Number of FMMUs (register 0x0004) and SyncManagers (0x0005) this ESC implements.
pub(crate) const NUM_FMMU: usize = 8;
/// Number of SyncManagers.
pub(crate) const NUM_SM: usize = 8;

/// Register addresses used by the model (ETG.1000.4 Table 31).
pub(crate) mod reg {
    pub const TYPE: u16 = 0x0000;
    pub const REVISION: u16 = 0x0001;
    pub const BUILD: u16 = 0x0002;
    pub const FMMU_COUNT: u16 = 0x0004;
    pub const SM_COUNT: u16 = 0x0005;
    pub const RAM_SIZE: u16 = 0x0006;
    pub const PORT_DESC: u16 = 0x0007;
    pub const FEATURES: u16 = 0x0008;
    pub const STATION_ADDRESS: u16 = 0x0010;
    pub const STATION_ALIAS: u16 = 0x0012;
    pub const DL_CONTROL: u16 = 0x0100;
    pub const DL_STATUS: u16 = 0x0110;
    pub const AL_CONTROL: u16 = 0x0120;
    pub const AL_STATUS: u16 = 0x0130;
    pub const AL_STATUS_CODE: u16 = 0x0134;
    pub const PDI_CONTROL: u16 = 0x0140;
    pub const WD_DIVIDER: u16 = 0x0400;
    pub const WD_TIME_PDI: u16 = 0x0410;
    pub const WD_TIME_PD: u16 = 0x0420;
    pub const WD_STATUS_PD: u16 = 0x0440;
    pub const WD_COUNTER_PD: u16 = 0x0442;
    pub const SII_CONTROL: u16 = 0x0502;
    pub const SII_ADDRESS: u16 = 0x0504;
    pub const SII_DATA: u16 = 0x0508;
    pub const FMMU0: u16 = 0x0600;
    pub const SM0: u16 = 0x0800;
    pub const DC_RECV_TIME_P0: u16 = 0x0900;
    pub const DC_SYSTEM_TIME: u16 = 0x0910;
    pub const DC_RECV_TIME_ECAT: u16 = 0x0918;
    pub const DC_SYSTEM_OFFSET: u16 = 0x0920;
    pub const DC_SYSTEM_DIFF: u16 = 0x092C;
    pub const DC_END: u16 = 0x09FF;
}

/// DL status 0x0110 of the last device on a line: PDI operational (bit 0), link (bit 4) and
/// communication (bit 9) on port 0, loops closed on ports 1–3 (bits 10, 12, 14).
pub(crate) const DL_STATUS_LAST: u16 = 0x0001 | 0x0010 | 0x0200 | 0x0400 | 0x1000 | 0x4000;

/// EtherCAT command codes (ETG.1000.4 Table 22).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandCode {
    /// 0: no operation.
    Nop,
    /// 1: auto-increment physical read.
    Aprd,
    /// 2: auto-increment physical write.
    Apwr,
    /// 3: auto-increment physical read-write.
    Aprw,
    /// 4: configured-address physical read.
    Fprd,
    /// 5: configured-address physical write.
    Fpwr,
    /// 6: configured-address physical read-write.
    Fprw,
    /// 7: broadcast read.
    Brd,
    /// 8: broadcast write.
    Bwr,
    /// 9: broadcast read-write.
    Brw,
    /// 10: logical read.
    Lrd,
    /// 11: logical write.
    Lwr,
    /// 12: logical read-write.
    Lrw,
    /// 13: auto-increment read, multiple write.
    Armw,
    /// 14: configured-address read, multiple write.
    Frmw,
    /// Anything else: passed on untouched.
    Unknown(u8),
}

impl CommandCode {
    /// Decodes the command byte.
    pub const fn from_raw(raw: u8) -> Self {
        match raw {
            0 => Self::Nop,
            1 => Self::Aprd,
            2 => Self::Apwr,
            3 => Self::Aprw,
            4 => Self::Fprd,
            5 => Self::Fpwr,
            6 => Self::Fprw,
            7 => Self::Brd,
            8 => Self::Bwr,
            9 => Self::Brw,
            10 => Self::Lrd,
            11 => Self::Lwr,
            12 => Self::Lrw,
            13 => Self::Armw,
            14 => Self::Frmw,
            other => Self::Unknown(other),
        }
    }
}

/// What the last datagrams did that the application layer (the PDI side) must react to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Events {
    /// AL control (0x0120) was written.
    pub al_control: bool,
    /// SII control (0x0502..0x0503) was written.
    pub sii_control: bool,
    /// A SyncManager's registers were written (bit n = SM n).
    pub sm_config: u8,
    /// A mailbox-mode SM in master-write direction became full (bit n = SM n).
    pub mailbox_written: u8,
    /// A mailbox-mode SM in master-read direction was read out (bit n = SM n).
    pub mailbox_read: u8,
    /// A buffered-mode SM in master-write direction was written completely (bit n = SM n).
    pub buffer_written: u8,
    /// DC receive-time latch (write to 0x0900).
    pub dc_latch: bool,
    /// DC system time (0x0910) was written by the master (value in the datagram).
    pub dc_system_time_write: Option<u64>,
}

/// A decoded SyncManager channel (registers 0x0800 + 8·n, ETG.1000.4 Table 59).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct SmConfig {
    /// Physical start address.
    pub start: u16,
    /// Length in bytes.
    pub len: u16,
    /// Control byte: bits 0–1 mode (0 buffered, 2 mailbox), bits 2–3 direction (0 master
    /// reads, 1 master writes), bit 6 watchdog trigger.
    pub control: u8,
    /// Activate byte: bit 0 enable, bit 1 repeat request.
    pub activate: u8,
    /// PDI control byte: bit 0 deactivated by the PDI, bit 1 repeat acknowledge.
    pub pdi_control: u8,
}

impl SmConfig {
    /// Whether the channel is in mailbox (1-buffer) mode.
    pub const fn is_mailbox(&self) -> bool {
        self.control & 0x03 == 0x02
    }
    /// Whether the master writes this channel.
    pub const fn master_writes(&self) -> bool {
        self.control & 0x0C == 0x04
    }
    /// Whether the ECAT side may access the channel now.
    pub const fn accessible(&self) -> bool {
        self.activate & 0x01 != 0 && self.pdi_control & 0x01 == 0 && self.len > 0
    }
    /// Whether the watchdog trigger bit is set.
    pub const fn watchdog(&self) -> bool {
        self.control & 0x40 != 0
    }
    /// End address (exclusive) as u32 so it cannot overflow.
    pub const fn end(&self) -> u32 {
        self.start as u32 + self.len as u32
    }
}

/// A decoded FMMU (registers 0x0600 + 16·n, ETG.1000.4 Table 57).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Fmmu {
    logical_start: u32,
    len: u16,
    physical_start: u16,
    read: bool,
    write: bool,
    enabled: bool,
}

/// The ESC memory and the datagram engine.
pub(crate) struct Esc {
    /// The whole ESC address space.
    pub mem: Box<[u8; MEM_SIZE]>,
    /// Events not yet handled by the application layer.
    pub events: Events,
    /// Whether the distributed-clock unit exists (register 0x0008 bit 2).
    pub dc: bool,
    /// Local DC time in ns at the start of the frame being processed.
    pub local_time_ns: u64,
}

/// Little-endian helpers on the ESC memory.
impl Esc {
    pub fn new(dc: bool) -> Self {
        let mem = Box::new([0u8; MEM_SIZE]);
        let mut esc = Self {
            mem,
            events: Events::default(),
            dc,
            local_time_ns: 0,
        };
        esc.power_on();
        esc
    }

    /// Register values after power-on (ET1100-like).
    fn power_on(&mut self) {
        self.mem.fill(0);
        self.mem[reg::TYPE as usize] = 0x11;
        self.mem[reg::REVISION as usize] = 0x00;
        self.set_u16(reg::BUILD, 0x0002);
        self.mem[reg::FMMU_COUNT as usize] = NUM_FMMU as u8;
        self.mem[reg::SM_COUNT as usize] = NUM_SM as u8;
        self.mem[reg::RAM_SIZE as usize] = 60;
        // Ports 0 and 1 MII, 2 and 3 not implemented.
        self.mem[reg::PORT_DESC as usize] = 0x0F;
        // Bit 2 DC supported, bit 3 64-bit DC, bit 8 enhanced DC sync activation.
        self.set_u16(reg::FEATURES, if self.dc { 0x010C } else { 0x0000 });
        // DL control: forwarding rule on, loops auto.
        self.set_u32(reg::DL_CONTROL, 0x0000_0001);
        self.set_u16(reg::DL_STATUS, DL_STATUS_LAST);
        self.mem[reg::AL_STATUS as usize] = 0x01;
        // PDI: 0x05 = SPI slave, as an ET1100 configured for a host microcontroller.
        self.mem[reg::PDI_CONTROL as usize] = 0x05;
        // Watchdog divider 2498 → 100 µs, process data watchdog 1000 → 100 ms (ESC defaults).
        self.set_u16(reg::WD_DIVIDER, 0x09C2);
        self.set_u16(reg::WD_TIME_PDI, 0x03E8);
        self.set_u16(reg::WD_TIME_PD, 0x03E8);
        self.set_u16(reg::WD_STATUS_PD, 0x0001);
        // SII: 8-byte reads (bit 6), 1-byte addressing.
        self.set_u16(reg::SII_CONTROL, 0x0040);
    }

    pub fn u16_at(&self, addr: u16) -> u16 {
        let a = usize::from(addr);
        u16::from_le_bytes([self.mem[a], self.mem[(a + 1) % MEM_SIZE]])
    }
    pub fn u32_at(&self, addr: u16) -> u32 {
        let a = usize::from(addr);
        let mut b = [0u8; 4];
        for (i, x) in b.iter_mut().enumerate() {
            *x = self.mem[(a + i) % MEM_SIZE];
        }
        u32::from_le_bytes(b)
    }
    pub fn u64_at(&self, addr: u16) -> u64 {
        u64::from(self.u32_at(addr)) | (u64::from(self.u32_at(addr.wrapping_add(4))) << 32)
    }
    pub fn set_u16(&mut self, addr: u16, v: u16) {
        self.set_bytes(addr, &v.to_le_bytes());
    }
    pub fn set_u32(&mut self, addr: u16, v: u32) {
        self.set_bytes(addr, &v.to_le_bytes());
    }
    pub fn set_u64(&mut self, addr: u16, v: u64) {
        self.set_bytes(addr, &v.to_le_bytes());
    }
    pub fn set_bytes(&mut self, addr: u16, data: &[u8]) {
        let a = usize::from(addr);
        for (i, &x) in data.iter().enumerate() {
            self.mem[(a + i) % MEM_SIZE] = x;
        }
    }

    /// SyncManager `n` as currently configured.
    pub fn sm(&self, n: usize) -> SmConfig {
        let base = reg::SM0 + 8 * n as u16;
        SmConfig {
            start: self.u16_at(base),
            len: self.u16_at(base + 2),
            control: self.mem[usize::from(base + 4)],
            activate: self.mem[usize::from(base + 6)],
            pdi_control: self.mem[usize::from(base + 7)],
        }
    }

    fn sm_status_addr(n: usize) -> usize {
        usize::from(reg::SM0) + 8 * n + 5
    }

    /// Mailbox full flag of SM `n` (status bit 3).
    pub fn mailbox_full(&self, n: usize) -> bool {
        self.mem[Self::sm_status_addr(n)] & 0x08 != 0
    }

    /// Sets or clears the mailbox-full flag of SM `n`.
    pub fn set_mailbox_full(&mut self, n: usize, full: bool) {
        let a = Self::sm_status_addr(n);
        if full {
            self.mem[a] |= 0x08;
        } else {
            self.mem[a] &= !0x08;
        }
    }

    /// Sets or clears "deactivated by PDI" (0x0807 + 8·n bit 0): the application uses it to
    /// close a channel in AL states where it must not be used.
    pub fn set_pdi_deactivated(&mut self, n: usize, off: bool) {
        let a = usize::from(reg::SM0) + 8 * n + 7;
        if off {
            self.mem[a] |= 0x01;
        } else {
            self.mem[a] &= !0x01;
        }
    }

    /// Copies the repeat request of SM `n` into its repeat acknowledge (PDI control bit 1).
    pub fn ack_repeat(&mut self, n: usize) {
        let sm = self.sm(n);
        let a = usize::from(reg::SM0) + 8 * n + 7;
        self.mem[a] = (self.mem[a] & !0x02) | (sm.activate & 0x02);
    }

    fn fmmu(&self, n: usize) -> Fmmu {
        let base = reg::FMMU0 + 16 * n as u16;
        let ty = self.mem[usize::from(base + 11)];
        Fmmu {
            logical_start: self.u32_at(base),
            len: self.u16_at(base + 4),
            physical_start: self.u16_at(base + 8),
            read: ty & 0x01 != 0,
            write: ty & 0x02 != 0,
            enabled: self.mem[usize::from(base + 12)] & 0x01 != 0,
        }
    }

    /// Station address 0x0010.
    pub fn station_address(&self) -> u16 {
        self.u16_at(reg::STATION_ADDRESS)
    }

    /// Whether `adp` addresses this slave in configured-address mode: the station address, or
    /// the alias when DL control bit 24 enables it.
    fn fp_addressed(&self, adp: u16) -> bool {
        let alias_on = self.u32_at(reg::DL_CONTROL) & (1 << 24) != 0;
        adp == self.station_address() || (alias_on && adp == self.u16_at(reg::STATION_ALIAS))
    }

    /// Whether a register byte may be written from the EtherCAT side.
    fn ecat_writable(&self, addr: u16) -> bool {
        match addr {
            0x0000..=0x000F => false, // information block
            0x0012..=0x0013 => false, // alias: loaded from SII word 4
            0x0110..=0x0111 => false, // DL status
            0x0130..=0x013F => false, // AL status, AL status code
            0x0140..=0x0141 => false, // PDI control
            0x0440..=0x0441 => false, // watchdog status
            0x0800..=0x087F => !matches!((addr - 0x0800) % 8, 5 | 7),
            0x0900..=0x09FF => self.dc,
            _ => true,
        }
    }

    /// Whether a register exists for the working counter (the DC block only with DC).
    fn exists(&self, addr: u16, len: usize) -> bool {
        if self.dc {
            return true;
        }
        let start = u32::from(addr);
        let end = start + len as u32;
        !(start <= u32::from(reg::DC_END) && end > u32::from(reg::DC_RECV_TIME_P0))
    }

    /// Puts the live DC system time into memory before a read covers it.
    fn refresh_live(&mut self, addr: u16, len: usize) {
        if !self.dc {
            return;
        }
        let start = u32::from(addr);
        let end = start + len as u32;
        let st = u32::from(reg::DC_SYSTEM_TIME);
        if start < st + 8 && end > st {
            let offset = self.u64_at(reg::DC_SYSTEM_OFFSET);
            let t = self.local_time_ns.wrapping_add(offset);
            self.set_u64(reg::DC_SYSTEM_TIME, t);
        }
    }

    /// Checks SM rules for an access of `len` bytes at `addr`. Returns `false` when an SM
    /// blocks it, and records mailbox/buffer events when the access completes a buffer.
    fn sm_gate(&mut self, addr: u16, len: usize, write: bool, commit: bool) -> bool {
        // SyncManagers guard process RAM only: the register space below 0x1000 stays
        // reachable whatever a channel's start address says (ESC datasheet section I,
        // SyncManager chapter), so a master can always blank a bad configuration.
        let start = u32::from(addr).max(PROCESS_RAM);
        let end = u32::from(addr) + len as u32;
        if start >= end {
            return true;
        }
        let mut hits: [(usize, bool); NUM_SM] = [(0, false); NUM_SM];
        let mut nhits = 0;
        for n in 0..NUM_SM {
            let sm = self.sm(n);
            // A channel the master has not enabled does not guard its memory (ESC datasheet
            // section I, 8.1): the bytes are plain RAM.
            if sm.len == 0 || sm.activate & 0x01 == 0 {
                continue;
            }
            let (s, e) = (u32::from(sm.start), sm.end());
            if start >= e || end <= s {
                continue;
            }
            if !sm.accessible() || sm.master_writes() != write {
                return false;
            }
            if sm.is_mailbox() {
                let full = self.mailbox_full(n);
                // Master writes only into an empty mailbox; reads only from a full one.
                if write == full {
                    return false;
                }
            }
            let completes = end >= e;
            hits[nhits] = (n, completes);
            nhits += 1;
        }
        if commit {
            for &(n, completes) in &hits[..nhits] {
                if !completes {
                    continue;
                }
                let sm = self.sm(n);
                let bit = 1u8 << n;
                match (sm.is_mailbox(), write) {
                    (true, true) => {
                        self.set_mailbox_full(n, true);
                        self.events.mailbox_written |= bit;
                    }
                    (true, false) => {
                        self.set_mailbox_full(n, false);
                        self.events.mailbox_read |= bit;
                    }
                    (false, true) => {
                        self.events.buffer_written |= bit;
                        // Status bit 0: write event (cleared by the PDI reading the buffer).
                        self.mem[Self::sm_status_addr(n)] |= 0x01;
                    }
                    (false, false) => {}
                }
            }
        }
        true
    }

    /// A physical read from the EtherCAT side. `or` combines into the datagram (BRD).
    fn ecat_read(&mut self, addr: u16, out: &mut [u8], or: bool) -> bool {
        if !self.exists(addr, out.len()) || !self.sm_gate(addr, out.len(), false, true) {
            return false;
        }
        self.refresh_live(addr, out.len());
        let a = usize::from(addr);
        for (i, x) in out.iter_mut().enumerate() {
            let v = self.mem[(a + i) % MEM_SIZE];
            *x = if or { *x | v } else { v };
        }
        true
    }

    /// A physical write from the EtherCAT side, with register write protection and events.
    fn ecat_write(&mut self, addr: u16, data: &[u8]) -> bool {
        if !self.exists(addr, data.len()) || !self.sm_gate(addr, data.len(), true, true) {
            return false;
        }
        let a = usize::from(addr);
        for (i, &x) in data.iter().enumerate() {
            let p = (a + i) % MEM_SIZE;
            let pa = p as u16;
            if p < 0x1000 {
                if !self.ecat_writable(pa) {
                    continue;
                }
                self.register_written(pa, x);
            } else {
                self.mem[p] = x;
            }
        }
        let start = u32::from(addr);
        let end = start + data.len() as u32;
        if self.dc && start <= u32::from(reg::DC_SYSTEM_TIME) && end >= 0x0918 {
            self.events.dc_system_time_write = Some(self.u64_at(reg::DC_SYSTEM_TIME));
        }
        true
    }

    /// One register byte written by the master: store it and note what changed.
    fn register_written(&mut self, addr: u16, v: u8) {
        let p = usize::from(addr);
        match addr {
            0x0120..=0x0121 => self.events.al_control = true,
            0x0502..=0x0503 => self.events.sii_control = true,
            0x0800..=0x087F => {
                let n = (addr - 0x0800) / 8;
                if usize::from(n) < NUM_SM {
                    self.events.sm_config |= 1 << n;
                }
            }
            0x0900..=0x0903 => self.events.dc_latch = true,
            0x0300..=0x030D => {
                // Error counters: any write clears them.
                self.mem[p] = 0;
                return;
            }
            0x0442 => {
                self.mem[p] = 0;
                return;
            }
            _ => {}
        }
        self.mem[p] = v;
    }

    /// Processes one datagram in place. `adp_ado` and `data` are the datagram's address field
    /// and data; the returned value is what this slave adds to the working counter.
    /// ETG.1000.4 §5.4: +1 per successful read, +1 per write, +3 for read-write; for LRW +1
    /// for a read FMMU hit and +2 for a write hit.
    pub fn datagram(&mut self, cmd: CommandCode, address: &mut [u8; 4], data: &mut [u8]) -> u16 {
        let adp = u16::from_le_bytes([address[0], address[1]]);
        let ado = u16::from_le_bytes([address[2], address[3]]);
        let set_adp = |address: &mut [u8; 4], v: u16| {
            address[..2].copy_from_slice(&v.to_le_bytes());
        };
        use CommandCode as C;
        match cmd {
            C::Nop | C::Unknown(_) => 0,
            C::Aprd | C::Apwr | C::Aprw | C::Armw => {
                let addressed = adp == 0;
                set_adp(address, adp.wrapping_add(1));
                if !addressed {
                    if cmd == C::Armw {
                        return u16::from(self.ecat_write(ado, data));
                    }
                    return 0;
                }
                self.physical(cmd, ado, data)
            }
            C::Fprd | C::Fpwr | C::Fprw | C::Frmw => {
                if !self.fp_addressed(adp) {
                    if cmd == C::Frmw {
                        return u16::from(self.ecat_write(ado, data));
                    }
                    return 0;
                }
                self.physical(cmd, ado, data)
            }
            C::Brd | C::Bwr | C::Brw => {
                set_adp(address, adp.wrapping_add(1));
                self.physical(cmd, ado, data)
            }
            C::Lrd | C::Lwr | C::Lrw => {
                let logical = u32::from_le_bytes(*address);
                self.logical(cmd, logical, data)
            }
        }
    }

    fn physical(&mut self, cmd: CommandCode, ado: u16, data: &mut [u8]) -> u16 {
        use CommandCode as C;
        match cmd {
            C::Aprd | C::Fprd | C::Armw | C::Frmw => u16::from(self.ecat_read(ado, data, false)),
            C::Brd => u16::from(self.ecat_read(ado, data, true)),
            C::Apwr | C::Fpwr | C::Bwr => u16::from(self.ecat_write(ado, data)),
            C::Aprw | C::Fprw | C::Brw => {
                // Read the old content into the datagram, write the master's data.
                let incoming = data.to_vec();
                let r = self.ecat_read(ado, data, cmd == C::Brw);
                let w = self.ecat_write(ado, &incoming);
                u16::from(r) + 2 * u16::from(w)
            }
            _ => 0,
        }
    }

    fn logical(&mut self, cmd: CommandCode, logical: u32, data: &mut [u8]) -> u16 {
        use CommandCode as C;
        let (want_read, want_write) = match cmd {
            C::Lrd => (true, false),
            C::Lwr => (false, true),
            _ => (true, true),
        };
        let d_start = u64::from(logical);
        let d_end = d_start + data.len() as u64;
        let mut read_hit = false;
        let mut write_hit = false;
        // Writes first, from the master's data, then reads replace the bytes they map.
        for pass in [true, false] {
            for n in 0..NUM_FMMU {
                let f = self.fmmu(n);
                if !f.enabled || f.len == 0 {
                    continue;
                }
                let is_write = pass;
                let wanted = if is_write {
                    f.write && want_write
                } else {
                    f.read && want_read
                };
                if !wanted {
                    continue;
                }
                let f_start = u64::from(f.logical_start);
                let f_end = f_start + u64::from(f.len);
                let s = d_start.max(f_start);
                let e = d_end.min(f_end);
                if s >= e {
                    continue;
                }
                let dat = (s - d_start) as usize..(e - d_start) as usize;
                let phys = (u64::from(f.physical_start) + (s - f_start)) as u16;
                if is_write {
                    write_hit |= self.ecat_write(phys, &data[dat]);
                } else {
                    read_hit |= self.ecat_read(phys, &mut data[dat], false);
                }
            }
        }
        match cmd {
            C::Lrd => u16::from(read_hit),
            C::Lwr => u16::from(write_hit),
            _ => u16::from(read_hit) + 2 * u16::from(write_hit),
        }
    }

    /// Resets all SMs' mailbox state (used when leaving PRE-OP towards INIT).
    pub fn clear_mailboxes(&mut self) {
        for n in 0..NUM_SM {
            self.mem[Self::sm_status_addr(n)] = 0;
        }
    }

    /// Reads `len` bytes of process RAM for the PDI side (no SM rules).
    pub fn pdi_read(&self, addr: u16, out: &mut [u8]) {
        let a = usize::from(addr);
        for (i, x) in out.iter_mut().enumerate() {
            *x = self.mem[(a + i) % MEM_SIZE];
        }
    }
}

/// Parses and processes every datagram of an EtherCAT frame in place (after the 14-byte
/// Ethernet header). Returns the number of datagrams, or `None` if the frame is not a valid
/// EtherCAT command frame. `after_datagram` runs between datagrams, where the application
/// layer reacts to [`Events`] as a real ESC's PDI would between two frames.
pub(crate) fn process_datagrams(
    esc: &mut Esc,
    payload: &mut [u8],
    mut after_datagram: impl FnMut(&mut Esc),
) -> Option<usize> {
    if payload.len() < 2 {
        return None;
    }
    let header = u16::from_le_bytes([payload[0], payload[1]]);
    let total = usize::from(header & 0x07FF);
    let frame_type = header >> 12;
    if frame_type != 1 || total + 2 > payload.len() {
        return None;
    }
    let mut pos = 2;
    let end = 2 + total;
    let mut count = 0;
    loop {
        // 10-byte datagram header, data, 2-byte WKC.
        if pos + 10 > end {
            return None;
        }
        let cmd = CommandCode::from_raw(payload[pos]);
        let len_field = u16::from_le_bytes([payload[pos + 6], payload[pos + 7]]);
        let dlen = usize::from(len_field & 0x07FF);
        let more = len_field & 0x8000 != 0;
        let data_start = pos + 10;
        let wkc_pos = data_start + dlen;
        if wkc_pos + 2 > end {
            return None;
        }
        let mut address = [
            payload[pos + 2],
            payload[pos + 3],
            payload[pos + 4],
            payload[pos + 5],
        ];
        let add = esc.datagram(cmd, &mut address, &mut payload[data_start..wkc_pos]);
        payload[pos + 2..pos + 6].copy_from_slice(&address);
        let wkc = u16::from_le_bytes([payload[wkc_pos], payload[wkc_pos + 1]]).wrapping_add(add);
        payload[wkc_pos..wkc_pos + 2].copy_from_slice(&wkc.to_le_bytes());
        count += 1;
        after_datagram(esc);
        pos = wkc_pos + 2;
        if !more {
            break;
        }
    }
    Some(count)
}
