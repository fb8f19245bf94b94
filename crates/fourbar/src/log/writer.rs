//! The logger: producer handle, queue, writer thread, MCAP layout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use rtrb::{Consumer, Producer, PushError, RingBuffer};
use serde::Serialize;

use super::LogError;
use super::records::{self as rec, LogRecord, LogStatus, SampleRecord};
use super::scene::{self, SceneSource};
use super::tail_file::TailFile;

/// Describes the run for the file's `fourbar.run` metadata record.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RunInfo {
    /// What produced the log (`"simulate"`, `"run --drive ethercat"`, ...).
    pub command: String,
    /// Further key/value pairs to store (seed, git revision, host, ...).
    pub fields: Vec<(String, String)>,
}

impl RunInfo {
    /// A run description with only the command.
    pub fn new(command: impl Into<String>) -> Self {
        Self {
            command: command.into(),
            fields: Vec::new(),
        }
    }

    /// Adds one key/value pair.
    #[must_use]
    pub fn with(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.fields.push((key.into(), value.into()));
        self
    }
}

/// Tuning of the logger; [`Default`] suits a 1 kHz loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoggerOptions {
    /// Records the queue holds (16 384 by default: 16 s of samples at 1 kHz, about 2.6 MB).
    pub queue_capacity: usize,
    /// How often the writer closes a chunk and makes the file complete on disk (0.5 s): the
    /// most data a SIGKILL can lose.
    pub flush_period: Duration,
    /// Compress chunks with LZ4 (on by default).
    pub compress: bool,
    /// Message bytes at which the writer closes a chunk and makes the file complete on disk
    /// even before the flush period (bounds what a full disk or a kill loses when records come
    /// faster than real time).
    pub chunk_size_bytes: u64,
    /// Ask the OS to put the file on disk (`fdatasync`) before reporting it finished (on by
    /// default): the log then survives a power loss right after the run. It costs about 20 ms
    /// for a 10 MB log on a VM disk; `fourbar simulate`, whose runs are reproducible bit for
    /// bit, leaves the write-back to the OS.
    pub sync_on_close: bool,
    /// Crash-test hook (`None` in normal use): write every flush page by page and step by step
    /// with this pause before each piece, so that a test killing the process at random instants
    /// lands in the middle of flushes, where the kernel may stop a write.
    #[doc(hidden)]
    pub slow_writes: Option<Duration>,
    /// Unix time (ns) of the run's time 0: every message's log time is this plus the record's
    /// time since the start. `None` (the default): the wall clock when the log is created.
    pub time_origin_unix_ns: Option<u64>,
}

impl Default for LoggerOptions {
    fn default() -> Self {
        Self {
            queue_capacity: 16_384,
            flush_period: Duration::from_millis(500),
            compress: true,
            chunk_size_bytes: 4 << 20,
            sync_on_close: true,
            slow_writes: None,
            time_origin_unix_ns: None,
        }
    }
}

/// What a finished log holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogStats {
    /// Records written (everything sent and not dropped); the logger's own status messages on
    /// `/fourbar/log_status` are not counted.
    pub messages: u64,
    /// Records dropped because the queue was full (or the writer had stopped).
    pub dropped: u64,
    /// Size of the file, bytes.
    pub bytes: u64,
    /// Wall-clock time from creation to finish, s.
    pub wall_s: f64,
    /// Messages handed to the live server for subscribed clients (0 without one).
    pub live_published: u64,
}

/// State shared by the producer handle, the logger and the writer thread.
#[derive(Debug)]
struct Shared {
    dropped: AtomicU64,
    stop: AtomicBool,
    /// Metadata records to write at the finish ([`Logger::add_metadata`]).
    extra: std::sync::Mutex<Vec<Metadata>>,
}

/// The control loop's end of the queue. Not `Clone`: the queue has a single producer.
pub struct LogSender {
    producer: Producer<LogRecord>,
    shared: Arc<Shared>,
}

