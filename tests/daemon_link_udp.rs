//! The link over real UDP sockets on 127.0.0.1, with the mavlink crate's
//! codec on the other side.

mod common;

use std::time::Duration;

use common::daemon::*;
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavType};
use uavdiag::daemon::config::SystemId;
use uavdiag::diagnosis::decide::State;
use uavdiag::diagnosis::report;
use uavdiag::link::{Link, LinkEvent, Origin};

fn our_heartbeat() -> MavMessage {
    report::heartbeat(&State::Healthy)
}

/// A UDP peer on loopback and our link (system 1) sending to it, connected.
async fn udpout_to_a_peer() -> (UdpPeer, Link) {
    let peer = UdpPeer::bind().await;
    let cfg = link_config(
        format!("udpout:127.0.0.1:{}", peer.port()),
        SystemId::Fixed(1),
    );
    let mut link = Link::open(&cfg).unwrap();
    connected(&mut link).await;
    (peer, link)
}

#[tokio::test]
async fn udpout_receives_counts_and_ignores_what_is_not_the_autopilot() {
    let (peer, mut link) = udpout_to_a_peer().await;

    // We speak first on udpout: the peer learns our address from it.
    assert!(link.send(our_heartbeat()));
    let (h, link_addr) = peer
        .expect(|h, m| match m {
            MavMessage::HEARTBEAT(hb) => Some((*h, hb.clone())),
            _ => None,
        })
        .await;
    let (h, hb) = h;
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    let port = link_addr.port();

    let frames: Vec<Vec<u8>> = vec![
        encode(header(1, 1, 0), &ap_heartbeat()),
        encode(header(1, 1, 1), &attitude(1000)),
        bad_crc_frame(header(1, 1, 2), &attitude(1100)), // dropped by the crate
        encode(header(1, 1, 3), &attitude(1200)),
        encode(header(255, 190, 0), &gcs_heartbeat()), // a GCS
        undecodable_frame(header(1, 1, 4)),            // parse error
        encode(header(1, 191, 9), &attitude(5)),       // our own echo
        [
            b"garbage\xfd\x01".as_slice(),
            &encode(header(1, 1, 5), &attitude(1300)),
        ]
        .concat(),
    ];
    for f in &frames {
        peer.send_to(port, f).await;
    }
    let mut got = Vec::new();
    next_event(&mut link, |e| match e {
        LinkEvent::Message {
            header,
            message,
            origin,
        } => {
            got.push((header.sequence, header.system_id, message.clone(), *origin));
            matches!(&**message, MavMessage::ATTITUDE(a) if a.time_boot_ms == 1300).then_some(())
        }
        _ => None,
    })
    .await;
    let summary: Vec<(u8, u32, Origin)> = got.iter().map(|g| (g.0, g.1, g.3)).collect();
    assert_eq!(
        summary,
        vec![
            (0, 1, Origin::Autopilot),
            (1, 1, Origin::Autopilot),
            (3, 1, Origin::Autopilot),
            (0, 255, Origin::Other),
            (5, 1, Origin::Autopilot),
        ],
        "the echo is dropped, the bad frames are skipped"
    );
    let s = link.stats();
    assert_eq!(s.corrupt_frames, 1, "{s:?}");
    assert_eq!(
        s.lost_frames, 2,
        "seq 2 (bad CRC) and 4 (undecodable): {s:?}"
    );
    assert_eq!(s.foreign_messages, 1, "{s:?}");
    assert_eq!(s.own_echoes, 1, "{s:?}");
    assert_eq!(s.from_autopilot, 4, "{s:?}");
    assert_eq!(s.sent, 1, "{s:?}");
    link.close().await;
}

#[tokio::test]
async fn udpin_sends_nothing_before_the_first_packet_then_replies_to_the_peer() {
    let port = free_udp_port();
    let cfg = link_config(format!("udpin:127.0.0.1:{port}"), SystemId::Fixed(1));
    let mut link = Link::open(&cfg).unwrap();
    connected(&mut link).await;

    for _ in 0..3 {
        assert!(link.send(our_heartbeat()), "queued, not an error");
    }
    eventually("three drops for lack of a peer", || {
        link.stats().dropped_no_peer == 3
    })
    .await;
    assert_eq!(link.stats().sent, 0);

    let peer = UdpPeer::bind().await;
    peer.send_to(port, &encode(header(1, 1, 0), &ap_heartbeat()))
        .await;
    next_event(&mut link, |e| {
        matches!(
            e,
            LinkEvent::Message {
                origin: Origin::Autopilot,
                ..
            }
        )
        .then_some(())
    })
    .await;

    link.send(our_heartbeat());
    let (h, _) = peer
        .expect(|h, m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(*h))
        .await;
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert_eq!(link.stats().sent, 1);
    // Nothing else was queued up and sent late.
    assert!(peer.recv(Duration::from_millis(200)).await.is_none());
    link.close().await;
}

#[tokio::test]
async fn auto_system_id_waits_for_the_autopilot_heartbeat() {
    let port = free_udp_port();
    let cfg = link_config(format!("udpin:127.0.0.1:{port}"), SystemId::Auto);
    let mut link = Link::open(&cfg).unwrap();
    connected(&mut link).await;
    let peer = UdpPeer::bind().await;

    // A GCS speaks first: the peer is known, our system id is not.
    peer.send_to(port, &encode(header(255, 190, 0), &gcs_heartbeat()))
        .await;
    next_event(&mut link, |e| {
        matches!(e, LinkEvent::Message { .. }).then_some(())
    })
    .await;
    link.send(our_heartbeat());
    eventually("a drop for lack of a system id", || {
        link.stats().dropped_no_identity == 1
    })
    .await;
    assert_eq!(link.our_ids(), None);

    peer.send_to(port, &encode(header(42, 1, 0), &ap_heartbeat()))
        .await;
    let found = next_event(&mut link, |e| match e {
        LinkEvent::AutopilotFound {
            system_id,
            component_id,
        } => Some((*system_id, *component_id)),
        _ => None,
    })
    .await;
    assert_eq!(found, (42, 1));
    assert_eq!(link.our_ids(), Some((42, 191)));
    assert_eq!(link.autopilot(), Some((42, 1)));

    link.send(our_heartbeat());
    let (h, _) = peer
        .expect(|h, m| matches!(m, MavMessage::HEARTBEAT(_)).then_some(*h))
        .await;
    assert_eq!((h.system_id, h.component_id), (42, 191));
    link.close().await;
}

#[tokio::test]
async fn close_flushes_what_is_queued() {
    let (peer, link) = udpout_to_a_peer().await;
    let bye = report::statustext(
        "uavdiag",
        mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_NOTICE,
        "stopping",
    );
    link.send(bye);
    link.close().await;
    let (text, _) = peer
        .expect(|_, m| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap().to_string()),
            _ => None,
        })
        .await;
    assert_eq!(text, "uavdiag: stopping");
}
