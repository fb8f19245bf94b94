//! The records a run logs, their MCAP topics and their JSON schemas.
//!
//! Every record is a small `Copy` struct without heap data, so the control loop can hand one to
//! the lock-free queue without allocating. The writer thread turns each into one JSON message on
//! its topic; the JSON schemas derived from the types ([`json_schema`]) let Foxglove list and
//! plot every numeric field (`/fourbar/iteration.rms_rad`, say).
//!
//! Times: `t_s` is the time since the start of the run in seconds (simulated time in an offline
//! run, loop time in a real-time run); the message's MCAP `log_time` is the run's start as Unix
//! time (metadata `log_time_origin_ns`) plus `t_s`, in nanoseconds, so that logs of one day sort
//! and align in a viewer. `t_s` must not decrease on a topic.

use schemars::JsonSchema;
use schemars::generate::SchemaSettings;
use serde::{Deserialize, Deserializer, Serialize};

/// Topic of [`SampleRecord`] messages: one per controller sample.
pub const TOPIC_SAMPLE: &str = "/fourbar/sample";
/// Topic of [`IterationRecord`] messages: one per learning iteration (cycle).
pub const TOPIC_ITERATION: &str = "/fourbar/iteration";
/// Topic of [`TimingRecord`] messages: one per real-time loop cycle.
pub const TOPIC_TIMING: &str = "/fourbar/timing";
/// Topic of [`JitterHistogram`] messages: wake-latency histograms of the real-time loop.
pub const TOPIC_JITTER: &str = "/fourbar/jitter";
/// Topic of [`LogStatus`] messages, written by the logger itself at every flush.
pub const TOPIC_STATUS: &str = "/fourbar/log_status";

/// Name of the MCAP metadata record that describes the run (version, command, the TOML text).
pub const METADATA_RUN: &str = "fourbar.run";
/// Name of the MCAP metadata record written by a clean finish (message and drop counts).
pub const METADATA_SUMMARY: &str = "fourbar.summary";
/// Name of the MCAP metadata record of a real-time run's end (`fourbar run`): `outcome`
/// (`completed`, `stopped`, `interrupted`, `failed`), `reason` (why it stopped, empty when it
/// completed), `drive_safe`, `drive_report` (the drive's stop sequence and counters, as
/// printed) and `cycles`/`stale_cycles`/`overruns` of the loop.
pub const METADATA_STOP: &str = "fourbar.stop";
/// Name of the attachment holding the run's configuration file verbatim.
pub const ATTACHMENT_CONFIG: &str = "config.toml";
/// Version of the layout described in this module; stored in [`METADATA_RUN`] as `log_format`.
/// Format 2 writes [`SampleRecord`] in protobuf and adds the 3D scene; format 1 (all JSON) is
/// still read.
pub const LOG_FORMAT_VERSION: u32 = 2;
/// The oldest log format this version reads.
pub const OLDEST_LOG_FORMAT: u32 = 1;

/// Accepts `null` (how JSON spells a non-finite number) as NaN, so a log that recorded a NaN
/// still reads back.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// One controller sample: the reference chain, the measurement and every computed-torque term.
///
/// Written as protobuf (schema `samplerecord.SampleRecord`, fields numbered 1… in the order
/// below, from the `foxglove::Encode` derive); JSON in logs of format 1.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema, foxglove::Encode,
)]
pub struct SampleRecord {
    /// Time since the start of the run, s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub t_s: f64,
    /// Learning iteration (cycle) number, starting at 1.
    pub iteration: u32,
    /// Sample index inside the cycle, starting at 0.
    pub sample: u32,
    /// Desired crank angle θ1 from the trajectory, rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub desired_rad: f64,
    /// Desired crank velocity, rad/s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub desired_vel_rad_s: f64,
    /// Reference handed to computed torque (desired plus the learned correction in the serial
    /// structure), rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub reference_rad: f64,
    /// Measured crank angle, rad (on a cycle whose reply came late: the state the controller
    /// predicted from the last fresh measurement and used).
    #[serde(deserialize_with = "f64_or_nan")]
    pub measured_rad: f64,
    /// Measured crank velocity, rad/s (late reply: predicted, as the angle).
    #[serde(deserialize_with = "f64_or_nan")]
    pub measured_vel_rad_s: f64,
    /// Tracking error desired − measured, rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub error_rad: f64,
    /// Commanded link-side torque after saturation, N·m.
    #[serde(deserialize_with = "f64_or_nan")]
    pub tau_link_nm: f64,
    /// Commanded motor-side torque (link torque over the transmission ratio), N·m.
    #[serde(deserialize_with = "f64_or_nan")]
    pub tau_motor_nm: f64,
    /// Learned correction at this sample (rad in the serial structure, N·m in the parallel one).
    #[serde(deserialize_with = "f64_or_nan")]
    pub correction: f64,
    /// Computed-torque acceleration feedforward, rad/s².
    #[serde(deserialize_with = "f64_or_nan")]
    pub acc_ff_rad_s2: f64,
    /// Proportional term of the outer PID loop, rad/s².
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_rad_s2: f64,
    /// Integral term, rad/s².
    #[serde(deserialize_with = "f64_or_nan")]
    pub i_rad_s2: f64,
    /// Derivative term, rad/s².
    #[serde(deserialize_with = "f64_or_nan")]
    pub d_rad_s2: f64,
    /// Commanded acceleration u = feedforward + P + I + D, rad/s².
    #[serde(deserialize_with = "f64_or_nan")]
    pub u_rad_s2: f64,
    /// Whether the torque hit the motor's limit at this sample.
    pub saturated: bool,
}

