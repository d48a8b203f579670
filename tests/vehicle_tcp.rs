//! The simulated vehicle listening on TCP like ArduPilot SITL (port 5760),
//! reached by the daemon's own link (`tcpout`) and stream requester: the
//! autopilot is found, every SET_MESSAGE_INTERVAL is accepted, the streams
//! come at the asked rate, and a client that leaves and comes back is
//! served again.

mod common;

use std::time::Duration;

use common::vehicle::*;
use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, RAW_IMU_DATA, SERVO_OUTPUT_RAW_DATA};
use mavlink::{Message, MessageData};

use uavdiag::daemon::config::{LinkConfig, TelemetryConfig};
use uavdiag::daemon::requests::{Outcome, StreamRequester};
use uavdiag::link::{Link, LinkEvent, Origin};
use uavdiag::vehicle::link::VehicleLink;
use uavdiag::vehicle::sim_vehicle::{self, SimVehicleConfig, VehicleObserver};

/// Runs the daemon's link and requester against `url` for `secs` of wall
/// time; returns the autopilot's messages (boot time, id) and the outcomes.
async fn daemon_side(
    url: &str,
    secs: f64,
) -> (Vec<(f64, u32)>, Vec<(u32, Outcome)>, Option<(u8, u8)>) {
    let cfg = LinkConfig {
        url: url.to_string(),
        reconnect_min_s: 0.05,
        reconnect_max_s: 0.2,
        ..LinkConfig::default()
    };
    let mut link = Link::open(&cfg).unwrap();
    let mut req = StreamRequester::for_config(&TelemetryConfig::default());
    let t0 = tokio::time::Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let mut found = None;
    let mut got = Vec::new();
    let mut poll = tokio::time::interval(Duration::from_millis(20));
    while now() < secs {
        tokio::select! {
            ev = link.recv() => match ev {
                Some(LinkEvent::AutopilotFound { system_id, component_id }) => {
                    found = Some((system_id, component_id));
                }
                Some(LinkEvent::Message { header, message, origin: Origin::Autopilot }) => {
                    req.observe(&header, &message, now());
                    if let Some(t) = boot_s(&message) {
                        got.push((t, message.message_id()));
                    }
                }
                Some(_) => {}
                None => break,
            },
            _ = poll.tick() => {
                if let Some(cmd) = req.poll(now()) {
                    link.send(cmd);
                }
            }
        }
    }
    link.close().await;
    (got, req.outcomes(), found)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemons_link_connects_like_to_sitl_and_gets_its_streams() {
    let link = VehicleLink::open("tcpin:127.0.0.1:0").await.unwrap();
    let port = link.local_addr().unwrap().port();
    let cfg = SimVehicleConfig {
        sim: sim(5, 120.0),
        speed: 10.0,
        ..SimVehicleConfig::default()
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let vehicle = tokio::spawn(sim_vehicle::run(
        cfg,
        link,
        VehicleObserver::default(),
        async {
            let _ = stopped.await;
        },
    ));
    let url = format!("tcpout:127.0.0.1:{port}");
    let (got, outcomes, found) = daemon_side(&url, 2.5).await;
    assert_eq!(found, Some((1, 1)));
    assert_eq!(outcomes.len(), 3);
    assert!(
        outcomes.iter().all(|(_, o)| *o == Outcome::Accepted),
        "{outcomes:?}"
    );
    // The daemon asks for half a 10 Hz tick: 20 Hz each, on the vehicle clock.
    for id in [
        ATTITUDE_DATA::ID,
        SERVO_OUTPUT_RAW_DATA::ID,
        RAW_IMU_DATA::ID,
    ] {
        let t: Vec<f64> = got
            .iter()
            .filter(|(_, i)| *i == id)
            .map(|(t, _)| *t)
            .collect();
        assert!(t.len() > 100, "message {id}: {}", t.len());
        let late: Vec<f64> = t.iter().copied().filter(|x| *x > t[0] + 5.0).collect();
        let r = (late.len() - 1) as f64 / (late.last().unwrap() - late[0]);
        assert!((r - 20.0).abs() < 0.6, "message {id}: {r} Hz");
    }
    // The client leaves; a new one is accepted and served (it asks again).
    let (got2, outcomes2, found2) = daemon_side(&url, 1.5).await;
    assert_eq!(found2, Some((1, 1)));
    assert!(
        outcomes2.iter().all(|(_, o)| *o == Outcome::Accepted),
        "{outcomes2:?}"
    );
    assert!(got2.iter().any(|(_, i)| *i == RAW_IMU_DATA::ID));
    let last_before = got.iter().map(|(t, _)| *t).fold(0.0, f64::max);
    assert!(
        got2.iter().all(|(t, _)| *t > last_before),
        "the flight went on meanwhile"
    );
    let _ = stop.send(());
    let s = tokio::time::timeout(WAIT, vehicle)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(s.interrupted);
    assert!(s.link.connects >= 2, "{:?}", s.link);
}
