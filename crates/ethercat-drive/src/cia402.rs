//! CiA 402 (IEC 61800-7-201/-301) drive profile: controlword 0x6040, statusword 0x6041, the power
//! state machine, modes of operation 0x6060/0x6061 and error code 0x603F.
//!
//! Everything here is `no_std`, allocation-free and shared by the master (which *commands* the
//! state machine) and the virtual drive (which *implements* it).

use core::fmt;

/// Controlword, object 0x6040 (u16). CiA 402 §8.4.1 (IEC 61800-7-201 Table 27).
///
/// Bit 0 switch on, bit 1 enable voltage, bit 2 quick stop (**active low**: 0 requests a quick
/// stop), bit 3 enable operation, bits 4–6 mode specific, bit 7 fault reset (acts on the rising
/// edge), bit 8 halt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Controlword(pub u16);

impl Controlword {
    /// Bit 0: switch on.
    pub const SWITCH_ON: u16 = 1 << 0;
    /// Bit 1: enable voltage.
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    /// Bit 2: quick stop, active low (the bit *set* means "no quick stop").
    pub const QUICK_STOP: u16 = 1 << 2;
    /// Bit 3: enable operation.
    pub const ENABLE_OPERATION: u16 = 1 << 3;
    /// Bit 7: fault reset; the drive acts on its rising edge (0 → 1).
    pub const FAULT_RESET: u16 = 1 << 7;
    /// Bit 8: halt.
    pub const HALT: u16 = 1 << 8;

    /// "Shutdown" 0x0006: transitions 2, 6, 8 (→ ready to switch on).
    pub const SHUTDOWN: Self = Self(0x0006);
    /// "Switch on" 0x0007: transition 3 (→ switched on); also "disable operation" (transition 5).
    pub const SWITCH_ON_CMD: Self = Self(0x0007);
    /// "Enable operation" 0x000F: transitions 4, 16 (→ operation enabled).
    pub const ENABLE_OPERATION_CMD: Self = Self(0x000F);
    /// "Disable voltage" 0x0000: transitions 7, 9, 10, 12 (→ switch on disabled).
    pub const DISABLE_VOLTAGE: Self = Self(0x0000);
    /// "Quick stop" 0x0002: transitions 7, 10, 11 (→ quick stop active from operation enabled).
    pub const QUICK_STOP_CMD: Self = Self(0x0002);
    /// "Fault reset" 0x0080: transition 15 on the rising edge of bit 7.
    pub const FAULT_RESET_CMD: Self = Self(0x0080);

    /// The raw 16-bit value.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// Whether `bit` (one of the associated bit constants) is set.
    pub const fn has(self, bit: u16) -> bool {
        self.0 & bit == bit
    }

    /// The device-control command this controlword encodes, decoded as a drive does it
    /// (IEC 61800-7-201 Table 28; bits 4–6 and 8–15 do not take part). `prev` is the previous
    /// controlword, needed because fault reset acts on the rising edge of bit 7.
    pub const fn command(self, prev: Controlword) -> Command {
        if self.has(Self::FAULT_RESET) && !prev.has(Self::FAULT_RESET) {
            return Command::FaultReset;
        }
        let b = self.0 & 0x000F;
        if b & Self::ENABLE_VOLTAGE == 0 {
            // x x 0 x: disable voltage has priority over everything but fault reset.
            Command::DisableVoltage
        } else if b & Self::QUICK_STOP == 0 {
            // x 0 1 x: quick stop.
            Command::QuickStop
        } else if b & Self::SWITCH_ON == 0 {
            // x 1 1 0: shutdown.
            Command::Shutdown
        } else if b & Self::ENABLE_OPERATION == 0 {
            // 0 1 1 1: switch on / disable operation.
            Command::SwitchOn
        } else {
            // 1 1 1 1: enable operation (switch on + enable operation from "ready to switch on").
            Command::EnableOperation
        }
    }
}

/// A CiA 402 device-control command (IEC 61800-7-201 Table 28).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Shutdown (0x06): → ready to switch on.
    Shutdown,
    /// Switch on (0x07): → switched on; from operation enabled this is "disable operation".
    SwitchOn,
    /// Enable operation (0x0F): → operation enabled.
    EnableOperation,
    /// Disable voltage (0x00): → switch on disabled.
    DisableVoltage,
    /// Quick stop (0x02): operation enabled → quick stop active; otherwise → switch on disabled.
    QuickStop,
    /// Fault reset (rising edge of bit 7): fault → switch on disabled.
    FaultReset,
}