/// What the convergence watchdog did at the end of an iteration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WatchdogEvent {
    /// Nothing: learning goes on.
    #[default]
    None,
    /// Growth of the error was detected; no action taken yet.
    Growth,
    /// Learning was frozen: the correction is kept but no longer updated.
    Frozen,
    /// The correction was rolled back to the best one seen.
    RolledBack,
}

impl WatchdogEvent {
    /// The name used in the JSON messages and in reports.
    pub const fn as_str(self) -> &'static str {
        match self {
            WatchdogEvent::None => "none",
            WatchdogEvent::Growth => "growth",
            WatchdogEvent::Frozen => "frozen",
            WatchdogEvent::RolledBack => "rolled_back",
        }
    }
}

/// Metrics of one learning iteration (thesis eq 5.1 for the RMS).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct IterationRecord {
    /// Time at the end of the iteration since the start of the run, s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub t_s: f64,
    /// Iteration number, starting at 1.
    pub iteration: u32,
    /// RMS of the tracking error over the cycle, rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub rms_rad: f64,
    /// Largest absolute tracking error over the cycle, rad.
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_abs_rad: f64,
    /// RMS divided by the first iteration's RMS.
    #[serde(deserialize_with = "f64_or_nan")]
    pub rms_ratio: f64,
    /// Max |e| divided by the first iteration's max |e|.
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_ratio: f64,
    /// What the convergence watchdog did after this iteration.
    pub watchdog_event: WatchdogEvent,
}

/// Timing of one real-time loop cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct TimingRecord {
    /// Time since the start of the loop, ns (the message's log time).
    pub t_ns: u64,
    /// Cycle counter, starting at 0.
    pub cycle: u64,
    /// Wake-up time minus the scheduled wake-up time, ns (negative: woke early).
    pub wake_latency_ns: i64,
    /// Time spent computing the cycle (receive, control step, send), ns.
    pub compute_ns: u64,
    /// Whether the cycle missed its deadline.
    pub overrun: bool,
    /// How many periods old the drive's measurement was (0: this cycle's frame's; k: a late
    /// or lost reply, the controller got it predicted k periods forward). Logs written before
    /// the field existed read as 0.
    #[serde(default)]
    pub measurement_age_cycles: u32,
    /// With distributed clocks: how long after the drive's SYNC0 pulse this cycle's frame
    /// passed it, ns (steady when the loop follows the drive's clock). Left out of the message
    /// without them (not `null`: viewers that compile the schema to a typed decoder refuse a
    /// nullable type); logs written before the field existed read as `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "u64")]
    pub sync0_offset_ns: Option<u64>,
    /// On a cycle's last sample: how long the between-cycle learning update that followed
    /// this step took on the control thread, ns; absent on every other sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "u64")]
    pub learning_update_ns: Option<u64>,
    /// On a cycle's last sample: whether that update ended after the next step's deadline
    /// (the next step then ran late by the excess, seen as its wake latency); absent on every
    /// other sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "bool")]
    pub learning_update_late: Option<bool>,
}

/// Number of buckets in a [`JitterHistogram`].
pub const JITTER_BUCKETS: usize = 32;

/// Histogram of the real-time loop's wake latency over a span of cycles.
///
/// Bucket `k` counts cycles with `k·bucket_width_ns <= latency < (k+1)·bucket_width_ns`; negative
/// latencies count in bucket 0, latencies past the last bucket in `overflow`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct JitterHistogram {
    /// Time since the start of the loop at the end of the span, ns (the message's log time).
    pub t_ns: u64,
    /// Cycles counted.
    pub cycles: u64,
    /// Width of each bucket, ns.
    pub bucket_width_ns: u32,
    /// Counts per bucket.
    pub counts: [u32; JITTER_BUCKETS],
    /// Cycles whose latency was past the last bucket.
    pub overflow: u32,
    /// Smallest latency seen, ns.
    pub min_latency_ns: i64,
    /// Largest latency seen, ns.
    pub max_latency_ns: i64,
}

