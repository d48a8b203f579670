//! The vehicle's end of a MAVLink connection: it sends whole packets exactly
//! as given (so a replay is byte-exact and the vehicle chooses its own
//! sequence numbers) and hands over what it hears.
//!
//! The link is the daemon's supervisor ([`crate::link::supervisor`]) with
//! packets for messages. Like ArduPilot SITL, a listening vehicle waits for
//! its peer: `tcpin` accepts one client at a time on a port bound once, and
//! accepts the next when it leaves; `udpin` sends to whoever spoke last, so
//! it can send only after someone spoke first. `udpout`, `tcpout` and
//! `serial` dial out; a TCP client that cannot connect (or loses its server)
//! retries with a backoff. TCP has Nagle off, so a replay's bursts go out as
//! they are paced. While the link is down, packets are dropped and counted,
//! as a real autopilot's telemetry is; while it is up, sending waits for the
//! transport, so nothing is lost on our side.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageWriteError;
use mavlink::{MAVLinkMessageRaw, MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader};
use tokio::sync::mpsc;
use tracing::warn;

use crate::link::backoff::Backoff;
use crate::link::counters::LinkCounters;
use crate::link::endpoint::Endpoint;
use crate::link::supervisor::{self, LinkSide, LinkTask, Settings, Taken};
use crate::link::transport::{Connection, Transport};

/// Packets waiting to go out.
const OUT_QUEUE: usize = 1024;
/// Received messages waiting for the vehicle.
const IN_QUEUE: usize = 1024;
const RETRY_MIN: Duration = Duration::from_millis(100);
const RETRY_MAX: Duration = Duration::from_secs(2);
/// How long queued packets may take to go out on close.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// Counters of the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VehicleLinkStats {
    pub sent: u64,
    /// Dropped because the link was down (no client, no peer yet, reconnecting).
    pub dropped_down: u64,
    pub send_errors: u64,
    pub received: u64,
    /// Frames with a good CRC that did not decode.
    pub undecodable: u64,
    pub connects: u64,
}

impl VehicleLinkStats {
    fn of(c: &LinkCounters) -> VehicleLinkStats {
        VehicleLinkStats {
            sent: c.sent.get(),
            dropped_down: c.dropped_link_down.get() + c.dropped_no_peer.get(),
            send_errors: c.send_errors.get(),
            received: c.received.get(),
            undecodable: c.corrupt_frames.get(),
            connects: c.connects.get(),
        }
    }
}

/// Sends packets on the link; cheap to clone.
#[derive(Debug, Clone)]
pub struct LinkTx {
    out: mpsc::Sender<Vec<u8>>,
}

impl LinkTx {
    /// Queue one whole MAVLink packet (v1 or v2, start byte to CRC). Waits
    /// when the queue is full; an error only once the link has closed.
    pub async fn send(&self, packet: Vec<u8>) -> anyhow::Result<()> {
        self.out
            .send(packet)
            .await
            .map_err(|_| anyhow::anyhow!("the vehicle link has closed"))
    }
}

/// The vehicle's link.
pub struct VehicleLink {
    url: String,
    tx: LinkTx,
    incoming: mpsc::Receiver<(MavHeader, MavMessage)>,
    local_addr: Option<SocketAddr>,
    counters: Arc<LinkCounters>,
    task: LinkTask,
}

