//! The MAVLink link: one connection (UDP, TCP or serial, MAVLink 2), kept up
//! by a background task that reconnects with exponential backoff and reports
//! every loss and recovery as an event (so the daemon can go STALE).
//!
//! - Incoming frames become [`LinkEvent::Message`]s tagged with their
//!   [`Origin`]: only the autopilot's feed the diagnosis; other systems and
//!   components are counted (and still delivered, for commands addressed to
//!   us); our own echoes are dropped. Undecodable frames are counted, never
//!   fatal; frames lost to bad CRCs show as gaps in the autopilot's sequence
//!   numbers (the crate drops them silently).
//! - Outgoing messages go through a bounded queue ([`LinkSender::send`] never
//!   blocks). They are dropped, with a count, while nothing can be sent: our
//!   system id is not known yet (`system_id = "auto"` before the autopilot's
//!   HEARTBEAT), no peer is known yet (`udpin` before the first packet), the
//!   link is down, or the queue is full. Periodic messages make up for it.
//! - Our identity: component `component_id` (191) of the autopilot's system,
//!   learnt from its HEARTBEAT or fixed by configuration.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnectable, AsyncMavConnection, MavHeader, MavlinkVersion, TcpConfig};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tracing::{debug, info, warn};

pub mod config;
pub mod endpoint;

pub use config::{LinkConfig, SystemId};
pub use endpoint::{check_url, Endpoint};

/// The crate's async connection with our dialect.
pub type Connection = mavlink::AsyncConnection<MavMessage>;

/// Outgoing messages waiting for the link.
pub const OUT_QUEUE: usize = 256;
/// Incoming events waiting for the daemon.
pub const EVENT_QUEUE: usize = 1024;
/// A write that takes longer than this means the peer stopped reading.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(2);
/// How long queued messages may take to go out on [`Link::close`].
pub const FLUSH_TIMEOUT: Duration = Duration::from_millis(500);
/// On udpout with an automatic system id, warn when nothing arrived by then.
const SILENT_UDPOUT_WARNING: Duration = Duration::from_secs(5);

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The autopilot we diagnose (its system, `autopilot_component`).
    Autopilot,
    /// Anyone else: ground stations, other components, other vehicles.
    Other,
    /// Ourselves, echoed back by a router.
    Own,
}

/// What the link reports.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    /// The transport is (again) open.
    Connected,
    /// The transport was lost; the link is reconnecting.
    Disconnected { reason: String },
    /// The autopilot's HEARTBEAT was seen for the first time: from now on our
    /// system id is known (with `system_id = "auto"`) and messages go out.
    AutopilotFound { system_id: u8, component_id: u8 },
    /// (Boxed: a MavMessage is large and events queue up.)
    Message {
        header: MavHeader,
        message: Box<MavMessage>,
        origin: Origin,
    },
}

/// Our ids and the autopilot's; decides the origin of every message.
#[derive(Debug, Clone)]
pub struct Identity {
    component: u8,
    autopilot_component: u8,
    autopilot_system: Option<u8>,
}

impl Identity {
    pub fn new(cfg: &LinkConfig) -> Identity {
        Identity {
            component: cfg.component_id,
            autopilot_component: cfg.autopilot_component,
            autopilot_system: match cfg.system_id {
                SystemId::Auto => None,
                SystemId::Fixed(id) => Some(id),
            },
        }
    }

    /// (our system, our component), once our system id is known.
    pub fn our_ids(&self) -> Option<(u8, u8)> {
        self.autopilot_system.map(|s| (s, self.component))
    }

