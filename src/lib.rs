//! fourbar: the application library — configuration, experiment runner, logging, the real-time
//! loop — shared by the `fourbar` binary, the tests, the benches and the Python bindings.

pub use fourbar_core as core;
pub use ilc;
pub mod log;
