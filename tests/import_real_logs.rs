//! The three real flight logs (shared/data/real), imported and checked
//! against an independent reading with pymavlink: tests/python/log_reference.py,
//! run with $UAVDIAG_PYTHON (test.sh sets it), gives message counts, corrupt
//! bytes, time spans, stream counts and the tick series the resampler's rules
//! give; every tick's validity and every value of the valid ticks must agree.
//! A second set of checks pins the headline numbers obtained that way, so they
//! hold without Python too.

mod common;

use std::path::Path;
use std::process::Command;

use common::data::real;
use serde_json::Value;
use uavdiag::logs::import::{import_file, ImportConfig, ImportReport};
use uavdiag::series::FlightSeries;
use uavdiag::telemetry::resample::Group;
use uavdiag::variables::{Var, N_VARS};

const TLOG: &str = "dronekit_flight_replay_2015-07-05_quad.tlog";
const BIN: &str = "forum_log_0038_mechanical_failure_quad.bin";
const LOG: &str = "loganalyzer_nan_ac311_quad.log";

fn import(name: &str, cfg: &ImportConfig) -> (FlightSeries, ImportReport) {
    let path = real(name);
    import_file(&path, cfg).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// pymavlink's reading of the log, from the reference script.
fn reference(name: &str, cfg: &ImportConfig) -> Value {
    let python = std::env::var_os("UAVDIAG_PYTHON")
        .expect("UAVDIAG_PYTHON must name a Python with pymavlink and numpy (test.sh sets it up)");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/log_reference.py");
    let out = Command::new(python)
        .arg(script)
        .arg(real(name))
        .args(["--rate", &cfg.resample.rate_hz.to_string()])
        .args(["--max-gap", &cfg.resample.max_gap_s.to_string()])
        .args(["--max-jump", &cfg.resample.max_jump_s.to_string()])
        .output()
        .expect("running the reference script");
    assert!(
        out.status.success(),
        "log_reference.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("reference JSON")
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Everything the reference computes, compared with the import.
fn check_against_reference(name: &str, cfg: &ImportConfig) {
    let (series, report) = import(name, cfg);
    let r = reference(name, cfg);

    // Message counts per type.
    let expected: std::collections::BTreeMap<String, u64> = r["messages"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().unwrap()))
        .collect();
    assert_eq!(report.messages, expected, "{name}: message counts");

    // Time span.
    let span = |k: &str| num(&r[k]);
    let first = report.first_time_s.unwrap();
    let last = report.last_time_s.unwrap();
    assert!(
        (first - span("first_time_s")).abs() < 1e-6,
        "{name}: first {first}"
    );
    assert!(
        (last - span("last_time_s")).abs() < 1e-6,
        "{name}: last {last}"
    );

    // Corrupt data.
    if let Some(t) = &report.tlog {
        assert_eq!(
            t.bad_crc + t.unknown_id + t.bad_payload,
            r["bad_data"].as_u64().unwrap()
        );
        assert_eq!(
            t.corrupt_bytes,
            r["corrupt_bytes"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(t.truncated > 0, r["trailing_bytes"].as_u64().unwrap() > 0);
    }
    if r.get("non_finite").is_some() {
        let nan: std::collections::BTreeMap<String, u64> =
            serde_json::from_value(r["non_finite"].clone()).unwrap();
        assert_eq!(report.non_finite, nan, "{name}: NaN fields");
    }

    // The streams.
    for g in Group::ALL {
        let s = report.resample.stream(g);
        let e = &r["streams"][g.name()];
        assert_eq!(s.accepted, e["accepted"].as_u64().unwrap(), "{name} {g:?}");
        assert_eq!(
            s.intervals,
            e["intervals"].as_u64().unwrap(),
            "{name} {g:?}"
        );
        assert!((s.span_s - num(&e["span_s"])).abs() < 1e-6, "{name} {g:?}");
    }

    // The ticks: segments, validity, values.
    let segs = r["segments"].as_array().unwrap();
    assert_eq!(report.segments.len(), segs.len(), "{name}: segments");
    for (s, e) in report.segments.iter().zip(segs) {
        assert!(
            (s.t0_s - num(&e["t0_s"])).abs() < 1e-9,
            "{name}: {s:?} vs {e}"
        );
        assert_eq!(s.len as u64, e["len"].as_u64().unwrap(), "{name}: {s:?}");
    }
    let valid: Vec<bool> = serde_json::from_value(r["valid"].clone()).unwrap();
    assert_eq!(series.valid, valid, "{name}: tick validity");
    let samples: Vec<[f64; N_VARS]> = serde_json::from_value(r["samples"].clone()).unwrap();
    let mut worst = (0.0f64, 0usize, Var::C1);
    for (i, (got, want)) in series.samples.iter().zip(&samples).enumerate() {
        if !series.valid[i] {
            continue; // values in a gap are placeholders
        }
        for v in Var::ALL {
            let (a, b) = (got[v.index()] as f64, want[v.index()]);
            let err = (a - b).abs() / (1e-3 + 1e-5 * b.abs());
            if err > worst.0 {
                worst = (err, i, v);
            }
        }
    }
    assert!(
        worst.0 <= 1.0,
        "{name}: tick {} {} is {} here, {} in the reference",
        worst.1,
        worst.2,
        series.samples[worst.1][worst.2.index()],
        samples[worst.1][worst.2.index()]
    );
}

#[test]
fn tlog_agrees_with_pymavlink() {
    check_against_reference(TLOG, &ImportConfig::default());
}

#[test]
fn dataflash_bin_agrees_with_pymavlink() {
    check_against_reference(BIN, &ImportConfig::default());
}

#[test]
fn dataflash_bin_at_50_hz_agrees_with_pymavlink() {
    let mut cfg = ImportConfig::default();
    cfg.resample.rate_hz = 50.0;
    check_against_reference(BIN, &cfg);
}

#[test]
fn dataflash_text_log_agrees_with_pymavlink() {
    check_against_reference(LOG, &ImportConfig::default());
}

// Headline numbers, obtained with `tests/python/log_reference.py FILE` (pymavlink
// 2.4.50) on the three logs and confirmed by `uavdiag inspect FILE`.

#[test]
fn tlog_headline_numbers() {
    let (series, r) = import(TLOG, &ImportConfig::default());
    assert_eq!(r.messages.len(), 35);
    assert_eq!(r.messages.values().sum::<u64>(), 75_477);
    for (kind, n) in [
        ("ATTITUDE", 2829),
        ("RAW_IMU", 2856),
        ("SCALED_IMU2", 2852),
        ("SERVO_OUTPUT_RAW", 2831),
        ("HEARTBEAT", 2421),
    ] {
        assert_eq!(r.messages[kind], n, "{kind}");
    }
    let t = r.tlog.as_ref().unwrap();
    // 1314 frames of message id 142 from the ground station (255/0) whose CRC
    // does not match this dialect's definition of 142, and a last record cut
    // off after 19 bytes.
    assert_eq!((t.bad_crc, t.truncated, t.corrupt), (1314, 1, 1315));
    assert_eq!(t.corrupt_bytes, 1314 * 21 + 19);
    assert!((r.duration_s().unwrap() - 1377.028777).abs() < 1e-5);
    // The autopilot rebooted 236 s into the recording.
    assert_eq!(r.resample.clock_back, 1);
    assert_eq!(r.segments.len(), 2);
    assert_eq!((r.segments[0].len, r.segments[1].len), (2345, 7973));
    assert_eq!(
        (series.len(), r.valid_ticks, r.resample.gaps),
        (10318, 9351, 42)
    );
    // About 2.7 Hz per stream: sparse radio telemetry.
    let rate = r.resample.stream(Group::Gyro).rate_hz().unwrap();
    assert!((rate - 2.766).abs() < 1e-3, "{rate}");
}

#[test]
fn dataflash_bin_headline_numbers() {
    let (series, r) = import(BIN, &ImportConfig::default());
    assert_eq!(r.messages.values().sum::<u64>(), 9628);
    for (kind, n) in [
        ("ATT", 292),
        ("IMU", 730),
        ("IMU2", 730),
        ("RCOU", 292),
        ("RATE", 292),
        ("FMT", 111),
    ] {
        assert_eq!(r.messages[kind], n, "{kind}");
    }
    let d = r.dataflash.as_ref().unwrap();
    assert_eq!((d.skipped, d.truncated), (0, 0));
    assert!((r.duration_s().unwrap() - 29.188808).abs() < 1e-6);
    assert_eq!((series.len(), r.valid_ticks), (291, 290));
    let imu = r.resample.stream(Group::Gyro).rate_hz().unwrap();
    let att = r.resample.stream(Group::Attitude).rate_hz().unwrap();
    assert!(
        (imu - 25.0).abs() < 0.01 && (att - 10.0).abs() < 0.01,
        "{imu} {att}"
    );
}

#[test]
fn dataflash_text_headline_numbers() {
    let (series, r) = import(LOG, &ImportConfig::default());
    assert_eq!(r.messages.values().sum::<u64>(), 2738);
    for (kind, n) in [
        ("ATT", 141),
        ("IMU", 705),
        ("RCOU", 141),
        ("PARM", 330),
        ("MODE", 1),
    ] {
        assert_eq!(r.messages[kind], n, "{kind}");
    }
    // The NaN of this LogAnalyzer test case are in three PARM values
    // (COMPASS_MOT_X/Y/Z), not in any variable the model uses.
    assert_eq!(r.non_finite.get("PARM"), Some(&3));
    assert_eq!(r.non_finite.len(), 1);
    // The "ArduCopter V3.1" banner line.
    assert_eq!(r.dataflash.as_ref().unwrap().bad_lines, 1);
    // Logging stops for 15.4 s (99.99 → 115.39 s): a jump, the series restarts.
    assert_eq!(r.resample.clock_jumps, 1);
    assert_eq!((series.len(), r.valid_ticks), (139, 137));
    assert!((r.duration_s().unwrap() - 29.379).abs() < 1e-9);
}

#[test]
fn the_tlog_names_what_to_try_when_its_gyro_source_is_absent() {
    use uavdiag::logs::import::ImportError;
    use uavdiag::telemetry::extract::ImuSource;
    let mut cfg = ImportConfig::default();
    cfg.extract.gyro_source = ImuSource::HighresImu.into();
    match import_file(&real(TLOG), &cfg) {
        Err(ImportError::Unusable(r)) => {
            let msg = r.missing[0].to_string();
            assert!(
                msg.contains("no HIGHRES_IMU in this log (gyro source highres-imu)"),
                "{msg}"
            );
            assert!(
                msg.contains("try --gyro raw-imu or --gyro scaled-imu2 or --gyro attitude"),
                "{msg}"
            );
        }
        other => panic!("expected Unusable, got {:?}", other.map(|(_, r)| r.missing)),
    }
}
