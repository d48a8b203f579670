//! The demo's orchestration (vehicle and daemon on loopback UDP, the live
//! printout, the score and its verdict) with a stand-in daemon made of the
//! daemon's own parts (link, stream requester, extraction and resampling,
//! STATUSTEXT) and a plain rule instead of the network: a roll-rate gyro that
//! reads exactly zero for a second is DAMAGE. It proves the plumbing, not
//! the model: `demo_real_daemon.rs` runs the real daemon.

mod common;

use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavSeverity;

use uavdiag::daemon::config::{LinkConfig, TelemetryConfig};
use uavdiag::daemon::requests::StreamRequester;
use uavdiag::diagnosis::report::statustext;
use uavdiag::link::{Link, LinkEvent, Origin};
use uavdiag::telemetry::extract::ExtractConfig;
use uavdiag::telemetry::pipeline::Pipeline;
use uavdiag::telemetry::resample::ResampleConfig;
use uavdiag::variables::Var;
use uavdiag::vehicle::demo::{run_demo, DemoPlan, Shutdown};

/// Consecutive ticks (10 Hz) that raise or clear the rule's alarm.
const TICKS: u32 = 10;

/// The stand-in daemon. `false_alarm_after_s`: also announce a LOCK this
/// long after the first tick, and clear it a second later.
async fn rule_daemon(
    url: String,
    shutdown: Shutdown,
    false_alarm_after_s: Option<f64>,
) -> anyhow::Result<()> {
    let mut link = Link::open(&LinkConfig {
        url,
        ..LinkConfig::default()
    })?;
    let mut req = StreamRequester::for_config(&TelemetryConfig::default());
    let mut pipeline = Pipeline::new(ExtractConfig::default(), ResampleConfig::default())?;
    let t0 = tokio::time::Instant::now();
    let mut poll = tokio::time::interval(Duration::from_millis(20));
    let (mut zeros, mut nonzeros, mut alarmed) = (0u32, 0u32, false);
    let mut first_tick: Option<f64> = None;
    let mut fake: Option<(f64, bool)> = false_alarm_after_s.map(|s| (s, false));
    let say = |link: &Link, sev, body: &str| link.send(statustext("uavdiag", sev, body));
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = poll.tick() => {
                if let Some(cmd) = req.poll(t0.elapsed().as_secs_f64()) {
                    link.send(cmd);
                }
            }
            ev = link.recv() => {
                let Some(LinkEvent::Message { header, message, origin: Origin::Autopilot }) = ev else {
                    continue;
                };
                req.observe(&header, &message, t0.elapsed().as_secs_f64());
                pipeline.push(&header, &message);
                while let Some(tick) = pipeline.poll() {
                    if !tick.valid {
                        continue;
                    }
                    let t = tick.t_s - *first_tick.get_or_insert(tick.t_s);
                    if let Some((at, raised)) = &mut fake {
                        if !*raised && t >= *at {
                            say(&link, MavSeverity::MAV_SEVERITY_CRITICAL, "LOCK yaw 95%");
                            *raised = true;
                        } else if *raised && t >= *at + 1.0 {
                            say(&link, MavSeverity::MAV_SEVERITY_NOTICE, "healthy again");
                            fake = None;
                        }
                    }
                    if tick.sample[Var::RollRate.index()] == 0.0 {
                        zeros += 1;
                        nonzeros = 0;
                    } else {
                        nonzeros += 1;
                        zeros = 0;
                    }
                    if !alarmed && zeros >= TICKS {
                        say(&link, MavSeverity::MAV_SEVERITY_CRITICAL, "DAMAGE roll_rate 100%");
                        alarmed = true;
                    } else if alarmed && nonzeros >= TICKS {
                        say(&link, MavSeverity::MAV_SEVERITY_NOTICE, "healthy again");
                        alarmed = false;
                    }
                }
            }
        }
    }
    link.close().await;
    Ok(())
}

fn plan() -> DemoPlan {
    let mut p = DemoPlan::new(2, 20.0);
    p.sim.duration_s = 70.0;
    p.faults = vec!["roll_rate:damage@35+10".parse().unwrap()];
    // The stand-in does not answer status requests.
    p.status_timeout = None;
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_diagnosed_fault_is_printed_live_timed_and_scored_as_a_pass() {
    let mut out = Vec::new();
    let report = tokio::time::timeout(
        common::vehicle::WAIT,
        run_demo(&plan(), |url, stop| rule_daemon(url, stop, None), &mut out),
    )
    .await
    .unwrap()
    .unwrap();
    let text = String::from_utf8(out).unwrap();
    eprintln!("{text}");
    let o = &report.score.outcomes[0];
    assert!(report.score.passed(), "{text}");
    assert!(o.class_ok() && o.var_ok());
    // Ten zero ticks at 10 Hz, plus the link: about a second after the onset.
    let lat = o.latency_s().unwrap();
    assert!((0.9..2.5).contains(&lat), "latency {lat}");
    assert!(o.cleared_s.unwrap() > 45.0);
    assert!(text.contains(">>> injecting damage on roll_rate"));
    assert!(text.contains(
        "CRITICAL uavdiag: DAMAGE roll_rate 100%   ← damage roll_rate injected at 35 s: +"
    ));
    assert!(
        text.contains("SET_MESSAGE_INTERVAL RAW_IMU 50000 µs: ACCEPTED"),
        "{text}"
    );
    assert!(text.contains("result: 1/1 faults diagnosed with the right class (1/1 with the right variable), 0 false alarm(s): PASS"));
    assert!(report.wall_s < 10.0, "70 s at 20×: {} s", report.wall_s);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_false_alarm_fails_the_demo() {
    let mut out = Vec::new();
    let report = tokio::time::timeout(
        common::vehicle::WAIT,
        run_demo(
            &plan(),
            |url, stop| rule_daemon(url, stop, Some(10.0)),
            &mut out,
        ),
    )
    .await
    .unwrap()
    .unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(!report.score.passed());
    assert_eq!(report.score.false_alarms.len(), 1, "{text}");
    assert!(report.score.outcomes[0].class_ok());
    assert!(
        text.contains("LOCK yaw 95%   ← no fault injected: FALSE ALARM"),
        "{text}"
    );
    assert!(text.contains(": FAIL"));
}

#[tokio::test]
async fn a_daemon_that_fails_ends_the_demo_with_its_error() {
    let mut out = Vec::new();
    let e = tokio::time::timeout(
        common::vehicle::WAIT,
        run_demo(
            &plan(),
            |_url, _stop| async { Err(anyhow::anyhow!("models/none.safetensors: no such file")) },
            &mut out,
        ),
    )
    .await
    .unwrap()
    .unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("the daemon failed") && e.contains("no such file"),
        "{e}"
    );
}