impl JitterHistogram {
    /// An empty histogram with the given bucket width (ns, at least 1).
    pub const fn new(bucket_width_ns: u32) -> Self {
        Self {
            t_ns: 0,
            cycles: 0,
            bucket_width_ns: if bucket_width_ns == 0 {
                1
            } else {
                bucket_width_ns
            },
            counts: [0; JITTER_BUCKETS],
            overflow: 0,
            min_latency_ns: i64::MAX,
            max_latency_ns: i64::MIN,
        }
    }

    /// Counts one cycle's wake latency (ns). Constant time, no allocation.
    pub fn record(&mut self, latency_ns: i64) {
        self.cycles += 1;
        self.min_latency_ns = self.min_latency_ns.min(latency_ns);
        self.max_latency_ns = self.max_latency_ns.max(latency_ns);
        let k = latency_ns.max(0) as u64 / u64::from(self.bucket_width_ns.max(1));
        match usize::try_from(k) {
            Ok(k) if k < JITTER_BUCKETS => self.counts[k] = self.counts[k].saturating_add(1),
            _ => self.overflow = self.overflow.saturating_add(1),
        }
    }
}

/// Written by the logger at every flush so that even a killed run tells how much it lost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LogStatus {
    /// Wall-clock time since the logger started, s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_s: f64,
    /// Records written so far (status messages not counted).
    pub written: u64,
    /// Records dropped so far because the queue was full.
    pub dropped: u64,
    /// Records waiting in the queue when this status was written.
    pub queued: u64,
}

/// Any record the control loop can send to the logger.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LogRecord {
    /// A controller sample.
    Sample(SampleRecord),
    /// Metrics at the end of an iteration.
    Iteration(IterationRecord),
    /// Timing of a real-time cycle.
    Timing(TimingRecord),
    /// A wake-latency histogram.
    Jitter(JitterHistogram),
}

impl From<SampleRecord> for LogRecord {
    fn from(r: SampleRecord) -> Self {
        LogRecord::Sample(r)
    }
}
impl From<IterationRecord> for LogRecord {
    fn from(r: IterationRecord) -> Self {
        LogRecord::Iteration(r)
    }
}
impl From<TimingRecord> for LogRecord {
    fn from(r: TimingRecord) -> Self {
        LogRecord::Timing(r)
    }
}
impl From<JitterHistogram> for LogRecord {
    fn from(r: JitterHistogram) -> Self {
        LogRecord::Jitter(r)
    }
}

/// The name of a record type's schema in the log: `fourbar.` and the type's name
/// (`fourbar.IterationRecord`).
#[must_use]
pub fn schema_name<T: JsonSchema>() -> String {
    format!("fourbar.{}", T::schema_name())
}

/// The JSON schema (draft 2020-12, schema encoding `jsonschema`) of a record type, derived from
/// the type and its doc comments, so that schema and message cannot disagree. Sub-schemas are
/// inlined and a unit-only enum is a string `enum`; no field has a nullable type (viewers that
/// compile the schema to a typed decoder refuse them): an absent value is left out.
#[must_use]
pub fn json_schema<T: JsonSchema>() -> String {
    // The schema of what is written (a field read with a default for older logs is still
    // always written, so required).
    let mut schema = SchemaSettings::draft2020_12()
        .for_serialize()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
        .into_root_schema_for::<T>()
        .to_value();
    simplify_enums(&mut schema);
    if let Some(object) = schema.as_object_mut() {
        object.insert("title".to_owned(), schema_name::<T>().into());
    }
    serde_json::to_string_pretty(&schema).unwrap_or_default()
}

/// Replaces every `oneOf` of string constants (a unit-only enum with documented variants) by
/// `"type": "string", "enum": [...]`, the form viewers list as a string field.
fn simplify_enums(schema: &mut serde_json::Value) {
    use serde_json::Value;
    match schema {
        Value::Object(object) => {
            let names: Option<Vec<Value>> =
                object
                    .get("oneOf")
                    .and_then(Value::as_array)
                    .and_then(|alts| {
                        alts.iter()
                            .map(|a| a.get("const").filter(|c| c.is_string()).cloned())
                            .collect()
                    });
            if let Some(names) = names {
                object.remove("oneOf");
                object.insert("type".to_owned(), "string".into());
                object.insert("enum".to_owned(), names.into());
            }
            object.values_mut().for_each(simplify_enums);
        }
        Value::Array(items) => items.iter_mut().for_each(simplify_enums),
        _ => {}
    }
}