impl VehicleLink {
    /// Opens `url` (`udpin:`, `udpout:`, `tcpin:`, `tcpout:` ADDR:PORT or
    /// `serial:PATH:BAUD`); listening sockets are bound now (an error here
    /// names the address), connections are made in the background.
    pub async fn open(url: &str) -> anyhow::Result<VehicleLink> {
        let endpoint = Endpoint::parse(url).map_err(|e| anyhow::anyhow!("connection {e}"))?;
        let mut transport = Transport::new(endpoint);
        let local_addr = transport
            .bind()
            .await
            .with_context(|| format!("{url}: cannot bind the listening socket"))?;
        let counters = Arc::new(LinkCounters::default());
        let (out_tx, out_rx) = mpsc::channel(OUT_QUEUE);
        let (in_tx, in_rx) = mpsc::channel(IN_QUEUE);
        let side = Arc::new(PacketSide {
            counters: counters.clone(),
            incoming: in_tx,
        });
        let settings = Settings {
            backoff: Backoff::new(RETRY_MIN, RETRY_MAX),
            // While up, sending waits for the transport: nothing is lost on our side.
            send_timeout: None,
            flush_timeout: FLUSH_TIMEOUT,
            silence_warning: None,
        };
        Ok(VehicleLink {
            url: url.to_string(),
            tx: LinkTx { out: out_tx },
            incoming: in_rx,
            local_addr,
            counters,
            task: supervisor::spawn(transport, settings, side, out_rx),
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// The address a listening link (`udpin`, `tcpin`) is bound to.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    pub fn sender(&self) -> LinkTx {
        self.tx.clone()
    }

    /// Waits until packets can go somewhere: a TCP client or server is
    /// connected, a `udpin` peer has spoken, a dialled link is open.
    pub async fn wait_up(&mut self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.task.wait_up().await,
            "{}: the link task ended",
            self.url
        );
        Ok(())
    }

    pub fn is_up(&self) -> bool {
        self.task.is_up()
    }

    /// The next message heard; None once the link has closed.
    pub async fn recv(&mut self) -> Option<(MavHeader, MavMessage)> {
        self.incoming.recv().await
    }

    pub fn stats(&self) -> VehicleLinkStats {
        VehicleLinkStats::of(&self.counters)
    }

    /// Sends what is queued (for at most 2 s) and closes the connection.
    pub async fn close(self) -> VehicleLinkStats {
        self.task.close().await;
        VehicleLinkStats::of(&self.counters)
    }
}

/// The vehicle's end: whole packets out as they are, messages in.
struct PacketSide {
    counters: Arc<LinkCounters>,
    incoming: mpsc::Sender<(MavHeader, MavMessage)>,
}

impl LinkSide for PacketSide {
    type Out = Vec<u8>;

    fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    async fn send(
        &self,
        conn: &Connection,
        packet: &Vec<u8>,
    ) -> Option<Result<usize, MessageWriteError>> {
        let Some(raw) = to_raw(packet) else {
            // The vehicle only hands over whole packets: a bug, not input.
            warn!("not a MAVLink packet ({} bytes): dropped", packet.len());
            self.counters.send_errors.inc();
            return None;
        };
        Some(conn.send_raw(&raw).await)
    }

    async fn frame(&self, header: MavHeader, message: MavMessage, _: MAVLinkMessageRaw) -> Taken {
        // Like a stock ArduPilot without a key: signatures are not looked at.
        match self.incoming.send((header, message)).await {
            Ok(()) => Taken::Accepted,
            Err(_) => Taken::Closed,
        }
    }
}

/// A packet as the crate's raw message type (which sends its bytes as they are).
fn to_raw(packet: &[u8]) -> Option<MAVLinkMessageRaw> {
    match *packet.first()? {
        mavlink::MAV_STX => {
            let mut b = [0u8; mavlink::consts::v1::FRAME_SIZE];
            b.get_mut(..packet.len())?.copy_from_slice(packet);
            let raw = MAVLinkV1MessageRaw::from_bytes_unparsed(b);
            (raw.raw_bytes().len() == packet.len()).then_some(MAVLinkMessageRaw::V1(raw))
        }
        mavlink::MAV_STX_V2 => {
            let mut b = [0u8; mavlink::consts::MAX_FRAME_SIZE];
            b.get_mut(..packet.len())?.copy_from_slice(packet);
            let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(b);
            (raw.raw_bytes().len() == packet.len()).then_some(MAVLinkMessageRaw::V2(raw))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};
    use mavlink::MavlinkVersion;

    fn packet(version: MavlinkVersion, msg: &MavMessage) -> Vec<u8> {
        let mut b = Vec::new();
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 7,
        };
        mavlink::write_versioned_msg(&mut b, version, h, msg).unwrap();
        b
    }

    #[test]
    fn raw_packets_keep_their_exact_bytes() {
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA {
            roll: 0.5,
            ..Default::default()
        });
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        for v in [MavlinkVersion::V1, MavlinkVersion::V2] {
            for m in [&att, &hb] {
                let p = packet(v, m);
                let raw = to_raw(&p).unwrap();
                assert_eq!(crate::link::frame::bytes(&raw), &p[..]);
            }
        }
        let p = packet(MavlinkVersion::V2, &att);
        assert!(
            to_raw(&p[..p.len() - 1]).is_none(),
            "a cut packet is refused"
        );
        assert!(to_raw(&[0x55, 1, 2]).is_none());
        assert!(to_raw(&[]).is_none());
    }