impl LogSender {
    /// Queues one record. Never blocks, never allocates, takes no lock: a full queue drops the
    /// record, counts it and returns `false`.
    #[inline]
    pub fn send(&mut self, record: impl Into<LogRecord>) -> bool {
        match self.producer.push(record.into()) {
            Ok(()) => true,
            Err(PushError::Full(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queues one record, waiting (yielding the thread) while the queue is full. For offline
    /// runs that produce records faster than real time and must not lose any; never use it in a
    /// real-time loop. Returns `false` (and counts a drop) only if the writer thread has ended.
    pub fn send_wait(&mut self, record: impl Into<LogRecord>) -> bool {
        let mut record = record.into();
        loop {
            match self.producer.push(record) {
                Ok(()) => return true,
                Err(PushError::Full(back)) => {
                    if self.producer.is_abandoned() || self.shared.stop.load(Ordering::Relaxed) {
                        self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                        return false;
                    }
                    record = back;
                    thread::yield_now();
                }
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Free places in the queue right now.
    pub fn free_slots(&self) -> usize {
        self.producer.slots()
    }
}

impl std::fmt::Debug for LogSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogSender")
            .field("free_slots", &self.producer.slots())
            .field("dropped", &self.dropped())
            .finish()
    }
}

/// Owns the writer thread of one MCAP run log. See the [module documentation](super).
///
/// Dropping a `Logger` without calling [`finish`](Self::finish) still finishes the file (and
/// ignores any error); call `finish` to learn the counts and errors.
#[derive(Debug)]
pub struct Logger {
    path: PathBuf,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<LogStats, LogError>>>,
}

impl Logger {
    /// Creates (or truncates) `path`, stores the configuration text and run description in it,
    /// makes it a complete MCAP file on disk, and starts the writer thread with
    /// [`LoggerOptions::default`].
    pub fn create(
        path: impl AsRef<Path>,
        config_toml: &str,
        run_info: &RunInfo,
    ) -> Result<(Logger, LogSender), LogError> {
        Self::create_with(path, config_toml, run_info, LoggerOptions::default())
    }

    /// [`create`](Self::create) with explicit options.
    pub fn create_with(
        path: impl AsRef<Path>,
        config_toml: &str,
        run_info: &RunInfo,
        options: LoggerOptions,
    ) -> Result<(Logger, LogSender), LogError> {
        Self::create_with_scene(path, config_toml, run_info, options, None)
    }

    /// [`create_with`](Self::create_with), also drawing the 3D scene on
    /// [`TOPIC_SCENE`](scene::TOPIC_SCENE) from the logged samples when `scene` is given.
    pub fn create_with_scene(
        path: impl AsRef<Path>,
        config_toml: &str,
        run_info: &RunInfo,
        options: LoggerOptions,
        scene: Option<SceneSource>,
    ) -> Result<(Logger, LogSender), LogError> {
        Self::create_live(path, config_toml, run_info, options, scene, None)
    }

    /// [`create_with_scene`](Self::create_with_scene), also publishing every message on the
    /// live server's channel of the same topic, schema and encoding when `live` is given.
    pub fn create_live(
        path: impl AsRef<Path>,
        config_toml: &str,
        run_info: &RunInfo,
        options: LoggerOptions,
        scene: Option<SceneSource>,
        #[cfg(feature = "live")] live: Option<&super::live::LiveServer>,
        #[cfg(not(feature = "live"))] live: Option<std::convert::Infallible>,
    ) -> Result<(Logger, LogSender), LogError> {
        let path = path.as_ref().to_path_buf();
        if options.queue_capacity == 0 {
            return Err(LogError::BadOption {
                name: "queue_capacity",
                value: "0".into(),
            });
        }
        if options.flush_period < Duration::from_millis(1)
            || options.flush_period > Duration::from_secs(60)
        {
            return Err(LogError::BadOption {
                name: "flush_period",
                value: format!("{:?} (allowed 1 ms to 60 s)", options.flush_period),
            });
        }
        let mut sink = TailFile::create(&path, options.slow_writes)
            .map_err(|e| LogError::io(&path, "create", &e))?;
        sink.sync_on_close = options.sync_on_close;
        let started = Instant::now();
        let mut writer = RecordWriter::new(&path, sink, &options, scene, live)?;
        writer.write_header(config_toml, run_info)?;

        let (mut producer, mut consumer) = RingBuffer::new(options.queue_capacity);
        // Touch every slot once now, so that the control loop's first pass through the ring
        // does not take a page fault per 4 KiB (tens of microseconds each on a loaded machine;
        // with mlockall the pages then stay resident).
        while producer
            .push(LogRecord::Timing(rec::TimingRecord::default()))
            .is_ok()
        {}
        while consumer.pop().is_ok() {}
        let shared = Arc::new(Shared {
            dropped: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            extra: std::sync::Mutex::new(Vec::new()),
        });
        let thread_shared = Arc::clone(&shared);
        let thread = thread::Builder::new()
            .name("fourbar-log".into())
            .spawn(move || writer_loop(writer, consumer, &thread_shared, options, started))
            .map_err(|e| LogError::io(&path, "start the writer thread for", &e))?;
        Ok((
            Logger {
                path,
                shared: Arc::clone(&shared),
                thread: Some(thread),
            },
            LogSender { producer, shared },
        ))
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Adds a metadata record written at the finish, before the summary (e.g. how a run
    /// ended, known only once it has).
    pub fn add_metadata(&self, name: &str, metadata: BTreeMap<String, String>) {
        if let Ok(mut extra) = self.shared.extra.lock() {
            extra.push(Metadata {
                name: name.to_owned(),
                metadata,
            });
        }
    }

    /// Writes everything still queued, then the summary and footer; returns the counts.
    ///
    /// Records sent after this call are dropped (and not reported).
    pub fn finish(mut self) -> Result<LogStats, LogError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<LogStats, LogError> {
        self.shared.stop.store(true, Ordering::Release);
        match self.thread.take() {
            Some(handle) => {
                handle.thread().unpark();
                handle.join().map_err(|_| LogError::WriterPanicked {
                    path: self.path.clone(),
                })?
            }
            None => Err(LogError::WriterPanicked {
                path: self.path.clone(),
            }),
        }
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.stop_and_join();
        }
    }
}

/// Converts seconds since the start of the run to an MCAP log time (ns), clamping nonsense
/// (negative, non-finite) to 0 rather than failing the log.
fn log_time_ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        // `as` saturates at u64::MAX for huge values.
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

fn unix_now() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// One channel with its own sequence counter (and its live twin).
struct Channel {
    id: u16,
    sequence: u32,
    #[cfg(feature = "live")]
    live: Option<super::live::LiveChannel>,
}

#[cfg(feature = "live")]
type LiveRef<'a> = Option<&'a super::live::LiveServer>;
#[cfg(not(feature = "live"))]
type LiveRef<'a> = Option<std::convert::Infallible>;

/// The live server's channel for `topic`, if there is a server.
#[cfg(feature = "live")]
fn live_channel(
    path: &Path,
    live: LiveRef<'_>,
    topic: &str,
    encoding: &str,
    schema: &foxglove::Schema,
) -> Result<Option<super::live::LiveChannel>, LogError> {
    live.map(|server| server.channel(topic, encoding, schema.clone()))
        .transpose()
        .map_err(|message| LogError::Mcap {
            path: path.to_path_buf(),
            message,
        })
}

/// The writer thread's MCAP side: channels, a reused JSON buffer, counters.
struct RecordWriter {
    path: PathBuf,
    mcap: Writer<TailFile>,
    sample: Channel,
    iteration: Channel,
    timing: Channel,
    jitter: Channel,
    status: Channel,
    scene: Channel,
    tf: Channel,
    limits: Channel,
    scene_source: Option<SceneSource>,
    json: Vec<u8>,
    messages: u64,
    /// Messages handed to the live server for subscribed clients.
    live_published: u64,
    /// Whether there is a live server (its count goes into the summary).
    live: bool,
    last_log_time: u64,
    /// Unix time of the run's time 0, ns (added to every record's time).
    origin_ns: u64,
    /// Message bytes written since the last flush.
    unflushed_bytes: u64,
    /// Flush when that reaches this ([`LoggerOptions::chunk_size_bytes`]).
    flush_bytes: u64,
}

impl RecordWriter {
    fn new(
        path: &Path,
        sink: TailFile,
        options: &LoggerOptions,
        scene_source: Option<SceneSource>,
        live: LiveRef<'_>,
    ) -> Result<Self, LogError> {
        let err = |e: mcap::McapError| LogError::write(path, &e);
        let origin_ns = options
            .time_origin_unix_ns
            .unwrap_or_else(|| u64::try_from(unix_now().as_nanos()).unwrap_or(u64::MAX));
        let mut mcap = WriteOptions::new()
            .compression(options.compress.then_some(Compression::Lz4))
            // One thread: the machine's cores belong to the control loop and the simulation.
            .compression_threads(0)
            // Chunks close only when the writer flushes (timer or `chunk_size_bytes` of messages),
            // so every closed chunk is also on disk.
            .chunk_size(None)
            // Chunks are built in memory and reach the sink whole (see tail_file.rs).
            .disable_seeking(true)
            .profile("")
            .library(concat!("fourbar ", env!("CARGO_PKG_VERSION"), " (mcap-rs)"))
            .create(sink)
            .map_err(err)?;
        let no_meta = BTreeMap::new();
        let mut proto_channel = |topic: &str, schema: Option<foxglove::Schema>| {
            let schema = schema.ok_or_else(|| LogError::Mcap {
                path: path.to_path_buf(),
                message: format!("no protobuf schema for {topic}"),
            })?;
            let schema_id = mcap
                .add_schema(&schema.name, &schema.encoding, &schema.data)
                .map_err(err)?;
            let id = mcap
                .add_channel(schema_id, topic, "protobuf", &no_meta)
                .map_err(err)?;
            Ok::<_, LogError>(Channel {
                id,
                sequence: 0,
                #[cfg(feature = "live")]
                live: live_channel(path, live, topic, "protobuf", &schema)?,
            })
        };
        let sample = proto_channel(
            rec::TOPIC_SAMPLE,
            <SampleRecord as foxglove::Encode>::get_schema(),
        )?;
        let scene = proto_channel(
            scene::TOPIC_SCENE,
            <foxglove::schemas::SceneUpdate as foxglove::Encode>::get_schema(),
        )?;
        let tf = proto_channel(
            scene::TOPIC_TF,
            <foxglove::schemas::FrameTransforms as foxglove::Encode>::get_schema(),
        )?;
        let mut channel = |topic: &str, schema_name: &str, schema: &str| {
            let schema_id = mcap
                .add_schema(schema_name, "jsonschema", schema.as_bytes())
                .map_err(err)?;
            let id = mcap
                .add_channel(schema_id, topic, "json", &no_meta)
                .map_err(err)?;
            Ok::<_, LogError>(Channel {
                id,
                sequence: 0,
                #[cfg(feature = "live")]
                live: live_channel(
                    path,
                    live,
                    topic,
                    "json",
                    &foxglove::Schema::new(schema_name, "jsonschema", schema.as_bytes().to_vec()),
                )?,
            })
        };
        let iteration = channel(
            rec::TOPIC_ITERATION,
            &rec::schema_name::<rec::IterationRecord>(),
            &rec::json_schema::<rec::IterationRecord>(),
        )?;
        let timing = channel(
            rec::TOPIC_TIMING,
            &rec::schema_name::<rec::TimingRecord>(),
            &rec::json_schema::<rec::TimingRecord>(),
        )?;
        let jitter = channel(
            rec::TOPIC_JITTER,
            &rec::schema_name::<rec::JitterHistogram>(),
            &rec::json_schema::<rec::JitterHistogram>(),
        )?;
        let status = channel(
            rec::TOPIC_STATUS,
            &rec::schema_name::<rec::LogStatus>(),
            &rec::json_schema::<rec::LogStatus>(),
        )?;
        let limits = channel(
            scene::TOPIC_LIMITS,
            &rec::schema_name::<scene::TorqueLimits>(),
            &rec::json_schema::<scene::TorqueLimits>(),
        )?;
        Ok(Self {
            path: path.to_path_buf(),
            mcap,
            sample,
            iteration,
            timing,
            jitter,
            status,
            scene,
            tf,
            limits,
            scene_source,
            json: Vec::with_capacity(1024),
            messages: 0,
            live_published: 0,
            live: live.is_some(),
            last_log_time: origin_ns,
            unflushed_bytes: 0,
            flush_bytes: options.chunk_size_bytes.max(1),
            origin_ns,
        })
    }

    fn mcap_err(&self, e: &mcap::McapError) -> LogError {
        LogError::write(&self.path, e)
    }

    /// Stores the run description and configuration, then flushes so the file is complete.
    fn write_header(&mut self, config_toml: &str, run: &RunInfo) -> Result<(), LogError> {
        // A first status at the run's start, before the metadata closes the chunk holding the
        // channels: a chunk without a message records its start as log time 0 (1970), and
        // viewers that take the time range from the chunk index (Lichtblick) then refuse a
        // range of 56 years.
        self.write_status(&LogStatus::default())?;
        let now = unix_now();
        let mut meta = BTreeMap::new();
        for (k, v) in &run.fields {
            meta.insert(k.clone(), v.clone());
        }
        // Our own keys win over caller fields of the same name.
        meta.insert("fourbar_version".into(), env!("CARGO_PKG_VERSION").into());
        meta.insert("log_format".into(), rec::LOG_FORMAT_VERSION.to_string());
        meta.insert("command".into(), run.command.clone());
        meta.insert("started_unix_s".into(), now.as_secs().to_string());
        meta.insert("log_time_origin_ns".into(), self.origin_ns.to_string());
        meta.insert("config_toml".into(), config_toml.into());
        self.mcap
            .write_metadata(&Metadata {
                name: rec::METADATA_RUN.into(),
                metadata: meta,
            })
            .map_err(|e| self.mcap_err(&e))?;
        self.mcap
            .attach(&Attachment {
                log_time: self.origin_ns,
                create_time: u64::try_from(now.as_nanos()).unwrap_or(u64::MAX),
                name: rec::ATTACHMENT_CONFIG.into(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(config_toml.as_bytes()),
            })
            .map_err(|e| self.mcap_err(&e))?;
        self.flush()
    }

    /// Writes already encoded bytes in `self.json` on `which`'s channel.
    fn write_encoded(&mut self, which: Which, log_time: u64) -> Result<(), LogError> {
        let channel = match which {
            Which::Sample => &mut self.sample,
            Which::Iteration => &mut self.iteration,
            Which::Timing => &mut self.timing,
            Which::Jitter => &mut self.jitter,
            Which::Status => &mut self.status,
            Which::Scene => &mut self.scene,
            Which::Tf => &mut self.tf,
            Which::Limits => &mut self.limits,
        };
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time,
            publish_time: log_time,
        };
        channel.sequence = channel.sequence.wrapping_add(1);
        self.unflushed_bytes += self.json.len() as u64;
        self.mcap
            .write_to_known_channel(&header, &self.json)
            .map_err(|e| LogError::write(&self.path, &e))?;
        #[cfg(feature = "live")]
        if let Some(live) = &channel.live
            && live.publish(&self.json, log_time)
        {
            self.live_published += 1;
        }
        if !matches!(
            which,
            Which::Status | Which::Scene | Which::Tf | Which::Limits
        ) {
            self.messages += 1;
        }
        self.last_log_time = self.last_log_time.max(log_time);
        Ok(())
    }

    fn write_proto<T: foxglove::Encode>(
        &mut self,
        which: Which,
        log_time: u64,
        value: &T,
    ) -> Result<(), LogError> {
        self.json.clear();
        value.encode(&mut self.json).map_err(|e| LogError::Mcap {
            path: self.path.clone(),
            message: format!("cannot encode a record as protobuf: {e}"),
        })?;
        self.write_encoded(which, log_time)
    }

    /// The sample in protobuf and, every `every_samples` samples, the scene drawn from it.
    fn write_sample(&mut self, r: &SampleRecord) -> Result<(), LogError> {
        let log_time = self.origin_ns.saturating_add(log_time_ns(r.t_s));
        self.write_proto(Which::Sample, log_time, r)?;
        let Some(src) = &self.scene_source else {
            return Ok(());
        };
        if r.sample % src.every_samples.max(1) != 0 {
            return Ok(());
        }
        let Some(measured) = (src.kinematics)(r.measured_rad) else {
            return Ok(());
        };
        let desired = (src.kinematics)(r.desired_rad);
        let update = scene::scene_update(
            log_time,
            &measured,
            desired.as_ref(),
            r.tau_link_nm,
            src.torque_limit_nm,
        );
        let limit = src.torque_limit_nm;
        self.write_proto(Which::Tf, log_time, &scene::frame_transforms(log_time))?;
        self.write_proto(Which::Scene, log_time, &update)?;
        let limits = scene::TorqueLimits {
            t_s: r.t_s,
            tau_link_max_nm: limit,
            tau_link_min_nm: -limit,
        };
        self.write_json(Which::Limits, log_time, &limits)
    }

    fn write_json<T: Serialize>(
        &mut self,
        which: Which,
        log_time: u64,
        value: &T,
    ) -> Result<(), LogError> {
        self.json.clear();
        serde_json::to_writer(&mut self.json, value).map_err(|e| LogError::Mcap {
            path: self.path.clone(),
            message: format!("cannot encode a record as JSON: {e}"),
        })?;
        self.write_encoded(which, log_time)
    }

    fn write_record(&mut self, record: &LogRecord) -> Result<(), LogError> {
        let o = self.origin_ns;
        match record {
            LogRecord::Sample(r) => self.write_sample(r),
            LogRecord::Iteration(r) => {
                self.write_json(Which::Iteration, o.saturating_add(log_time_ns(r.t_s)), r)
            }
            LogRecord::Timing(r) => self.write_json(Which::Timing, o.saturating_add(r.t_ns), r),
            LogRecord::Jitter(r) => self.write_json(Which::Jitter, o.saturating_add(r.t_ns), r),
        }
    }

    fn write_status(&mut self, status: &LogStatus) -> Result<(), LogError> {
        self.write_json(Which::Status, self.last_log_time, status)
    }

    /// Closes the current chunk and makes the file complete on disk.
    fn flush(&mut self) -> Result<(), LogError> {
        self.unflushed_bytes = 0;
        self.mcap.flush().map_err(|e| self.mcap_err(&e))
    }

    fn finish(
        mut self,
        dropped: u64,
        wall_s: f64,
        extra: Vec<Metadata>,
    ) -> Result<LogStats, LogError> {
        for m in &extra {
            self.mcap.write_metadata(m).map_err(|e| self.mcap_err(&e))?;
        }
        let mut meta = BTreeMap::new();
        meta.insert("messages".into(), self.messages.to_string());
        meta.insert("dropped".into(), dropped.to_string());
        meta.insert("wall_s".into(), format!("{wall_s:.3}"));
        if self.live {
            meta.insert("live_published".into(), self.live_published.to_string());
        }
        meta.insert("finished_unix_s".into(), unix_now().as_secs().to_string());
        self.mcap
            .write_metadata(&Metadata {
                name: rec::METADATA_SUMMARY.into(),
                metadata: meta,
            })
            .map_err(|e| self.mcap_err(&e))?;
        self.mcap.finish().map_err(|e| self.mcap_err(&e))?;
        let sink = self.mcap.into_inner();
        let bytes = sink
            .close()
            .map_err(|e| LogError::io(&self.path, "write", &e))?;
        Ok(LogStats {
            messages: self.messages,
            dropped,
            bytes,
            wall_s,
            live_published: self.live_published,
        })
    }
}

#[derive(Clone, Copy)]
enum Which {
    Sample,
    Iteration,
    Timing,
    Jitter,
    Status,
    Scene,
    Tf,
    Limits,
}

/// Runs [`drain_loop`]; when writing fails, asks the run to stop (as Ctrl-C does, see
/// [`super::request_stop`]) so that it ends soon with the error instead of computing on
/// without a log. The file keeps the last complete end written before the failure.
fn writer_loop(
    w: RecordWriter,
    queue: Consumer<LogRecord>,
    shared: &Shared,
    options: LoggerOptions,
    started: Instant,
) -> Result<LogStats, LogError> {
    let result = drain_loop(w, queue, shared, options, started);
    if result.is_err() {
        shared.stop.store(true, Ordering::Release);
        super::request_stop();
    }
    result
}

/// Drains the queue, flushes on the timer, finishes when told to stop and the queue is empty.
fn drain_loop(
    mut w: RecordWriter,
    mut queue: Consumer<LogRecord>,
    shared: &Shared,
    options: LoggerOptions,
    started: Instant,
) -> Result<LogStats, LogError> {
    // Idle wait: short enough that a 1 kHz producer refills at most a few slots meanwhile.
    const IDLE: Duration = Duration::from_millis(2);
    let status = |w: &RecordWriter, queue: &Consumer<LogRecord>| LogStatus {
        wall_s: started.elapsed().as_secs_f64(),
        written: w.messages,
        dropped: shared.dropped.load(Ordering::Relaxed),
        queued: queue.slots() as u64,
    };
    let mut next_flush = Instant::now() + options.flush_period;
    loop {
        // Read the stop flag before draining: everything queued before it was set is written.
        let stopping = shared.stop.load(Ordering::Acquire);
        let mut drained = 0_u32;
        while let Ok(record) = queue.pop() {
            w.write_record(&record)?;
            drained += 1;
            // A chunk's worth written: close it and put it on disk now, so that what a full disk
            // or a kill loses is at most one chunk, however fast the records come (offline, a
            // flush period's worth can be tens of MB).
            if w.unflushed_bytes >= w.flush_bytes {
                w.write_status(&status(&w, &queue))?;
                w.flush()?;
            }
            // Under a flood, still flush on time.
            if drained % 1024 == 0 && Instant::now() >= next_flush {
                break;
            }
        }
        let now = Instant::now();
        if stopping && queue.is_empty() {
            break;
        }
        if now >= next_flush {
            w.write_status(&status(&w, &queue))?;
            w.flush()?;
            next_flush = now + options.flush_period;
        }
        if drained == 0 {
            thread::park_timeout(IDLE.min(next_flush.saturating_duration_since(now)));
        }
    }
    w.write_status(&status(&w, &queue))?;
    let wall_s = started.elapsed().as_secs_f64();
    let extra = shared
        .extra
        .lock()
        .map(|mut e| std::mem::take(&mut *e))
        .unwrap_or_default();
    w.finish(shared.dropped.load(Ordering::Relaxed), wall_s, extra)
}
