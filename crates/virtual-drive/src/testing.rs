//! Helpers for tests and benches: a plant that needs no four-bar model, a frame builder,
//! and a bring-up to OP through frames alone.
//!
//! ```
//! use virtual_drive::testing::{InertiaPlant, bring_to_op_cst, cst_cycle_frame, working_counter};
//! use virtual_drive::{DriveConfig, FrameOutcome, VirtualDrive};
//!
//! let mut drive = VirtualDrive::new(DriveConfig::default(), Box::new(InertiaPlant::new(2e-3, 4.0))).unwrap();
//! bring_to_op_cst(&mut drive, 0).unwrap();
//! let mut frame = cst_cycle_frame(0, 0x0006);
//! assert_eq!(drive.process_frame(&mut frame, 1_000_000), FrameOutcome::Reply);
//! assert_eq!(working_counter(&frame, 0), Some(3)); // LRW: inputs read + outputs written
//! assert_eq!(working_counter(&frame, 1), Some(1)); // FPRD AL status
//! // Second datagram: header at 16 + 12 + 20 = 48, data at 58: AL status OP.
//! assert_eq!(frame[58], 0x08);
//! ```

use crate::{CommandCode, PlantModel, SlaveError, VirtualDrive};
use fourbar_core::ModelError;

/// A rigid inertia on the link side with exact integration: J·θ̈ = τ. With constant torque
/// over a step, θ and θ̇ follow closed-form expressions, so tests can check the drive's
/// unit chain against hand-derived numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaPlant {
    /// Link-side inertia, kg·m².
    pub inertia_kgm2: f64,
    /// Motor turns per link turn.
    pub ratio: f64,
    /// Link angle, rad.
    pub theta1_rad: f64,
    /// Link velocity, rad/s.
    pub theta1d_rad_s: f64,
}

impl InertiaPlant {
    /// At rest at θ₁ = 0.
    pub fn new(inertia_kgm2: f64, ratio: f64) -> Self {
        Self {
            inertia_kgm2,
            ratio,
            theta1_rad: 0.0,
            theta1d_rad_s: 0.0,
        }
    }
}

impl PlantModel for InertiaPlant {
    fn step(&mut self, tau_link_nm: f64, dt_s: f64) -> Result<(), ModelError> {
        let acc = tau_link_nm / self.inertia_kgm2;
        if !acc.is_finite() {
            return Err(ModelError::NonFinite);
        }
        self.theta1_rad += self.theta1d_rad_s * dt_s + 0.5 * acc * dt_s * dt_s;
        self.theta1d_rad_s += acc * dt_s;
        Ok(())
    }
    fn theta1_rad(&self) -> f64 {
        self.theta1_rad
    }
    fn theta1d_rad_s(&self) -> f64 {
        self.theta1d_rad_s
    }
    fn transmission_ratio(&self) -> f64 {
        self.ratio
    }
}

/// Station address [`bring_to_op_cst`] assigns (ethercrab's first address).
pub const STATION_ADDRESS: u16 = 0x1000;
/// Logical address of the process image [`bring_to_op_cst`] maps: outputs (6 bytes) at
/// 0..6, inputs (14 bytes) at 6..20.
pub const LOGICAL_START: u32 = 0;

