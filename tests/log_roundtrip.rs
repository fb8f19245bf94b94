//! Run-log writer and reader: exact round trips, drop counting, files that are complete while
//! being written, and damaged files that give errors instead of panics.
#![allow(missing_docs)]
#![cfg(test)]

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use fourbar::log::read::{ReadOptions, parse_log, read_log};
use fourbar::log::records::{self, JITTER_BUCKETS};
use fourbar::log::scene::TorqueLimits;
use fourbar::log::{
    IterationRecord, JitterHistogram, LogError, Logger, LoggerOptions, RunInfo, SampleRecord,
    TimingRecord, WatchdogEvent,
};

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fourbar-log-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A small deterministic generator (64-bit LCG, Knuth's MMIX constants) so the values cover
/// signs and magnitudes without a dependency.
struct Lcg(u64);
impl Lcg {
    fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let unit = (self.0 >> 11) as f64 / (1_u64 << 53) as f64; // [0, 1)
        let exponent = ((self.0 >> 3) % 40) as i32 - 20; // 1e-20 .. 1e19
        (unit - 0.5) * 10_f64.powi(exponent)
    }
}

fn random_sample(g: &mut Lcg, k: u32) -> SampleRecord {
    SampleRecord {
        t_s: f64::from(k) * 1e-3,
        iteration: k / 1000 + 1,
        sample: k % 1000,
        desired_rad: g.next_f64(),
        desired_vel_rad_s: g.next_f64(),
        reference_rad: g.next_f64(),
        measured_rad: g.next_f64(),
        measured_vel_rad_s: g.next_f64(),
        error_rad: g.next_f64(),
        tau_link_nm: g.next_f64(),
        tau_motor_nm: g.next_f64(),
        correction: g.next_f64(),
        acc_ff_rad_s2: g.next_f64(),
        p_rad_s2: g.next_f64(),
        i_rad_s2: g.next_f64(),
        d_rad_s2: -0.0,
        // Edge cases of float printing: the smallest subnormal and the largest finite value.
        u_rad_s2: if k % 2 == 0 { 5e-324 } else { f64::MAX },
        saturated: k % 3 == 0,
    }
}

const CONFIG: &str = "# test\nseed = 7\n[robot]\nm1_kg = 1.25\n[ilc]\nlaw = \"pd\"\n";

