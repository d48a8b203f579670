//! `gyro_source = auto`, the default, through the real pipeline: a flight
//! whose only IMU message is SCALED_IMU, or HIGHRES_IMU, is diagnosed by the
//! daemon over UDP (never stale) and by `uavdiag diagnose` from its .tlog,
//! while a daemon fixed to RAW_IMU sits stale on the same stream; a RAW_IMU
//! that stops mid-flight hands over to SCALED_IMU without going stale; and
//! where RAW_IMU streams, `auto` makes exactly the series RAW_IMU makes (so
//! training data and the shipped model's inputs do not change).

mod common;

use std::time::Duration;

use common::cli::uavdiag;
use common::e2e::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use uavdiag::classes::FaultClass;
use uavdiag::daemon::config::{GyroSource, ImuSource};
use uavdiag::logs::import::{import_file, series_from_messages, ImportConfig};
use uavdiag::sim::{fly, Profile, SimConfig, SimFlight, StreamRates};
use uavdiag::telemetry::arming::heartbeat_armed;

/// Replay speed of the live tests (the e2e tests' pace: few skipped inferences).
const SPEED: f64 = 4.0;
/// The target: a diagnosis within this long of the first full window.
const DIAGNOSED_WITHIN_S: f64 = 15.0;
/// The window: 100 samples at 10 Hz.
const WINDOW_S: f64 = 10.0;

/// A hover with take-off whose IMU streams are `rates`' (25 Hz each).
fn flight(seed: u64, rates: StreamRates) -> SimFlight {
    fly(SimConfig {
        seed,
        duration_s: 40.0,
        profile: Profile::Hover,
        takeoff: true,
        landing: false,
        rates,
        ..SimConfig::default()
    })
    .unwrap()
}

fn only(imu: ImuSource) -> StreamRates {
    let mut r = StreamRates {
        raw_imu_hz: 0.0,
        scaled_imu_hz: 0.0,
        highres_imu_hz: 0.0,
        ..StreamRates::default()
    };
    match imu {
        ImuSource::ScaledImu => r.scaled_imu_hz = 25.0,
        ImuSource::HighresImu => r.highres_imu_hz = 25.0,
        other => panic!("the simulator sends no {other}"),
    }
    r
}

/// The message types a flight carries.
fn imu_messages(f: &SimFlight) -> Vec<&'static str> {
    use mavlink::Message;
    let mut names: Vec<&'static str> = f
        .messages
        .iter()
        .map(|(_, m)| m.message_name())
        .filter(|n| n.contains("IMU"))
        .collect();
    names.sort();
    names.dedup();
    names
}

/// Vehicle time of the first armed HEARTBEAT.
fn armed_at(f: &SimFlight) -> f64 {
    f.messages
        .iter()
        .find_map(|(t, m)| match m {
            MavMessage::HEARTBEAT(hb) if heartbeat_armed(hb) => Some(*t),
            _ => None,
        })
        .expect("the flight arms")
}

/// Flies `messages` to a daemon configured by `edit`; returns the STATUSTEXTs
/// (vehicle time, text) and the final status.
async fn fly_live(
    model: &std::path::Path,
    edit: impl FnOnce(&mut uavdiag::daemon::config::Config),
    messages: &[(f64, MavMessage)],
) -> (Vec<(f64, String)>, uavdiag::diagnosis::status::StatusReport) {
    let port = free_udp_port();
    let mut cfg = config(format!("udpin:127.0.0.1:{port}"), model);
    edit(&mut cfg);
    let daemon = Daemon::start(cfg);
    let vehicle = Vehicle::new(port).await;
    vehicle.fly(messages, SPEED, None).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let status = vehicle.query_status().await;
    daemon.stop().await.unwrap();
    let texts = vehicle
        .statustexts()
        .into_iter()
        .map(|(t, _, s)| (t, s))
        .collect();
    (texts, status)
}

