//! The simulated vehicle on UDP: ArduCopter's defaults (HEARTBEAT only),
//! MAV_CMD_SET_MESSAGE_INTERVAL honoured and acknowledged, rates as measured
//! by a listener on the vehicle's own clock, and a reboot that restarts the
//! clock, the sequence numbers and the stream settings.

mod common;

use std::collections::BTreeMap;

use common::vehicle::*;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavType, ATTITUDE_DATA,
    COMMAND_LONG_DATA, HIGHRES_IMU_DATA, RAW_IMU_DATA, SCALED_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
};
use mavlink::{MavHeader, Message, MessageData};

use uavdiag::vehicle::link::VehicleLink;
use uavdiag::vehicle::sim_vehicle::{self, SimVehicleConfig, VehicleObserver};

fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        command: cmd,
        param1: p1,
        param2: p2,
        ..Default::default()
    })
}

fn set_interval(id: u32, us: f32) -> MavMessage {
    command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id as f32, us)
}

/// Starts a vehicle on udpin; returns its task and address.
async fn vehicle(
    cfg: SimVehicleConfig,
) -> (
    tokio::task::JoinHandle<anyhow::Result<sim_vehicle::SimRunSummary>>,
    std::net::SocketAddr,
) {
    let link = VehicleLink::open("udpin:127.0.0.1:0").await.unwrap();
    let addr = link.local_addr().unwrap();
    let task = tokio::spawn(sim_vehicle::run(
        cfg,
        link,
        VehicleObserver::default(),
        std::future::pending(),
    ));
    (task, addr)
}

