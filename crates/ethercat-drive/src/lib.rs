#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]

#[deny(clippy::indexing_slicing)] // no_std part: no indexing that can fail
pub mod cia402;
#[deny(clippy::indexing_slicing)] // no_std part: no indexing that can fail
pub mod error;
#[cfg(feature = "std")]
pub mod master;
#[cfg(feature = "std")]
pub mod packet;
#[deny(clippy::indexing_slicing)] // no_std part: no indexing that can fail
pub mod pdo;
#[deny(clippy::indexing_slicing)] // no_std part: no indexing that can fail
pub mod units;

pub use error::Error;
