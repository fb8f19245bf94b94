//! Reading run logs back: iteration metrics, sample series, stored configuration.
//!
//! The reader scans the file from start to end (chunks decompressed on the way) rather than
//! trusting the summary index, so the same code reads a finished log, a log whose run was
//! killed or hit a full disk (it ends at the provisional end of the last flush and has no
//! index), and a damaged log, e.g. one cut short by an interrupted copy (reading stops at the
//! first damaged record and [`RunLog::truncated`] says why; everything before it is kept). Chunk
//! crcs are checked before any message of a chunk is returned, and in a finished log the data-
//! and summary-section crcs too, so a flipped byte anywhere past the leading magic is noticed.
//! Chunks may be zstd- or LZ4-compressed (the latter as other MCAP writers produce them).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{McapError, McapResult};
use serde::de::DeserializeOwned;

use super::LogError;
use super::records::{
    self as rec, IterationRecord, JitterHistogram, LogStatus, SampleRecord, TimingRecord,
};

/// MCAP magic bytes at the start of every file.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Which series to decode. Iteration metrics, status and metadata are always read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReadOptions {
    /// Decode `/fourbar/sample` messages into [`RunLog::samples`].
    pub samples: bool,
    /// Decode `/fourbar/timing` and `/fourbar/jitter` messages.
    pub timing: bool,
}

impl Default for ReadOptions {
    /// Everything.
    fn default() -> Self {
        Self {
            samples: true,
            timing: true,
        }
    }
}

impl ReadOptions {
    /// Only metadata, iteration metrics and status: fast, small, what `fourbar report` needs.
    pub const fn metrics_only() -> Self {
        Self {
            samples: false,
            timing: false,
        }
    }
}

/// A run log read back.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunLog {
    /// The file.
    pub path: PathBuf,
    /// The configuration text stored with the run (attachment `config.toml`, else metadata).
    pub config_toml: Option<String>,
    /// The `fourbar.run` metadata: `fourbar_version`, `log_format`, `command`, `started_unix_s`,
    /// `config_toml` and the caller's [`RunInfo`](super::RunInfo) fields.
    pub run: BTreeMap<String, String>,
    /// The `fourbar.summary` metadata (`messages`, `dropped`, `wall_s`), present only when the
    /// logger finished cleanly.
    pub summary: Option<BTreeMap<String, String>>,
    /// Per-iteration metrics, in file order.
    pub iterations: Vec<IterationRecord>,
    /// Samples (empty unless [`ReadOptions::samples`]).
    pub samples: Vec<SampleRecord>,
    /// Real-time cycle timings (empty unless [`ReadOptions::timing`]).
    pub timing: Vec<TimingRecord>,
    /// Wake-latency histograms (empty unless [`ReadOptions::timing`]).
    pub jitter: Vec<JitterHistogram>,
    /// The last status the logger wrote (every flush and at finish).
    pub last_status: Option<LogStatus>,
    /// The `fourbar.stop` metadata of a real-time run ([`rec::METADATA_STOP`]), when written.
    pub stop: Option<BTreeMap<String, String>>,
    /// Messages per topic, all topics, whether decoded or not.
    pub message_counts: BTreeMap<String, u64>,
    /// Whether the logger finished cleanly (wrote its summary).
    pub finished: bool,
    /// Why reading stopped before the end of the file, if it did.
    pub truncated: Option<String>,
}

impl RunLog {
    /// Records dropped by the queue: from the clean-finish summary, else from the last status
    /// (a killed run), else `None`.
    pub fn dropped(&self) -> Option<u64> {
        self.summary
            .as_ref()
            .and_then(|s| s.get("dropped"))
            .and_then(|d| d.parse().ok())
            .or(self.last_status.map(|s| s.dropped))
    }
}

/// Largest record or decompressed chunk the reader accepts, bytes. Our chunks are at most a few
/// MiB; the limit stops a damaged length field from asking for an absurd allocation.
const RECORD_LIMIT_BYTES: usize = 256 << 20;