#[test]
fn round_trip_exact_values() {
    let path = temp_path("round_trip.mcap");
    let (logger, mut tx) = Logger::create(
        &path,
        CONFIG,
        &RunInfo::new("simulate --k 3").with("seed", "7"),
    )
    .unwrap();
    let mut g = Lcg(42);
    let samples: Vec<SampleRecord> = (0..2500).map(|k| random_sample(&mut g, k)).collect();
    let iterations: Vec<IterationRecord> = (1..=3)
        .map(|n| IterationRecord {
            t_s: f64::from(n),
            iteration: n,
            rms_rad: g.next_f64().abs(),
            max_abs_rad: g.next_f64().abs(),
            rms_ratio: g.next_f64(),
            max_ratio: g.next_f64(),
            watchdog_event: [
                WatchdogEvent::None,
                WatchdogEvent::Frozen,
                WatchdogEvent::RolledBack,
            ][n as usize - 1],
        })
        .collect();
    let timing: Vec<TimingRecord> = (0..10)
        .map(|c| TimingRecord {
            t_ns: c * 1_000_000,
            cycle: c,
            wake_latency_ns: 5_000 - c as i64 * 1_000,
            compute_ns: 20_000 + c,
            overrun: c == 7,
            measurement_age_cycles: u32::from(c == 8),
            // Present in DC mode only: both forms must survive the round trip.
            sync0_offset_ns: (c % 2 == 0).then_some(250_000 + c),
            learning_update_ns: (c == 9).then_some(180_000),
            learning_update_late: (c == 9).then_some(false),
        })
        .collect();
    let mut hist = JitterHistogram::new(1_000);
    for t in &timing {
        hist.record(t.wake_latency_ns);
    }
    hist.t_ns = 9_000_000;
    // Queue capacity is 16 384, more than we send: nothing may be dropped.
    for (k, s) in samples.iter().enumerate() {
        assert!(tx.send(*s));
        if (k + 1) % 1000 == 0 {
            assert!(tx.send(iterations[k / 1000]));
        }
    }
    assert!(tx.send(iterations[2]));
    for t in &timing {
        assert!(tx.send(*t));
    }
    assert!(tx.send(hist));
    let stats = logger.finish().unwrap();
    assert_eq!(stats.dropped, 0);
    assert_eq!(
        stats.bytes,
        std::fs::metadata(&path).unwrap().len(),
        "reported size is the file's size"
    );

    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(log.finished);
    assert_eq!(log.truncated, None);
    assert_eq!(log.samples, samples);
    assert_eq!(log.iterations, iterations);
    assert_eq!(log.timing, timing);
    assert_eq!(log.jitter, vec![hist]);
    assert_eq!(log.config_toml.as_deref(), Some(CONFIG));
    assert_eq!(log.run["command"], "simulate --k 3");
    assert_eq!(log.run["seed"], "7");
    assert_eq!(log.run["config_toml"], CONFIG);
    assert_eq!(log.run["log_format"], "2");
    assert_eq!(log.dropped(), Some(0));
    let data_messages = 2500 + 3 + 10 + 1;
    let status = log.message_counts[records::TOPIC_STATUS];
    assert!(status >= 1, "the final status is always written");
    assert_eq!(stats.messages, data_messages);
    assert_eq!(
        log.summary.as_ref().unwrap()["messages"],
        data_messages.to_string()
    );

    // The histogram as counted by hand: latencies 5000, 4000, ..., -4000 ns in 1000-ns buckets:
    // negatives and 0 in bucket 0 (5 of them: -4000..0), then one each in buckets 1..5.
    let mut expected_counts = [0_u32; JITTER_BUCKETS];
    expected_counts[0] = 5;
    expected_counts[1..=5].fill(1);
    assert_eq!(hist.counts, expected_counts);
    assert_eq!((hist.min_latency_ns, hist.max_latency_ns), (-4000, 5000));

    // An independent reader: the mcap crate's strict, indexed view of the same file.
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished log has a summary");
    let stats_rec = summary.stats.expect("statistics record");
    assert_eq!(stats_rec.message_count, data_messages + status);
    // The five record topics, the (here empty) scene, its frame tree and the torque limits.
    assert_eq!(stats_rec.channel_count, 8);
    let mut topics = BTreeSet::new();
    let mut n = 0_u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        if m.channel.topic == "/fourbar/sample" {
            assert_eq!(m.channel.message_encoding, "protobuf");
            assert_eq!(schema.encoding, "protobuf");
        } else {
            assert_eq!(m.channel.message_encoding, "json");
            assert_eq!(schema.encoding, "jsonschema");
        }
        topics.insert(m.channel.topic.clone());
        n += 1;
    }
    assert_eq!(n, data_messages + status);
    assert_eq!(
        topics,
        [
            "/fourbar/iteration",
            "/fourbar/jitter",
            "/fourbar/log_status",
            "/fourbar/sample",
            "/fourbar/timing"
        ]
        .into_iter()
        .map(String::from)
        .collect()
    );
}

#[test]
fn non_finite_values_read_back_as_nan() {
    let path = temp_path("nan.mcap");
    let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("nan")).unwrap();
    tx.send(SampleRecord {
        error_rad: f64::NAN,
        tau_link_nm: f64::INFINITY,
        ..SampleRecord::default()
    });
    logger.finish().unwrap();
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(log.samples[0].error_rad.is_nan());
    // Samples are protobuf doubles: an infinity stays one.
    assert_eq!(log.samples[0].tau_link_nm, f64::INFINITY);
    assert_eq!(log.samples[0].measured_rad, 0.0);
}