/// Statusword, object 0x6041 (u16). CiA 402 §8.4.2 (IEC 61800-7-201 Table 30).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Statusword(pub u16);

impl Statusword {
    /// Bit 0: ready to switch on.
    pub const READY_TO_SWITCH_ON: u16 = 1 << 0;
    /// Bit 1: switched on.
    pub const SWITCHED_ON: u16 = 1 << 1;
    /// Bit 2: operation enabled.
    pub const OPERATION_ENABLED: u16 = 1 << 2;
    /// Bit 3: fault.
    pub const FAULT: u16 = 1 << 3;
    /// Bit 4: voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Bit 5: quick stop (active low: 0 while a quick stop is active).
    pub const QUICK_STOP: u16 = 1 << 5;
    /// Bit 6: switch on disabled.
    pub const SWITCH_ON_DISABLED: u16 = 1 << 6;
    /// Bit 7: warning.
    pub const WARNING: u16 = 1 << 7;
    /// Bit 9: remote (the drive accepts the controlword from the fieldbus).
    pub const REMOTE: u16 = 1 << 9;
    /// Bit 10: target reached.
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Bit 11: internal limit active.
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
    /// The bits that encode the power state: 0x006F.
    pub const STATE_MASK: u16 = 0x006F;

    /// The raw 16-bit value.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// Whether `bit` (one of the associated bit constants) is set.
    pub const fn has(self, bit: u16) -> bool {
        self.0 & bit == bit
    }

    /// The power state encoded in bits 0–3, 5, 6 (mask 0x006F).
    ///
    /// IEC 61800-7-201 Table 30: the states "not ready to switch on", "switch on disabled",
    /// "fault reaction active" and "fault" do not define bit 5 (quick stop), so for them only
    /// mask 0x004F is compared — real drives report switch-on-disabled as 0x0250 *or* 0x0270.
    /// Patterns the standard does not define decode to [`PowerState::Invalid`].
    pub const fn state(self) -> PowerState {
        let s = self.0;
        match s & 0x004F {
            0x0000 => return PowerState::NotReadyToSwitchOn,
            0x0040 => return PowerState::SwitchOnDisabled,
            0x000F => return PowerState::FaultReactionActive,
            0x0008 => return PowerState::Fault,
            _ => {}
        }
        match s & Self::STATE_MASK {
            0x0021 => PowerState::ReadyToSwitchOn,
            0x0023 => PowerState::SwitchedOn,
            0x0027 => PowerState::OperationEnabled,
            0x0007 => PowerState::QuickStopActive,
            _ => PowerState::Invalid {
                bits: s & Self::STATE_MASK,
            },
        }
    }

    /// The canonical statusword (state bits only, plus bit 4 "voltage enabled" where the state
    /// implies it) a drive reports in `state`. Used by the virtual drive.
    pub const fn from_state(state: PowerState) -> Self {
        Self(match state {
            PowerState::NotReadyToSwitchOn => 0x0000,
            PowerState::SwitchOnDisabled => 0x0040,
            PowerState::ReadyToSwitchOn => 0x0021,
            PowerState::SwitchedOn => 0x0023 | Self::VOLTAGE_ENABLED,
            PowerState::OperationEnabled => 0x0027 | Self::VOLTAGE_ENABLED,
            PowerState::QuickStopActive => 0x0007 | Self::VOLTAGE_ENABLED,
            PowerState::FaultReactionActive => 0x000F,
            PowerState::Fault => 0x0008,
            PowerState::Invalid { bits } => bits,
        })
    }
}

