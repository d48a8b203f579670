//! The daemon end to end on UDP loopback, with models whose answer is known
//! (random weights, class head pinned): a simulated flight from the ground
//! through arming, warmup, diagnosis, landing and silence, and what the
//! daemon must say at each step — STATUSTEXT, HEARTBEAT, NAMED_VALUE, stream
//! requests. The trained model's diagnoses are judged in `e2e_faults.rs`.

mod common;

use std::time::Duration;

use common::e2e::*;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavSeverity, MavState, MavType,
};
use uavdiag::classes::FaultClass;
use uavdiag::sim::{fly, Profile, SimConfig};

/// Vehicle time runs this many times faster than the wall clock.
const SPEED: f64 = 10.0;

fn first_index(texts: &[(f64, MavSeverity, String)], body_is: &str) -> Option<usize> {
    texts.iter().position(|(_, _, t)| body(t) == body_is)
}

/// Vehicle time of the first HEARTBEAT with the armed flag.
fn arm_time(flight: &uavdiag::sim::SimFlight) -> f64 {
    flight
        .messages
        .iter()
        .find_map(|(t, m)| match m {
            MavMessage::HEARTBEAT(h)
                if h.base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED) =>
            {
                Some(*t)
            }
            _ => None,
        })
        .expect("the flight arms")
}