#[test]
fn full_queue_drops_and_counts() {
    let path = temp_path("drops.mcap");
    let options = LoggerOptions {
        queue_capacity: 4,
        ..LoggerOptions::default()
    };
    let (logger, mut tx) = Logger::create_with(&path, "", &RunInfo::new("drops"), options).unwrap();
    // Pushing takes nanoseconds, formatting and writing a message about a microsecond: a
    // 4-slot queue cannot keep up with 20 000 back-to-back pushes.
    let total = 20_000_u32;
    let mut accepted = 0_u64;
    for k in 0..total {
        if tx.send(SampleRecord {
            t_s: f64::from(k) * 1e-3,
            sample: k,
            ..SampleRecord::default()
        }) {
            accepted += 1;
        }
    }
    let dropped = tx.dropped();
    assert_eq!(accepted + dropped, u64::from(total));
    assert!(dropped > 0, "a 4-slot queue must overflow");
    assert_eq!(logger.dropped(), dropped);
    let stats = logger.finish().unwrap();
    assert_eq!(stats.dropped, dropped);
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert_eq!(log.samples.len() as u64, accepted);
    assert_eq!(log.dropped(), Some(dropped));
    assert_eq!(log.last_status.unwrap().dropped, dropped);
    // What got through is in order.
    assert!(log.samples.windows(2).all(|w| w[0].sample < w[1].sample));

    // With waiting sends nothing is lost, even through the tiny queue.
    let path = temp_path("wait.mcap");
    let (logger, mut tx) = Logger::create_with(&path, "", &RunInfo::new("wait"), options).unwrap();
    for k in 0..2000_u32 {
        assert!(tx.send_wait(SampleRecord {
            sample: k,
            ..SampleRecord::default()
        }));
    }
    assert_eq!(logger.finish().unwrap().dropped, 0);
    assert_eq!(
        read_log(&path, &ReadOptions::default())
            .unwrap()
            .samples
            .len(),
        2000
    );
}

#[test]
fn file_is_complete_while_being_written() {
    let path = temp_path("live.mcap");
    let options = LoggerOptions {
        flush_period: Duration::from_millis(100),
        ..LoggerOptions::default()
    };
    let (logger, mut tx) =
        Logger::create_with(&path, CONFIG, &RunInfo::new("live"), options).unwrap();
    // Right after create: configuration and the first logger status only, and already a valid
    // file.
    let bytes = std::fs::read(&path).unwrap();
    let first: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert_eq!(first, [records::TOPIC_STATUS]);
    let early = parse_log(&path, &bytes, &ReadOptions::default()).unwrap();
    assert_eq!(early.config_toml.as_deref(), Some(CONFIG));
    assert!(!early.finished);

    for k in 0..500_u32 {
        tx.send(SampleRecord {
            t_s: f64::from(k) * 1e-3,
            sample: k,
            ..SampleRecord::default()
        });
    }
    // Several flush periods later the records are on disk and the strict reader (end magic
    // required, every record checked) accepts the file.
    std::thread::sleep(Duration::from_millis(600));
    let bytes = std::fs::read(&path).unwrap();
    let strict: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let samples = strict
        .iter()
        .filter(|m| m.channel.topic == records::TOPIC_SAMPLE)
        .count();
    assert_eq!(samples, 500);
    let live = parse_log(&path, &bytes, &ReadOptions::default()).unwrap();
    assert_eq!(live.samples.len(), 500);
    assert!(!live.finished);
    assert_eq!(live.truncated, None);
    assert_eq!(live.samples[499].sample, 499);
    logger.finish().unwrap();
}

#[test]
fn dropping_the_logger_still_finishes_the_file() {
    let path = temp_path("dropped_logger.mcap");
    {
        let (_logger, mut tx) = Logger::create(&path, "", &RunInfo::new("drop")).unwrap();
        tx.send(IterationRecord {
            iteration: 1,
            ..IterationRecord::default()
        });
    }
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert!(log.finished);
    assert_eq!(log.iterations.len(), 1);
}

/// Every `type` anywhere in `schema` (properties, items, nested objects), with its path.
fn types_in(schema: &serde_json::Value, path: &str, out: &mut Vec<(String, serde_json::Value)>) {
    match schema {
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                if k == "type" {
                    out.push((path.to_owned(), v.clone()));
                } else {
                    types_in(v, &format!("{path}/{k}"), out);
                }
            }
        }
        serde_json::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                types_in(v, &format!("{path}/{i}"), out);
            }
        }
        _ => {}
    }
}

