//! fourbar-core: the model of a one-degree-of-freedom four-bar parallel robot, `#![no_std]`
//! and without `alloc`, so the same code runs in the offline simulation, the real-time loop and
//! on a microcontroller.
#![no_std]

pub mod error;
pub mod model;

pub use error::ModelError;
pub use model::{Model, Reduced};