    /// (system, component) of the autopilot, once known.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.autopilot_system.map(|s| (s, self.autopilot_component))
    }

    /// The header our messages go out with (the crate fills the sequence).
    pub fn our_header(&self) -> Option<MavHeader> {
        self.our_ids().map(|(s, c)| MavHeader {
            system_id: u32::from(s),
            component_id: c,
            sequence: 0,
        })
    }

    /// Who sent this; the second value is true when this message made the
    /// autopilot known (its first HEARTBEAT, with an automatic system id).
    pub fn classify(&mut self, header: &MavHeader, msg: &MavMessage) -> (Origin, bool) {
        // MavHeader holds 32-bit system ids (a MAVLink 2 extension); ours are u8.
        let Ok(sys) = u8::try_from(header.system_id) else {
            return (Origin::Other, false);
        };
        let comp = header.component_id;
        let mut learnt = false;
        if self.autopilot_system.is_none() && comp == self.autopilot_component && sys != 0 {
            if let MavMessage::HEARTBEAT(h) = msg {
                // A GCS or companion heartbeat says MAV_AUTOPILOT_INVALID.
                if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                    self.autopilot_system = Some(sys);
                    learnt = true;
                }
            }
        }
        let origin = if self.autopilot() == Some((sys, comp)) {
            Origin::Autopilot
        } else if self.our_ids() == Some((sys, comp)) {
            Origin::Own
        } else {
            Origin::Other
        };
        (origin, learnt)
    }
}

/// Frames missing from one sender's sequence numbers.
#[derive(Debug, Clone, Default)]
pub struct SequenceGaps {
    last: Option<u8>,
}

impl SequenceGaps {
    /// Frames skipped before `seq` (0 for the first, a duplicate, or in order).
    pub fn observe(&mut self, seq: u8) -> u64 {
        let lost = match self.last {
            Some(last) if seq != last => u64::from(seq.wrapping_sub(last).wrapping_sub(1)),
            _ => 0,
        };
        self.last = Some(seq);
        lost
    }

    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Exponential backoff between reconnection attempts.
#[derive(Debug, Clone)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Backoff {
        let max = max.max(min);
        Backoff {
            min,
            max,
            next: min,
        }
    }

    pub fn from_config(cfg: &LinkConfig) -> Backoff {
        Backoff::new(
            Duration::from_secs_f64(cfg.reconnect_min_s),
            Duration::from_secs_f64(cfg.reconnect_max_s),
        )
    }

    /// The delay to wait now; the next one doubles, up to the maximum.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }

    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

/// Counters of the link, as last read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames decoded.
    pub received: u64,
    pub from_autopilot: u64,
    /// Frames the parser rejected (valid CRC, bad payload: unknown enum value…).
    pub corrupt_frames: u64,
    /// Gaps in the autopilot's sequence numbers (bad CRCs, drops).
    pub lost_frames: u64,
    pub foreign_messages: u64,
    pub own_echoes: u64,
    pub sent: u64,
    pub dropped_no_peer: u64,
    pub dropped_no_identity: u64,
    pub dropped_link_down: u64,
    pub dropped_queue_full: u64,
    pub send_errors: u64,
    /// Successful connections (the first included).
    pub connects: u64,
    /// Connections after the first.
    pub reconnects: u64,
}

impl LinkStats {
    /// Every outgoing message that did not go out.
    pub fn dropped_outgoing(&self) -> u64 {
        self.dropped_no_peer
            + self.dropped_no_identity
            + self.dropped_link_down
            + self.dropped_queue_full
            + self.send_errors
    }
}

#[derive(Debug, Default)]
struct Counter(AtomicU64);

impl Counter {
    fn inc(&self) {
        self.add(1);
    }
    fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
    fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

#[derive(Debug, Default)]
struct Counters {
    received: Counter,
    from_autopilot: Counter,
    corrupt_frames: Counter,
    lost_frames: Counter,
    foreign_messages: Counter,
    own_echoes: Counter,
    sent: Counter,
    dropped_no_peer: Counter,
    dropped_no_identity: Counter,
    dropped_link_down: Counter,
    dropped_queue_full: Counter,
    send_errors: Counter,
    connects: Counter,
    reconnects: Counter,
}

impl Counters {
    fn snapshot(&self) -> LinkStats {
        LinkStats {
            received: self.received.get(),
            from_autopilot: self.from_autopilot.get(),
            corrupt_frames: self.corrupt_frames.get(),
            lost_frames: self.lost_frames.get(),
            foreign_messages: self.foreign_messages.get(),
            own_echoes: self.own_echoes.get(),
            sent: self.sent.get(),
            dropped_no_peer: self.dropped_no_peer.get(),
            dropped_no_identity: self.dropped_no_identity.get(),
            dropped_link_down: self.dropped_link_down.get(),
            dropped_queue_full: self.dropped_queue_full.get(),
            send_errors: self.send_errors.get(),
            connects: self.connects.get(),
            reconnects: self.reconnects.get(),
        }
    }
}

/// What the link task, the reader and the handles share.
#[derive(Debug)]
struct Shared {
    counters: Counters,
    state: Mutex<(Identity, SequenceGaps)>,
}

impl Shared {
    fn state(&self) -> MutexGuard<'_, (Identity, SequenceGaps)> {
        // A panic elsewhere cannot leave the identity half-written: keep going.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    UdpIn,
    UdpOut,
    Stream,
}

impl Transport {
    fn of(url: &str) -> Transport {
        if url.starts_with("udpin:") {
            Transport::UdpIn
        } else if url.starts_with("udpout:") {
            Transport::UdpOut
        } else {
            Transport::Stream
        }
    }