/// The daemon on a free loopback udpin port, with a 10 Hz model that always
/// answers `class`: its temp dir (removed at drop), the port, the daemon.
fn daemon_with_model(name: &str, class: FaultClass) -> (TempDir, u16, Daemon) {
    let dir = TempDir::new(name);
    let model = dir.file("model.safetensors");
    write_model(&model, 10.0, Some(class));
    let port = free_udp_port();
    let daemon = Daemon::start(config(format!("udpin:127.0.0.1:{port}"), &model));
    (dir, port, daemon)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flight_from_the_ground_is_idle_then_warms_up_then_healthy_then_idle_then_stale() {
    let (_dir, port, daemon) = daemon_with_model("flow", FaultClass::Healthy);

    let flight = fly(SimConfig {
        seed: 11,
        duration_s: 70.0,
        profile: Profile::Hover,
        takeoff: true,
        landing: true,
        ..SimConfig::default()
    })
    .unwrap();
    let armed_at = arm_time(&flight);
    let vehicle = Vehicle::new(port).await;
    vehicle.fly(&flight.messages, SPEED, None).await;
    // Silence: the daemon must go stale within its timeout (1 s) and a bit.
    let quiet_from = vehicle.heard_len();
    let stale = vehicle
        .wait_for(quiet_from, Duration::from_secs(3), |h| {
            h.statustext()
                .filter(|(_, t)| body(t) == "telemetry stale (no telemetry)")
        })
        .await;
    daemon.stop().await.expect("the daemon stops cleanly");
    let stale = stale.expect("STALE after the telemetry stopped");
    assert_eq!(stale.0, MavSeverity::MAV_SEVERITY_WARNING);

    let texts = vehicle.statustexts();
    let summary: Vec<String> = texts
        .iter()
        .map(|(t, _, s)| format!("{t:.1} {s}"))
        .collect();
    eprintln!("statustexts:\n  {}", summary.join("\n  "));
    let idle = first_index(&texts, "disarmed, idle").expect("idle on the ground");
    let armed = first_index(&texts, "armed, warming up").expect("warming up once armed");
    let healthy = first_index(&texts, "healthy").expect("healthy after warmup");
    assert!(idle < armed && armed < healthy, "{summary:?}");
    // Arming is seen at the first armed HEARTBEAT (1 Hz).
    let (t_armed, sev, _) = &texts[armed];
    assert_eq!(*sev, MavSeverity::MAV_SEVERITY_INFO);
    assert!(
        (*t_armed - armed_at).abs() < 0.5,
        "armed at {armed_at}, told {t_armed}"
    );
    // Healthy after a full window: 100 ticks at 10 Hz, plus the first
    // (invalid) tick and the transport; never before.
    let (t_healthy, sev, _) = &texts[healthy];
    assert_eq!(*sev, MavSeverity::MAV_SEVERITY_INFO);
    let warmup = t_healthy - t_armed;
    assert!((9.9..12.0).contains(&warmup), "warmup took {warmup} s");
    // Landing disarms: idle again, once.
    let idle_again = texts
        .iter()
        .skip(healthy)
        .filter(|(_, _, t)| body(t) == "disarmed, idle")
        .count();
    assert_eq!(idle_again, 1, "{summary:?}");
    assert!(
        texts
            .iter()
            .all(|(_, s, _)| *s != MavSeverity::MAV_SEVERITY_CRITICAL),
        "no fault from a healthy model: {summary:?}"
    );
    assert_eq!(body(&texts.last().unwrap().2), "stopping");

    let heard = vehicle.heard();
    // Every message is ours: the autopilot's system, component 191.
    assert!(heard
        .iter()
        .all(|h| (h.header.system_id, h.header.component_id) == (1, 191)));
    // HEARTBEAT: onboard controller, STANDBY while idle or warming up, ACTIVE
    // while healthy; about 1 Hz.
    let beats: Vec<&Heard> = heard
        .iter()
        .filter(|h| h.heartbeat_status().is_some())
        .collect();
    for b in &beats {
        let MavMessage::HEARTBEAT(hb) = &b.msg else {
            unreachable!()
        };
        assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
        assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    }
    let span_s = (beats[beats.len() - 1].at - beats[0].at).as_secs_f64();
    let n = beats.len() as f64;
    assert!(
        (n - 1.0 - span_s).abs() <= 1.0,
        "{n} heartbeats over {span_s:.1} s"
    );
    let active = beats
        .iter()
        .filter(|b| b.heartbeat_status() == Some(MavState::MAV_STATE_ACTIVE))
        .count();
    assert!(active >= 1, "an ACTIVE heartbeat while healthy");
    assert!(beats
        .iter()
        .filter(|b| b.vehicle_s < armed_at)
        .all(|b| b.heartbeat_status() == Some(MavState::MAV_STATE_STANDBY)));
    // NAMED_VALUEs: diag_state 1 (healthy) with class 0 while healthy, 4 (idle) on the ground.
    let states: Vec<i32> = heard
        .iter()
        .filter_map(|h| h.named_int("diag_state"))
        .collect();
    assert!(states.contains(&1) && states.contains(&4), "{states:?}");
    let conf: Vec<f32> = heard
        .iter()
        .filter_map(|h| h.named_float("diag_conf"))
        .collect();
    assert!(conf.iter().any(|&c| c > 0.99), "{conf:?}");
    // The stream requests: ATTITUDE, SERVO_OUTPUT_RAW, RAW_IMU at 20 Hz, to (1, 1).
    let mut asked: Vec<(u32, f32)> = heard
        .iter()
        .filter_map(|h| match &h.msg {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                assert_eq!((c.target_system, c.target_component), (1, 1));
                Some((c.param1 as u32, c.param2))
            }
            _ => None,
        })
        .collect();
    asked.dedup();
    assert_eq!(
        asked,
        vec![(30, 50_000.0), (36, 50_000.0), (27, 50_000.0)],
        "each asked once (the vehicle accepts)"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fault_is_raised_after_the_debounce_and_earned_again_after_a_silence() {
    let (_dir, port, daemon) = daemon_with_model("fault", FaultClass::Drift);
    // Airborne and armed from the first message.
    let flight = fly(SimConfig {
        seed: 12,
        duration_s: 40.0,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        ..SimConfig::default()
    })
    .unwrap();
    let (first, second) = flight.messages.split_at(flight.messages.len() / 2);
    let vehicle = Vehicle::new(port).await;
    vehicle.fly(first, SPEED, None).await;
    let mark = vehicle.heard_len();
    // Three quiet seconds: stale; then the flight goes on.
    let stale = vehicle
        .wait_for(mark, Duration::from_secs(3), |h| {
            h.statustext()
                .filter(|(_, t)| body(t).starts_with("telemetry stale"))
        })
        .await;
    vehicle.fly(second, SPEED, None).await;
    daemon.stop().await.expect("the daemon stops cleanly");
    assert!(stale.is_some(), "stale during the silence");

    let texts = vehicle.statustexts();
    let summary: Vec<String> = texts
        .iter()
        .map(|(t, _, s)| format!("{t:.1} {s}"))
        .collect();
    eprintln!("statustexts:\n  {}", summary.join("\n  "));
    let faults: Vec<&(f64, MavSeverity, String)> = texts
        .iter()
        .filter(|(_, _, t)| body(t).starts_with("DRIFT "))
        .collect();
    assert_eq!(texts.len(), faults.len() + 3, "nothing else: {summary:?}");
    assert_eq!(faults.len(), 2, "raised once per window run: {summary:?}");
    let t0 = first[0].0;
    for (_, sev, text) in &faults {
        assert_eq!(*sev, MavSeverity::MAV_SEVERITY_CRITICAL);
        assert_eq!(text, "uavdiag: DRIFT c1 100%");
    }
    // First fault: a full window (100 ticks) then 5 consecutive votes, i.e.
    // 10.4 s of flight; the upper bound leaves room for a loaded machine
    // delaying the vehicle's pacing (the lower bound is the property).
    let first_fault = faults[0].0 - t0;
    assert!(
        (10.3..16.0).contains(&first_fault),
        "raised {first_fault} s after the first message"
    );
    // Back from stale: warming up, and the fault only after a new full window.
    let back = texts
        .iter()
        .position(|(_, _, t)| body(t) == "telemetry back, warming up")
        .expect("recovery is announced");
    let resumed = second[0].0;
    let again = faults[1].0 - resumed;
    assert!(texts[back].0 < faults[1].0);
    assert!(
        (10.3..16.0).contains(&again),
        "raised again {again} s after resuming"
    );
    // HEARTBEAT says CRITICAL while the fault stands.
    let heard = vehicle.heard();
    assert!(heard
        .iter()
        .any(|h| h.heartbeat_status() == Some(MavState::MAV_STATE_CRITICAL)));
    let cls: Vec<i32> = heard
        .iter()
        .filter_map(|h| h.named_int("diag_cls"))
        .collect();
    assert!(cls.contains(&(FaultClass::Drift.index() as i32)), "{cls:?}");
}
