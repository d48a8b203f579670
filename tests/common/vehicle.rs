//! Shared by the vehicle, replay and demo tests: MAVLink on the test's side
//! (the mavlink crate), a UDP peer that collects what it hears, bounded waits.
#![allow(dead_code)] // each test binary uses a different subset

pub use super::data::real;
pub use super::mavlink::{decode_all, encode, gcs_heartbeat};

use std::path::{Path, PathBuf};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkReader};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use uavdiag::sim::{Profile, SimConfig};

/// Longest any wait in these tests may take.
pub const WAIT: Duration = Duration::from_secs(30);

pub const DRONEKIT: &str = "dronekit_flight_replay_2015-07-05_quad.tlog";

pub fn sim(seed: u64, duration_s: f64) -> SimConfig {
    SimConfig {
        seed,
        duration_s,
        profile: Profile::Mixed,
        truth_every: 0,
        ..SimConfig::default()
    }
}

pub fn header(sys: u8, comp: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(sys),
        component_id: comp,
        sequence: 0,
    }
}

/// One datagram as heard: when (test clock) and its bytes.
#[derive(Debug, Clone)]
pub struct Datagram {
    pub at: tokio::time::Instant,
    pub bytes: Vec<u8>,
}

/// A UDP peer on 127.0.0.1 that hands every datagram it receives to a channel.
pub struct Peer {
    pub socket: std::sync::Arc<UdpSocket>,
    pub rx: mpsc::UnboundedReceiver<Datagram>,
}

impl Peer {
    pub async fn bind() -> Peer {
        let socket = std::sync::Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let (tx, rx) = mpsc::unbounded_channel();
        let s = socket.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 65536];
            loop {
                match s.recv_from(&mut buf).await {
                    Ok((n, _)) => {
                        let d = Datagram {
                            at: tokio::time::Instant::now(),
                            bytes: buf[..n].to_vec(),
                        };
                        if tx.send(d).is_err() {
                            return;
                        }
                    }
                    Err(_) => tokio::time::sleep(Duration::from_millis(1)).await,
                }
            }
        });
        Peer { socket, rx }
    }

    pub fn port(&self) -> u16 {
        self.socket.local_addr().unwrap().port()
    }

    pub async fn send_to(&self, to: std::net::SocketAddr, m: &MavMessage) {
        self.socket
            .send_to(&encode(header(255, 190), m), to)
            .await
            .unwrap();
    }

    /// The next message (any sender) within `WAIT`.
    pub async fn next(&mut self) -> (MavHeader, MavMessage) {
        let d = tokio::time::timeout(WAIT, self.rx.recv())
            .await
            .expect("nothing heard in time")
            .expect("peer closed");
        decode_all(&d.bytes)
            .into_iter()
            .next()
            .expect("a datagram without a MAVLink frame")
    }

    /// Everything already received.
    pub fn drain(&mut self) -> Vec<(MavHeader, MavMessage)> {
        self.drain_timed()
            .into_iter()
            .map(|(_, h, m)| (h, m))
            .collect()
    }

    /// Everything already received, with its arrival time.
    pub fn drain_timed(&mut self) -> Vec<(tokio::time::Instant, MavHeader, MavMessage)> {
        let mut out = Vec::new();
        while let Ok(d) = self.rx.try_recv() {
            out.extend(decode_all(&d.bytes).into_iter().map(|(h, m)| (d.at, h, m)));
        }
        out
    }
}

/// Vehicle boot time of a message that carries one, in seconds.
pub fn boot_s(m: &MavMessage) -> Option<f64> {
    match m {
        MavMessage::ATTITUDE(a) => Some(f64::from(a.time_boot_ms) * 1e-3),
        MavMessage::SCALED_IMU(a) => Some(f64::from(a.time_boot_ms) * 1e-3),
        MavMessage::SYSTEM_TIME(a) => Some(f64::from(a.time_boot_ms) * 1e-3),
        MavMessage::RAW_IMU(a) => Some(a.time_usec as f64 * 1e-6),
        MavMessage::HIGHRES_IMU(a) => Some(a.time_usec as f64 * 1e-6),
        MavMessage::SERVO_OUTPUT_RAW(a) => Some(f64::from(a.time_usec) * 1e-6),
        _ => None,
    }
}
