//! `replay` of a DataFlash .bin (a real quad's SD-card log): it becomes the
//! MAVLink a vehicle would send, and a receiver that imports that telemetry
//! the way the daemon does gets the same 16-variable series as the direct
//! import of the .bin, to the resolution of the MAVLink fields.

mod common;

use std::f64::consts::{PI, TAU};

use common::vehicle::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;

use uavdiag::logs::import::{import_file, series_from_messages, ImportConfig};
use uavdiag::variables::{Var, N_VARS};
use uavdiag::vehicle::link::VehicleLink;
use uavdiag::vehicle::replay::{replay, ReplayConfig, ReplaySummary};

const BIN: &str = "forum_log_0038_mechanical_failure_quad.bin";

/// Replays the real log `name` at 50× to a UDP peer on loopback: the
/// replay's summary and every message the peer heard.
async fn replay_to_a_peer(name: &str) -> (ReplaySummary, Vec<(MavHeader, MavMessage)>) {
    let mut peer = Peer::bind().await;
    let link = VehicleLink::open(&format!("udpout:127.0.0.1:{}", peer.port()))
        .await
        .unwrap();
    let cfg = ReplayConfig {
        speed: 50.0,
        ..ReplayConfig::new(real(name))
    };
    let summary = tokio::time::timeout(WAIT, replay(cfg, link, std::future::pending()))
        .await
        .unwrap()
        .unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    (summary, peer.drain())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bin_replays_as_the_telemetry_of_the_same_flight() {
    let (summary, msgs) = replay_to_a_peer(BIN).await;
    assert_eq!(msgs.len() as u64, summary.sent);
    assert!(summary.dataflash.as_ref().unwrap().messages > 9000);
    assert!(msgs
        .iter()
        .all(|(h, _)| (h.system_id, h.component_id) == (1, 1)));

    let (direct, _) = import_file(&real(BIN), &ImportConfig::default()).unwrap();
    let (replayed, _) = series_from_messages(msgs.clone(), &ImportConfig::default()).unwrap();
    assert!(
        (direct.t0_s - replayed.t0_s).abs() < 1e-9,
        "{} vs {}",
        direct.t0_s,
        replayed.t0_s
    );
    assert_eq!(direct.len(), replayed.len());
    assert_eq!(direct.valid, replayed.valid);
    // Resolution of the fields: 1 mrad/s, 1 milli-g, 1 µs; angles are f32
    // but ATTITUDE's time is whole milliseconds (DataFlash has µs), so an
    // interpolated angle may be off by 1 ms of its change between the two
    // records around the tick. The derived accelerations differentiate the
    // gyro's rounding (×10 Hz).
    let rate_hz = 10.0;
    let att: Vec<(f64, [f32; 3])> = msgs
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::ATTITUDE(a) => {
                Some((f64::from(a.time_boot_ms) * 1e-3, [a.roll, a.pitch, a.yaw]))
            }
            _ => None,
        })
        .collect();
    // Fastest change (rad/s) of each angle between records near `t`.
    let att_slope = |t: f64| {
        let i = att.partition_point(|a| a.0 <= t);
        let mut s = [0f64; 3];
        for j in i.saturating_sub(2)..(i + 2).min(att.len()) {
            if j == 0 {
                continue;
            }
            let (t0, a0) = att[j - 1];
            let (t1, a1) = att[j];
            for k in 0..3 {
                let d = f64::from(a1[k] - a0[k]);
                let d = (d + PI).rem_euclid(TAU) - PI;
                s[k] = s[k].max(d.abs() / (t1 - t0).max(1e-3));
            }
        }
        s
    };
    let tol = |v: Var, t: f64| match v {
        Var::RollRate | Var::PitchRate | Var::YawRate => 0.5e-3 + 1e-6,
        Var::RollAcc | Var::PitchAcc | Var::YawAcc => 2.0 * 0.5e-3 * rate_hz + 1e-5,
        Var::Ax | Var::Ay | Var::Az => 0.5 * 9.80665e-3 + 1e-6,
        Var::C1 | Var::C2 | Var::C3 | Var::C4 => 0.5 + 1e-3,
        Var::Roll => 1e-3 * att_slope(t)[0] + 1e-6,
        Var::Pitch => 1e-3 * att_slope(t)[1] + 1e-6,
        Var::Yaw => 1e-3 * att_slope(t)[2] + 1e-6,
    };
    let mut worst = [0f32; N_VARS];
    for (i, (a, b)) in direct.samples.iter().zip(&replayed.samples).enumerate() {
        let t = direct.time_of(i);
        for v in Var::ALL {
            let k = v.index();
            let d = (a[k] - b[k]).abs();
            worst[k] = worst[k].max(d);
            assert!(
                f64::from(d) <= tol(v, t),
                "{v} at {t:.2} s: {} vs {}",
                a[k],
                b[k]
            );
        }
    }
    eprintln!("largest differences by variable: {worst:?}");
}

/// A text DataFlash log with NaN readings (a real AC 3.1.1 log): the same
/// path; what is not finite is dropped, never sent, as the import drops it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_text_log_with_nans_replays_to_the_same_ticks_as_its_import() {
    const LOG: &str = "loganalyzer_nan_ac311_quad.log";
    let (summary, msgs) = replay_to_a_peer(LOG).await;
    assert_eq!(msgs.len() as u64, summary.sent);
    assert!(summary.tlog.is_none());
    let stats = summary.dataflash.as_ref().unwrap();
    assert!(stats.messages > 0);
    let finite = |m: &MavMessage| match m {
        MavMessage::ATTITUDE(a) => [a.roll, a.pitch, a.yaw].iter().all(|x| x.is_finite()),
        _ => true,
    };
    assert!(msgs.iter().all(|(_, m)| finite(m)));
    let (direct, _) = import_file(&real(LOG), &ImportConfig::default()).unwrap();
    let (replayed, _) = series_from_messages(msgs, &ImportConfig::default()).unwrap();
    assert_eq!(direct.len(), replayed.len());
    assert_eq!(direct.valid, replayed.valid);
    eprintln!(
        "{}: {} records → {} messages, {} ticks ({} valid)",
        LOG,
        stats.messages,
        summary.sent,
        direct.len(),
        direct.valid.iter().filter(|v| **v).count()
    );
}