#[test]
fn no_schema_has_a_list_of_types_or_null() {
    // Lichtblick compiles a channel's JSON schema to a typed decoder and drops the channel
    // when a type is a list (a nullable ["integer", "null"]) or "null": every schema the log
    // writes must use single types only, nested ones included.
    let schemas = [
        records::json_schema::<SampleRecord>(),
        records::json_schema::<IterationRecord>(),
        records::json_schema::<TimingRecord>(),
        records::json_schema::<JitterHistogram>(),
        records::json_schema::<fourbar::log::LogStatus>(),
        records::json_schema::<TorqueLimits>(),
    ];
    for text in &schemas {
        let schema: serde_json::Value = serde_json::from_str(text).unwrap();
        let mut types = Vec::new();
        types_in(&schema, "", &mut types);
        assert!(types.len() > 3, "{text}");
        for (path, ty) in types {
            assert!(
                ty.as_str().is_some_and(|t| t != "null"),
                "{} at {path}: type {ty} is not one non-null type",
                schema["title"]
            );
        }
    }
    // The walk itself finds a nullable type where there is one.
    let nullable =
        serde_json::json!({"properties": {"x": {"items": {"type": ["integer", "null"]}}}});
    let mut types = Vec::new();
    types_in(&nullable, "", &mut types);
    assert_eq!(
        types,
        [(
            "/properties/x/items".to_owned(),
            serde_json::json!(["integer", "null"])
        )]
    );
}

#[test]
fn schemas_list_exactly_the_serialized_fields() {
    fn keys_of(v: &serde_json::Value) -> BTreeSet<String> {
        v.as_object().unwrap().keys().cloned().collect()
    }
    // (schema, a record with every optional field present, the default record)
    let timing_full = TimingRecord {
        sync0_offset_ns: Some(1),
        learning_update_ns: Some(1),
        learning_update_late: Some(true),
        ..TimingRecord::default()
    };
    let limits = TorqueLimits {
        t_s: 0.0,
        tau_link_max_nm: 0.5,
        tau_link_min_nm: -0.5,
    };
    let cases = [
        (
            records::json_schema::<SampleRecord>(),
            serde_json::to_value(SampleRecord::default()).unwrap(),
            serde_json::to_value(SampleRecord::default()).unwrap(),
        ),
        (
            records::json_schema::<IterationRecord>(),
            serde_json::to_value(IterationRecord::default()).unwrap(),
            serde_json::to_value(IterationRecord::default()).unwrap(),
        ),
        (
            records::json_schema::<TimingRecord>(),
            serde_json::to_value(timing_full).unwrap(),
            serde_json::to_value(TimingRecord::default()).unwrap(),
        ),
        (
            records::json_schema::<JitterHistogram>(),
            serde_json::to_value(JitterHistogram::new(1)).unwrap(),
            serde_json::to_value(JitterHistogram::new(1)).unwrap(),
        ),
        (
            records::json_schema::<fourbar::log::LogStatus>(),
            serde_json::to_value(fourbar::log::LogStatus::default()).unwrap(),
            serde_json::to_value(fourbar::log::LogStatus::default()).unwrap(),
        ),
        (
            records::json_schema::<TorqueLimits>(),
            serde_json::to_value(limits).unwrap(),
            serde_json::to_value(limits).unwrap(),
        ),
    ];
    for (schema, value, minimal) in cases {
        let schema: serde_json::Value = serde_json::from_str(&schema).unwrap();
        let fields = keys_of(&value);
        assert_eq!(
            keys_of(&schema["properties"]),
            fields,
            "{}",
            schema["title"]
        );
        let required: BTreeSet<String> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        // An absent optional field is left out of the message, so it is not required.
        assert_eq!(required, keys_of(&minimal), "{}", schema["title"]);
        // Type of each field as serialized matches the schema's type, and it is one type:
        // viewers that compile the schema (Lichtblick, Foxglove) refuse a list of types such
        // as a nullable ["integer", "null"] and drop the whole channel.
        for (name, v) in value.as_object().unwrap() {
            let ty = schema["properties"][name]["type"]
                .as_str()
                .unwrap_or_else(|| panic!("{} field {name}: not one type", schema["title"]));
            let ok = match ty {
                "number" => v.is_number(),
                "integer" => v.is_i64() || v.is_u64(),
                "boolean" => v.is_boolean(),
                "string" => v.is_string(),
                "array" => v.is_array(),
                _ => false,
            };
            assert!(ok, "{} field {name}: {v} is not {ty}", schema["title"]);
        }
    }
}