/// The CiA 402 power drive system state (IEC 61800-7-201 Figure 12), decoded from the
/// statusword. Exhaustive: every u16 decodes to exactly one variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PowerState {
    /// xxxx xxxx x0xx 0000: initialising; the drive leaves it on its own.
    NotReadyToSwitchOn,
    /// xxxx xxxx x1xx 0000 (0x0040): power stage off, waiting for "shutdown".
    SwitchOnDisabled,
    /// xxxx xxxx x01x 0001 (0x0021).
    ReadyToSwitchOn,
    /// xxxx xxxx x01x 0011 (0x0023): power stage on, no torque.
    SwitchedOn,
    /// xxxx xxxx x01x 0111 (0x0027): following the fieldbus setpoints.
    OperationEnabled,
    /// xxxx xxxx x00x 0111 (0x0007): quick stop ramp running or finished.
    QuickStopActive,
    /// xxxx xxxx x0xx 1111 (0x000F): reacting to a fault.
    FaultReactionActive,
    /// xxxx xxxx x0xx 1000 (0x0008): faulted, power stage off.
    Fault,
    /// A bit pattern the standard does not define (the masked bits are kept).
    Invalid {
        /// Statusword & 0x006F.
        bits: u16,
    },
}

impl PowerState {
    /// Whether the power stage may produce torque in this state.
    pub const fn torque_possible(self) -> bool {
        matches!(
            self,
            PowerState::OperationEnabled | PowerState::QuickStopActive
        )
    }

    /// Whether the drive reports a fault (or is reacting to one).
    pub const fn is_fault(self) -> bool {
        matches!(self, PowerState::Fault | PowerState::FaultReactionActive)
    }

    /// Short lower-case name, as the standard spells it.
    pub const fn name(self) -> &'static str {
        match self {
            PowerState::NotReadyToSwitchOn => "not ready to switch on",
            PowerState::SwitchOnDisabled => "switch on disabled",
            PowerState::ReadyToSwitchOn => "ready to switch on",
            PowerState::SwitchedOn => "switched on",
            PowerState::OperationEnabled => "operation enabled",
            PowerState::QuickStopActive => "quick stop active",
            PowerState::FaultReactionActive => "fault reaction active",
            PowerState::Fault => "fault",
            PowerState::Invalid { .. } => "invalid statusword",
        }
    }
}

impl fmt::Display for PowerState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PowerState::Invalid { bits } => {
                write!(f, "invalid statusword (state bits {bits:#06x})")
            }
            other => f.write_str(other.name()),
        }
    }
}

/// Where the master wants the drive's power state machine to go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// Operation enabled: torque follows the setpoint (transitions 2, 3, 4; fault reset first).
    OperationEnabled,
    /// Quick stop: from operation enabled, transition 11 (the drive ramps down on its own and
    /// stays in quick stop active); from any other state, the same as [`Target::Disabled`].
    QuickStop,
    /// Switch on disabled: power stage off (transitions 7, 9, 10, 12 via "disable voltage").
    Disabled,
}

/// The master side of the CiA 402 state machine: given the drive's current state, the
/// controlword that moves it one transition toward the [`Target`].
///
/// It remembers the last controlword it produced so that a fault reset is a clean rising edge
/// of bit 7: in `Fault` it alternates 0x0080 / 0x0000, so a drive that did not react to one edge
/// sees another two cycles later.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cia402Master {
    last: Controlword,
    fault_resets: u32,
}

impl Default for Cia402Master {
    fn default() -> Self {
        Self::new()
    }
}

impl Cia402Master {
    /// A state machine whose previous controlword was 0x0000.
    pub const fn new() -> Self {
        Self {
            last: Controlword::DISABLE_VOLTAGE,
            fault_resets: 0,
        }
    }

    /// The last controlword produced.
    pub const fn last(&self) -> Controlword {
        self.last
    }

    /// How many fault-reset rising edges have been sent.
    pub const fn fault_resets(&self) -> u32 {
        self.fault_resets
    }

    /// The controlword for this cycle, given the state the drive reports and the target.
    pub fn step(&mut self, state: PowerState, target: Target) -> Controlword {
        let cw = Self::command_for(state, target, self.last);
        if cw.has(Controlword::FAULT_RESET) && !self.last.has(Controlword::FAULT_RESET) {
            self.fault_resets = self.fault_resets.saturating_add(1);
        }
        self.last = cw;
        cw
    }

