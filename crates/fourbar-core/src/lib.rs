#![doc = include_str!("../README.md")]
#![no_std]
// No panics on the control path: no indexing that can fail (tests may index).
#![deny(clippy::indexing_slicing)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod control;
pub mod controller;
pub mod dynamics;
pub mod error;
pub mod integrate;
pub mod kinematics;
pub mod model;
pub mod params;
pub mod plant;
pub mod regressor;
pub mod trajectory;

pub use control::{ComputedTorque, CtTerms, PidGains};
pub use controller::{
    AntiWindup, Command, ControlError, Controller, ControllerSettings, CycleSummary, Saturation,
    StepOutput,
};
pub use dynamics::FourBarModel;
pub use error::ModelError;
pub use integrate::Integrator;
pub use kinematics::{Position, Ratios};
pub use model::{Model, Reduced};
pub use params::{Branch, Grashof, ParamError, RobotParams};
pub use plant::Plant;
pub use trajectory::{CycleShape, FourierSeries, IlcCycle, Poly7, Setpoint, Trajectory};