/// All records of a file in order, chunks decompressed and flattened, each chunk's CRC checked
/// before any of its records is returned (so a damaged chunk yields nothing rather than
/// altered numbers), and the closing magic optional.
struct Records<'a> {
    rest: &'a [u8],
    reader: LinearReader,
}

impl<'a> Records<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        let options = LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            // A finished file carries both crcs (a killed run's provisional end has 0, "not
            // computed"): a flipped byte outside the chunks is then found too.
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(RECORD_LIMIT_BYTES);
        Self {
            rest: bytes,
            reader: LinearReader::new_with_options(options),
        }
    }

    fn next(&mut self) -> Option<McapResult<Record<'static>>> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.rest.len());
                    self.reader.insert(len).copy_from_slice(&self.rest[..len]);
                    self.reader.notify_read(len);
                    self.rest = &self.rest[len..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    if !matches!(
                        opcode,
                        op::CHANNEL | op::MESSAGE | op::METADATA | op::ATTACHMENT | op::FOOTER
                    ) {
                        // Not used here: not decoded, so its fields cannot do harm.
                        return Some(Ok(Record::Unknown {
                            opcode,
                            data: Cow::Borrowed(&[]),
                        }));
                    }
                    if let Err(len) = check_lengths(opcode, data) {
                        return Some(Err(McapError::RecordTooLarge { opcode, len }));
                    }
                    return Some(mcap::parse_record(opcode, data).map(Record::into_owned));
                }
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }
}

/// Checks that every length-prefixed field of a record this reader decodes fits inside the
/// record: the mcap crate reserves a string's claimed length before reading it, so a forged
/// length in a damaged file would allocate gigabytes. `Err` carries the claimed length.
fn check_lengths(opcode: u8, data: &[u8]) -> Result<(), u64> {
    struct Cursor<'a>(&'a [u8]);
    impl Cursor<'_> {
        fn skip(&mut self, n: u64) -> Result<(), u64> {
            let n_usize = usize::try_from(n).map_err(|_| n)?;
            self.0 = self.0.get(n_usize..).ok_or(n)?;
            Ok(())
        }
        fn uint(&mut self, n: usize) -> Result<u64, u64> {
            let b = self.0.get(..n).ok_or(n as u64)?;
            let mut v = [0u8; 8];
            v[..n].copy_from_slice(b);
            self.0 = &self.0[n..];
            Ok(u64::from_le_bytes(v))
        }
        fn string(&mut self) -> Result<(), u64> {
            let n = self.uint(4)?;
            self.skip(n)
        }
        fn map(&mut self) -> Result<(), u64> {
            let n = self.uint(4)?;
            let inner = self.0.get(..usize::try_from(n).map_err(|_| n)?).ok_or(n)?;
            let mut entries = Cursor(inner);
            while !entries.0.is_empty() {
                entries.string()?;
                entries.string()?;
            }
            self.skip(n)
        }
    }
    let mut c = Cursor(data);
    match opcode {
        // id u16, schema id u16, topic, message encoding, metadata map
        op::CHANNEL => {
            c.skip(4)?;
            c.string()?;
            c.string()?;
            c.map()
        }
        // name, metadata map
        op::METADATA => {
            c.string()?;
            c.map()
        }
        // log time u64, create time u64, name, media type, data (u64 length), crc u32
        op::ATTACHMENT => {
            c.skip(16)?;
            c.string()?;
            c.string()?;
            let n = c.uint(8)?;
            c.skip(n)
        }
        _ => Ok(()),
    }
}

fn decode<T: DeserializeOwned>(
    path: &Path,
    topic: &str,
    sequence: u32,
    data: &[u8],
) -> Result<T, LogError> {
    serde_json::from_slice(data).map_err(|e| LogError::BadMessage {
        path: path.to_path_buf(),
        topic: topic.into(),
        sequence,
        message: e.to_string(),
    })
}