    /// Pure form of [`Cia402Master::step`]: the controlword for `state` → `target` given the
    /// previous controlword `prev` (only its bit 7 matters).
    pub const fn command_for(state: PowerState, target: Target, prev: Controlword) -> Controlword {
        match target {
            Target::OperationEnabled => match state {
                // Transition 1 happens inside the drive; keep the outputs inert meanwhile.
                PowerState::NotReadyToSwitchOn => Controlword::DISABLE_VOLTAGE,
                PowerState::SwitchOnDisabled => Controlword::SHUTDOWN, // 2
                PowerState::ReadyToSwitchOn => Controlword::SWITCH_ON_CMD, // 3
                PowerState::SwitchedOn | PowerState::OperationEnabled => {
                    Controlword::ENABLE_OPERATION_CMD // 4, then hold
                }
                // Transition 16 (quick stop active → operation enabled) is optional in drives
                // and would resume torque abruptly: go through switch on disabled (12) instead.
                PowerState::QuickStopActive => Controlword::DISABLE_VOLTAGE,
                // Wait for the fault reaction to finish (transition 14 is automatic).
                PowerState::FaultReactionActive => Controlword::DISABLE_VOLTAGE,
                // Transition 15: fault reset acts on the rising edge of bit 7.
                PowerState::Fault => {
                    if prev.has(Controlword::FAULT_RESET) {
                        Controlword::DISABLE_VOLTAGE
                    } else {
                        Controlword::FAULT_RESET_CMD
                    }
                }
                PowerState::Invalid { .. } => Controlword::DISABLE_VOLTAGE,
            },
            Target::QuickStop => match state {
                PowerState::OperationEnabled | PowerState::QuickStopActive => {
                    Controlword::QUICK_STOP_CMD // 11, then hold
                }
                _ => Controlword::DISABLE_VOLTAGE,
            },
            Target::Disabled => Controlword::DISABLE_VOLTAGE,
        }
    }
}

/// The drive side of the state machine: the next state after receiving `cmd` in `state`
/// (IEC 61800-7-201 Figure 12, transitions 2–12 and 15; 13/14 are fault driven and 16 is not
/// supported, as in most servo drives). Returns `state` for commands that do not apply.
/// Quick stop active → switch on disabled (transition 12) is taken on "disable voltage" here;
/// a drive whose quick-stop option code makes it automatic implements that itself.
pub const fn drive_transition(state: PowerState, cmd: Command) -> PowerState {
    use Command as C;
    use PowerState as S;
    match (state, cmd) {
        (S::Fault, C::FaultReset) => S::SwitchOnDisabled, // 15
        (S::Fault | S::FaultReactionActive | S::NotReadyToSwitchOn, _) => state,
        (S::SwitchOnDisabled, C::Shutdown) => S::ReadyToSwitchOn, // 2
        (S::ReadyToSwitchOn, C::SwitchOn) => S::SwitchedOn,       // 3
        (S::ReadyToSwitchOn, C::EnableOperation) => S::OperationEnabled, // 3 + 4
        (S::ReadyToSwitchOn, C::DisableVoltage | C::QuickStop) => S::SwitchOnDisabled, // 7
        (S::SwitchedOn, C::EnableOperation) => S::OperationEnabled, // 4
        (S::SwitchedOn, C::Shutdown) => S::ReadyToSwitchOn,       // 6
        (S::SwitchedOn, C::DisableVoltage | C::QuickStop) => S::SwitchOnDisabled, // 10
        (S::OperationEnabled, C::SwitchOn) => S::SwitchedOn,      // 5
        (S::OperationEnabled, C::Shutdown) => S::ReadyToSwitchOn, // 8
        (S::OperationEnabled, C::DisableVoltage) => S::SwitchOnDisabled, // 9
        (S::OperationEnabled, C::QuickStop) => S::QuickStopActive, // 11
        (S::QuickStopActive, C::DisableVoltage) => S::SwitchOnDisabled, // 12
        _ => state,
    }
}

/// Modes of operation, object 0x6060 (command) / 0x6061 (display), i8. CiA 402 §8.4.3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModeOfOperation {
    /// 0: no mode assigned.
    NoMode,
    /// 1: profile position.
    ProfilePosition,
    /// 2: velocity (frequency converter).
    Velocity,
    /// 3: profile velocity.
    ProfileVelocity,
    /// 4: profile torque.
    ProfileTorque,
    /// 6: homing.
    Homing,
    /// 7: interpolated position.
    InterpolatedPosition,
    /// 8: cyclic synchronous position (CSP).
    CyclicSyncPosition,
    /// 9: cyclic synchronous velocity (CSV).
    CyclicSyncVelocity,
    /// 10: cyclic synchronous torque (CST) — the mode this project uses.
    CyclicSyncTorque,
    /// Negative values: manufacturer specific.
    Manufacturer(i8),
    /// Other positive values (5, 11…127): reserved by the standard.
    Reserved(i8),
}

