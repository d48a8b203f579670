//! The real flight logs (shared/data/real), imported and checked against an
//! independent reading with pymavlink: tests/python/log_reference.py,
//! run with $UAVDIAG_PYTHON (test.sh sets it), gives message counts, corrupt
//! bytes, time spans, stream counts and the tick series the resampler's rules
//! give; every tick's validity and every value of the valid ticks must agree.
//! A second set of checks pins the headline numbers obtained that way, so they
//! hold without Python too. A third, [`REAL_LOGS`], has one row per log in the
//! folder (one per firmware generation): every log imports with the ticks and
//! rates of its row and plausible values, or is refused for what it lacks.

mod common;

use std::path::Path;
use std::process::Command;

use common::data::real;
use serde_json::Value;
use uavdiag::logs::import::{import_file, ImportConfig, ImportError, ImportReport};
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

// Every real log in the folder, each firmware generation: one row per log.
// A log added to shared/data/real is one more row (the test below fails until
// it has one). The numbers were measured with `uavdiag inspect FILE` and agree
// with pymavlink's reading (`every_dataflash_log_agrees_with_pymavlink`).

/// What importing one real log must give.
enum Expect {
    /// A series: its ticks and valid ticks at 10 Hz, the rates (Hz) of the
    /// pwm, attitude and gyro streams, and its ticks armed and disarmed (from
    /// HEARTBEAT, or DataFlash EV/ARM records).
    Series {
        ticks: usize,
        valid: usize,
        hz: [f64; 3],
        armed: [usize; 2],
    },
    /// Refused: the variables it lacks and words of the reason; every other
    /// stream must still be read.
    Refused {
        vars: &'static [Var],
        reason: &'static str,
    },
}
use Expect::{Refused, Series};

const MOTORS: &[Var] = &[Var::C1, Var::C2, Var::C3, Var::C4];

/// (file, firmware and what it has, what its import gives).
#[rustfmt::skip]
const REAL_LOGS: &[(&str, &str, Expect)] = &[
    (TLOG, "MAVLink radio telemetry, RAW_IMU", Series { ticks: 10318, valid: 9351, hz: [2.74, 2.74, 2.77], armed: [4276, 6042] }),
    (BIN, "Copter 3.4.6: RCOU C1..C14, IMU+IMU2, TimeUS", Series { ticks: 291, valid: 290, hz: [10.0, 10.0, 25.0], armed: [291, 0] }),
    (LOG, "Copter 3.1.1 text: RCOU Chan1..Chan8, TimeMS", Series { ticks: 139, valid: 137, hz: [10.0, 10.0, 50.0], armed: [139, 0] }),
    ("erlerobot_pxf_218_loiter_auto_rtl_quad.bin", "Copter 3.3-dev: RCOU Ch1..Ch12, TimeMS", Series { ticks: 3349, valid: 3348, hz: [10.0, 10.0, 50.0], armed: [3349, 0] }),
    ("erlerobot_pxf_103_loiter_rtl_crashcheck_quad.bin", "Copter 3.3-dev: RCOU Ch1..Ch12", Series { ticks: 2115, valid: 2114, hz: [10.0, 10.0, 50.0], armed: [2115, 0] }),
    ("erlerobot_pxf_25_repeated_gpsglitch_baroerr_quad.bin", "Copter 3.3-dev: RCOU Ch1..Ch12, ATT without ErrRP", Series { ticks: 2107, valid: 2106, hz: [9.98, 9.98, 49.9], armed: [2107, 0] }),
    ("dronekit-la-testdata_log171_pixhawk_ekfcheck_flip_quad.bin", "Copter 3.3-dev: RCOU Ch1..Ch4, IMU..IMU3, RATE", Series { ticks: 2425, valid: 2402, hz: [49.1, 9.82, 49.1], armed: [1814, 611] }),
    ("erlerobot_erlebrain_22_highvibe_clipping_quad.bin", "Copter 3.4-rc2: RCOU C1..C14, TimeUS", Series { ticks: 2001, valid: 1999, hz: [9.47, 23.7, 23.7], armed: [2001, 0] }),
    ("erlerobot_erlebrain_24_normalvibe_quad.bin", "Copter 3.4-rc2", Series { ticks: 1980, valid: 1972, hz: [9.40, 23.5, 23.5], armed: [1980, 0] }),
    ("erlerobot_erlebrain3_stab_althold_quad.bin", "Copter 3.4-rc2", Series { ticks: 2650, valid: 2640, hz: [9.39, 23.5, 23.5], armed: [2650, 0] }),
    ("spark404-dataflashlog_rtl_land_segment_highvibeZ_quad.bin", "Copter 3.5+: IMU with GHz/AHz", Series { ticks: 508, valid: 507, hz: [9.89, 9.89, 24.7], armed: [508, 0] }),
    ("joeydouglas_2014-10-18_20-04-24_pixhawk_noRCOU_multicopter.bin", "Copter 3.1.3: RCOU declared, never logged", Refused { vars: MOTORS, reason: "no RCOU record in this log (its FMT declares RCOU, but none was logged)" }),
];

