//! The vehicle's end of a MAVLink connection: it sends whole packets exactly
//! as given (so a replay is byte-exact and the vehicle chooses its own
//! sequence numbers) and hands over what it hears.
//!
//! Transports are the mavlink crate's. Like ArduPilot SITL, a listening
//! vehicle waits for its peer: `tcpin` accepts one client at a time and
//! listens again when it leaves; `udpin` sends to whoever spoke last, so it
//! can send only after someone spoke first. `udpout`, `tcpout` and `serial`
//! dial out; a TCP client that cannot connect (or loses its server) retries
//! with a backoff. While the link is down, packets are dropped and counted,
//! as a real autopilot's telemetry is; while it is up, sending waits for the
//! transport, so nothing is lost on our side.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{
    AsyncConnectable, AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV1MessageRaw,
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, TcpConfig, UdpConfig, UdpMode,
};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tracing::{debug, info, warn};

use crate::link::endpoint::check_url;

type Connection = mavlink::AsyncConnection<MavMessage>;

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

#[derive(Debug, Default)]
struct Counters {
    sent: AtomicU64,
    dropped_down: AtomicU64,
    send_errors: AtomicU64,
    received: AtomicU64,
    undecodable: AtomicU64,
    connects: AtomicU64,
}

fn inc(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

impl Counters {
    fn snapshot(&self) -> VehicleLinkStats {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        VehicleLinkStats {
            sent: g(&self.sent),
            dropped_down: g(&self.dropped_down),
            send_errors: g(&self.send_errors),
            received: g(&self.received),
            undecodable: g(&self.undecodable),
            connects: g(&self.connects),
        }
    }
}

enum Endpoint {
    /// Bound by us, so a port 0 gets a known port.
    UdpIn(std::net::UdpSocket),
    TcpIn(std::net::TcpListener),
    /// udpout, tcpout, serial: the crate dials.
    Dial(String),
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
    up: watch::Receiver<bool>,
    local_addr: Option<SocketAddr>,
    counters: Arc<Counters>,
    stop: watch::Sender<bool>,
    task: Option<JoinHandle<()>>,
}

impl VehicleLink {
    /// Opens `url` (`udpin:`, `udpout:`, `tcpin:`, `tcpout:` ADDR:PORT or
    /// `serial:PATH:BAUD`); listening sockets are bound now (an error here
    /// names the address), connections are made in the background.
    pub async fn open(url: &str) -> anyhow::Result<VehicleLink> {
        check_url(url).map_err(|e| anyhow::anyhow!("connection {e}"))?;
        let (scheme, addr) = url.split_once(':').unwrap_or(("", ""));
        let (endpoint, local_addr) = match scheme {
            "udpin" => {
                let s = std::net::UdpSocket::bind(addr)
                    .with_context(|| format!("{url}: cannot bind {addr}"))?;
                let local = s.local_addr().ok();
                (Endpoint::UdpIn(s), local)
            }
            "tcpin" => {
                let l = std::net::TcpListener::bind(addr)
                    .with_context(|| format!("{url}: cannot listen on {addr}"))?;
                let local = l.local_addr().ok();
                (Endpoint::TcpIn(l), local)
            }
            _ => (Endpoint::Dial(url.to_string()), None),
        };
        let counters = Arc::new(Counters::default());
        let (out_tx, out_rx) = mpsc::channel(OUT_QUEUE);
        let (in_tx, in_rx) = mpsc::channel(IN_QUEUE);
        let (up_tx, up_rx) = watch::channel(false);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(supervise(Supervisor {
            url: url.to_string(),
            endpoint,
            counters: counters.clone(),
            out: out_rx,
            incoming: in_tx,
            up: up_tx,
            stop: stop_rx,
        }));
        Ok(VehicleLink {
            url: url.to_string(),
            tx: LinkTx { out: out_tx },
            incoming: in_rx,
            up: up_rx,
            local_addr,
            counters,
            stop: stop_tx,
            task: Some(task),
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
        self.up
            .wait_for(|up| *up)
            .await
            .map(|_| ())
            .map_err(|_| anyhow::anyhow!("{}: the link task ended", self.url))
    }

    pub fn is_up(&self) -> bool {
        *self.up.borrow()
    }

    /// The next message heard; None once the link has closed.
    pub async fn recv(&mut self) -> Option<(MavHeader, MavMessage)> {
        self.incoming.recv().await
    }

    pub fn stats(&self) -> VehicleLinkStats {
        self.counters.snapshot()
    }

    /// Sends what is queued (for at most 2 s) and closes the connection.
    pub async fn close(mut self) -> VehicleLinkStats {
        let _ = self.stop.send(true);
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
        self.counters.snapshot()
    }
}

impl Drop for VehicleLink {
    fn drop(&mut self) {
        if let Some(task) = self.task.take() {
            task.abort();
        }
    }
}

struct Supervisor {
    url: String,
    endpoint: Endpoint,
    counters: Arc<Counters>,
    out: mpsc::Receiver<Vec<u8>>,
    incoming: mpsc::Sender<(MavHeader, MavMessage)>,
    up: watch::Sender<bool>,
    stop: watch::Receiver<bool>,
}

enum Wake<T> {
    Done(T),
    Stop,
}

impl Supervisor {
    /// Awaits `fut`, dropping (and counting) outgoing packets meanwhile.
    async fn while_down<F: std::future::Future>(&mut self, fut: F) -> Wake<F::Output> {
        tokio::pin!(fut);
        loop {
            tokio::select! {
                r = &mut fut => return Wake::Done(r),
                p = self.out.recv() => match p {
                    Some(_) => inc(&self.counters.dropped_down),
                    None => return Wake::Stop,
                },
                _ = self.stop.changed() => return Wake::Stop,
            }
        }
    }

    async fn connect(&mut self) -> std::io::Result<(Connection, bool)> {
        match &self.endpoint {
            Endpoint::UdpIn(s) => {
                let cfg = UdpConfig::from_socket(s.try_clone()?, UdpMode::Udpin)?;
                // Up once a peer has spoken: before, the crate sends nowhere.
                Ok((cfg.connect_async::<MavMessage>().await?, false))
            }
            Endpoint::TcpIn(l) => {
                let cfg = TcpConfig::from_listener(l.try_clone()?)?;
                let fut = cfg.connect_async::<MavMessage>();
                match self.while_down(fut).await {
                    Wake::Done(r) => Ok((r?, true)),
                    Wake::Stop => Err(std::io::ErrorKind::Interrupted.into()),
                }
            }
            Endpoint::Dial(url) => {
                let url = url.clone();
                let fut = mavlink::connect_async::<MavMessage>(&url);
                match self.while_down(fut).await {
                    Wake::Done(r) => Ok((r?, true)),
                    Wake::Stop => Err(std::io::ErrorKind::Interrupted.into()),
                }
            }
        }
    }

    fn is_udp(&self) -> bool {
        matches!(&self.endpoint, Endpoint::UdpIn(_))
            || matches!(&self.endpoint, Endpoint::Dial(u) if u.starts_with("udp"))
    }

    async fn flush(&mut self, conn: &Connection) {
        let deadline = tokio::time::Instant::now() + FLUSH_TIMEOUT;
        while let Ok(p) = self.out.try_recv() {
            if tokio::time::Instant::now() >= deadline {
                inc(&self.counters.dropped_down);
                continue;
            }
            let _ = self.write(conn, &p).await;
        }
    }

    /// Err only when the transport is lost (TCP, serial).
    async fn write(&self, conn: &Connection, packet: &[u8]) -> Result<(), String> {
        let Some(raw) = to_raw(packet) else {
            // The vehicle only hands over whole packets: a bug, not input.
            warn!("not a MAVLink packet ({} bytes): dropped", packet.len());
            inc(&self.counters.send_errors);
            return Ok(());
        };
        match conn.send_raw(&raw).await {
            Ok(0) => inc(&self.counters.dropped_down),
            Ok(_) => inc(&self.counters.sent),
            Err(e) => {
                inc(&self.counters.send_errors);
                if !self.is_udp() {
                    return Err(format!("send failed: {e}"));
                }
                debug!("udp send failed: {e}");
            }
        }
        Ok(())
    }
}

async fn supervise(mut s: Supervisor) {
    let mut delay = RETRY_MIN;
    loop {
        let (mut conn, up_now) = match s.connect().await {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => return,
            Err(e) => {
                if delay == RETRY_MIN {
                    warn!("{}: {e}; retrying", s.url);
                } else {
                    debug!("{}: {e}; retrying", s.url);
                }
                if let Wake::Stop = s.while_down(tokio::time::sleep(delay)).await {
                    return;
                }
                delay = (delay * 2).min(RETRY_MAX);
                continue;
            }
        };
        delay = RETRY_MIN;
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        let conn = Arc::new(conn);
        inc(&s.counters.connects);
        info!("{}: link open", s.url);
        if up_now {
            let _ = s.up.send(true);
        }
        let mut reader = tokio::spawn(read_loop(
            conn.clone(),
            s.is_udp(),
            s.counters.clone(),
            s.incoming.clone(),
            s.up.clone(),
        ));
        let reason = loop {
            tokio::select! {
                r = &mut reader => break r.unwrap_or_else(|e| format!("reader failed: {e}")),
                p = s.out.recv() => match p {
                    Some(p) => {
                        // Before a udpin peer is known the crate sends nowhere.
                        if !*s.up.borrow() {
                            inc(&s.counters.dropped_down);
                            continue;
                        }
                        if let Err(reason) = s.write(&conn, &p).await {
                            break reason;
                        }
                    }
                    None => {
                        reader.abort();
                        return;
                    }
                },
                _ = s.stop.changed() => {
                    s.flush(&conn).await;
                    reader.abort();
                    return;
                }
            }
        };
        reader.abort();
        let _ = s.up.send(false);
        warn!("{}: link lost ({reason}); reconnecting", s.url);
        if let Wake::Stop = s.while_down(tokio::time::sleep(RETRY_MIN)).await {
            return;
        }
    }
}

async fn read_loop(
    conn: Arc<Connection>,
    udp: bool,
    counters: Arc<Counters>,
    incoming: mpsc::Sender<(MavHeader, MavMessage)>,
    up: watch::Sender<bool>,
) -> String {
    loop {
        match conn.try_recv().await {
            Ok(m) => {
                inc(&counters.received);
                // A udpin peer is known from its first packet on.
                if !*up.borrow() {
                    let _ = up.send(true);
                }
                if incoming.send(m).await.is_err() {
                    return "closed".into();
                }
            }
            Err(MessageReadError::Parse(e)) => {
                inc(&counters.undecodable);
                debug!("undecodable frame: {e}");
            }
            Err(MessageReadError::Io(e)) => {
                use std::io::ErrorKind::*;
                if udp
                    && matches!(
                        e.kind(),
                        UnexpectedEof | ConnectionRefused | ConnectionReset | Interrupted
                    )
                {
                    // An ICMP error from a peer not (yet) listening, or an
                    // empty datagram: the socket lives on.
                    tokio::time::sleep(Duration::from_millis(5)).await;
                    continue;
                }
                return e.to_string();
            }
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
                let bytes = match &raw {
                    MAVLinkMessageRaw::V1(r) => r.raw_bytes().to_vec(),
                    MAVLinkMessageRaw::V2(r) => r.raw_bytes().to_vec(),
                };
                assert_eq!(bytes, p);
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
}