/// The protobuf wire form of [`SampleRecord`](rec::SampleRecord) as the writer's
/// `foxglove::Encode` derive lays it out (fields numbered in declaration order from 1), decoded
/// with prost; `tests/log_roundtrip.rs` checks the two agree on every field.
#[derive(Clone, PartialEq, prost::Message)]
struct SampleProto {
    #[prost(double, tag = "1")]
    t_s: f64,
    #[prost(uint32, tag = "2")]
    iteration: u32,
    #[prost(uint32, tag = "3")]
    sample: u32,
    #[prost(double, tag = "4")]
    desired_rad: f64,
    #[prost(double, tag = "5")]
    desired_vel_rad_s: f64,
    #[prost(double, tag = "6")]
    reference_rad: f64,
    #[prost(double, tag = "7")]
    measured_rad: f64,
    #[prost(double, tag = "8")]
    measured_vel_rad_s: f64,
    #[prost(double, tag = "9")]
    error_rad: f64,
    #[prost(double, tag = "10")]
    tau_link_nm: f64,
    #[prost(double, tag = "11")]
    tau_motor_nm: f64,
    #[prost(double, tag = "12")]
    correction: f64,
    #[prost(double, tag = "13")]
    acc_ff_rad_s2: f64,
    #[prost(double, tag = "14")]
    p_rad_s2: f64,
    #[prost(double, tag = "15")]
    i_rad_s2: f64,
    #[prost(double, tag = "16")]
    d_rad_s2: f64,
    #[prost(double, tag = "17")]
    u_rad_s2: f64,
    #[prost(bool, tag = "18")]
    saturated: bool,
}

fn decode_sample(
    path: &Path,
    topic: &str,
    sequence: u32,
    encoding: &str,
    data: &[u8],
) -> Result<rec::SampleRecord, LogError> {
    if encoding != "protobuf" {
        return decode(path, topic, sequence, data);
    }
    let p = <SampleProto as prost::Message>::decode(data).map_err(|e| LogError::BadMessage {
        path: path.to_path_buf(),
        topic: topic.into(),
        sequence,
        message: e.to_string(),
    })?;
    Ok(rec::SampleRecord {
        t_s: p.t_s,
        iteration: p.iteration,
        sample: p.sample,
        desired_rad: p.desired_rad,
        desired_vel_rad_s: p.desired_vel_rad_s,
        reference_rad: p.reference_rad,
        measured_rad: p.measured_rad,
        measured_vel_rad_s: p.measured_vel_rad_s,
        error_rad: p.error_rad,
        tau_link_nm: p.tau_link_nm,
        tau_motor_nm: p.tau_motor_nm,
        correction: p.correction,
        acc_ff_rad_s2: p.acc_ff_rad_s2,
        p_rad_s2: p.p_rad_s2,
        i_rad_s2: p.i_rad_s2,
        d_rad_s2: p.d_rad_s2,
        u_rad_s2: p.u_rad_s2,
        saturated: p.saturated,
    })
}

/// The largest log [`read_log`] reads (it holds the whole file in memory): far above a
/// 10 000-iteration run's log, far below what would exhaust a workstation's memory.
pub const MAX_LOG_BYTES: u64 = 8 * 1024 * 1024 * 1024;

/// Reads a run log (a regular file of at most [`MAX_LOG_BYTES`]). See the [module documentation](self) for what is tolerated.
///
/// Errors: the file cannot be read, is not MCAP, is damaged before the run description, is an
/// MCAP file of someone else, claims a log format other than
/// [`LOG_FORMAT_VERSION`](rec::LOG_FORMAT_VERSION), or holds a message on one of our topics that
/// does not parse.
pub fn read_log(path: impl AsRef<Path>, options: &ReadOptions) -> Result<RunLog, LogError> {
    let path = path.as_ref();
    let bytes = prototype::input::read_bytes(path, MAX_LOG_BYTES).map_err(|e| LogError::Io {
        path: path.to_path_buf(),
        op: "read",
        kind: match &e {
            prototype::input::InputError::Io { kind, .. } => *kind,
            _ => std::io::ErrorKind::InvalidInput,
        },
        message: e.to_string(),
    })?;
    parse_log(path, &bytes, options)
}