impl ModeOfOperation {
    /// Decodes the raw i8 value.
    pub const fn from_raw(raw: i8) -> Self {
        match raw {
            0 => Self::NoMode,
            1 => Self::ProfilePosition,
            2 => Self::Velocity,
            3 => Self::ProfileVelocity,
            4 => Self::ProfileTorque,
            6 => Self::Homing,
            7 => Self::InterpolatedPosition,
            8 => Self::CyclicSyncPosition,
            9 => Self::CyclicSyncVelocity,
            10 => Self::CyclicSyncTorque,
            r if r < 0 => Self::Manufacturer(r),
            r => Self::Reserved(r),
        }
    }

    /// The raw i8 value.
    pub const fn raw(self) -> i8 {
        match self {
            Self::NoMode => 0,
            Self::ProfilePosition => 1,
            Self::Velocity => 2,
            Self::ProfileVelocity => 3,
            Self::ProfileTorque => 4,
            Self::Homing => 6,
            Self::InterpolatedPosition => 7,
            Self::CyclicSyncPosition => 8,
            Self::CyclicSyncVelocity => 9,
            Self::CyclicSyncTorque => 10,
            Self::Manufacturer(r) | Self::Reserved(r) => r,
        }
    }
}

impl fmt::Display for ModeOfOperation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Self::NoMode => "no mode",
            Self::ProfilePosition => "profile position",
            Self::Velocity => "velocity",
            Self::ProfileVelocity => "profile velocity",
            Self::ProfileTorque => "profile torque",
            Self::Homing => "homing",
            Self::InterpolatedPosition => "interpolated position",
            Self::CyclicSyncPosition => "cyclic synchronous position (CSP)",
            Self::CyclicSyncVelocity => "cyclic synchronous velocity (CSV)",
            Self::CyclicSyncTorque => "cyclic synchronous torque (CST)",
            Self::Manufacturer(_) => "manufacturer-specific mode",
            Self::Reserved(_) => "reserved mode",
        };
        write!(f, "{name} ({})", self.raw())
    }
}

/// Drive error code, object 0x603F (u16), with the CiA 301/402 meanings
/// (CiA 402-2 Annex A; the classes follow the CiA 301 emergency error code table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorCode(pub u16);

impl ErrorCode {
    /// The readable meaning: a specific text for the common servo codes, else the class.
    pub const fn text(self) -> &'static str {
        match self.0 {
            0x0000 => "no error",
            0x1000 => "generic error",
            0x2220 => "continuous over-current (device input side)",
            0x2310 => "continuous over-current",
            0x2311 => "continuous over-current no. 1",
            0x2320 => "short circuit / earth leakage (motor side)",
            0x2330 => "earth leakage",
            0x3110 => "mains over-voltage",
            0x3120 => "mains under-voltage",
            0x3130 => "phase failure",
            0x3210 => "DC link over-voltage",
            0x3220 => "DC link under-voltage",
            0x4210 => "excess temperature, device",
            0x4310 => "excess temperature, drive",
            0x4410 => "excess temperature, supply",
            0x5112 => "supply voltage low (24 V)",
            0x5441 => "contact 1 (safe torque off) open",
            0x5530 => "data storage (EEPROM) error",
            0x6010 => "software reset (watchdog)",
            0x6320 => "parameter error",
            0x7121 => "motor blocked",
            0x7300 => "sensor error",
            0x7305 => "incremental sensor 1 fault (encoder)",
            0x7500 => "communication error",
            0x8110 => "CAN overrun",
            0x8130 => "life guard / heartbeat error",
            0x8311 => "excess torque",
            0x8400 => "velocity speed controller error",
            0x8480 => "velocity following error",
            0x8611 => "following error",
            0x8612 => "reference limit",
            0x8700 => "sync controller error",
            0x9000 => "external error",
            0xFF00..=0xFFFF => "manufacturer specific",
            code => match code >> 12 {
                0x1 => "generic error",
                0x2 => "current error",
                0x3 => "voltage error",
                0x4 => "temperature error",
                0x5 => "device hardware error",
                0x6 => "device software error",
                0x7 => "additional modules error",
                0x8 => "monitoring error",
                0x9 => "external error",
                0xF => "additional functions error",
                _ => "unknown error code",
            },
        }
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "drive error {:#06x}: {}", self.0, self.text())
    }
}

