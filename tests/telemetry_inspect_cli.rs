//! `uavdiag inspect` on a real log, as a user runs it.

mod common;

use common::data::real;

fn inspect(args: &[&str]) -> (bool, String, String) {
    common::cli::uavdiag(&[&["inspect"], args].concat())
}

#[test]
fn inspect_reports_what_the_bin_holds() {
    let bin = real("forum_log_0038_mechanical_failure_quad.bin");
    let (ok, out, err) = inspect(&[bin.to_str().unwrap()]);
    assert!(ok, "{err}");
    for line in [
        "format:   DataFlash binary log (.bin)",
        "ATT 292",
        "NaN/Inf:  none",
        "ticks:    291 at 10 Hz (29.1 s), 290 valid (99.7 %)",
        "variables: all 16 derived",
    ] {
        assert!(out.contains(line), "missing {line:?} in\n{out}");
    }
    assert!(out.contains("gyro") && out.contains("24.99 Hz"), "{out}");
}

#[test]
fn inspect_says_why_a_variable_cannot_be_derived_and_fails() {
    let tlog = real("dronekit_flight_replay_2015-07-05_quad.tlog");
    let (ok, out, err) = inspect(&[tlog.to_str().unwrap(), "--gyro", "highres-imu"]);
    assert!(!ok);
    assert!(out.contains("variables: cannot derive"), "{out}");
    assert!(out.contains("roll_rate, pitch_rate, yaw_rate, roll_acc, pitch_acc, yaw_acc: no HIGHRES_IMU in this log"), "{out}");
    assert!(err.contains("cannot be imported"), "{err}");
}

#[test]
fn inspect_json_is_machine_readable() {
    let log = real("loganalyzer_nan_ac311_quad.log");
    let (ok, out, err) = inspect(&[log.to_str().unwrap(), "--json", "--rate", "20"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["format"], "dataflash_text");
    assert_eq!(v["non_finite"]["PARM"], 3);
    assert_eq!(v["config"]["resample"]["rate_hz"], 20.0);
    assert_eq!(v["resample"]["streams"]["gyro"]["accepted"], 705);
}

#[test]
fn inspect_refuses_bad_options_and_files_clearly() {
    let log = real("loganalyzer_nan_ac311_quad.log");
    let (ok, _, err) = inspect(&[log.to_str().unwrap(), "--gyro", "compass"]);
    assert!(!ok && err.contains("unknown IMU source 'compass'"), "{err}");
    let (ok, _, err) = inspect(&[log.to_str().unwrap(), "--rate", "500"]);
    assert!(!ok && err.contains("rate_hz = 500"), "{err}");
    let (ok, _, err) = inspect(&["/nonexistent/flight.tlog"]);
    assert!(!ok && err.contains("/nonexistent/flight.tlog"), "{err}");
}

/// `--stats` on a real quad: its figures beside the simulator's range. The
/// Erle-Brain 3's accelerometers are quieter at 10 Hz than any simulated
/// airframe's (the measured sim-to-real gap), and that is what it says.
#[test]
fn inspect_stats_sets_a_real_log_beside_the_simulator() {
    let bin = real("erlerobot_erlebrain3_stab_althold_quad.bin");
    let args = [
        bin.to_str().unwrap(),
        "--stats",
        "--sim-flights",
        "3",
        "--sim-duration",
        "40",
    ];
    let (ok, out, err) = inspect(&args);
    assert!(ok, "{err}");
    assert!(out.contains("over 3 simulated flights"), "{out}");
    assert!(out.contains("step/tick [sim]"), "{out}");
    let az = out
        .lines()
        .find(|l| l.trim_start().starts_with("az:"))
        .unwrap_or_default();
    assert!(az.contains("step below"), "{out}");

    let (ok, json, err) = inspect(&[&args[..], &["--json"]].concat());
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["stats"]["sim"]["flights"], 3);
    let valid = v["stats"]["log"]["valid_ticks"].as_u64().unwrap();
    assert!(
        valid > 2000 && valid <= v["report"]["ticks"].as_u64().unwrap(),
        "{valid}"
    );
    assert_eq!(v["stats"]["log"]["vars"].as_array().unwrap().len(), 16);
}
