//! Run logs in MCAP: a writer thread behind a lock-free queue, a reader, and `fourbar report`.
//!
//! The control loop owns a [`LogSender`] and pushes `Copy` records ([`SampleRecord`],
//! [`IterationRecord`], [`TimingRecord`], [`JitterHistogram`]) into a bounded single-producer
//! single-consumer ring: a push never blocks, never allocates and never takes a lock; when the
//! ring is full the record is dropped and counted. The [`Logger`] owns the thread that drains the
//! ring, encodes each record (protobuf or JSON) and writes it to an MCAP file (LZ4-compressed chunks,
//! schemas that Foxglove can plot), with the run's configuration stored in the file.
//!
//! Crash safety: every flush period (0.5 s by default) the writer closes the current chunk and
//! puts it on disk followed by a provisional end of file (a data-end record, a footer without
//! summary, the closing magic), in an order of small writes such that at every instant, also in
//! the middle of a flush, the file ends in a complete end that seeking and streaming readers
//! accept (see `tail_file.rs`). A run killed with SIGKILL therefore loses at most one flush
//! period of data and any MCAP reader opens the rest; a write that fails (a full disk) stops the
//! run with the OS's error and leaves the last complete end in place. [`Logger::finish`] writes
//! the real summary and footer.
//!
//! # File layout
//!
//! | what | where |
//! | --- | --- |
//! | samples ([`SampleRecord`]) | topic `/fourbar/sample`, protobuf schema `samplerecord.SampleRecord` |
//! | 3D scene (every 20th logged sample: linkage measured and desired, torque arrow) | `/fourbar/scene`, `foxglove.SceneUpdate` (protobuf, [`scene`]) |
//! | its frame tree (world → fourbar, with every scene) | `/fourbar/tf`, `foxglove.FrameTransforms` (protobuf) |
//! | iteration metrics ([`IterationRecord`]) | `/fourbar/iteration`, `fourbar.IterationRecord` |
//! | real-time cycle timing ([`TimingRecord`]) | `/fourbar/timing`, `fourbar.TimingRecord` |
//! | wake-latency histograms ([`JitterHistogram`]) | `/fourbar/jitter`, `fourbar.JitterHistogram` |
//! | logger progress ([`LogStatus`], every flush) | `/fourbar/log_status`, `fourbar.LogStatus` |
//! | run description | metadata `fourbar.run`: `fourbar_version`, `log_format`, `command`, `started_unix_s`, `log_time_origin_ns`, `config_toml`, caller fields |
//! | configuration file | attachment `config.toml` (`application/toml`) |
//! | clean-finish counts | metadata `fourbar.summary`: `messages`, `dropped`, `wall_s`, `finished_unix_s` |
//!
//! Samples and the scene are protobuf (fast to write, decoded natively by Foxglove and
//! Lichtblick); the small records are JSON (`json` message encoding) with JSON schemas
//! (`jsonschema` schema encoding, derived from the record types by [`records::json_schema`]);
//! logs of format 1 held samples in JSON and still read; log time = the run's start as Unix time (metadata `log_time_origin_ns`:
//! the wall clock at the start, so a viewer's clock shows the day and time of the run) plus the
//! record's `t_s` (or `t_ns`) since the start of the run.
//! Chunks are LZ4-compressed (measured on the main job: zstd's compression alone cost a third of
//! the run's CPU time; LZ4 writes files about 30 % larger at a quarter of that cost); a finished file has the usual summary section (statistics, chunk
//! and metadata indexes).
//!
//! ```
//! use fourbar::log::{Logger, RunInfo, SampleRecord, IterationRecord, read};
//! # fn main() -> Result<(), fourbar::log::LogError> {
//! let path = std::env::temp_dir().join(format!("fourbar-doc-{}.mcap", std::process::id()));
//! let (logger, mut tx) = Logger::create(&path, "[run]\niterations = 1\n", &RunInfo::new("doc"))?;
//! for k in 0..3_u32 {
//!     let queued = tx.send(SampleRecord { t_s: f64::from(k) * 1e-3, sample: k, error_rad: 0.5, ..Default::default() });
//!     assert!(queued);
//! }
//! tx.send(IterationRecord { t_s: 3e-3, iteration: 1, rms_rad: 0.5, max_abs_rad: 0.5, ..Default::default() });
//! let stats = logger.finish()?;
//! assert_eq!((stats.messages, stats.dropped), (4, 0));
//!
//! let log = read::read_log(&path, &read::ReadOptions::default())?;
//! assert_eq!(log.samples.len(), 3);
//! assert_eq!(log.samples[2].sample, 2);
//! assert_eq!(log.iterations[0].rms_rad, 0.5);
//! assert_eq!(log.config_toml.as_deref(), Some("[run]\niterations = 1\n"));
//! assert!(log.finished);
//! # std::fs::remove_file(&path).ok();
//! # Ok(()) }
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

#[cfg(feature = "live")]
pub mod live;
pub mod read;
pub mod records;
pub mod report;
pub mod scene;
pub mod selftest;
mod tail_file;
mod writer;

pub use records::{
    IterationRecord, JitterHistogram, LogRecord, LogStatus, SampleRecord, TimingRecord,
    WatchdogEvent,
};
pub use writer::{LogSender, LogStats, Logger, LoggerOptions, RunInfo};

