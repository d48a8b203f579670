//! Faults from `--fault` in the vehicle's messages: the same flight flown
//! twice (deterministic from its seed), healthy and faulted, recorded with
//! `--record`; record by record the faulted fields differ by the fault, in
//! the message's own units, and nothing else does.

mod common;

use std::path::Path;

use common::vehicle::*;
use mavlink::dialects::ardupilotmega::MavMessage;

use uavdiag::faults::FaultSpec;
use uavdiag::logs::tlog::{TlogItem, TlogReader, TlogRecord};
use uavdiag::variables::Var;
use uavdiag::vehicle::healthy_std;
use uavdiag::vehicle::link::VehicleLink;
use uavdiag::vehicle::sim_vehicle::{self, SimVehicleConfig, VehicleObserver};

async fn fly_recorded(faults: &[&str], record: &Path) -> sim_vehicle::SimRunSummary {
    // A peer that listens and never answers: udpout is up at once.
    let peer = Peer::bind().await;
    let link = VehicleLink::open(&format!("udpout:127.0.0.1:{}", peer.port()))
        .await
        .unwrap();
    let cfg = SimVehicleConfig {
        sim: sim(11, 40.0),
        speed: 0.0,
        stream_rate_hz: 10.0,
        faults: faults
            .iter()
            .map(|f| f.parse::<FaultSpec>().unwrap())
            .collect(),
        record: Some(record.to_path_buf()),
        ..SimVehicleConfig::default()
    };
    let s = tokio::time::timeout(
        WAIT,
        sim_vehicle::run(
            cfg,
            link,
            VehicleObserver::default(),
            std::future::pending(),
        ),
    )
    .await
    .unwrap()
    .unwrap();
    drop(peer);
    s
}

fn records(path: &Path) -> Vec<TlogRecord> {
    TlogReader::open(path)
        .unwrap()
        .map(|i| match i.unwrap() {
            TlogItem::Record(r) => *r,
            other => panic!("corrupt record in our own recording: {other:?}"),
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn faults_rewrite_only_their_fields_in_the_fields_units() {
    let dir = std::env::temp_dir().join(format!("uavdiag-vehicle-faults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (healthy_path, faulty_path) = (dir.join("healthy.tlog"), dir.join("faulty.tlog"));
    let faults = [
        "az:scale@10+5",       // RAW_IMU zacc, milli-g
        "roll_rate:bias@20+5", // RAW_IMU xgyro, mrad/s
        "c2:damage@28+2",      // SERVO_OUTPUT_RAW servo2_raw, µs
        "pitch:lock@32+3",     // ATTITUDE pitch, rad
    ];
    let h = fly_recorded(&[], &healthy_path).await;
    let f = fly_recorded(&faults, &faulty_path).await;
    assert_eq!(h.sent, f.sent, "a fault must not change what is sent");
    assert_eq!(h.faulted, 0);
    let (hr, fr) = (records(&healthy_path), records(&faulty_path));
    assert_eq!(hr.len(), fr.len());

    let std = healthy_std::of_simulated_flight(&sim(11, 40.0), 10.0).unwrap();
    let bias_mrad = f64::from(std[Var::RollRate.index()]) * 1000.0;
    let lock_rad = std[Var::Pitch.index()];
    assert!(bias_mrad > 5.0 && lock_rad > 0.0, "{bias_mrad} {lock_rad}");

    let t0 = hr[0].unix_us;
    let mut changed = 0;
    let mut seen = [0usize; 4];
    for (a, b) in hr.iter().zip(&fr) {
        assert_eq!(a.unix_us, b.unix_us);
        // The flight's clock, from its first record (sent within the first
        // base period, 10 ms, of the flight: hence the margins below).
        let t = (a.unix_us - t0) as f64 * 1e-6;
        let within = |from: f64, to: f64| t >= from - 0.011 && t < to;
        if a.raw == b.raw {
            continue;
        }
        changed += 1;
        match (&a.message, &b.message) {
            (MavMessage::RAW_IMU(x), MavMessage::RAW_IMU(y)) if within(10.0, 15.0) => {
                let want = (f64::from(x.zacc) * 1.2).round();
                assert!(
                    (f64::from(y.zacc) - want).abs() <= 1.0,
                    "{} vs {want}",
                    y.zacc
                );
                assert_eq!((x.xgyro, x.xacc), (y.xgyro, y.xacc));
                seen[0] += 1;
            }
            (MavMessage::RAW_IMU(x), MavMessage::RAW_IMU(y)) if within(20.0, 25.0) => {
                let d = f64::from(y.xgyro) - f64::from(x.xgyro);
                assert!(
                    (d - bias_mrad).abs() <= 1.0,
                    "bias {d} mrad/s, want {bias_mrad}"
                );
                assert_eq!((x.zacc, x.ygyro), (y.zacc, y.ygyro));
                seen[1] += 1;
            }
            (MavMessage::SERVO_OUTPUT_RAW(x), MavMessage::SERVO_OUTPUT_RAW(y))
                if within(28.0, 30.0) =>
            {
                assert_eq!(y.servo2_raw, 0);
                assert!(x.servo2_raw > 1000);
                assert_eq!(
                    (x.servo1_raw, x.servo3_raw, x.servo4_raw),
                    (y.servo1_raw, y.servo3_raw, y.servo4_raw)
                );
                seen[2] += 1;
            }
            (MavMessage::ATTITUDE(x), MavMessage::ATTITUDE(y)) if within(32.0, 35.0) => {
                assert_eq!(y.pitch, lock_rad);
                assert_eq!((x.roll, x.yaw, x.rollspeed), (y.roll, y.yaw, y.rollspeed));
                seen[3] += 1;
            }
            (x, y) => panic!("at {t:.3} s an unfaulted message changed: {x:?} → {y:?}"),
        }
    }
    // 10 Hz streams: about 50, 50, 20 and 30 faulted messages.
    assert_eq!(changed as u64, f.faulted);
    for (n, want) in seen.iter().zip([50, 50, 20, 30]) {
        assert!((*n as i64 - want).abs() <= 2, "{seen:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn faults_without_a_sensor_are_refused_before_the_flight() {
    let link = VehicleLink::open("udpout:127.0.0.1:9").await.unwrap();
    let cfg = SimVehicleConfig {
        sim: sim(1, 10.0),
        faults: vec!["yaw_acc:bias@2".parse().unwrap()],
        ..SimVehicleConfig::default()
    };
    let e = sim_vehicle::run(
        cfg,
        link,
        VehicleObserver::default(),
        std::future::pending(),
    )
    .await
    .unwrap_err()
    .to_string();
    assert!(e.contains("yaw_acc is derived from yaw_rate"), "{e}");
}