fn good_log_bytes() -> (PathBuf, Vec<u8>) {
    let path = temp_path("good_for_damage.mcap");
    let (logger, mut tx) = Logger::create(&path, CONFIG, &RunInfo::new("damage")).unwrap();
    let mut g = Lcg(1);
    for k in 0..100 {
        tx.send(random_sample(&mut g, k));
    }
    tx.send(IterationRecord {
        iteration: 1,
        ..IterationRecord::default()
    });
    logger.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

#[test]
fn unreadable_files_give_errors_naming_the_file() {
    let missing = temp_path("does_not_exist.mcap");
    let e = read_log(&missing, &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, LogError::Io { .. }));
    assert!(e.to_string().contains("does_not_exist.mcap"), "{e}");

    let empty = temp_path("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = read_log(&empty, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e,
        LogError::NotMcap {
            path: empty.clone(),
            len: 0
        }
    );
    assert_eq!(
        e.to_string(),
        format!(
            "log {}: not an MCAP file (0 bytes, no MCAP magic at the start)",
            empty.display()
        )
    );

    let text = temp_path("text.mcap");
    std::fs::write(&text, b"iteration,rms_rad\n1,0.1\n").unwrap();
    assert!(matches!(
        read_log(&text, &ReadOptions::default()),
        Err(LogError::NotMcap { len: 24, .. })
    ));

    let garbage = temp_path("garbage.mcap");
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend([0xAB; 64]);
    std::fs::write(&garbage, &bytes).unwrap();
    let e = read_log(&garbage, &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, LogError::Mcap { .. }), "{e:?}");
    assert!(e.to_string().contains("garbage.mcap"));

    // A valid MCAP file that is not ours.
    let foreign = temp_path("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&foreign).unwrap(),
        ))
        .unwrap();
        let ch = w
            .add_channel(0, "/other", "json", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = read_log(&foreign, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e,
        LogError::NotFourbarLog {
            path: foreign.clone()
        }
    );
}

#[test]
fn a_bad_message_on_our_topic_is_an_error() {
    let path = temp_path("bad_message.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        w.write_metadata(&mcap::records::Metadata {
            name: records::METADATA_RUN.into(),
            metadata: [("command".to_string(), "x".to_string())].into(),
        })
        .unwrap();
        let ch = w
            .add_channel(0, records::TOPIC_ITERATION, "json", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 3,
                log_time: 0,
                publish_time: 0,
            },
            b"{\"iteration\": \"one\"}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = read_log(&path, &ReadOptions::default()).unwrap_err();
    assert!(
        matches!(&e, LogError::BadMessage { topic, sequence: 3, .. } if topic == "/fourbar/iteration"),
        "{e:?}"
    );
}

