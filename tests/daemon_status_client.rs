//! `uavdiag status` against a small responder made of the daemon's own parts
//! (link + health responder) on 127.0.0.1: the library query, the real
//! binary's table, and the clear failure when nothing answers.

mod common;

use std::process::Command;
use std::time::Duration;

use common::daemon::*;
use mavlink::dialects::ardupilotmega::MavResult;
use uavdiag::classes::FaultClass;
use uavdiag::daemon::status_client::{query, QueryError};
use uavdiag::diagnosis::decide::State;
use uavdiag::diagnosis::status::DaemonStatus;
use uavdiag::link::Link;
use uavdiag::variables::Var;

fn fault_status() -> DaemonStatus {
    let mut s = DaemonStatus::new(100, 27);
    s.state = State::Fault {
        class: FaultClass::Bias,
        var: Var::PitchRate,
        confidence: 0.94,
    };
    s.window_fill = 100;
    s.rates.insert(30, 20.0);
    s.rates.insert(27, 20.0);
    s.rates.insert(36, 10.0);
    s.counters.lost_frames = 12;
    s.counters.reconnects = 2;
    s.inference_last_ms = Some(3.5);
    s.inference_p99_ms = Some(5.0);
    s.counters.inferences = 999;
    s.uptime_s = 61.0;
    s
}

async fn responder_on_udpin() -> (u16, tokio::task::JoinHandle<Link>) {
    let (port, link) = udpin_link().await;
    (port, spawn_responder(link, fault_status()))
}

#[tokio::test]
async fn query_collects_the_whole_reply() {
    let (port, responder) = responder_on_udpin().await;
    let r = query(&format!("udpout:127.0.0.1:{port}"), WAIT, (0, 191), None)
        .await
        .unwrap();
    assert!(r.is_complete());
    assert_eq!(r.from, Some((1, 191)));
    assert_eq!(r.ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(r.text.as_ref().unwrap().1, "uavdiag: BIAS pitch_rate 94%");
    assert_eq!(r.ints["st_lost"], 12);
    assert_eq!(r.floats["st_inf_p99"], 5.0);
    // A query for another system id gets nothing from system 1.
    let e = query(
        &format!("udpout:127.0.0.1:{port}"),
        Duration::from_millis(700),
        (9, 191),
        None,
    )
    .await
    .unwrap_err();
    assert!(matches!(e, QueryError::NoAnswer { .. }), "{e}");
    responder.abort();
}

#[tokio::test]
async fn the_binary_prints_a_table_and_fails_clearly_when_nobody_answers() {
    let (port, responder) = responder_on_udpin().await;
    let exe = env!("CARGO_BIN_EXE_uavdiag");
    let out = tokio::task::spawn_blocking(move || {
        Command::new(exe)
            .args([
                "status",
                "--link",
                &format!("udpout:127.0.0.1:{port}"),
                "--timeout",
                "5",
            ])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for needle in [
        "uavdiag on system 1, component 191",
        "state        FAULT",
        "uavdiag: BIAS pitch_rate 94% [CRITICAL]",
        "bias on pitch_rate, p = 0.94",
        "100/100 samples",
        "last 3.50 ms, median -, p99 5.00 ms, 999 runs",
        "ATTITUDE 20.0, IMU 20.0, SERVO_OUTPUT_RAW 10.0",
        "lost 12, foreign 0, reconnects 2",
        "00h 01m 01s",
    ] {
        assert!(stdout.contains(needle), "{needle:?} not in\n{stdout}");
    }
    responder.abort();

    // Nobody on this port.
    let silent = free_udp_port();
    let out = tokio::task::spawn_blocking(move || {
        Command::new(exe)
            .args([
                "status",
                "--link",
                &format!("udpout:127.0.0.1:{silent}"),
                "--timeout",
                "0.8",
            ])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "no answer from component 191 on udpout:127.0.0.1:{silent} within 0.8 s"
        )),
        "{stderr}"
    );
}