/// [`read_log`] on bytes already in memory; `path` only names them in errors.
pub fn parse_log(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<RunLog, LogError> {
    if !bytes.starts_with(MAGIC) {
        return Err(LogError::NotMcap {
            path: path.to_path_buf(),
            len: bytes.len() as u64,
        });
    }
    let mut records = Records::new(bytes);
    let mut log = RunLog {
        path: path.to_path_buf(),
        ..RunLog::default()
    };
    // Channel id → (topic, message encoding).
    let mut topics: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut config_from_attachment = None;
    let mut first_error = None;
    let mut footer = false;
    while let Some(record) = records.next() {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                first_error = Some(e);
                break;
            }
        };
        match record {
            Record::Footer(_) => footer = true,
            Record::Channel(c) => {
                topics.insert(c.id, (c.topic, c.message_encoding));
            }
            Record::Message { header, data } => {
                let Some((topic, encoding)) = topics.get(&header.channel_id) else {
                    continue;
                };
                *log.message_counts.entry(topic.clone()).or_insert(0) += 1;
                let seq = header.sequence;
                match topic.as_str() {
                    rec::TOPIC_ITERATION => {
                        log.iterations.push(decode(path, topic, seq, &data)?);
                    }
                    rec::TOPIC_STATUS => {
                        log.last_status = Some(decode(path, topic, seq, &data)?);
                    }
                    rec::TOPIC_SAMPLE if options.samples => {
                        log.samples
                            .push(decode_sample(path, topic, seq, encoding, &data)?);
                    }
                    rec::TOPIC_TIMING if options.timing => {
                        log.timing.push(decode(path, topic, seq, &data)?);
                    }
                    rec::TOPIC_JITTER if options.timing => {
                        log.jitter.push(decode(path, topic, seq, &data)?);
                    }
                    _ => {}
                }
            }
            Record::Metadata(m) if m.name == rec::METADATA_RUN => log.run = m.metadata,
            Record::Metadata(m) if m.name == rec::METADATA_STOP => log.stop = Some(m.metadata),
            Record::Metadata(m) if m.name == rec::METADATA_SUMMARY => {
                log.summary = Some(m.metadata);
            }
            Record::Attachment { header, data, .. } if header.name == rec::ATTACHMENT_CONFIG => {
                config_from_attachment = Some(String::from_utf8_lossy(&data).into_owned());
            }
            _ => {}
        }
    }
    if log.run.is_empty() {
        return Err(match first_error {
            Some(e) => LogError::mcap(path, &e),
            None => LogError::NotFourbarLog {
                path: path.to_path_buf(),
            },
        });
    }
    let format = log.run.get("log_format").map(String::as_str);
    let known = format
        .and_then(|f| f.parse::<u32>().ok().filter(|v| v.to_string() == f))
        .is_some_and(|v| (rec::OLDEST_LOG_FORMAT..=rec::LOG_FORMAT_VERSION).contains(&v));
    if !known {
        return Err(LogError::UnsupportedFormat {
            path: path.to_path_buf(),
            found: format.map(str::to_string),
        });
    }
    log.config_toml = config_from_attachment.or_else(|| log.run.get("config_toml").cloned());
    log.finished = log.summary.is_some();
    log.truncated = match first_error {
        Some(e) => Some(e.to_string()),
        None if !footer => Some("the file ends without a footer".into()),
        None if !bytes.ends_with(MAGIC) => Some("the file ends inside its closing magic".into()),
        None => None,
    };
    Ok(log)
}

/// Only the per-iteration metrics of a log.
pub fn read_iterations(path: impl AsRef<Path>) -> Result<Vec<IterationRecord>, LogError> {
    Ok(read_log(path, &ReadOptions::metrics_only())?.iterations)
}

/// Only the samples of a log.
pub fn read_samples(path: impl AsRef<Path>) -> Result<Vec<SampleRecord>, LogError> {
    let options = ReadOptions {
        samples: true,
        timing: false,
    };
    Ok(read_log(path, &options)?.samples)
}

/// Only the configuration text stored in a log.
pub fn read_config(path: impl AsRef<Path>) -> Result<Option<String>, LogError> {
    Ok(read_log(path, &ReadOptions::metrics_only())?.config_toml)
}
