//! fourbar: the application library — configuration, experiment runner, logging, the real-time
//! loop — shared by the `fourbar` binary, the tests, the benches and the Python bindings.

pub use fourbar_core as core;
pub use ilc;

pub mod analysis;
pub mod cli;
pub mod config;
pub mod controller;
pub mod error;
pub mod models;
pub mod reproduce;
pub mod rt;
pub mod runner;

pub use config::Config;
pub use error::Error;
pub mod log;
