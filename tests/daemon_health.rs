//! Health on request, round trip over UDP on 127.0.0.1: a ground station
//! (the mavlink crate's own async connection, system 255 component 190) asks
//! the daemon's parts (link + responder) and checks every reply.

mod common;

use std::time::Duration;

use common::daemon::*;
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavSeverity, COMMAND_LONG_DATA,
};
use mavlink::{AsyncMavConnection, MavHeader};
use uavdiag::classes::FaultClass;
use uavdiag::diagnosis::decide::State;
use uavdiag::diagnosis::status::DaemonStatus;
use uavdiag::variables::Var;

type Gcs = mavlink::AsyncConnection<MavMessage>;

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

fn command(command: MavCmd, param1: f32, target: (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command,
        param1,
        target_system: target.0,
        target_component: target.1,
        ..Default::default()
    })
}

/// Everything component (1, 191) sends within `wait` (HEARTBEATs aside).
async fn replies(gcs: &Gcs, wait: Duration) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let _ = tokio::time::timeout(wait, async {
        loop {
            if let Ok((h, m)) = gcs.recv().await {
                if (h.system_id, h.component_id) == (1, 191) {
                    let last = matches!(&m, MavMessage::NAMED_VALUE_INT(v)
                        if v.name.to_str().unwrap() == "st_uptime");
                    out.push(m);
                    if last {
                        return;
                    }
                }
            }
        }
    })
    .await;
    out
}

fn ack_of(m: &[MavMessage]) -> Vec<(MavCmd, MavResult)> {
    m.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

/// Sends `cmd` to our component and expects one COMMAND_ACK of `result`
/// for it, and nothing else, within half a second.
async fn answered_by_one_ack(gcs: &Gcs, cmd: MavCmd, param1: f32, result: MavResult) {
    gcs.send(&GCS, &command(cmd, param1, (1, 191)))
        .await
        .unwrap();
    let r = replies(gcs, Duration::from_millis(500)).await;
    assert_eq!(ack_of(&r), vec![(cmd, result)]);
    assert_eq!(r.len(), 1, "{r:?}");
}

#[tokio::test]
async fn request_message_round_trip_over_udp() {
    let (port, link) = udpin_link().await;
    let mut status = DaemonStatus::new(100, 27);
    status.state = State::Fault {
        class: FaultClass::Drift,
        var: Var::RollRate,
        confidence: 0.97,
    };
    status.window_fill = 100;
    status.counters.corrupt_frames = 4;
    let responder = spawn_responder(link, status);

    let gcs: Gcs = mavlink::connect_async(&format!("udpout:127.0.0.1:{port}"))
        .await
        .unwrap();

    // ONBOARD_COMPUTER_STATUS, addressed to us.
    gcs.send(
        &GCS,
        &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 390.0, (1, 191)),
    )
    .await
    .unwrap();
    let r = replies(&gcs, WAIT).await;
    assert_eq!(
        ack_of(&r),
        vec![(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            MavResult::MAV_RESULT_ACCEPTED
        )]
    );
    assert!(
        matches!(&r[0], MavMessage::COMMAND_ACK(_)),
        "the ACK comes first"
    );
    let ocs = r
        .iter()
        .find_map(|m| match m {
            MavMessage::ONBOARD_COMPUTER_STATUS(c) => Some(c.clone()),
            _ => None,
        })
        .expect("ONBOARD_COMPUTER_STATUS");
    if std::path::Path::new("/proc/meminfo").exists() {
        assert!(ocs.ram_total > 0 && ocs.ram_total != u32::MAX);
        assert!(ocs.uptime > 0);
    }
    let text = r
        .iter()
        .find_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some((t.severity, t.text.to_str().unwrap().to_string())),
            _ => None,
        })
        .expect("STATUSTEXT");
    assert_eq!(
        text,
        (
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "uavdiag: DRIFT roll_rate 97%".to_string()
        )
    );
    let int = |name: &str| {
        r.iter().find_map(|m| match m {
            MavMessage::NAMED_VALUE_INT(v) if v.name.to_str().unwrap() == name => Some(v.value),
            _ => None,
        })
    };
    assert_eq!(int("diag_cls"), Some(FaultClass::Drift.index() as i32));
    assert_eq!(int("diag_var"), Some(Var::RollRate.index() as i32));
    assert_eq!(int("st_corrupt"), Some(4));
    assert_eq!(int("st_fill"), Some(100));

    // HEARTBEAT on request, broadcast target.
    gcs.send(&GCS, &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 0.0, (0, 0)))
        .await
        .unwrap();
    let r = replies(&gcs, WAIT).await;
    assert_eq!(ack_of(&r)[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert!(r.iter().any(|m| matches!(m, MavMessage::HEARTBEAT(_))));

    // Another message id: DENIED. Another command: UNSUPPORTED. Only the ACK.
    answered_by_one_ack(
        &gcs,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        33.0,
        MavResult::MAV_RESULT_DENIED,
    )
    .await;
    answered_by_one_ack(
        &gcs,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        1.0,
        MavResult::MAV_RESULT_UNSUPPORTED,
    )
    .await;

    // For the autopilot's component: not ours to answer.
    gcs.send(
        &GCS,
        &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 390.0, (1, 1)),
    )
    .await
    .unwrap();
    let r = replies(&gcs, Duration::from_millis(500)).await;
    assert!(r.is_empty(), "{r:?}");

    responder.abort();
}
