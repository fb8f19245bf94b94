//! ethercat-drive: drive a CiA 402 servo over EtherCAT in cyclic synchronous torque mode.
//!
//! - [`cia402`], [`pdo`], [`units`], [`error`]: `no_std`, no alloc — the CiA 402 power state
//!   machine, the Elmo CST process-data layout with its packing, and the unit conversions
//!   between SI link-side quantities and drive integers. Shared by the master and the
//!   `virtual-drive` crate (the emulated servo drive), and usable on a microcontroller.
//! - `master` (feature `std`): the EtherCAT master on `ethercrab`.
//! - `packet` (feature `std`): the AF_PACKET socket for EtherCAT frames on a Linux interface,
//!   used by the master's TX/RX loop and by `virtual-drive`.
//!
//! The crate does not depend on the robot model: link-side torques and angles cross it as SI
//! values, and the virtual drive with its simulated plant builds on it, not in it.
//!
//! ```
//! use ethercat_drive::cia402::{Cia402Master, PowerState, Statusword, Target};
//! // A drive reporting "switch on disabled" (0x0250) is sent "shutdown" (0x0006).
//! let state = Statusword(0x0250).state();
//! assert_eq!(state, PowerState::SwitchOnDisabled);
//! let cw = Cia402Master::new().step(state, Target::OperationEnabled);
//! assert_eq!(cw.bits(), 0x0006);
//! ```
#![cfg_attr(not(feature = "std"), no_std)]

pub mod cia402;
pub mod error;
#[cfg(feature = "std")]
pub mod master;
#[cfg(feature = "std")]
pub mod packet;
pub mod pdo;
pub mod units;

pub use error::Error;
