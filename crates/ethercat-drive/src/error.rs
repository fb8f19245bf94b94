//! The crate's error type, and EtherCAT AL state / AL status code decoding (ETG.1000.6).

use crate::cia402::{ErrorCode, PowerState};
use core::fmt;

/// EtherCAT application-layer state, register 0x0130 bits 0–3 (ETG.1000.6 §6.4.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AlState {
    /// 0x01 INIT.
    Init,
    /// 0x02 PRE-OPERATIONAL (mailbox running).
    PreOp,
    /// 0x03 BOOTSTRAP.
    Bootstrap,
    /// 0x04 SAFE-OPERATIONAL (inputs valid, outputs safe).
    SafeOp,
    /// 0x08 OPERATIONAL.
    Op,
    /// Any other value of bits 0–3.
    Unknown(u8),
}

impl AlState {
    /// Decodes bits 0–3 of AL status 0x0130 (bit 4, the error indication, is ignored here).
    pub const fn from_raw(raw: u8) -> Self {
        match raw & 0x0F {
            0x01 => Self::Init,
            0x02 => Self::PreOp,
            0x03 => Self::Bootstrap,
            0x04 => Self::SafeOp,
            0x08 => Self::Op,
            other => Self::Unknown(other),
        }
    }

    /// The register value of this state.
    pub const fn raw(self) -> u8 {
        match self {
            Self::Init => 0x01,
            Self::PreOp => 0x02,
            Self::Bootstrap => 0x03,
            Self::SafeOp => 0x04,
            Self::Op => 0x08,
            Self::Unknown(r) => r,
        }
    }
}

impl fmt::Display for AlState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Init => f.write_str("INIT"),
            Self::PreOp => f.write_str("PRE-OP"),
            Self::Bootstrap => f.write_str("BOOTSTRAP"),
            Self::SafeOp => f.write_str("SAFE-OP"),
            Self::Op => f.write_str("OP"),
            Self::Unknown(r) => write!(f, "unknown AL state {r:#04x}"),
        }
    }
}

/// AL status code, register 0x0134 (ETG.1000.6 Table 11), with readable text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct AlStatusCode(pub u16);

impl AlStatusCode {
    /// 0x0000 no error.
    pub const NO_ERROR: Self = Self(0x0000);
    /// 0x0011 invalid requested state change.
    pub const INVALID_STATE_CHANGE: Self = Self(0x0011);
    /// 0x0012 unknown requested state.
    pub const UNKNOWN_STATE: Self = Self(0x0012);
    /// 0x0016 invalid mailbox configuration (PRE-OP).
    pub const INVALID_MAILBOX_CONFIG: Self = Self(0x0016);
    /// 0x0017 invalid sync manager configuration.
    pub const INVALID_SM_CONFIG: Self = Self(0x0017);
    /// 0x001B sync manager watchdog.
    pub const SM_WATCHDOG: Self = Self(0x001B);
    /// 0x001D invalid output configuration (SM2 length/PDO assignment).
    pub const INVALID_OUTPUT_CONFIG: Self = Self(0x001D);
    /// 0x001E invalid input configuration (SM3 length/PDO assignment).
    pub const INVALID_INPUT_CONFIG: Self = Self(0x001E);
    /// 0x0024 invalid input mapping.
    pub const INVALID_INPUT_MAPPING: Self = Self(0x0024);
    /// 0x0025 invalid output mapping.
    pub const INVALID_OUTPUT_MAPPING: Self = Self(0x0025);
    /// 0x0030 invalid DC SYNC configuration.
    pub const INVALID_DC_SYNC_CONFIG: Self = Self(0x0030);