/// CiA 402 object indices this crate uses.
pub mod object {
    /// Error code (u16).
    pub const ERROR_CODE: u16 = 0x603F;
    /// Controlword (u16).
    pub const CONTROLWORD: u16 = 0x6040;
    /// Statusword (u16).
    pub const STATUSWORD: u16 = 0x6041;
    /// Quick stop option code (i16).
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    /// Modes of operation (i8).
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    /// Modes of operation display (i8).
    pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;
    /// Position actual value (i32, counts).
    pub const POSITION_ACTUAL: u16 = 0x6064;
    /// Velocity actual value (i32, counts/s).
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    /// Target torque (i16, per mille of rated torque).
    pub const TARGET_TORQUE: u16 = 0x6071;
    /// Max torque (u16, per mille of rated torque).
    pub const MAX_TORQUE: u16 = 0x6072;
    /// Motor rated current (u32, mA).
    pub const MOTOR_RATED_CURRENT: u16 = 0x6075;
    /// Motor rated torque (u32, mN·m).
    pub const MOTOR_RATED_TORQUE: u16 = 0x6076;
    /// Torque actual value (i16, per mille of rated torque).
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    /// Supported drive modes (u32 bit field).
    pub const SUPPORTED_DRIVE_MODES: u16 = 0x6502;
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    // Golden values: docs/ethercat.md and IEC 61800-7-201 Table 30, typed by hand.
    #[test]
    fn statusword_golden_states() {
        let cases: [(u16, PowerState); 14] = [
            (0x0000, PowerState::NotReadyToSwitchOn),
            (0x0040, PowerState::SwitchOnDisabled),
            (0x0250, PowerState::SwitchOnDisabled), // Elmo-style: remote + voltage bits
            (0x0270, PowerState::SwitchOnDisabled), // bit 5 is don't-care here
            (0x0021, PowerState::ReadyToSwitchOn),
            (0x0231, PowerState::ReadyToSwitchOn),
            (0x0023, PowerState::SwitchedOn),
            (0x0027, PowerState::OperationEnabled),
            (0x1637, PowerState::OperationEnabled), // target reached, remote, bit 12
            (0x0007, PowerState::QuickStopActive),
            (0x000F, PowerState::FaultReactionActive),
            (0x0008, PowerState::Fault),
            (0x0218, PowerState::Fault),
            (0x0228, PowerState::Fault),
        ];
        for (raw, want) in cases {
            assert_eq!(Statusword(raw).state(), want, "statusword {raw:#06x}");
        }
        assert_eq!(
            Statusword(0x0001).state(),
            PowerState::Invalid { bits: 0x0001 }
        );
        assert_eq!(
            Statusword(0x0061).state(),
            PowerState::Invalid { bits: 0x0061 }
        );
    }

    #[test]
    fn controlword_golden_commands() {
        let z = Controlword(0);
        assert_eq!(Controlword(0x0006).command(z), Command::Shutdown);
        assert_eq!(Controlword(0x0007).command(z), Command::SwitchOn);
        assert_eq!(Controlword(0x000F).command(z), Command::EnableOperation);
        assert_eq!(Controlword(0x0000).command(z), Command::DisableVoltage);
        assert_eq!(Controlword(0x0002).command(z), Command::QuickStop);
        assert_eq!(Controlword(0x000B).command(z), Command::QuickStop);
        assert_eq!(Controlword(0x0080).command(z), Command::FaultReset);
        // Holding bit 7 high is not a second reset.
        assert_eq!(
            Controlword(0x0080).command(Controlword(0x0080)),
            Command::DisableVoltage
        );
        assert_eq!(Controlword::SHUTDOWN.bits(), 0x06);
        assert_eq!(Controlword::SWITCH_ON_CMD.bits(), 0x07);
        assert_eq!(Controlword::ENABLE_OPERATION_CMD.bits(), 0x0F);
        assert_eq!(Controlword::QUICK_STOP_CMD.bits(), 0x02);
        assert_eq!(Controlword::FAULT_RESET_CMD.bits(), 0x80);
    }

