//! # ilc — iterative learning control on fixed-length cycles, `#![no_std]`, no `alloc`
//!
//! Learns a correction for a repetitive task from the error of earlier cycles. The crate knows
//! nothing of the robot: it stores sampled cycles of `f64` (errors in, corrections out), and
//! between cycles forms `u_{k+1} = Q(u_k + L e_k)` (Bristow, Tharayil & Alleyne 2006) with
//! the thesis's P-type (eq 4.1), PD-type (eq 4.3) and PID-type (eq 1.2) laws, phase lead, a
//! zero-phase Q filter and a current-cycle term. It reports per-iteration metrics (RMS of
//! eq 5.1, peak) and runs a convergence watchdog that freezes learning or rolls back to the
//! best correction when the error grows. [`analysis`] evaluates L and Q in the frequency
//! domain so the caller can check `max |Q(1 − L·T)| < 1` with its own T before running.
//!
//! Every choice the thesis leaves open is a parameter: derivative discretisation
//! ([`Derivative`]; `kd` units per variant), sample period, edge handling ([`Edge`]),
//! injection point ([`Injection`]).
//!
//! ```
//! use ilc::{IlcConfig, LawConfig, Learner};
//!
//! // P-type, kp = 0.5, on a "plant" that passes the correction straight through (y = r − d + u
//! // → e = d − u): each cycle halves the error.
//! let mut learner: Learner<4> = Learner::new(IlcConfig::with_law(LawConfig::p_type(0.5)), 4)?;
//! let d = [0.0, 1.0, -2.0, 1.0];
//! let mut rms = [0.0; 3];
//! for k in 0..3 {
//!     for (i, di) in d.iter().enumerate() {
//!         let e = di - learner.correction(i);
//!         learner.record(i, e, 0.0)?;
//!     }
//!     rms[k] = learner.end_cycle()?.metrics.rms_error;
//! }
//! // RMS of d = √(6/4) = 1.2247…, then ×0.5 per iteration.
//! assert!((rms[0] - 1.224_744_871).abs() < 1e-9);
//! assert!((rms[1] - 0.612_372_436).abs() < 1e-9);
//! assert!((rms[2] - 0.306_186_218).abs() < 1e-9);
//! assert_eq!(learner.corrections(), &[0.0, 0.875, -1.75, 0.875]);
//! # Ok::<(), ilc::IlcError>(())
//! ```
//!
//! Per-sample cost: [`Learner::correction`] is a load and a multiply-add, [`Learner::record`]
//! two stores. [`Learner::end_cycle`] is O(n·taps) and may filter non-causally.
#![no_std]

pub mod analysis;
mod buffer;
mod complex;
mod error;
mod filter;
mod law;
mod learner;
mod metrics;
mod watchdog;

pub use buffer::CycleBuffer;
pub use complex::Complex;
pub use error::IlcError;
pub use filter::{
    Edge, GAUSSIAN_TRUNCATION_SIGMAS, MAX_BUTTERWORTH_ORDER, MAX_GAUSSIAN_HALF_TAPS,
    MAX_WARMUP_SAMPLES, QFilter, ZeroPhaseFilter,
};
pub use law::{Derivative, LawConfig};
pub use learner::{CorrectionTerms, CycleReport, IlcConfig, Injection, Learner};
pub use metrics::{CycleMetrics, rms_and_peak};
pub use watchdog::{
    LearningState, MAX_WATCHDOG_WINDOW, Measure, Trigger, WatchdogAction, WatchdogConfig,
    WatchdogEvent, Watched,
};