    fn is_udp(self) -> bool {
        self != Transport::Stream
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("link.url: {0}")]
    BadUrl(String),
}

/// Queues messages for the link; cheap to clone, never blocks.
#[derive(Debug, Clone)]
pub struct LinkSender {
    tx: mpsc::Sender<MavMessage>,
    shared: Arc<Shared>,
}

impl LinkSender {
    /// Queues a message; false (and counted) when the queue is full or the
    /// link closed.
    pub fn send(&self, msg: MavMessage) -> bool {
        match self.tx.try_send(msg) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.shared.counters.dropped_queue_full.inc();
                false
            }
            Err(mpsc::error::TrySendError::Closed(_)) => {
                self.shared.counters.dropped_link_down.inc();
                false
            }
        }
    }

    /// (our system, our component), once known.
    pub fn our_ids(&self) -> Option<(u8, u8)> {
        self.shared.state().0.our_ids()
    }
}

/// The link: events in, messages out, and its counters.
#[derive(Debug)]
pub struct Link {
    events: mpsc::Receiver<LinkEvent>,
    sender: LinkSender,
    shared: Arc<Shared>,
    stop: watch::Sender<bool>,
    task: Option<JoinHandle<()>>,
}

impl Link {
    /// Starts the link task (call inside a Tokio runtime). It connects in the
    /// background and keeps reconnecting; only a malformed connection string
    /// is an error here.
    pub fn open(cfg: &LinkConfig) -> Result<Link, LinkError> {
        check_url(&cfg.url).map_err(LinkError::BadUrl)?;
        let shared = Arc::new(Shared {
            counters: Counters::default(),
            state: Mutex::new((Identity::new(cfg), SequenceGaps::default())),
        });
        let (out_tx, out_rx) = mpsc::channel(OUT_QUEUE);
        let (ev_tx, ev_rx) = mpsc::channel(EVENT_QUEUE);
        let (stop_tx, stop_rx) = watch::channel(false);
        let task = tokio::spawn(supervise(Supervisor {
            url: cfg.url.clone(),
            transport: Transport::of(&cfg.url),
            auto_id: cfg.system_id == SystemId::Auto,
            backoff: Backoff::from_config(cfg),
            shared: shared.clone(),
            events: ev_tx,
            out: out_rx,
            stop: stop_rx,
        }));
        Ok(Link {
            events: ev_rx,
            sender: LinkSender {
                tx: out_tx,
                shared: shared.clone(),
            },
            shared,
            stop: stop_tx,
            task: Some(task),
        })
    }

    /// The next event; None once the link task has ended.
    pub async fn recv(&mut self) -> Option<LinkEvent> {
        self.events.recv().await
    }

    pub fn sender(&self) -> LinkSender {
        self.sender.clone()
    }

    /// Queues one message (see [`LinkSender::send`]).
    pub fn send(&self, msg: MavMessage) -> bool {
        self.sender.send(msg)
    }

    pub fn stats(&self) -> LinkStats {
        self.shared.counters.snapshot()
    }

    /// (our system, our component), once known.
    pub fn our_ids(&self) -> Option<(u8, u8)> {
        self.shared.state().0.our_ids()
    }

    /// (system, component) of the autopilot, once known.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.shared.state().0.autopilot()
    }

    /// Sends what is queued (for at most [`FLUSH_TIMEOUT`]) and stops.
    pub async fn close(mut self) {
        let _ = self.stop.send(true);
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(task) = self.task.take() {
            task.abort();
        }
    }
}

