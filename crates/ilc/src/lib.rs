#![doc = include_str!("../README.md")]
#![no_std]
// No panics on the control path: no indexing that can fail (tests may index).
#![deny(clippy::indexing_slicing)]

pub mod analysis;
mod buffer;
mod error;
mod filter;
mod law;
mod learner;
mod metrics;
pub mod norm_optimal;
mod watchdog;

pub use buffer::CycleBuffer;
/// Complex number `re + j·im` for frequency responses (`num-complex`, `no_std` through `libm`).
pub type Complex = num_complex::Complex64;
pub use error::IlcError;
pub use filter::{
    Edge, GAUSSIAN_TRUNCATION_SIGMAS, MAX_BUTTERWORTH_ORDER, MAX_GAUSSIAN_HALF_TAPS,
    MAX_WARMUP_SAMPLES, QFilter, ZeroPhaseFilter,
};
pub use law::{Derivative, LawConfig};
pub use learner::{CorrectionTerms, CycleReport, IlcConfig, Injection, Learner};
pub use metrics::{CycleMetrics, rms_and_peak};
pub use norm_optimal::{LtvSample, LtvSystem, NormOptimal, NormOptimalConfig, NormOptimalReport};
pub use watchdog::{
    LearningState, MAX_WATCHDOG_WINDOW, Measure, Trigger, WatchdogAction, WatchdogConfig,
    WatchdogEvent, Watched,
};