    #[test]
    fn master_sequence_to_operation_enabled() {
        let mut m = Cia402Master::new();
        let seq = [
            (PowerState::SwitchOnDisabled, 0x0006),
            (PowerState::ReadyToSwitchOn, 0x0007),
            (PowerState::SwitchedOn, 0x000F),
            (PowerState::OperationEnabled, 0x000F),
        ];
        for (state, cw) in seq {
            assert_eq!(m.step(state, Target::OperationEnabled).bits(), cw);
        }
    }

    #[test]
    fn fault_reset_is_a_rising_edge() {
        let mut m = Cia402Master::new();
        let a = m.step(PowerState::Fault, Target::OperationEnabled);
        let b = m.step(PowerState::Fault, Target::OperationEnabled);
        let c = m.step(PowerState::Fault, Target::OperationEnabled);
        assert_eq!((a.bits(), b.bits(), c.bits()), (0x0080, 0x0000, 0x0080));
        assert_eq!(m.fault_resets(), 2);
        // A drive following the commands leaves fault on the first edge.
        assert_eq!(
            drive_transition(PowerState::Fault, a.command(Controlword(0))),
            PowerState::SwitchOnDisabled
        );
    }

    #[test]
    fn quick_stop_then_disable() {
        let mut m = Cia402Master::new();
        assert_eq!(
            m.step(PowerState::OperationEnabled, Target::QuickStop)
                .bits(),
            0x0002
        );
        assert_eq!(
            drive_transition(PowerState::OperationEnabled, Command::QuickStop),
            PowerState::QuickStopActive
        );
        assert_eq!(
            m.step(PowerState::QuickStopActive, Target::Disabled).bits(),
            0x0000
        );
        assert_eq!(
            drive_transition(PowerState::QuickStopActive, Command::DisableVoltage),
            PowerState::SwitchOnDisabled
        );
    }

    #[test]
    fn modes_decode() {
        assert_eq!(
            ModeOfOperation::from_raw(10),
            ModeOfOperation::CyclicSyncTorque
        );
        assert_eq!(
            ModeOfOperation::from_raw(8),
            ModeOfOperation::CyclicSyncPosition
        );
        assert_eq!(
            ModeOfOperation::from_raw(9),
            ModeOfOperation::CyclicSyncVelocity
        );
        assert_eq!(
            ModeOfOperation::from_raw(-3),
            ModeOfOperation::Manufacturer(-3)
        );
        assert_eq!(ModeOfOperation::from_raw(5), ModeOfOperation::Reserved(5));
        for raw in i8::MIN..=i8::MAX {
            assert_eq!(ModeOfOperation::from_raw(raw).raw(), raw);
        }
    }

    #[test]
    fn error_code_text() {
        assert_eq!(ErrorCode(0x8611).text(), "following error");
        assert_eq!(ErrorCode(0x3215).text(), "voltage error");
        assert_eq!(ErrorCode(0xFF12).text(), "manufacturer specific");
        extern crate std;
        use std::string::ToString;
        assert_eq!(
            ErrorCode(0x2320).to_string(),
            "drive error 0x2320: short circuit / earth leakage (motor side)"
        );
    }

    proptest::proptest! {
        /// Every statusword decodes to one state, and the canonical word of a defined state
        /// decodes back to that state.
        #[test]
        fn statusword_roundtrip(raw in proptest::prelude::any::<u16>()) {
            let s = Statusword(raw).state();
            proptest::prop_assert_eq!(Statusword::from_state(s).state(), s);
        }

        /// Following the master's controlwords, a drive that starts anywhere reaches operation
        /// enabled within 6 cycles (fault → reset → 2 → 3 → 4).
        #[test]
        fn master_drives_any_state_to_op(start in 0usize..8) {
            let states = [
                PowerState::SwitchOnDisabled, PowerState::ReadyToSwitchOn, PowerState::SwitchedOn,
                PowerState::OperationEnabled, PowerState::QuickStopActive, PowerState::Fault,
                PowerState::SwitchOnDisabled, PowerState::Fault,
            ];
            let mut state = states[start];
            let mut m = Cia402Master::new();
            let mut prev = Controlword(0);
            for _ in 0..6 {
                let cw = m.step(state, Target::OperationEnabled);
                state = drive_transition(state, cw.command(prev));
                prev = cw;
            }
            proptest::prop_assert_eq!(state, PowerState::OperationEnabled);
        }
    }
}