struct Supervisor {
    url: String,
    transport: Transport,
    auto_id: bool,
    backoff: Backoff,
    shared: Arc<Shared>,
    events: mpsc::Sender<LinkEvent>,
    out: mpsc::Receiver<MavMessage>,
    stop: watch::Receiver<bool>,
}

/// Why the supervisor's wait ended.
enum Wake<T> {
    Done(T),
    Stop,
}

impl Supervisor {
    /// Awaits `fut`, dropping (and counting) outgoing messages meanwhile.
    async fn while_down<F: std::future::Future>(&mut self, fut: F) -> Wake<F::Output> {
        tokio::pin!(fut);
        loop {
            tokio::select! {
                r = &mut fut => return Wake::Done(r),
                m = self.out.recv() => match m {
                    Some(_) => self.shared.counters.dropped_link_down.inc(),
                    None => return Wake::Stop,
                },
                _ = self.stop.changed() => return Wake::Stop,
            }
        }
    }

    async fn write(&self, conn: &Connection, msg: &MavMessage) -> Result<(), String> {
        let c = &self.shared.counters;
        let Some(header) = self.shared.state().0.our_header() else {
            c.dropped_no_identity.inc();
            return Ok(());
        };
        match tokio::time::timeout(SEND_TIMEOUT, conn.send(&header, msg)).await {
            // The crate sends nothing (and returns 0) while udpin has no peer.
            Ok(Ok(0)) => c.dropped_no_peer.inc(),
            Ok(Ok(_)) => c.sent.inc(),
            Ok(Err(e)) => {
                c.send_errors.inc();
                if !self.transport.is_udp() {
                    return Err(format!("send failed: {e}"));
                }
                debug!("udp send failed: {e}");
            }
            Err(_) => {
                c.send_errors.inc();
                return Err(format!("send blocked for {SEND_TIMEOUT:?}"));
            }
        }
        Ok(())
    }

    async fn flush(&mut self, conn: &Connection) {
        let deadline = tokio::time::Instant::now() + FLUSH_TIMEOUT;
        while let Ok(m) = self.out.try_recv() {
            if tokio::time::Instant::now() >= deadline {
                self.shared.counters.dropped_link_down.inc();
                continue;
            }
            let _ = self.write(conn, &m).await;
        }
    }
}

async fn supervise(mut s: Supervisor) {
    let mut connected_before = false;
    let mut failures = 0u32;
    loop {
        let url = s.url.clone();
        let opened = match s.while_down(connect(&url)).await {
            Wake::Done(r) => r,
            Wake::Stop => return,
        };
        let mut conn = match opened {
            Ok(c) => c,
            Err(e) => {
                failures += 1;
                let delay = s.backoff.next_delay();
                if failures == 1 {
                    warn!("cannot open {}: {e}; retrying", s.url);
                } else {
                    debug!("cannot open {} (attempt {failures}): {e}", s.url);
                }
                match s.while_down(tokio::time::sleep(delay)).await {
                    Wake::Done(()) => continue,
                    Wake::Stop => return,
                }
            }
        };
        failures = 0;
        conn.set_protocol_version(MavlinkVersion::V2);
        // Send MAVLink 2, but still hear an autopilot that speaks 1.
        conn.set_allow_recv_any_version(true);
        let conn = Arc::new(conn);
        s.backoff.reset();
        s.shared.counters.connects.inc();
        if connected_before {
            s.shared.counters.reconnects.inc();
        }
        connected_before = true;
        s.shared.state().1.reset();
        info!("link open: {}", s.url);
        if s.events.send(LinkEvent::Connected).await.is_err() {
            return;
        }
        let mut reader = tokio::spawn(read_loop(
            conn.clone(),
            s.transport,
            s.auto_id,
            s.shared.clone(),
            s.events.clone(),
        ));
        // However the supervisor ends (returned, aborted), the reader goes too
        // and the socket is released.
        let _reader_guard = AbortOnDrop(reader.abort_handle());
        let reason = loop {
            tokio::select! {
                r = &mut reader => break r.unwrap_or_else(|e| format!("reader failed: {e}")),
                m = s.out.recv() => match m {
                    Some(m) => {
                        if let Err(reason) = s.write(&conn, &m).await {
                            break reason;
                        }
                    }
                    None => return,
                },
                _ = s.stop.changed() => {
                    s.flush(&conn).await;
                    return;
                }
            }
        };
        warn!("link lost ({}): {reason}", s.url);
        if s.events
            .send(LinkEvent::Disconnected { reason })
            .await
            .is_err()
        {
            return;
        }
        let delay = s.backoff.next_delay();
        if let Wake::Stop = s.while_down(tokio::time::sleep(delay)).await {
            return;
        }
    }
}