/// The folder the real logs are in.
fn real_dir() -> std::path::PathBuf {
    let any = real(REAL_LOGS[0].0);
    any.parent().unwrap().to_path_buf()
}

#[test]
fn every_log_in_the_folder_has_a_row() {
    let mut files: Vec<String> = std::fs::read_dir(real_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f != "README.md")
        .collect();
    files.sort();
    let rows: Vec<&str> = REAL_LOGS.iter().map(|r| r.0).collect();
    let without: Vec<&String> = files
        .iter()
        .filter(|f| !rows.contains(&f.as_str()))
        .collect();
    assert!(
        without.is_empty(),
        "real logs without a row in REAL_LOGS (add one line each): {without:?}"
    );
    for r in &rows {
        assert!(
            files.iter().any(|f| f == r),
            "{r}: in REAL_LOGS, not in the folder"
        );
    }
}

/// The checks every imported real flight must pass, as a list of failures.
fn plausibility(series: &FlightSeries) -> Vec<String> {
    const G: f64 = 9.80665;
    let mut bad = Vec::new();
    let valid: Vec<&[f32; N_VARS]> = series
        .samples
        .iter()
        .zip(&series.valid)
        .filter(|(_, v)| **v)
        .map(|(s, _)| s)
        .collect();
    let worst = |vars: &[Var], what: &str, ok: &dyn Fn(f64) -> bool| -> Option<String> {
        let mut out = None;
        for (i, s) in valid.iter().enumerate() {
            for &v in vars {
                let x = s[v.index()] as f64;
                if !ok(x) && out.is_none() {
                    out = Some(format!("valid tick {i}: {} = {x}, {what}", v.name()));
                }
            }
        }
        out
    };
    bad.extend(worst(&Var::ALL, "not finite", &|x| x.is_finite()));
    bad.extend(worst(MOTORS, "outside 800..2200 µs", &|x| {
        (800.0..=2200.0).contains(&x)
    }));
    // Angles as logged, up to 2° past their range: inverted in ACRO, log171's
    // ATT Roll reaches -181.16° (-18116 cdeg in the record).
    let past = 2f64.to_radians();
    let (pi, half_pi) = (std::f64::consts::PI, std::f64::consts::FRAC_PI_2);
    bad.extend(worst(&[Var::Roll], "|roll| > π + 2°", &|x| {
        x.abs() < pi + past
    }));
    bad.extend(worst(&[Var::Pitch], "|pitch| > π/2 + 2°", &|x| {
        x.abs() < half_pi + past
    }));
    let rates = [Var::RollRate, Var::PitchRate, Var::YawRate];
    bad.extend(worst(&rates, "|rate| > 2000°/s", &|x| {
        x.abs() < 2000f64.to_radians()
    }));
    // Yaw is unwrapped: from one valid tick to the next it moves less than π.
    let yaw = series.column(Var::Yaw);
    for i in 1..yaw.len() {
        if series.valid[i] && (yaw[i] - yaw[i - 1]).abs() >= std::f32::consts::PI {
            bad.push(format!("tick {i}: yaw jumps {} → {}", yaw[i - 1], yaw[i]));
            break;
        }
    }
    // Hovering, flying or on the ground, the accelerometer reads about g.
    let n = valid.len().max(1) as f64;
    let mean_abs_az = valid
        .iter()
        .map(|s| (s[Var::Az.index()] as f64).abs())
        .sum::<f64>()
        / n;
    let mean_az = valid.iter().map(|s| s[Var::Az.index()] as f64).sum::<f64>() / n;
    if !(0.85 * G..=1.15 * G).contains(&mean_abs_az) || mean_az > -0.7 * G {
        bad.push(format!(
            "mean az {mean_az:.2}, mean |az| {mean_abs_az:.2} m/s²: not about -g"
        ));
    }
    // What was measured, for `--nocapture`.
    let range = |v: Var| {
        let xs = valid.iter().map(|s| s[v.index()]);
        let lo = xs.clone().fold(f32::INFINITY, f32::min);
        (lo, xs.fold(f32::NEG_INFINITY, f32::max))
    };
    let pwm: Vec<(f32, f32)> = MOTORS.iter().map(|&v| range(v)).collect();
    let pwm = (
        pwm.iter().map(|r| r.0).fold(f32::INFINITY, f32::min),
        pwm.iter().map(|r| r.1).fold(f32::NEG_INFINITY, f32::max),
    );
    let roll = range(Var::Roll);
    eprintln!(
        "  {} valid ticks: pwm {:.0}..{:.0} µs, roll {:.1}..{:.1}°, mean az {mean_az:.2} m/s²",
        valid.len(),
        pwm.0,
        pwm.1,
        roll.0.to_degrees(),
        roll.1.to_degrees()
    );
    bad
}

