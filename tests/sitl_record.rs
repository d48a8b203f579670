//! `uavdiag record` against the real autopilot (ArduPilot Copter SITL,
//! `../shared/sitl/arducopter` or $UAVDIAG_SITL): a short seeded flight with
//! one SIM_ fault, recorded as a .tlog that the project's own import reads
//! back whole, and a flight file that `diagnose --recorded-faults` scores
//! against. Without the binary the test fails, saying where it looked.

mod common;

use common::cli::uavdiag;
use common::tempdir::TempDir;
use uavdiag::autopilot::sidecar::Sidecar;
use uavdiag::logs::import::{import_file, ImportConfig};

/// `uavdiag record` of seed `seed` for `duration` s into `tlog`; its stdout.
fn record(tlog: &std::path::Path, seed: &str, duration: &str, extra: &[&str]) -> String {
    let sitl = common::sitl::binary();
    let mut args = vec![
        "record",
        "--autopilot",
        sitl.to_str().unwrap(),
        "--out",
        tlog.to_str().unwrap(),
        "--seed",
        seed,
        "--duration",
        duration,
    ];
    args.extend(extra);
    let (ok, out, err) = uavdiag(&args);
    assert!(ok, "record failed:\n{out}\n{err}");
    out
}

#[test]
fn a_recorded_sitl_flight_imports_and_its_fault_is_scored() {
    let dir = TempDir::new("record");
    let tlog = dir.file("f.tlog");
    let out = record(&tlog, "3", "30", &["--fault", "SIM_ACC1_BIAS_Z=2@10+10"]);
    assert!(out.contains("1 fault(s)"), "{out}");

    // What was flown: armed, airborne, the fault set 10 s after take-off
    // and cleared 10 s later, labelled az bias; the autopilot's texts kept.
    let flight = Sidecar::read(&dir.file("f.json")).unwrap();
    assert_eq!(flight.seed, 3);
    assert!(flight.armed_ms < flight.takeoff_ms && flight.takeoff_ms < flight.landed_ms);
    let f = &flight.faults[0];
    assert_eq!((f.param.as_str(), f.value), ("SIM_ACC1_BIAS_Z", 2.0));
    let after_takeoff = f.set_ms - flight.takeoff_ms;
    assert!((10_000..11_000).contains(&after_takeoff), "{after_takeoff}");
    let lasted = f.cleared_ms.unwrap() - f.set_ms;
    assert!((10_000..11_000).contains(&lasted), "{lasted}");
    assert_eq!(f.class.as_deref(), Some("bias"));
    assert_eq!(f.vars, ["az"]);
    assert!(
        flight.statustexts.iter().any(|n| n.text.contains("Arm")),
        "{:?}",
        flight.statustexts
    );

    // The tlog as the daemon would read it: RAW_IMU chosen, the streams at
    // the daemon's 20 Hz request, every tick from arming to landing valid
    // and stamped on the vehicle clock.
    let (series, report) = import_file(&tlog, &ImportConfig::default()).unwrap();
    let text = uavdiag(&["inspect", tlog.to_str().unwrap()]).1;
    assert!(text.contains("gyro source auto (RAW_IMU)"), "{text}");
    assert!(text.contains("variables: all 16 derived"), "{text}");
    let (armed, _) = report.arming_counts().unwrap();
    let flown_s = f64::from(flight.landed_ms - flight.armed_ms) / 1000.0;
    assert!(
        (armed as f64 / 10.0 - flown_s).abs() < 1.5,
        "{armed} armed ticks for {flown_s} s armed"
    );
    assert!(series.valid.iter().filter(|v| **v).count() >= armed);
    let span = report.duration_s().unwrap();
    let boot_s = f64::from(flight.landed_ms) / 1000.0;
    assert!(
        span > boot_s - 2.0,
        "records span {span:.1} s of wall stamps, the flight {boot_s:.1} s of vehicle time"
    );

    // The daemon's decisions scored against the fault.
    let (ok, out, err) = uavdiag(&["diagnose", tlog.to_str().unwrap(), "--recorded-faults"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("false alarms: "), "{out}");
    assert!(
        out.contains("fault SIM_ACC1_BIAS_Z=2 at ") && out.contains("(bias az)"),
        "{out}"
    );
}

#[test]
fn record_refuses_a_bad_fault_and_a_missing_autopilot() {
    let base = [
        "record",
        "--autopilot",
        "/nonexistent/arducopter",
        "--out",
        "/tmp/x.tlog",
    ];
    for (extra, why) in [
        (&["--fault", "SIM_GYR1_BIAS_X=0.2"][..], "no '@AT'"),
        (
            &[][..],
            "no ArduPilot SITL binary at /nonexistent/arducopter",
        ),
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let (ok, _, err) = uavdiag(&args);
        assert!(!ok && err.contains(why), "{args:?}: {err}");
    }
}

/// The SITL-trained file (`models/stdgcn-sitl.safetensors`, trained on
/// recorded seeds 1..16) on a fresh healthy SITL flight of another seed,
/// through the daemon's own decision (`diagnose`): no fault report. The
/// default file's reports on the same flight are printed beside it.
#[test]
fn the_sitl_trained_model_raises_nothing_on_a_fresh_healthy_sitl_flight() {
    let dir = TempDir::new("record-healthy");
    let tlog = dir.file("h.tlog");
    record(&tlog, "40", "90", &[]);
    let reports = |model: &str| {
        let (ok, out, err) = uavdiag(&["diagnose", tlog.to_str().unwrap(), "--model", model]);
        assert!(ok, "{out}\n{err}");
        let n: usize = out
            .lines()
            .last()
            .and_then(|l| l.split(", ").last())
            .and_then(|l| l.strip_suffix(" fault report(s)"))
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no report count in:\n{out}"));
        (n, out)
    };
    let (default_n, _) = reports("models/stdgcn.safetensors");
    eprintln!("default model: {default_n} fault reports on the healthy SITL flight");
    let (n, text) = reports("models/stdgcn-sitl.safetensors");
    assert_eq!(
        n, 0,
        "the SITL-trained model raised faults on a healthy flight:\n{text}"
    );
    assert!(text.contains("healthy"), "never healthy:\n{text}");
}
