//! The link over real TCP on 127.0.0.1: it receives, it reconnects after the
//! peer closes the connection (reporting both as events), and it waits for a
//! server that is not there yet.

mod common;

use std::time::Duration;

use common::daemon::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use uavdiag::daemon::config::SystemId;
use uavdiag::diagnosis::decide::State;
use uavdiag::diagnosis::report;
use uavdiag::link::{Link, LinkEvent, Origin};

/// The autopilot's end of one TCP connection.
struct TcpPeer {
    reader: AsyncMavlinkReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
    seq: u8,
}

impl TcpPeer {
    fn new(stream: TcpStream) -> TcpPeer {
        let (r, w) = stream.into_split();
        TcpPeer {
            reader: AsyncMavlinkReader::new(r),
            writer: w,
            seq: 0,
        }
    }

    async fn send(&mut self, m: &MavMessage) {
        let h = header(1, 1, self.seq);
        self.seq = self.seq.wrapping_add(1);
        mavlink::write_v2_msg_async(&mut self.writer, h, m)
            .await
            .unwrap();
    }

    async fn recv(&mut self) -> (MavHeader, MavMessage) {
        tokio::time::timeout(
            WAIT,
            self.reader.read_message::<MavMessage>(MavlinkVersion::V2),
        )
        .await
        .expect("nothing from the link")
        .expect("bad frame from the link")
    }
}

async fn accept(listener: &TcpListener) -> TcpPeer {
    let (s, _) = tokio::time::timeout(WAIT, listener.accept())
        .await
        .expect("the link did not connect")
        .unwrap();
    TcpPeer::new(s)
}

async fn attitude_arrives(link: &mut Link, ms: u32) {
    next_event(link, |e| match e {
        LinkEvent::Message {
            message,
            origin: Origin::Autopilot,
            ..
        } => matches!(&**message, MavMessage::ATTITUDE(a) if a.time_boot_ms == ms).then_some(()),
        _ => None,
    })
    .await
}

#[tokio::test]
async fn tcpout_reconnects_after_the_peer_closes() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let cfg = link_config(format!("tcpout:127.0.0.1:{port}"), SystemId::Fixed(1));
    let mut link = Link::open(&cfg).unwrap();

    let mut peer = accept(&listener).await;
    connected(&mut link).await;
    peer.send(&ap_heartbeat()).await;
    peer.send(&attitude(1000)).await;
    attitude_arrives(&mut link, 1000).await;
    link.send(report::heartbeat(&State::Healthy));
    let (h, m) = peer.recv().await;
    assert_eq!((h.system_id, h.component_id), (1, 191));
    assert!(matches!(m, MavMessage::HEARTBEAT(_)));

    drop(peer);
    let reason = next_event(&mut link, |e| match e {
        LinkEvent::Disconnected { reason } => Some(reason.clone()),
        _ => None,
    })
    .await;
    assert!(!reason.is_empty());

    let mut peer = accept(&listener).await;
    connected(&mut link).await;
    assert_eq!(link.stats().reconnects, 1);
    assert_eq!(link.stats().connects, 2);
    peer.send(&attitude(2000)).await;
    attitude_arrives(&mut link, 2000).await;
    link.send(report::heartbeat(&State::Healthy));
    let (h, _) = peer.recv().await;
    assert_eq!(h.component_id, 191);
    // A new connection starts a new sequence: no false losses.
    assert_eq!(link.stats().lost_frames, 0);
    link.close().await;
}

#[tokio::test]
async fn tcpout_waits_for_a_server_that_is_not_there_yet() {
    let port = free_tcp_port();
    let cfg = link_config(format!("tcpout:127.0.0.1:{port}"), SystemId::Fixed(1));
    let mut link = Link::open(&cfg).unwrap();
    // Messages sent while down are dropped and counted, not errors.
    link.send(report::heartbeat(&State::Healthy));
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(link.stats().connects, 0);
    assert_eq!(link.stats().dropped_link_down, 1);

    let listener = TcpListener::bind(("127.0.0.1", port)).await.unwrap();
    let mut peer = accept(&listener).await;
    connected(&mut link).await;
    peer.send(&attitude(7)).await;
    attitude_arrives(&mut link, 7).await;
    assert_eq!(
        link.stats().reconnects,
        0,
        "the first connection is not a reconnection"
    );
    link.close().await;
}

#[tokio::test]
async fn tcpin_accepts_again_after_the_client_leaves() {
    let port = free_tcp_port();
    let cfg = link_config(format!("tcpin:127.0.0.1:{port}"), SystemId::Fixed(1));
    let mut link = Link::open(&cfg).unwrap();

    async fn connect(port: u16) -> TcpPeer {
        let t0 = tokio::time::Instant::now();
        loop {
            match TcpStream::connect(("127.0.0.1", port)).await {
                Ok(s) => return TcpPeer::new(s),
                Err(_) if t0.elapsed() < WAIT => {
                    tokio::time::sleep(Duration::from_millis(20)).await
                }
                Err(e) => panic!("link not listening: {e}"),
            }
        }
    }

    let mut peer = connect(port).await;
    connected(&mut link).await;
    peer.send(&attitude(1)).await;
    attitude_arrives(&mut link, 1).await;
    drop(peer);
    next_event(&mut link, |e| {
        matches!(e, LinkEvent::Disconnected { .. }).then_some(())
    })
    .await;

    let mut peer = connect(port).await;
    connected(&mut link).await;
    peer.send(&attitude(2)).await;
    attitude_arrives(&mut link, 2).await;
    link.send(report::heartbeat(&State::Healthy));
    assert!(matches!(peer.recv().await.1, MavMessage::HEARTBEAT(_)));
    link.close().await;
}