/// Messages by type with their boot times, within `[from, to)` of boot time.
fn rate(msgs: &[(MavHeader, MavMessage)], id: u32, from: f64, to: f64) -> f64 {
    let n = msgs
        .iter()
        .filter(|(_, m)| m.message_id() == id)
        .filter_map(|(_, m)| boot_s(m))
        .filter(|t| (from..to).contains(t))
        .count();
    n as f64 / (to - from)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeat_only_until_asked_then_the_requested_rates_with_acks() {
    let cfg = SimVehicleConfig {
        sim: sim(3, 30.0),
        speed: 10.0,
        ..SimVehicleConfig::default()
    };
    let (task, addr) = vehicle(cfg).await;
    let mut peer = Peer::bind().await;
    // udpin: the vehicle speaks once someone has.
    peer.send_to(addr, &gcs_heartbeat()).await;
    let mut before = Vec::new();
    while before.len() < 3 {
        before.push(peer.next().await);
    }
    for (h, m) in &before {
        assert_eq!((h.system_id, h.component_id), (1, 1));
        match m {
            MavMessage::HEARTBEAT(hb) => {
                assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
                assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
            }
            other => panic!("ArduCopter sends only HEARTBEAT until asked, got {other:?}"),
        }
    }
    let asks = [
        (RAW_IMU_DATA::ID, 20_000.0),
        (ATTITUDE_DATA::ID, 100_000.0),
        (SCALED_IMU_DATA::ID, 40_000.0),
        (HIGHRES_IMU_DATA::ID, 10_000.0),
        (24, 100_000.0), // GPS_RAW_INT: not simulated
    ];
    for (id, us) in asks {
        peer.send_to(addr, &set_interval(id, us)).await;
    }
    // Deprecated in MAVLink, still answered by ArduPilot.
    #[allow(deprecated)]
    let get = command(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        RAW_IMU_DATA::ID as f32,
        0.0,
    );
    peer.send_to(addr, &get).await;
    let summary = tokio::time::timeout(WAIT, task)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    let msgs: Vec<_> = before.into_iter().chain(peer.drain()).collect();
    let acks: Vec<MavResult> = msgs
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .collect();
    use MavResult::*;
    assert_eq!(
        acks,
        [
            MAV_RESULT_ACCEPTED,
            MAV_RESULT_ACCEPTED,
            MAV_RESULT_ACCEPTED,
            MAV_RESULT_ACCEPTED,
            MAV_RESULT_DENIED,
            MAV_RESULT_ACCEPTED
        ]
    );
    assert!(msgs.iter().any(|(_, m)| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id as u32 == RAW_IMU_DATA::ID && i.interval_us == 20_000)));
    // Measured on the vehicle's clock from 2 s after the requests.
    let t_req = msgs
        .iter()
        .find_map(|(_, m)| match m {
            MavMessage::ATTITUDE(a) => Some(f64::from(a.time_boot_ms) * 1e-3),
            _ => None,
        })
        .expect("ATTITUDE after the request");
    let end = msgs
        .iter()
        .filter_map(|(_, m)| boot_s(m))
        .fold(0.0, f64::max);
    let (from, to) = (t_req + 2.0, end - 0.5);
    assert!(to - from > 15.0, "{from}..{to}");
    let mut rates = BTreeMap::new();
    for (id, want) in [
        (RAW_IMU_DATA::ID, 50.0),
        (ATTITUDE_DATA::ID, 10.0),
        (SCALED_IMU_DATA::ID, 25.0),
        (HIGHRES_IMU_DATA::ID, 100.0),
        (SERVO_OUTPUT_RAW_DATA::ID, 0.0),
    ] {
        let r = rate(&msgs, id, from, to);
        rates.insert(id, r);
        assert!(
            (r - want).abs() <= 0.03 * want + 0.1,
            "message {id}: {r:.2} Hz, asked {want} Hz"
        );
    }
    eprintln!("measured rates (Hz) by message id: {rates:?}");
    // The vehicle counted what it sent the same way.
    assert_eq!(summary.sent.get("SERVO_OUTPUT_RAW"), None);
    assert_eq!(summary.commands.len(), 6, "{:?}", summary.commands);
    // Armed in flight.
    assert!(
        msgs.iter().any(|(_, m)| matches!(m,
        MavMessage::HEARTBEAT(h) if h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)))
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reboot_restarts_the_clock_the_sequence_and_the_stream_rates() {
    let cfg = SimVehicleConfig {
        sim: sim(4, 30.0),
        speed: 10.0,
        // SRn_ = 5 Hz, so the groups stream before and after the reboot.
        stream_rate_hz: 5.0,
        reboot_at_s: Some(15.0),
        ..SimVehicleConfig::default()
    };
    let (task, addr) = vehicle(cfg).await;
    let mut peer = Peer::bind().await;
    peer.send_to(addr, &gcs_heartbeat()).await;
    // Wait for the flight to start (the first packet stays in the queue).
    while peer.rx.is_empty() {
        tokio::time::sleep(std::time::Duration::from_millis(2)).await;
    }
    peer.send_to(addr, &set_interval(RAW_IMU_DATA::ID, 20_000.0))
        .await;
    let summary = tokio::time::timeout(WAIT, task)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(summary.rebooted);
    let timed = peer.drain_timed();
    let msgs: Vec<(MavHeader, MavMessage)> =
        timed.iter().map(|(_, h, m)| (*h, m.clone())).collect();
    // The boot clock goes back once, to the few seconds a boot takes.
    let times: Vec<(usize, f64)> = msgs
        .iter()
        .enumerate()
        .filter(|(_, (_, m))| matches!(m, MavMessage::ATTITUDE(_)))
        .map(|(i, (_, m))| (i, boot_s(m).unwrap()))
        .collect();
    let backs: Vec<usize> = times
        .windows(2)
        .filter(|w| w[1].1 < w[0].1)
        .map(|w| w[1].0)
        .collect();
    assert_eq!(backs.len(), 1, "one clock reset expected");
    let at = backs[0];
    let (_, last_before) = times.iter().rev().find(|(i, _)| *i < at).unwrap();
    let first_after = boot_s(&msgs[at].1).unwrap();
    assert!(*last_before > 15.0, "{last_before}");
    assert!(
        (4.0..4.5).contains(&first_after),
        "boot time after the reboot: {first_after}"
    );
    // The silence is the longest pause on the wall clock (4 s at 10×); the
    // first packet after it starts the sequence numbers again, and the
    // clock goes back there.
    let (gap_at, gap) = timed
        .windows(2)
        .enumerate()
        .map(|(i, w)| (i + 1, w[1].0 - w[0].0))
        .max_by_key(|(_, d)| *d)
        .unwrap();
    assert!(gap.as_secs_f64() > 0.25, "longest pause {gap:?}");
    // Every packet arrived in order: numbered from 0 at the start, and again
    // from 0 after the silence.
    for (j, (h, _)) in msgs[..gap_at].iter().enumerate() {
        assert_eq!(h.sequence, j as u8);
    }
    for (k, (h, _)) in msgs[gap_at..].iter().enumerate() {
        assert_eq!(h.sequence, k as u8);
    }
    assert!(msgs[gap_at..at]
        .iter()
        .all(|(_, m)| boot_s(m).is_none_or(|t| t < 5.0)));
    // Rates: RAW_IMU at the asked 50 Hz before, back to the 5 Hz default after.
    let raw: Vec<f64> = msgs
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::RAW_IMU(r) => Some(r.time_usec as f64 * 1e-6),
            _ => None,
        })
        .collect();
    let reset = raw.windows(2).position(|w| w[1] < w[0]).unwrap() + 1;
    let (before, after) = raw.split_at(reset);
    let span = |v: &[f64]| v.last().unwrap() - v.first().unwrap();
    let r_after = (after.len() - 1) as f64 / span(after);
    assert!(
        (r_after - 5.0).abs() < 0.3,
        "after the reboot: {r_after} Hz"
    );
    let late: Vec<f64> = before
        .iter()
        .copied()
        .filter(|t| *t > before[0] + 3.0)
        .collect();
    let r_before = (late.len() - 1) as f64 / span(&late);
    assert!(
        (r_before - 50.0).abs() < 1.5,
        "before the reboot: {r_before} Hz"
    );
    // About 4 s of silence on the vehicle's Unix clock (SYSTEM_TIME).
    let unix: Vec<u64> = msgs
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::SYSTEM_TIME(s) => Some(s.time_unix_usec),
            _ => None,
        })
        .collect();
    let gap = unix
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .max()
        .unwrap();
    assert!(
        (4.0e6..4.5e6).contains(&(gap as f64)),
        "longest silence {gap} µs"
    );
}