/// Everything that can go wrong creating, writing or reading a run log.
///
/// Each variant names the file; [`Display`](fmt::Display) gives one line a user can act on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LogError {
    /// An operating-system I/O call failed.
    Io {
        /// The log file.
        path: PathBuf,
        /// What we were doing ("create", "read", "write", ...).
        op: &'static str,
        /// The OS error kind.
        kind: std::io::ErrorKind,
        /// The OS error text.
        message: String,
    },
    /// The file does not start with the MCAP magic bytes.
    NotMcap {
        /// The file.
        path: PathBuf,
        /// Its length in bytes.
        len: u64,
    },
    /// The MCAP library rejected the file (or a write).
    Mcap {
        /// The file.
        path: PathBuf,
        /// The library's message.
        message: String,
    },
    /// The file is a valid MCAP file but was not written by this logger.
    NotFourbarLog {
        /// The file.
        path: PathBuf,
    },
    /// The run description names a log format this version does not read (or none).
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// The `log_format` it claims, cut to a readable length.
        found: Option<String>,
    },
    /// A message on one of our topics did not parse as its record type.
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's sequence number on its channel.
        sequence: u32,
        /// What the JSON parser said.
        message: String,
    },
    /// The writer thread panicked (a bug); the file may end at the last flush.
    WriterPanicked {
        /// The log file.
        path: PathBuf,
    },
    /// The queue capacity or flush period is unusable.
    BadOption {
        /// Which option.
        name: &'static str,
        /// Its value, as text.
        value: String,
    },
    /// Installing the SIGINT/SIGTERM handler failed.
    Signal {
        /// The OS error text.
        message: String,
    },
}

impl LogError {
    pub(crate) fn io(path: &Path, op: &'static str, e: &std::io::Error) -> Self {
        LogError::Io {
            path: path.to_path_buf(),
            op,
            kind: e.kind(),
            message: e.to_string(),
        }
    }

    /// A failed write through the MCAP library: an I/O error stays an I/O error (so that "No
    /// space left on device" reaches the user as such), anything else is the library's.
    pub(crate) fn write(path: &Path, e: &mcap::McapError) -> Self {
        match e {
            mcap::McapError::Io(io) => Self::io(path, "write", io),
            other => Self::mcap(path, other),
        }
    }

    pub(crate) fn mcap(path: &Path, e: &mcap::McapError) -> Self {
        LogError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    /// The log file the error is about, if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            LogError::Io { path, .. }
            | LogError::NotMcap { path, .. }
            | LogError::Mcap { path, .. }
            | LogError::NotFourbarLog { path }
            | LogError::UnsupportedFormat { path, .. }
            | LogError::BadMessage { path, .. }
            | LogError::WriterPanicked { path } => Some(path),
            LogError::BadOption { .. } | LogError::Signal { .. } => None,
        }
    }

    /// What went wrong, without the file name (for callers that print the file themselves).
    pub fn reason(&self) -> String {
        match self {
            LogError::Io { message, .. } => message.clone(),
            LogError::NotMcap { len, .. } => {
                format!("not an MCAP file ({len} bytes, no MCAP magic at the start)")
            }
            LogError::Mcap { message, .. } => format!("damaged or unreadable MCAP: {message}"),
            LogError::NotFourbarLog { .. } => format!(
                "an MCAP file but not a fourbar run log (no \"{}\" metadata)",
                records::METADATA_RUN
            ),
            LogError::UnsupportedFormat { found, .. } => {
                let found = match found {
                    Some(f) if f.chars().count() > 40 => {
                        format!("\"{}…\"", f.chars().take(40).collect::<String>())
                    }
                    Some(f) => format!("\"{f}\""),
                    None => "none".into(),
                };
                format!(
                    "log format {found} is not one this fourbar reads (it reads format \"{}\" to format \"{}\")",
                    records::OLDEST_LOG_FORMAT,
                    records::LOG_FORMAT_VERSION
                )
            }
            LogError::BadMessage {
                topic,
                sequence,
                message,
                ..
            } => format!("message {sequence} on {topic} does not parse: {message}"),
            LogError::WriterPanicked { .. } => {
                "the writer thread panicked; the file ends at its last flush".into()
            }
            LogError::BadOption { name, value } => {
                format!("logger option {name} = {value} is unusable")
            }
            LogError::Signal { message } => {
                format!("cannot install the SIGINT/SIGTERM handler: {message}")
            }
        }
    }
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Io {
                path, op, message, ..
            } => {
                write!(f, "log {}: cannot {op}: {message}", path.display())
            }
            _ => match self.path() {
                Some(path) => write!(f, "log {}: {}", path.display(), self.reason()),
                None => f.write_str(&self.reason()),
            },
        }
    }
}
impl std::error::Error for LogError {}

/// The flag of [`install_stop_flag`], once installed.
static STOP_FLAG: Mutex<Option<Arc<AtomicBool>>> = Mutex::new(None);

/// Raises the flag of [`install_stop_flag`] (if a run installed it), as a signal would: the
/// log writer calls it when a write fails, so that the run stops at a clean point and reports
/// the failure instead of running on without its log.
pub(crate) fn request_stop() {
    let slot = STOP_FLAG
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(flag) = slot.as_ref() {
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Returns the process's stop flag, for the run loop to poll so that it can stop at a clean
/// point and [`Logger::finish`] writes a complete file. A failed log write raises it too.
///
/// The first call creates the flag and hands it to `install`, which registers what else raises
/// it (the command line's SIGINT/SIGTERM handlers); its error is returned and nothing is kept.
/// Later calls return the same flag without calling `install`.
///
/// # Errors
/// What `install` returns.
pub fn install_stop_flag(
    install: impl FnOnce(&Arc<AtomicBool>) -> Result<(), LogError>,
) -> Result<Arc<AtomicBool>, LogError> {
    // A poisoned lock only means another caller panicked between the check and the store;
    // the Option is still either empty or a registered flag.
    let mut slot = STOP_FLAG
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(flag) = slot.as_ref() {
        return Ok(Arc::clone(flag));
    }
    let flag = Arc::new(AtomicBool::new(false));
    install(&flag)?;
    *slot = Some(Arc::clone(&flag));
    Ok(flag)
}