/// Opens the transport. TCP goes through a socket of ours with Nagle's
/// algorithm off (TCP_NODELAY), which the crate leaves on: a report is a
/// burst of small messages, and with Nagle every one after the first waits
/// for the peer's ACK — up to its delayed-ACK time (40 ms on Linux) or its
/// next packet (measured by `benches/daemon_latency.rs`: about half the
/// autopilot's message interval on loopback).
async fn connect(url: &str) -> std::io::Result<Connection> {
    let stream = if let Some(addr) = url.strip_prefix("tcpout:") {
        tokio::net::TcpStream::connect(addr).await?
    } else if let Some(addr) = url.strip_prefix("tcpin:") {
        // As the crate does: one client per listening attempt.
        let listener = tokio::net::TcpListener::bind(addr).await?;
        listener.accept().await?.0
    } else {
        return mavlink::connect_async::<MavMessage>(url).await;
    };
    stream.set_nodelay(true)?;
    TcpConfig::from_stream(stream.into_std()?)?
        .connect_async::<MavMessage>()
        .await
}

struct AbortOnDrop(tokio::task::AbortHandle);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Reads until the transport fails; returns why.
async fn read_loop(
    conn: Arc<Connection>,
    transport: Transport,
    auto_id: bool,
    shared: Arc<Shared>,
    events: mpsc::Sender<LinkEvent>,
) -> String {
    let c = &shared.counters;
    let mut heard = false;
    loop {
        let r = if !heard && transport == Transport::UdpOut && auto_id {
            // try_recv is cancel-safe: a partial frame stays buffered.
            match tokio::time::timeout(SILENT_UDPOUT_WARNING, conn.try_recv()).await {
                Ok(r) => r,
                Err(_) => {
                    warn!(
                        "nothing received on udpout after {SILENT_UDPOUT_WARNING:?}; with \
                         link.system_id = \"auto\" uavdiag waits for the autopilot to speak first. \
                         If the peer waits for us, set link.system_id to the vehicle's id"
                    );
                    heard = true;
                    continue;
                }
            }
        } else {
            conn.try_recv().await
        };
        match r {
            Ok((header, message)) => {
                heard = true;
                c.received.inc();
                let (origin, learnt) = {
                    let mut st = shared.state();
                    let (origin, learnt) = st.0.classify(&header, &message);
                    if origin == Origin::Autopilot {
                        c.lost_frames.add(st.1.observe(header.sequence));
                    }
                    (origin, learnt)
                };
                match origin {
                    Origin::Autopilot => c.from_autopilot.inc(),
                    Origin::Other => c.foreign_messages.inc(),
                    Origin::Own => {
                        c.own_echoes.inc();
                        continue;
                    }
                }
                if learnt {
                    let system_id = u8::try_from(header.system_id).unwrap_or(0);
                    info!(
                        "autopilot found: system {system_id}, component {}",
                        header.component_id
                    );
                    let ev = LinkEvent::AutopilotFound {
                        system_id,
                        component_id: header.component_id,
                    };
                    if events.send(ev).await.is_err() {
                        return "closed".into();
                    }
                }
                let ev = LinkEvent::Message {
                    header,
                    message: Box::new(message),
                    origin,
                };
                if events.send(ev).await.is_err() {
                    return "closed".into();
                }
            }
            Err(MessageReadError::Parse(e)) => {
                c.corrupt_frames.inc();
                debug!("undecodable frame: {e}");
            }
            Err(MessageReadError::Io(e)) => {
                use std::io::ErrorKind::*;
                // A UDP socket survives an empty datagram (read as EOF by the
                // crate) or an ICMP error from a peer that went away.
                if transport.is_udp()
                    && matches!(
                        e.kind(),
                        UnexpectedEof | ConnectionRefused | ConnectionReset | Interrupted
                    )
                {
                    debug!("udp receive: {e}");
                    tokio::time::sleep(Duration::from_millis(5)).await;
                    continue;
                }
                return e.to_string();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavType, ATTITUDE_DATA, HEARTBEAT_DATA};

    fn header(sys: u32, comp: u8) -> MavHeader {
        MavHeader {
            system_id: sys,
            component_id: comp,
            sequence: 0,
        }
    }

    fn heartbeat(autopilot: MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            autopilot,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            ..Default::default()
        })
    }

    #[test]
    fn auto_identity_is_learnt_from_the_autopilot_heartbeat_only() {
        let mut id = Identity::new(&LinkConfig::default());
        assert_eq!(id.our_ids(), None);
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        assert_eq!(id.classify(&header(7, 1), &att), (Origin::Other, false));
        // A GCS heartbeat teaches nothing.
        let gcs = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert_eq!(id.classify(&header(255, 190), &gcs), (Origin::Other, false));
        assert_eq!(id.classify(&header(7, 1), &gcs), (Origin::Other, false));
        let ap = heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(id.classify(&header(7, 1), &ap), (Origin::Autopilot, true));
        assert_eq!(id.our_ids(), Some((7, 191)));
        assert_eq!(id.autopilot(), Some((7, 1)));
        assert_eq!(id.classify(&header(7, 1), &att), (Origin::Autopilot, false));
        // Another autopilot later does not take over.
        assert_eq!(id.classify(&header(9, 1), &ap), (Origin::Other, false));
        assert_eq!(id.classify(&header(7, 191), &att), (Origin::Own, false));
        assert_eq!(id.classify(&header(7, 154), &att), (Origin::Other, false));
        assert_eq!(id.classify(&header(300, 1), &att), (Origin::Other, false));
        let h = id.our_header().unwrap();
        assert_eq!((h.system_id, h.component_id), (7, 191));
    }

    #[test]
    fn fixed_identity_knows_everything_from_the_start() {
        let cfg = LinkConfig {
            system_id: SystemId::Fixed(3),
            ..LinkConfig::default()
        };
        let mut id = Identity::new(&cfg);
        assert_eq!(id.our_ids(), Some((3, 191)));
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        assert_eq!(id.classify(&header(3, 1), &att), (Origin::Autopilot, false));
        let ap = heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(id.classify(&header(1, 1), &ap), (Origin::Other, false));
    }

    #[test]
    fn sequence_gaps_count_missing_frames_across_wraparound() {
        let mut g = SequenceGaps::default();
        assert_eq!(g.observe(250), 0);
        assert_eq!(g.observe(251), 0);
        assert_eq!(g.observe(254), 2);
        assert_eq!(g.observe(1), 2, "255 and 0 missing");
        assert_eq!(g.observe(1), 0, "duplicate");
        g.reset();
        assert_eq!(g.observe(100), 0);
    }

    #[test]
    fn backoff_doubles_to_the_maximum_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(500));
        let d: Vec<u128> = (0..5).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(d, vec![100, 200, 400, 500, 500]);
        b.reset();
        assert_eq!(b.next_delay().as_millis(), 100);
    }

    #[test]
    fn dropped_outgoing_sums_every_reason() {
        let s = LinkStats {
            dropped_no_peer: 1,
            dropped_no_identity: 2,
            dropped_link_down: 3,
            dropped_queue_full: 4,
            send_errors: 5,
            ..LinkStats::default()
        };
        assert_eq!(s.dropped_outgoing(), 15);
    }

    #[tokio::test]
    async fn a_bad_url_is_refused_at_open() {
        let cfg = LinkConfig {
            url: "udp:127.0.0.1:1".into(),
            ..LinkConfig::default()
        };
        let e = Link::open(&cfg).unwrap_err().to_string();
        assert!(e.starts_with("link.url: unknown scheme 'udp'"), "{e}");
    }
}
