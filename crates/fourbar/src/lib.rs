//! fourbar: the application library — configuration, experiment runner, analysis, logging —
//! shared by the `fourbar` command line (package `fourbar-cli`), the tests, the benches and the
//! Python bindings. It links no command-line or EtherCAT crate.

pub use fourbar_core;
pub use ilc;

pub mod analysis;
pub mod config;
pub mod controller;
pub mod error;
pub mod identify;
pub mod models;
pub mod reproduce;
pub mod runner;
pub mod sweep;

pub use config::Config;
pub use error::Error;
pub mod log;