    /// The text of ETG.1000.6 Table 11 for this code.
    pub const fn text(self) -> &'static str {
        match self.0 {
            0x0000 => "no error",
            0x0001 => "unspecified error",
            0x0002 => "no memory",
            0x0003 => "invalid device setup",
            0x0011 => "invalid requested state change",
            0x0012 => "unknown requested state",
            0x0013 => "bootstrap not supported",
            0x0014 => "no valid firmware",
            0x0015 | 0x0016 => "invalid mailbox configuration",
            0x0017 => "invalid sync manager configuration",
            0x0018 => "no valid inputs available",
            0x0019 => "no valid outputs",
            0x001A => "synchronization error",
            0x001B => "sync manager watchdog",
            0x001C => "invalid sync manager types",
            0x001D => "invalid output configuration",
            0x001E => "invalid input configuration",
            0x001F => "invalid watchdog configuration",
            0x0020 => "slave needs cold start",
            0x0021 => "slave needs INIT",
            0x0022 => "slave needs PRE-OP",
            0x0023 => "slave needs SAFE-OP",
            0x0024 => "invalid input mapping",
            0x0025 => "invalid output mapping",
            0x0026 => "inconsistent settings",
            0x0027 => "free-run not supported",
            0x0028 => "synchronization not supported",
            0x0029 => "free-run needs 3-buffer mode",
            0x002A => "background watchdog",
            0x002B => "no valid inputs and outputs",
            0x002C => "fatal sync error",
            0x002D => "no sync error",
            0x0030 => "invalid DC SYNC configuration",
            0x0031 => "invalid DC latch configuration",
            0x0032 => "PLL error",
            0x0033 => "DC sync IO error",
            0x0034 => "DC sync timeout error",
            0x0035 => "DC invalid sync cycle time",
            0x0036 => "DC SYNC0 cycle time",
            0x0037 => "DC SYNC1 cycle time",
            0x0041 => "mailbox AoE error",
            0x0042 => "mailbox EoE error",
            0x0043 => "mailbox CoE error",
            0x0044 => "mailbox FoE error",
            0x0045 => "mailbox SoE error",
            0x004F => "mailbox VoE error",
            0x0050 => "EEPROM no access",
            0x0051 => "EEPROM error",
            0x0060 => "slave restarted locally",
            0x0061 => "device identification value updated",
            0x00F0 => "application controller available",
            0x8000..=0xFFFF => "vendor specific",
            _ => "reserved AL status code",
        }
    }
}

impl fmt::Display for AlStatusCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "AL status code {:#06x}: {}", self.0, self.text())
    }
}

