#![doc = include_str!("../README.md")]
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