    #[tokio::test]
    async fn a_bad_connection_string_is_refused_with_what_is_wrong() {
        let e = VehicleLink::open("udp:127.0.0.1:14550")
            .await
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("unknown scheme 'udp'"), "{e}");
        let e = VehicleLink::open("tcpout:127.0.0.1:0")
            .await
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("port 0"), "{e}");
    }

    const WAIT: Duration = Duration::from_secs(5);

    async fn read_exact(s: &mut tokio::net::TcpStream, len: usize) -> Vec<u8> {
        let mut b = vec![0; len];
        tokio::time::timeout(WAIT, tokio::io::AsyncReadExt::read_exact(s, &mut b))
            .await
            .expect("nothing from the vehicle")
            .unwrap();
        b
    }

    #[tokio::test]
    async fn tcpout_reconnects_after_the_server_drops_it() {
        let server = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = server.local_addr().unwrap();
        let mut link = VehicleLink::open(&format!("tcpout:{addr}")).await.unwrap();
        let tx = link.sender();
        let p = packet(
            MavlinkVersion::V2,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        for round in 1..=2u64 {
            let (mut s, _) = tokio::time::timeout(WAIT, server.accept())
                .await
                .unwrap_or_else(|_| panic!("round {round}: the vehicle did not connect"))
                .unwrap();
            // The loss was seen (down) before this connection was made.
            tokio::time::timeout(WAIT, link.wait_up())
                .await
                .unwrap()
                .unwrap();
            tx.send(p.clone()).await.unwrap();
            assert_eq!(read_exact(&mut s, p.len()).await, p, "round {round}");
            assert_eq!(link.stats().connects, round);
        }
        let stats = link.close().await;
        assert_eq!((stats.sent, stats.send_errors), (2, 0));
    }

    #[tokio::test]
    async fn tcpin_serves_a_client_that_comes_back_on_the_same_port() {
        let link = VehicleLink::open("tcpin:127.0.0.1:0").await.unwrap();
        let addr = link.local_addr().unwrap();
        let tx = link.sender();
        let p = packet(
            MavlinkVersion::V2,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        for round in 1..=2u64 {
            let mut client = tokio::time::timeout(WAIT, tokio::net::TcpStream::connect(addr))
                .await
                .unwrap()
                .unwrap_or_else(|e| panic!("round {round}: not listening: {e}"));
            // Up again only once the previous client's loss was seen.
            let t0 = tokio::time::Instant::now();
            while !(link.stats().connects == round && link.is_up()) {
                assert!(t0.elapsed() < WAIT, "round {round}: client not accepted");
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            tx.send(p.clone()).await.unwrap();
            assert_eq!(read_exact(&mut client, p.len()).await, p, "round {round}");
        }
        assert_eq!(link.close().await.sent, 2);
    }
}