#[test]
fn damaged_logs_never_panic() {
    let (path, bytes) = good_log_bytes();
    let full = parse_log(&path, &bytes, &ReadOptions::default()).unwrap();
    assert_eq!(full.samples.len(), 100);
    // Every cut: an error, or the records before the cut (never more, never invented).
    let mut cut_ok = 0;
    // About 270 cuts: every byte of the closing records, strided elsewhere (debug builds
    // decompress slowly).
    let tail = bytes.len().saturating_sub(120);
    let cuts = (0..tail).step_by(tail / 150 + 1).chain(tail..bytes.len());
    for cut in cuts {
        match parse_log(&path, &bytes[..cut], &ReadOptions::default()) {
            Ok(log) => {
                cut_ok += 1;
                assert!(log.samples.len() <= 100);
                assert_eq!(log.samples[..], full.samples[..log.samples.len()]);
                assert!(log.truncated.is_some(), "a cut at {cut} must be reported");
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
    assert!(cut_ok > 0, "cuts after the run description still read");
    // Flipped bytes anywhere: no panic, and never altered samples: chunk CRCs are checked, so
    // what reads back is the original series up to some point.
    let mut flips_ok = 0;
    for pos in (8..bytes.len()).step_by(bytes.len() / 150 + 1) {
        let mut damaged = bytes.clone();
        damaged[pos] ^= 0x5A;
        if let Ok(log) = parse_log(&path, &damaged, &ReadOptions::default()) {
            flips_ok += 1;
            assert!(log.samples.len() <= 100);
            assert_eq!(
                log.samples[..],
                full.samples[..log.samples.len()],
                "flip at {pos}"
            );
        }
    }
    assert!(
        flips_ok > 0,
        "flips in indexes and padding leave the file readable"
    );
}

/// Log times are Unix times: the run's start (stored as `log_time_origin_ns`) plus the record's
/// time since the start, so a viewer's clock shows the day of the run.
#[test]
fn log_times_are_wall_clock_from_the_stored_origin() {
    let path = temp_path("wall_clock.mcap");
    let origin = 1_765_000_000_123_456_789_u64;
    let options = LoggerOptions {
        time_origin_unix_ns: Some(origin),
        ..LoggerOptions::default()
    };
    let (logger, mut tx) = Logger::create_with(&path, "", &RunInfo::new("clock"), options).unwrap();
    tx.send(SampleRecord {
        t_s: 1.5,
        ..SampleRecord::default()
    });
    tx.send(TimingRecord {
        t_ns: 2_000,
        ..TimingRecord::default()
    });
    logger.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut times = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        times.insert(m.channel.topic.clone(), m.log_time);
    }
    assert_eq!(times[records::TOPIC_SAMPLE], origin + 1_500_000_000);
    assert_eq!(times[records::TOPIC_TIMING], origin + 2_000);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let run = summary
        .metadata_indexes
        .iter()
        .find(|i| i.name == records::METADATA_RUN)
        .unwrap();
    let meta = mcap::read::metadata(&bytes, run).unwrap();
    assert_eq!(meta.metadata["log_time_origin_ns"], origin.to_string());

    // Without an explicit origin: the wall clock at creation (within the test's run time).
    let before = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let (logger, mut tx) = Logger::create(&path, "", &RunInfo::new("clock")).unwrap();
    tx.send(SampleRecord::default());
    logger.finish().unwrap();
    let after = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let bytes = std::fs::read(&path).unwrap();
    let t = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == records::TOPIC_SAMPLE)
        .unwrap()
        .log_time;
    assert!((before..=after).contains(&t), "{before} <= {t} <= {after}");
}

/// A log of format 1 (samples in JSON, as earlier versions wrote them) still reads.
#[test]
fn a_format_1_log_with_json_samples_reads() {
    let path = temp_path("format1.mcap");
    let mut g = Lcg(7);
    let written: Vec<SampleRecord> = (0..20).map(|k| random_sample(&mut g, k)).collect();
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        w.write_metadata(&mcap::records::Metadata {
            name: records::METADATA_RUN.into(),
            metadata: [
                ("command".to_string(), "simulate".to_string()),
                ("log_format".to_string(), "1".to_string()),
            ]
            .into(),
        })
        .unwrap();
        let schema = w
            .add_schema(
                "fourbar.SampleRecord",
                "jsonschema",
                records::json_schema::<SampleRecord>().as_bytes(),
            )
            .unwrap();
        let ch = w
            .add_channel(schema, records::TOPIC_SAMPLE, "json", &Default::default())
            .unwrap();
        for (k, s) in written.iter().enumerate() {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: k as u32,
                    log_time: k as u64,
                    publish_time: k as u64,
                },
                &serde_json::to_vec(s).unwrap(),
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    let log = read_log(&path, &ReadOptions::default()).unwrap();
    assert_eq!(log.samples.len(), written.len());
    for (got, want) in log.samples.iter().zip(&written) {
        // JSON has no infinity or NaN (null reads as NaN): compare the finite fields exactly.
        assert_eq!(got.sample, want.sample);
        assert_eq!(got.t_s, want.t_s);
        if want.error_rad.is_finite() {
            assert_eq!(got.error_rad, want.error_rad);
        }
    }
}