/// An EtherCAT frame of `datagrams` = (command, address field, data), as a master builds it
/// (ETG.1000.4 §5.3: Ethernet II, EtherCAT header type 1, datagrams with "more follows").
pub fn build_frame(datagrams: &[(CommandCode, [u8; 4], &[u8])]) -> Vec<u8> {
    let mut f = vec![0xFF; 6];
    f.extend_from_slice(&[0x10; 6]);
    f.extend_from_slice(&[0x88, 0xA4]);
    let total: usize = datagrams.iter().map(|(_, _, d)| 12 + d.len()).sum();
    f.extend_from_slice(&((total as u16 & 0x07FF) | 0x1000).to_le_bytes());
    for (i, (cmd, address, data)) in datagrams.iter().enumerate() {
        f.push(command_byte(*cmd));
        f.push(i as u8);
        f.extend_from_slice(address);
        let more = if i + 1 < datagrams.len() { 0x8000 } else { 0 };
        f.extend_from_slice(&((data.len() as u16 & 0x07FF) | more).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(data);
        f.extend_from_slice(&[0, 0]);
    }
    if f.len() < 60 {
        f.resize(60, 0);
    }
    f
}

fn command_byte(cmd: CommandCode) -> u8 {
    use CommandCode as C;
    match cmd {
        C::Nop => 0,
        C::Aprd => 1,
        C::Apwr => 2,
        C::Aprw => 3,
        C::Fprd => 4,
        C::Fpwr => 5,
        C::Fprw => 6,
        C::Brd => 7,
        C::Bwr => 8,
        C::Brw => 9,
        C::Lrd => 10,
        C::Lwr => 11,
        C::Lrw => 12,
        C::Armw => 13,
        C::Frmw => 14,
        C::Unknown(b) => b,
    }
}

/// The address field of a physical datagram: position or station `adp`, register `ado`.
pub fn physical(adp: u16, ado: u16) -> [u8; 4] {
    let a = adp.to_le_bytes();
    let o = ado.to_le_bytes();
    [a[0], a[1], o[0], o[1]]
}

/// The frame of one CST cycle as ethercrab's `tx_rx` sends it: an LRW of the 20-byte image
/// mapped by [`bring_to_op_cst`] (target torque, controlword, mode 10 out; zeros where the
/// inputs go) and an FPRD of AL status. Working counters come back as 3 and 1.
pub fn cst_cycle_frame(torque_per_mille: i16, controlword: u16) -> Vec<u8> {
    let mut image = [0u8; 20];
    image[0..2].copy_from_slice(&torque_per_mille.to_le_bytes());
    image[2..4].copy_from_slice(&controlword.to_le_bytes());
    image[4] = 10;
    build_frame(&[
        (CommandCode::Lrw, LOGICAL_START.to_le_bytes(), &image),
        (
            CommandCode::Fprd,
            physical(STATION_ADDRESS, 0x0130),
            &[0, 0],
        ),
    ])
}

/// The working counter of datagram `n` of a reply (None if the frame is shorter).
pub fn working_counter(frame: &[u8], n: usize) -> Option<u16> {
    let mut p = 16;
    for i in 0..=n {
        let lf = u16::from_le_bytes([*frame.get(p + 6)?, *frame.get(p + 7)?]);
        let w = p + 10 + usize::from(lf & 0x07FF);
        if i == n {
            return Some(u16::from_le_bytes([*frame.get(w)?, *frame.get(w + 1)?]));
        }
        p = w + 2;
    }
    None
}

/// Brings a freshly powered drive to OP with the Elmo CST PDO assignment (0x1602 + 0x160B,
/// 0x1A02 + 0x1A11) through frames only, as a master would: station address, mailbox SMs,
/// PRE-OP, PDO assignment by SDO subindex by subindex, SM2/SM3 and FMMUs, SAFE-OP, OP. For
/// benches and tests that need a drive in OP without an ethercrab master.
///
/// # Errors
/// [`SlaveError::BringUp`] naming the step that the drive refused.
pub fn bring_to_op_cst(drive: &mut VirtualDrive, now_ns: u64) -> Result<(), SlaveError> {
    let mut m = Master { drive, now_ns };
    m.write(
        CommandCode::Apwr,
        physical(0, 0x0010),
        &STATION_ADDRESS.to_le_bytes(),
        "station address",
    )?;
    let mbx = m.read(0x0018 * 2 + 2, 2, "SII mailbox size")?;
    let mbx = u16::from_le_bytes([mbx[0], mbx[1]]);
    let layout = crate::sii::SmLayout::new(mbx);
    m.sm(0, layout.mbx_out, mbx, 0x26, "SM0")?;
    m.sm(1, layout.mbx_in, mbx, 0x22, "SM1")?;
    m.state(0x02, "PRE-OP")?;
    for (index, pdos) in [(0x1C12u16, [0x1602u16, 0x160B]), (0x1C13, [0x1A02, 0x1A11])] {
        m.sdo(&layout, index, 0, &[0])?;
        m.sdo(&layout, index, 1, &pdos[0].to_le_bytes())?;
        m.sdo(&layout, index, 2, &pdos[1].to_le_bytes())?;
        m.sdo(&layout, index, 0, &[2])?;
    }
    m.sm(2, layout.outputs, 6, 0x64, "SM2")?;
    m.sm(3, layout.inputs, 14, 0x20, "SM3")?;
    m.fmmu(0, LOGICAL_START, 6, layout.outputs, 0x02)?;
    m.fmmu(1, LOGICAL_START + 6, 14, layout.inputs, 0x01)?;
    m.state(0x04, "SAFE-OP")?;
    m.state(0x08, "OP")
}

struct Master<'a> {
    drive: &'a mut VirtualDrive,
    now_ns: u64,
}

