//! Helpers for the daemon's loopback tests: MAVLink 2 encoded and decoded by
//! the mavlink crate on the test's side, bounded waits, and a responder made
//! of the daemon's own parts (link + health).
#![allow(dead_code)] // each test binary uses a different subset

pub use super::mavlink::{decode_all, encode, gcs_heartbeat};
pub use super::net::{free_tcp_port, free_udp_port};

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavState, MavType, ATTITUDE_DATA, HEARTBEAT_DATA,
};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, Message};
use tokio::net::UdpSocket;

use uavdiag::daemon::config::{LinkConfig, SystemId};
use uavdiag::daemon::health::Responder;
use uavdiag::daemon::host::HostMonitor;
use uavdiag::diagnosis::status::DaemonStatus;
use uavdiag::link::{Link, LinkEvent, Origin};

pub const WAIT: Duration = Duration::from_secs(5);

pub fn header(sys: u8, comp: u8, seq: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(sys),
        component_id: comp,
        sequence: seq,
    }
}

pub fn ap_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: Default::default(),
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

pub fn attitude(time_boot_ms: u32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms,
        roll: 0.1,
        pitch: -0.2,
        yaw: 1.5,
        ..Default::default()
    })
}

/// A frame with a valid CRC whose payload does not decode: a HEARTBEAT with
/// an out-of-range MAV_TYPE (200).
pub fn undecodable_frame(h: MavHeader) -> Vec<u8> {
    let mut f = encode(h, &ap_heartbeat());
    // MAVLink 2: 10 header bytes; HEARTBEAT payload: custom_mode u32, then type.
    f[10 + 4] = 200;
    let len = f[1] as usize;
    let crc = mavlink::calculate_crc(&f[1..10 + len], MavMessage::extra_crc(0));
    f[10 + len..10 + len + 2].copy_from_slice(&crc.to_le_bytes());
    f
}

/// A frame whose CRC is wrong (one payload byte flipped).
pub fn bad_crc_frame(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut f = encode(h, m);
    f[12] ^= 0x55;
    f
}

pub fn link_config(url: String, system_id: SystemId) -> LinkConfig {
    LinkConfig {
        url,
        system_id,
        reconnect_min_s: 0.05,
        reconnect_max_s: 0.2,
        ..LinkConfig::default()
    }
}

/// The next link event that `pick` accepts, within [`WAIT`].
pub async fn next_event<T>(link: &mut Link, mut pick: impl FnMut(&LinkEvent) -> Option<T>) -> T {
    let wait = async {
        loop {
            match link.recv().await {
                Some(ev) => {
                    if let Some(t) = pick(&ev) {
                        return t;
                    }
                }
                None => panic!("link ended"),
            }
        }
    };
    tokio::time::timeout(WAIT, wait)
        .await
        .expect("expected link event did not come in time")
}

pub async fn connected(link: &mut Link) {
    next_event(link, |e| matches!(e, LinkEvent::Connected).then_some(())).await
}

/// Our link (system 1) listening on a free UDP port of loopback, connected
/// (udpin is up once bound): the port and the link.
pub async fn udpin_link() -> (u16, Link) {
    let port = free_udp_port();
    let mut link = Link::open(&link_config(
        format!("udpin:127.0.0.1:{port}"),
        SystemId::Fixed(1),
    ))
    .unwrap();
    connected(&mut link).await;
    (port, link)
}

/// Polls `cond` every 10 ms for at most [`WAIT`].
pub async fn eventually(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = tokio::time::Instant::now();
    while !cond() {
        assert!(t0.elapsed() < WAIT, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// A UDP peer speaking MAVLink 2 through the mavlink crate's codec.
pub struct UdpPeer {
    pub sock: UdpSocket,
}

impl UdpPeer {
    pub async fn bind() -> UdpPeer {
        UdpPeer {
            sock: UdpSocket::bind("127.0.0.1:0").await.unwrap(),
        }
    }

    pub fn port(&self) -> u16 {
        self.sock.local_addr().unwrap().port()
    }

    pub async fn send_to(&self, port: u16, bytes: &[u8]) {
        self.sock.send_to(bytes, ("127.0.0.1", port)).await.unwrap();
    }

    /// The next frames (one datagram) and where they came from, or None
    /// after `wait`.
    pub async fn recv(
        &self,
        wait: Duration,
    ) -> Option<(Vec<(MavHeader, MavMessage)>, std::net::SocketAddr)> {
        let mut buf = vec![0u8; 2048];
        match tokio::time::timeout(wait, self.sock.recv_from(&mut buf)).await {
            Ok(Ok((n, from))) => Some((decode_all(&buf[..n]), from)),
            Ok(Err(e)) => panic!("peer recv: {e}"),
            Err(_) => None,
        }
    }

    /// The next message that `pick` accepts, within [`WAIT`].
    pub async fn expect<T>(
        &self,
        mut pick: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> (T, std::net::SocketAddr) {
        let t0 = tokio::time::Instant::now();
        loop {
            let left = WAIT.saturating_sub(t0.elapsed());
            let (frames, from) = self
                .recv(left)
                .await
                .expect("expected message did not come");
            for (h, m) in &frames {
                if let Some(t) = pick(h, m) {
                    return (t, from);
                }
            }
        }
    }
}

/// The daemon's answering side, wired from its parts: every message from
/// the link goes through the health responder, replies go back out.
pub fn spawn_responder(mut link: Link, status: DaemonStatus) -> tokio::task::JoinHandle<Link> {
    tokio::spawn(async move {
        let mut responder = Responder::new("uavdiag", HostMonitor::new());
        let started = std::time::Instant::now();
        while let Some(ev) = link.recv().await {
            if let LinkEvent::Message {
                message, origin, ..
            } = ev
            {
                if origin == Origin::Own {
                    continue;
                }
                let Some(us) = link.our_ids() else { continue };
                let t_ms = started.elapsed().as_millis() as u32;
                for reply in responder.handle(&message, us, &status, t_ms) {
                    link.send(reply);
                }
            }
        }
        link
    })
}