/// One row's import against what the row says, as a list of failures.
fn check_row(file: &str, expect: &Expect) -> Vec<String> {
    let cfg = ImportConfig::default();
    let result = import_file(&real(file), &cfg);
    match (expect, result) {
        (
            Series {
                ticks,
                valid,
                hz,
                armed,
            },
            Ok((series, r)),
        ) => {
            let mut bad = Vec::new();
            if (series.len(), r.valid_ticks) != (*ticks, *valid) {
                bad.push(format!(
                    "{} ticks, {} valid; expected {ticks}, {valid}",
                    series.len(),
                    r.valid_ticks
                ));
            }
            if series.rate_hz != 10.0 {
                bad.push(format!("series at {} Hz", series.rate_hz));
            }
            for (g, want) in [Group::Pwm, Group::Attitude, Group::Gyro]
                .into_iter()
                .zip(hz)
            {
                let got = r.resample.stream(g).rate_hz().unwrap_or(0.0);
                if (got - want).abs() > 0.01 * want {
                    bad.push(format!(
                        "{} stream at {got:.3} Hz, expected {want}",
                        g.name()
                    ));
                }
            }
            let arming = r.arming_counts().map(|(a, d)| [a, d]);
            if arming != Some(*armed) {
                bad.push(format!(
                    "armed/disarmed ticks {arming:?}, expected {armed:?}"
                ));
            }
            bad.extend(plausibility(&series));
            bad
        }
        (Refused { vars, reason }, Err(ImportError::Unusable(r))) => {
            let mut bad = Vec::new();
            match r.missing.as_slice() {
                [m] if m.vars == *vars && m.reason.contains(reason) => {}
                other => bad.push(format!(
                    "refused for {:?}; expected {vars:?}: {reason}",
                    other.iter().map(|m| m.to_string()).collect::<Vec<_>>()
                )),
            }
            for g in Group::ALL {
                let lacks = g.needed_by().iter().all(|v| vars.contains(v));
                if !lacks && r.resample.stream(g).accepted == 0 {
                    bad.push(format!("no {} observation read", g.name()));
                }
            }
            bad
        }
        (Series { .. }, Err(e)) => vec![format!("refused: {e}")],
        (Refused { .. }, Ok((s, _))) => {
            vec![format!("imported ({} ticks), expected refused", s.len())]
        }
        (_, Err(e)) => vec![format!("failed: {e}")],
    }
}

#[test]
fn every_real_log_imports_or_is_refused_as_its_row_says() {
    let mut failures = Vec::new();
    for (file, firmware, expect) in REAL_LOGS {
        eprintln!("{file}:");
        for f in check_row(file, expect) {
            failures.push(format!("{file} ({firmware}): {f}"));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn the_log_without_motor_outputs_still_reads_its_att_and_imus() {
    // Counted independently (records framed by their FMT lengths): ATT 3326,
    // IMU 16627, IMU2 16627; RCOU and RCIN declared, never written.
    let file = "joeydouglas_2014-10-18_20-04-24_pixhawk_noRCOU_multicopter.bin";
    let (_, r) = uavdiag::logs::import::scan_file(&real(file), &ImportConfig::default()).unwrap();
    for (kind, n) in [("ATT", 3326), ("IMU", 16627), ("IMU2", 16627), ("FMT", 30)] {
        assert_eq!(r.messages.get(kind), Some(&n), "{kind}");
    }
    assert!(!r.messages.contains_key("RCOU") && !r.messages.contains_key("MOT"));
    let d = r.dataflash.as_ref().unwrap();
    assert_eq!((d.skipped, d.bad_formats, d.undecodable), (0, 0, 0));
    let att = r.resample.stream(Group::Attitude).rate_hz().unwrap();
    let imu = r.resample.stream(Group::Gyro).rate_hz().unwrap();
    assert!(
        (att - 10.0).abs() < 0.05 && (imu - 50.0).abs() < 0.3,
        "{att} {imu}"
    );
}

#[test]
fn every_dataflash_log_agrees_with_pymavlink() {
    // The three of the tests above are already compared.
    for (file, _, expect) in REAL_LOGS {
        if [TLOG, BIN, LOG].contains(file) {
            continue;
        }
        match expect {
            Series { .. } => check_against_reference(file, &ImportConfig::default()),
            Refused { .. } => {
                let cfg = ImportConfig::default();
                let (_, report) = uavdiag::logs::import::scan_file(&real(file), &cfg).unwrap();
                let r = reference(file, &cfg);
                let expected: std::collections::BTreeMap<String, u64> =
                    serde_json::from_value(r["messages"].clone()).unwrap();
                assert_eq!(report.messages, expected, "{file}: message counts");
            }
        }
    }
}