impl Master<'_> {
    fn one(&mut self, cmd: CommandCode, address: [u8; 4], data: &[u8]) -> Option<(Vec<u8>, u16)> {
        let mut f = build_frame(&[(cmd, address, data)]);
        self.now_ns += 10_000;
        if self.drive.process_frame(&mut f, self.now_ns) != crate::FrameOutcome::Reply {
            return None;
        }
        let n = data.len();
        let wkc = working_counter(&f, 0)?;
        Some((f.get(26..26 + n)?.to_vec(), wkc))
    }

    fn write(
        &mut self,
        cmd: CommandCode,
        address: [u8; 4],
        data: &[u8],
        step: &'static str,
    ) -> Result<(), SlaveError> {
        match self.one(cmd, address, data) {
            Some((_, 1)) => Ok(()),
            _ => Err(SlaveError::BringUp { step }),
        }
    }

    fn fpwr(&mut self, ado: u16, data: &[u8], step: &'static str) -> Result<(), SlaveError> {
        self.write(
            CommandCode::Fpwr,
            physical(STATION_ADDRESS, ado),
            data,
            step,
        )
    }

    fn fprd(&mut self, ado: u16, len: usize, step: &'static str) -> Result<Vec<u8>, SlaveError> {
        match self.one(
            CommandCode::Fprd,
            physical(STATION_ADDRESS, ado),
            &vec![0; len],
        ) {
            Some((d, 1)) => Ok(d),
            _ => Err(SlaveError::BringUp { step }),
        }
    }

    /// Reads `len` bytes of SII from byte offset `byte`.
    fn read(&mut self, byte: u16, len: usize, step: &'static str) -> Result<Vec<u8>, SlaveError> {
        let word = u32::from(byte / 2);
        let mut req = vec![0x00, 0x01];
        req.extend_from_slice(&word.to_le_bytes());
        self.fpwr(0x0502, &req, step)?;
        let d = self.fprd(0x0508, 4, step)?;
        let off = usize::from(byte % 2);
        d.get(off..off + len)
            .map(<[u8]>::to_vec)
            .ok_or(SlaveError::BringUp { step })
    }

    fn sm(
        &mut self,
        n: u16,
        start: u16,
        len: u16,
        control: u8,
        step: &'static str,
    ) -> Result<(), SlaveError> {
        let mut b = start.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[control, 0, 1, 0]);
        self.fpwr(0x0800 + 8 * n, &b, step)
    }

    fn fmmu(
        &mut self,
        n: u16,
        logical: u32,
        len: u16,
        phys: u16,
        ty: u8,
    ) -> Result<(), SlaveError> {
        let mut b = logical.to_le_bytes().to_vec();
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&[0, 7]);
        b.extend_from_slice(&phys.to_le_bytes());
        b.extend_from_slice(&[0, ty, 1, 0, 0, 0]);
        self.fpwr(0x0600 + 16 * n, &b, "FMMU")
    }

    fn state(&mut self, state: u8, step: &'static str) -> Result<(), SlaveError> {
        self.fpwr(0x0120, &[state, 0], step)?;
        let s = self.fprd(0x0130, 1, step)?;
        if s.first() == Some(&state) {
            Ok(())
        } else {
            Err(SlaveError::BringUp { step })
        }
    }

    /// Expedited SDO download through the mailbox; fails on an abort.
    fn sdo(
        &mut self,
        layout: &crate::sii::SmLayout,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(), SlaveError> {
        let step = "PDO assignment (SDO download)";
        let n = data.len().min(4) as u8;
        let mut msg = vec![10, 0, 0, 0, 0, 0x13, 0x00, 0x20, 0x23 | ((4 - n) << 2)];
        msg.extend_from_slice(&index.to_le_bytes());
        msg.push(sub);
        msg.extend_from_slice(&data[..usize::from(n)]);
        msg.resize(usize::from(layout.mbx_len), 0);
        self.fpwr(layout.mbx_out, &msg, step)?;
        let reply = self.fprd(layout.mbx_in, usize::from(layout.mbx_len), step)?;
        if reply.get(8) == Some(&0x60) {
            Ok(())
        } else {
            Err(SlaveError::BringUp { step })
        }
    }
}