/// Everything that can go wrong in this crate. `Copy`, and each variant carries the values
/// that explain it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// A process-data buffer is shorter than the layout.
    BufferTooShort {
        /// Bytes the layout needs.
        needed: usize,
        /// Bytes supplied.
        got: usize,
    },
    /// A unit scale is not finite and positive.
    InvalidUnits {
        /// The [`crate::units::DriveUnits`] field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A quantity that must be finite is NaN or infinite.
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// A frame came back with the wrong working counter.
    WorkingCounter {
        /// Expected working counter.
        expected: u16,
        /// Received working counter.
        received: u16,
    },
    /// The drive left (or never reached) the AL state the master needs.
    AlState {
        /// State the master needs.
        expected: AlState,
        /// State the drive reports.
        actual: AlState,
        /// AL status code the drive reports.
        code: AlStatusCode,
    },
    /// The drive reports a CiA 402 fault.
    DriveFault {
        /// Error code 0x603F.
        code: ErrorCode,
        /// Statusword 0x6041 at the time.
        statusword: u16,
    },
    /// The drive did not reach a CiA 402 state in time.
    PowerStateTimeout {
        /// State wanted.
        wanted: PowerState,
        /// Last state seen.
        last: PowerState,
        /// Cycles waited.
        cycles: u32,
    },
    /// The drive does not display the mode of operation requested.
    WrongMode {
        /// Mode written to 0x6060.
        requested: i8,
        /// Mode read from 0x6061.
        displayed: i8,
    },
    /// The process image has a different size than the CST layout.
    ProcessImageSize {
        /// Outputs (SM2) bytes found.
        outputs: usize,
        /// Inputs (SM3) bytes found.
        inputs: usize,
    },
    /// The bus has a different number of devices than expected.
    DeviceCount {
        /// Devices expected.
        expected: usize,
        /// Devices found.
        found: usize,
    },
    /// A configuration value is out of range.
    InvalidConfig {
        /// Which setting.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// More consecutive bad process-data cycles than the fault policy tolerates.
    #[cfg(feature = "std")]
    TooManyBadCycles {
        /// Length of the run of bad cycles.
        consecutive: u32,
        /// Run length the policy tolerates.
        tolerated: u32,
        /// What the last bad cycle was.
        last: crate::master::BadCycleKind,
    },
    /// An SDO transfer failed.
    #[cfg(feature = "std")]
    Sdo {
        /// Object index.
        index: u16,
        /// Subindex.
        subindex: u8,
        /// What ethercrab reported (an abort code, a timeout, …).
        error: ethercrab::error::Error,
    },
    /// The drive left "operation enabled" on its own.
    PowerStateLost {
        /// State it reports now.
        state: PowerState,
        /// Statusword 0x6041.
        statusword: u16,
    },
    /// The network interface cannot be used.
    InvalidInterface {
        /// Why.
        reason: &'static str,
    },
    /// The device on the bus is not the one expected.
    Identity {
        /// Which identity field.
        field: &'static str,
        /// Value expected.
        expected: u32,
        /// Value found.
        found: u32,
    },
    /// A process-data frame did not come back before the cycle deadline.
    FrameTimeout {
        /// The deadline, µs.
        timeout_us: u32,
    },
    /// The TX/RX thread ended unexpectedly (its message is in the stop report).
    TransportEnded,
    /// An error from the ethercrab master.
    #[cfg(feature = "std")]
    EtherCat(ethercrab::error::Error),
    /// An operating system error (socket, thread, timer).
    #[cfg(feature = "std")]
    Os {
        /// What was being done.
        what: &'static str,
        /// The error kind.
        kind: std::io::ErrorKind,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::BufferTooShort { needed, got } => write!(
                f,
                "process-data buffer too short: need {needed} bytes, got {got}"
            ),
            Error::InvalidUnits { field, value } => write!(
                f,
                "invalid drive unit setting {field} = {value}: must be finite and > 0"
            ),
            Error::NonFinite { what } => write!(f, "{what} is not finite"),
            Error::WorkingCounter { expected, received } => write!(
                f,
                "working counter {received}, expected {expected} (frame lost or a device did not answer)"
            ),
            Error::AlState {
                expected,
                actual,
                code,
            } => write!(f, "drive in AL state {actual}, expected {expected}; {code}"),
            Error::DriveFault { code, statusword } => {
                write!(f, "{code} (statusword {statusword:#06x})")
            }
            Error::PowerStateTimeout {
                wanted,
                last,
                cycles,
            } => write!(
                f,
                "drive did not reach CiA 402 state '{wanted}' within {cycles} cycles (last state '{last}')"
            ),
            Error::WrongMode {
                requested,
                displayed,
            } => write!(
                f,
                "drive displays mode of operation {displayed}, requested {requested}"
            ),
            Error::ProcessImageSize { outputs, inputs } => write!(
                f,
                "process image is {outputs} output / {inputs} input bytes, CST layout needs 6 / 14"
            ),
            Error::DeviceCount { expected, found } => {
                write!(f, "found {found} EtherCAT devices, expected {expected}")
            }
            Error::InvalidConfig { field, value } => {
                write!(f, "invalid setting {field} = {value}")
            }
            #[cfg(feature = "std")]
            Error::TooManyBadCycles {
                consecutive,
                tolerated,
                last,
            } => write!(
                f,
                "{consecutive} consecutive bad process-data cycles (tolerated: {tolerated}); last: {last}"
            ),
            #[cfg(feature = "std")]
            Error::Sdo {
                index,
                subindex,
                error,
            } => write!(f, "SDO {index:#06x}:{subindex:02x}: {error}"),
            Error::PowerStateLost { state, statusword } => write!(
                f,
                "drive left 'operation enabled': now '{state}' (statusword {statusword:#06x})"
            ),
            Error::InvalidInterface { reason } => write!(f, "network interface: {reason}"),
            Error::Identity {
                field,
                expected,
                found,
            } => write!(
                f,
                "device {field} is {found:#010x}, expected {expected:#010x}"
            ),
            Error::FrameTimeout { timeout_us } => {
                write!(f, "process-data frame not back within {timeout_us} µs")
            }
            Error::TransportEnded => f.write_str("the EtherCAT TX/RX thread ended"),
            #[cfg(feature = "std")]
            Error::EtherCat(e) => write!(f, "EtherCAT: {e}"),
            #[cfg(feature = "std")]
            Error::Os { what, kind } => write!(f, "{what}: {kind}"),
        }
    }
}

impl core::error::Error for Error {}

#[cfg(feature = "std")]
impl From<ethercrab::error::Error> for Error {
    fn from(e: ethercrab::error::Error) -> Self {
        Error::EtherCat(e)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    extern crate std;
    use std::string::ToString;

    #[test]
    fn al_codes_readable() {
        assert_eq!(
            AlStatusCode::SM_WATCHDOG.to_string(),
            "AL status code 0x001b: sync manager watchdog"
        );
        assert_eq!(AlStatusCode(0x001D).text(), "invalid output configuration");
        assert_eq!(AlStatusCode(0x8001).text(), "vendor specific");
        assert_eq!(AlState::from_raw(0x14), AlState::SafeOp);
        assert_eq!(AlState::Op.raw(), 8);
    }

    #[test]
    fn errors_readable() {
        let e = Error::DriveFault {
            code: ErrorCode(0x8611),
            statusword: 0x0218,
        };
        assert_eq!(
            e.to_string(),
            "drive error 0x8611: following error (statusword 0x0218)"
        );
        let e = Error::AlState {
            expected: AlState::Op,
            actual: AlState::SafeOp,
            code: AlStatusCode::SM_WATCHDOG,
        };
        assert_eq!(
            e.to_string(),
            "drive in AL state SAFE-OP, expected OP; AL status code 0x001b: sync manager watchdog"
        );
    }
}