/// The live and the offline diagnosis of a flight whose only IMU is `imu`.
async fn diagnosed_with_only(imu: ImuSource, seed: u64, want_id: i32, dir_name: &str) {
    let dir = TempDir::new(dir_name);
    let model = dir.file("drift.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Drift));
    let f = flight(seed, only(imu));
    assert_eq!(imu_messages(&f), [imu.gyro_message()], "the stream's IMU");
    let armed = armed_at(&f);

    // Live, default configuration (auto).
    let (texts, status) = fly_live(&model, |_| {}, &f.messages).await;
    eprintln!("{imu}: {texts:?}\n{}", status.render());
    assert!(
        texts.iter().all(|(_, t)| !t.contains("stale")),
        "{imu}: stale {texts:?}"
    );
    let (t_fault, _) = texts
        .iter()
        .find(|(_, t)| t == "uavdiag: DRIFT c1 100%")
        .unwrap_or_else(|| panic!("{imu}: no diagnosis in {texts:?}"));
    // The window fills in the 10 s after arming (the disarmed ticks are idle).
    let late = t_fault - (armed + WINDOW_S);
    eprintln!("{imu}: DRIFT raised {late:.2} s after the first full window");
    assert!(
        late <= DIAGNOSED_WITHIN_S,
        "{imu}: diagnosed {late:.1} s after the first full window"
    );
    assert_eq!(status.ints["st_imu"], want_id, "{imu}");
    assert!(
        status.floats["st_hz_imu"] > 0.0,
        "{imu}: the rate of the IMU in use"
    );
    assert!(
        status
            .render()
            .contains(&format!("body rates   from {}", imu.gyro_message())),
        "{}",
        status.render()
    );

    // Offline: the .tlog imports by default and `diagnose` finds the same.
    let tlog = dir.file("flight.tlog");
    write_tlog(&tlog, &f);
    let (series, report) = import_file(&tlog, &ImportConfig::default())
        .unwrap_or_else(|e| panic!("{imu}: the default import refused the tlog: {e}"));
    assert!(report.missing.is_empty());
    assert!(series.valid.iter().filter(|v| **v).count() > 300);
    assert_eq!(report.extract.as_ref().unwrap().imu_source, Some(imu));
    let (ok, out, err) = uavdiag(&[
        "diagnose",
        tlog.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ]);
    assert!(ok, "{imu}: {err}\n{out}");
    assert!(
        out.contains(&format!("gyro:     auto ({})", imu.gyro_message())),
        "{out}"
    );
    assert!(
        out.lines()
            .any(|l| l.contains("FAULT") && l.contains("drift") && l.contains("c1")),
        "{imu}: no diagnosis offline\n{out}"
    );
    let (ok, out, _) = uavdiag(&["inspect", tlog.to_str().unwrap()]);
    assert!(ok, "{out}");
    assert!(
        out.contains(&format!("gyro source auto ({})", imu.gyro_message())),
        "{out}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scaled_imu_only_stream_is_diagnosed_not_stale() {
    diagnosed_with_only(ImuSource::ScaledImu, 41, 26, "scaled-only").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_highres_imu_only_stream_is_diagnosed_not_stale() {
    diagnosed_with_only(ImuSource::HighresImu, 42, 105, "highres-only").await;
}

/// The starting point, kept as a control: fixed to RAW_IMU, the
/// daemon sits stale on a SCALED_IMU stream and diagnoses nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fixed_to_raw_imu_the_same_stream_is_stale() {
    let dir = TempDir::new("fixed-raw");
    let model = dir.file("drift.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Drift));
    let f = flight(41, only(ImuSource::ScaledImu));
    let end = armed_at(&f) + WINDOW_S + 5.0;
    let part: Vec<(f64, MavMessage)> = f
        .messages
        .iter()
        .filter(|(t, _)| *t < end)
        .cloned()
        .collect();
    let (texts, status) = fly_live(
        &model,
        |c| c.telemetry.gyro_source = GyroSource::Fixed(ImuSource::RawImu),
        &part,
    )
    .await;
    assert!(
        texts
            .iter()
            .any(|(_, t)| t == "uavdiag: telemetry stale (no RAW_IMU)"),
        "{texts:?}"
    );
    assert!(texts.iter().all(|(_, t)| !t.contains("DRIFT")), "{texts:?}");
    assert_eq!(
        status.ints["st_imu"], 27,
        "fixed: RAW_IMU, streaming or not"
    );
}

/// RAW_IMU stops 20 s into the flight; SCALED_IMU goes on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_imu_stopping_mid_flight_hands_over_to_scaled_imu() {
    let dir = TempDir::new("handover");
    let model = dir.file("drift.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Drift));
    let f = flight(43, StreamRates::default());
    assert_eq!(imu_messages(&f), ["RAW_IMU", "SCALED_IMU"]);
    let stop = f.start_s + 20.0;
    let messages: Vec<(f64, MavMessage)> = f
        .messages
        .iter()
        .filter(|(t, m)| !(matches!(m, MavMessage::RAW_IMU(_)) && *t >= stop))
        .cloned()
        .collect();
    let (texts, status) = fly_live(&model, |_| {}, &messages).await;
    eprintln!("{texts:?}\n{}", status.render());
    assert!(texts.iter().all(|(_, t)| !t.contains("stale")), "{texts:?}");
    assert_eq!(status.ints["st_imu"], 26, "SCALED_IMU at the end");
    // A diagnosis after the handover too (the window refilled from SCALED_IMU).
    assert!(
        texts
            .iter()
            .any(|(t, s)| *t > stop + 1.0 && s == "uavdiag: DRIFT c1 100%"),
        "{texts:?}"
    );

    let tlog = dir.file("handover.tlog");
    let handed = SimFlight {
        messages,
        ..f.clone()
    };
    write_tlog(&tlog, &handed);
    let (ok, out, err) = uavdiag(&["inspect", tlog.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("gyro source auto (SCALED_IMU at the end; 1 switch)"),
        "{out}"
    );
    let (_, report) = import_file(&tlog, &ImportConfig::default()).unwrap();
    let x = report.extract.unwrap();
    assert_eq!(
        (x.imu_source, x.imu_switches),
        (Some(ImuSource::ScaledImu), 2)
    );
    // The handover breaks the series once: no window spans two IMUs.
    assert_eq!(report.resample.gaps, 1);
}

/// Where RAW_IMU streams (with SCALED_IMU, as the simulator sends them),
/// `auto` reads RAW_IMU from its first message: the very series RAW_IMU makes.
#[test]
fn auto_makes_the_raw_imu_series_where_raw_imu_streams() {
    for seed in [1, 2, 3] {
        let f = flight(seed, StreamRates::default());
        let msgs = || f.messages.iter().map(|(_, m)| (ap_header(0), m.clone()));
        let mut fixed = ImportConfig::default();
        fixed.extract.gyro_source = ImuSource::RawImu.into();
        let (want, _) = series_from_messages(msgs(), &fixed).unwrap();
        let (got, report) = series_from_messages(msgs(), &ImportConfig::default()).unwrap();
        assert_eq!(got.t0_s, want.t0_s, "seed {seed}");
        assert_eq!(got.valid, want.valid, "seed {seed}");
        assert!(got.samples == want.samples, "seed {seed}: other values");
        let x = report.extract.unwrap();
        assert_eq!((x.imu_source, x.imu_switches), (Some(ImuSource::RawImu), 1));
    }
}
