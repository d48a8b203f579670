//! The daemon end to end under bad conditions, with a model that always says
//! healthy (so any fault message is a false one): a TCP link the autopilot
//! closes, a flood at 10× the requested rate mixed with corrupt frames, NaN
//! fields, other systems' traffic and an autopilot reboot. Each must be
//! survived, never turn into a fault, and show in `status`.

mod common;

use std::cell::Cell;
use std::time::Duration;

use common::e2e::*;
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavSeverity, MavState, ATTITUDE_DATA, HEARTBEAT_DATA,
};
use mavlink::{MavHeader, Message};
use tokio::net::TcpListener;
use uavdiag::classes::FaultClass;
use uavdiag::sim::{fly, Profile, SimConfig, StreamRates};

fn summary(texts: &[(f64, MavSeverity, String)]) -> Vec<String> {
    texts
        .iter()
        .map(|(t, _, s)| format!("{t:.1} {s}"))
        .collect()
}

fn no_fault(texts: &[(f64, MavSeverity, String)]) {
    assert!(
        texts
            .iter()
            .all(|(_, s, _)| *s != MavSeverity::MAV_SEVERITY_CRITICAL),
        "a fault from a healthy model: {:?}",
        summary(texts)
    );
}

fn hover(seed: u64, duration_s: f64, rates: StreamRates) -> uavdiag::sim::SimFlight {
    fly(SimConfig {
        seed,
        duration_s,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        rates,
        ..SimConfig::default()
    })
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_closed_tcp_link_is_stale_then_reconnects_and_recovers() {
    let dir = TempDir::new("tcp");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let daemon = Daemon::start(config(format!("tcpout:127.0.0.1:{port}"), &model));
    let flight = hover(21, 30.0, StreamRates::default());
    let (first, second) = flight.messages.split_at(flight.messages.len() / 2);
    let accept = || async {
        let (s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
            .await
            .expect("the daemon did not connect")
            .unwrap();
        Vehicle::tcp(s)
    };

    let before = accept().await;
    before.fly(first, 10.0, None).await;
    let healthy = before
        .wait_for(0, Duration::from_secs(2), |h| {
            h.statustext().filter(|(_, t)| body(t) == "healthy")
        })
        .await;
    assert!(healthy.is_some(), "{:?}", summary(&before.statustexts()));
    // The autopilot closes the connection (a SITL restart, a cable).
    drop(before);

    let after = accept().await;
    // Quiet for a moment: the daemon must not call it healthy meanwhile.
    tokio::time::sleep(Duration::from_millis(400)).await;
    after.fly(second, 10.0, None).await;
    let back = after
        .wait_for(0, Duration::from_secs(2), |h| {
            h.statustext().filter(|(_, t)| body(t) == "healthy")
        })
        .await;
    let status = after.query_status().await;
    daemon.stop().await.expect("the daemon stops cleanly");

    let texts = after.statustexts();
    eprintln!("after reconnecting:\n  {}", summary(&texts).join("\n  "));
    let bodies: Vec<&str> = texts.iter().map(|(_, _, t)| body(t)).collect();
    assert_eq!(
        &bodies[..3],
        &[
            "telemetry stale (no telemetry)",
            "telemetry back, warming up",
            "healthy"
        ],
        "stale after the drop, then a fresh window"
    );
    assert!(back.is_some());
    no_fault(&texts);
    // Its first HEARTBEAT on the new connection says STANDBY (stale).
    let first_beat = after
        .heard()
        .iter()
        .find_map(|h| h.heartbeat_status())
        .unwrap();
    assert_eq!(first_beat, MavState::MAV_STATE_STANDBY);
    assert_eq!(status.ints["st_reconn"], 1, "{}", status.render());
    assert_eq!(status.ints["st_state"], 1, "{}", status.render());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn floods_corrupt_frames_nan_foreign_traffic_and_a_reboot_are_counted_and_survived() {
    let dir = TempDir::new("flood");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let port = free_udp_port();
    let daemon = Daemon::start(config(format!("udpin:127.0.0.1:{port}"), &model));
    // 200 Hz per stream: 10× the 20 Hz the daemon asks for.
    let flood = StreamRates {
        attitude_hz: 200.0,
        servo_output_raw_hz: 200.0,
        raw_imu_hz: 200.0,
        scaled_imu_hz: 0.0,
        jitter_ms: 0.3,
        ..StreamRates::default()
    };
    let flight = hover(22, 16.0, flood);
    let vehicle = Vehicle::new(port).await;
    let (bad_crc, undecodable, foreign, nan) =
        (Cell::new(0u64), Cell::new(0), Cell::new(0), Cell::new(0));
    let bump = |c: &Cell<u64>, n: u64| c.set(c.get() + n);
    let speed = 2.0;
    // The daemon knows the autopilot from its first HEARTBEAT on: the junk
    // starts after it, so that every piece is counted as what it is.
    let known_from = flight
        .messages
        .iter()
        .find_map(|(t, m)| matches!(m, MavMessage::HEARTBEAT(_)).then_some(*t + 0.1))
        .unwrap();
    vehicle
        .fly_with(&flight.messages, speed, None, |i, t| {
            let v = &vehicle;
            let (bad_crc, undecodable, foreign, nan) = (&bad_crc, &undecodable, &foreign, &nan);
            async move {
                if t < known_from {
                    return;
                }
                if i % 50 == 10 {
                    // A frame damaged in transit: its sequence number is lost.
                    let mut f = encode(ap_header(v.next_seq()), &attitude_at(t, 0.0));
                    f[12] ^= 0x55;
                    v.send_raw(&f).await;
                    bump(bad_crc, 1);
                }
                if i % 50 == 20 {
                    v.send_raw(&undecodable_heartbeat(v.next_seq())).await;
                    bump(undecodable, 1);
                }
                if i % 50 == 30 {
                    // Another vehicle and a ground station on the same link.
                    let other = MavHeader {
                        system_id: 2,
                        component_id: 1,
                        sequence: 0,
                    };
                    v.send_as(other, &attitude_at(t, 1.0)).await;
                    let gcs = MavHeader {
                        system_id: 255,
                        component_id: 190,
                        sequence: 0,
                    };
                    v.send_as(gcs, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
                        .await;
                    bump(foreign, 2);
                }
                if i % 200 == 40 {
                    v.send(&attitude_at(t, f32::NAN)).await;
                    bump(nan, 1);
                }
            }
        })
        .await;
    let (bad_crc, undecodable, foreign, nan) =
        (bad_crc.get(), undecodable.get(), foreign.get(), nan.get());
    // (The status replies carry a STATUSTEXT of the state: count before them.)
    let flood_texts = vehicle.statustexts();
    let mid = vehicle.query_status().await;
    // The autopilot reboots: its clock starts again near zero.
    let reboot = fly(SimConfig {
        seed: 23,
        duration_s: 14.0,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        boot_offset_s: Some(3.0),
        ..SimConfig::default()
    })
    .unwrap();
    let mark = vehicle.heard_len();
    vehicle.fly(&reboot.messages, 5.0, None).await;
    let reboot_texts = vehicle.statustexts()[flood_texts.len() + 1..].to_vec();
    let end = vehicle.query_status().await;
    daemon.stop().await.expect("the daemon stops cleanly");

    let texts = vehicle.statustexts();
    eprintln!("statustexts:\n  {}", summary(&texts).join("\n  "));
    eprintln!("status after the flood:\n{}", mid.render());
    eprintln!("status at the end:\n{}", end.render());
    no_fault(&texts);
    let bodies = |t: &[(f64, MavSeverity, String)]| -> Vec<String> {
        t.iter().map(|(_, _, s)| body(s).to_string()).collect()
    };
    assert_eq!(
        bodies(&flood_texts),
        ["healthy"],
        "diagnosed through the flood"
    );
    assert_eq!(
        bodies(&reboot_texts),
        ["warming up (0/100)", "healthy"],
        "a fresh window after the reboot"
    );
    let m = &mid.ints;
    assert_eq!(m["st_state"], 1, "healthy after the flood");
    assert!(m["st_corrupt"] as u64 >= undecodable, "{}", mid.render());
    assert!(m["st_lost"] as u64 >= bad_crc, "{}", mid.render());
    assert!(m["st_foreign"] as u64 >= foreign, "{}", mid.render());
    assert!(m["st_nan"] as u64 >= nan, "{}", mid.render());
    // 200 Hz of vehicle time at 2× is 400 Hz on the wall clock.
    let att = mid.floats["st_hz_att"];
    assert!((300.0..500.0).contains(&att), "ATTITUDE at {att} Hz");
    assert!(m["st_infer"] > 0);
    let e = &end.ints;
    assert!(e["st_clkrst"] >= 1, "{}", end.render());
    assert_eq!(e["st_state"], 1, "{}", end.render());
    // The reboot makes the daemon ask for the streams again.
    let asked_again = vehicle
        .heard()
        .iter()
        .skip(mark)
        .filter(|h| {
            matches!(&h.msg, MavMessage::COMMAND_LONG(c)
                if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL)
        })
        .count();
    assert!(asked_again >= 3, "{asked_again} requests after the reboot");
}

fn attitude_at(t: f64, roll: f32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: (t * 1e3) as u32,
        roll,
        ..Default::default()
    })
}

/// A frame with a valid CRC whose payload does not decode: a HEARTBEAT with
/// an out-of-range MAV_TYPE.
fn undecodable_heartbeat(seq: u8) -> Vec<u8> {
    let mut f = encode(
        ap_header(seq),
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
    );
    f[10 + 4] = 200;
    let len = f[1] as usize;
    let crc = mavlink::calculate_crc(&f[1..10 + len], MavMessage::extra_crc(0));
    f[10 + len..10 + len + 2].copy_from_slice(&crc.to_le_bytes());
    f
}
