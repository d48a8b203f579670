//! The daemon's MAVLink link: one connection (UDP, TCP or serial, MAVLink 2),
//! kept up by the [`supervisor`] (shared with the simulated vehicle), which
//! reconnects with exponential backoff; every loss and recovery is reported
//! as an event (so the daemon can go STALE).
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
//! - Our [`identity`]: component `component_id` (191) of the autopilot's
//!   system, learnt from its HEARTBEAT or fixed by configuration.
//! - [`signing`] (`[link.signing]`): every frame's signature is checked as
//!   it is read, before anything else looks at it; what the policy refuses
//!   (unsigned commands, bad signatures, replays) is counted and reported as
//!   a [`LinkEvent::Refused`], never delivered, and cannot make the autopilot
//!   known. What we send is signed.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageWriteError;
use mavlink::{MAVLinkMessageRaw, MavHeader, Message};
use tokio::sync::mpsc;
use tracing::{debug, info, warn};

pub mod backoff;
pub mod config;
pub mod counters;
pub mod datagram;
pub mod endpoint;
pub mod frame;
pub mod identity;
pub mod sequence_gaps;
pub mod signing;
pub mod supervisor;
pub mod transport;

pub use backoff::Backoff;
pub use config::{LinkConfig, SystemId};
pub use endpoint::{check_url, Endpoint};
pub use identity::{Identity, Origin};
pub use sequence_gaps::SequenceGaps;
pub use signing::{Refusal, Signing, SigningCounts, SigningError};
pub use transport::Connection;

use counters::{Counter, LinkCounters};
use supervisor::{LinkSide, LinkTask, Settings, Taken};
use transport::Transport;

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
    /// A frame refused by `[link.signing]` (counted; not delivered).
    Refused {
        header: MavHeader,
        /// The message's name (COMMAND_LONG…).
        name: &'static str,
        /// A command (COMMAND_LONG, COMMAND_INT): what an operator must hear of.
        command: bool,
        reason: Refusal,
    },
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
    /// `[link.signing]` is on (incoming frames are checked)…
    pub signing: bool,
    /// …and what we send is signed.
    pub signing_outgoing: bool,
    /// What signing let in and refused.
    pub signing_counts: SigningCounts,
}

impl LinkStats {
    /// Every refused frame.
    pub fn refused(&self) -> u64 {
        self.signing_counts.refused()
    }

    /// Every outgoing message that did not go out.
    pub fn dropped_outgoing(&self) -> u64 {
        self.dropped_no_peer
            + self.dropped_no_identity
            + self.dropped_link_down
            + self.dropped_queue_full
            + self.send_errors
    }
}

/// The supervisor's counters and the daemon's own.
#[derive(Debug, Default)]
struct Counters {
    link: LinkCounters,
    from_autopilot: Counter,
    lost_frames: Counter,
    foreign_messages: Counter,
    own_echoes: Counter,
    dropped_no_identity: Counter,
    dropped_queue_full: Counter,
    signed_valid: Counter,
    unsigned_accepted: Counter,
    refused_unsigned: Counter,
    refused_bad_signature: Counter,
    refused_replay: Counter,
    refused_commands: Counter,
}

impl Counters {
    fn snapshot(&self) -> LinkStats {
        let l = &self.link;
        LinkStats {
            received: l.received.get(),
            from_autopilot: self.from_autopilot.get(),
            corrupt_frames: l.corrupt_frames.get(),
            lost_frames: self.lost_frames.get(),
            foreign_messages: self.foreign_messages.get(),
            own_echoes: self.own_echoes.get(),
            sent: l.sent.get(),
            dropped_no_peer: l.dropped_no_peer.get(),
            dropped_no_identity: self.dropped_no_identity.get(),
            dropped_link_down: l.dropped_link_down.get(),
            dropped_queue_full: self.dropped_queue_full.get(),
            send_errors: l.send_errors.get(),
            connects: l.connects.get(),
            reconnects: l.reconnects.get(),
            signing: false,
            signing_outgoing: false,
            signing_counts: SigningCounts {
                signed_valid: self.signed_valid.get(),
                unsigned_accepted: self.unsigned_accepted.get(),
                refused_unsigned: self.refused_unsigned.get(),
                refused_bad_signature: self.refused_bad_signature.get(),
                refused_replay: self.refused_replay.get(),
                refused_commands: self.refused_commands.get(),
            },
        }
    }

    fn refused(&self, reason: Refusal, command: bool) {
        match reason {
            Refusal::Unsigned => self.refused_unsigned.inc(),
            Refusal::BadSignature => self.refused_bad_signature.inc(),
            Refusal::Replay => self.refused_replay.inc(),
        }
        if command {
            self.refused_commands.inc();
        }
    }
}

/// What the link task, the reader and the handles share.
#[derive(Debug)]
struct Shared {
    counters: Counters,
    state: Mutex<(Identity, SequenceGaps)>,
    signing: Option<Signing>,
    /// Sequence numbers of signed frames (which we frame ourselves).
    sequence: AtomicU8,
    /// A failed write of the timestamp file was told (once until it works).
    persist_failed: AtomicBool,
}

impl Shared {
    fn stats(&self) -> LinkStats {
        LinkStats {
            signing: self.signing.is_some(),
            signing_outgoing: self.signing.as_ref().is_some_and(Signing::signs_outgoing),
            ..self.counters.snapshot()
        }
    }

    /// Writes the signing timestamp when due (`force`: now); a failure is
    /// logged once, and again after it worked.
    fn persist_timestamp(&self, force: bool) {
        let Some(s) = &self.signing else { return };
        match s.persist(force) {
            Ok(_) => {
                if self.persist_failed.swap(false, Ordering::Relaxed) {
                    info!("signing timestamp written again");
                }
            }
            Err(e) => {
                if !self.persist_failed.swap(true, Ordering::Relaxed) {
                    warn!("{e}; after a restart the signing timestamp may go back and peers refuse what we send");
                }
            }
        }
    }

    fn state(&self) -> MutexGuard<'_, (Identity, SequenceGaps)> {
        // A panic elsewhere cannot leave the identity half-written: keep going.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("link.url: {0}")]
    BadUrl(String),
    #[error(transparent)]
    Signing(#[from] SigningError),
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
                self.shared.counters.link.dropped_link_down.inc();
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
    task: LinkTask,
}

impl Link {
    /// Starts the link task (call inside a Tokio runtime). It connects in the
    /// background and keeps reconnecting; only a malformed connection string
    /// is an error here.
    pub fn open(cfg: &LinkConfig) -> Result<Link, LinkError> {
        let endpoint = Endpoint::parse(&cfg.url).map_err(LinkError::BadUrl)?;
        let auto_id = cfg.system_id == SystemId::Auto;
        let settings = Settings {
            backoff: Backoff::from_config(cfg),
            send_timeout: Some(SEND_TIMEOUT),
            flush_timeout: FLUSH_TIMEOUT,
            silence_warning: (auto_id && matches!(endpoint, Endpoint::UdpOut(_)))
                .then_some(SILENT_UDPOUT_WARNING),
        };
        let signing = cfg.signing.as_ref().map(Signing::open).transpose()?;
        if let Some(s) = &signing {
            let o = s.options();
            info!(
                "MAVLink signing on (key {}, link id {}): outgoing {}, unsigned commands {}, \
                 unsigned autopilot telemetry {}; timestamp {} from {}",
                o.key_file.display(),
                o.link_id,
                if o.sign_outgoing {
                    "signed"
                } else {
                    "NOT signed"
                },
                if o.accept_unsigned {
                    "ACCEPTED"
                } else {
                    "refused"
                },
                if o.accept_unsigned || o.accept_unsigned_telemetry {
                    "accepted"
                } else {
                    "refused"
                },
                s.newest_timestamp(),
                o.timestamp_file.display(),
            );
        }
        let shared = Arc::new(Shared {
            counters: Counters::default(),
            state: Mutex::new((Identity::new(cfg), SequenceGaps::default())),
            signing,
            sequence: AtomicU8::new(0),
            persist_failed: AtomicBool::new(false),
        });
        let (out_tx, out_rx) = mpsc::channel(OUT_QUEUE);
        let (ev_tx, ev_rx) = mpsc::channel(EVENT_QUEUE);
        let side = Arc::new(DaemonSide {
            shared: shared.clone(),
            events: ev_tx,
        });
        // A tcpin or udpin socket is bound on the first attempt (retried
        // with the backoff while the port is taken) and kept from then on.
        let task = supervisor::spawn(Transport::new(endpoint), settings, side, out_rx);
        Ok(Link {
            events: ev_rx,
            sender: LinkSender {
                tx: out_tx,
                shared: shared.clone(),
            },
            shared,
            task,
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
        self.shared.stats()
    }

    /// (our system, our component), once known.
    pub fn our_ids(&self) -> Option<(u8, u8)> {
        self.shared.state().0.our_ids()
    }

    /// (system, component) of the autopilot, once known.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.shared.state().0.autopilot()
    }

    /// Sends what is queued (for at most [`FLUSH_TIMEOUT`]) and stops; the
    /// signing timestamp is written last.
    pub async fn close(self) {
        self.task.close().await;
        self.shared.persist_timestamp(true);
        if self.shared.signing.is_some() {
            let s = self.shared.stats().signing_counts;
            info!(
                "signing: {} signed frames in, {} unsigned accepted; refused {} unsigned, \
                 {} bad signature, {} replayed ({} of them commands)",
                s.signed_valid,
                s.unsigned_accepted,
                s.refused_unsigned,
                s.refused_bad_signature,
                s.refused_replay,
                s.refused_commands
            );
        }
    }
}

/// The daemon's end: messages go out with our header once our identity is
/// known; frames come in classified by origin, as events.
struct DaemonSide {
    shared: Arc<Shared>,
    events: mpsc::Sender<LinkEvent>,
}

impl LinkSide for DaemonSide {
    type Out = MavMessage;

    fn counters(&self) -> &LinkCounters {
        &self.shared.counters.link
    }

    async fn send(
        &self,
        conn: &Connection,
        msg: &MavMessage,
    ) -> Option<Result<usize, MessageWriteError>> {
        let Some(mut header) = self.shared.state().0.our_header() else {
            self.shared.counters.dropped_no_identity.inc();
            return None;
        };
        self.shared.persist_timestamp(false);
        if let Some(signing) = &self.shared.signing {
            header.sequence = self.shared.sequence.fetch_add(1, Ordering::Relaxed);
            if let Some(raw) = signing.sign(header, msg) {
                return Some(conn.send_raw(&MAVLinkMessageRaw::V2(raw)).await);
            }
        }
        Some(conn.send(&header, msg).await)
    }

    async fn frame(&self, header: MavHeader, message: MavMessage, raw: MAVLinkMessageRaw) -> Taken {
        let c = &self.shared.counters;
        if let Some(signing) = &self.shared.signing {
            // Before anything learns from the frame (its HEARTBEAT would make
            // the autopilot known).
            let origin = self.shared.state().0.peek(&header, &message);
            if origin != Origin::Own {
                let check = signing.check(&raw);
                let from_autopilot = origin == Origin::Autopilot;
                match signing::admit(signing.options(), check, from_autopilot, &message) {
                    Ok(()) if check == signing::Check::Valid => c.signed_valid.inc(),
                    Ok(()) => c.unsigned_accepted.inc(),
                    Err(reason) => {
                        let command = signing::is_command(&message);
                        c.refused(reason, command);
                        if from_autopilot {
                            // It arrived: no gap in the autopilot's sequence
                            // (a stock ArduPilot streams unsigned messages
                            // the diagnosis does not read, all refused).
                            let gaps = self.shared.state().1.observe(header.sequence);
                            c.lost_frames.add(gaps);
                        }
                        debug!(
                            "refused ({}): {} from {}/{}",
                            reason.word(),
                            message.message_name(),
                            header.system_id,
                            header.component_id
                        );
                        let ev = LinkEvent::Refused {
                            header,
                            name: message.message_name(),
                            command,
                            reason,
                        };
                        // A full queue drops the event, never the link (the
                        // frame is counted all the same).
                        return match self.events.try_send(ev) {
                            Err(mpsc::error::TrySendError::Closed(_)) => Taken::Closed,
                            _ => Taken::Ignored,
                        };
                    }
                }
            }
        }
        let (origin, learnt) = {
            let mut st = self.shared.state();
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
                // Anyone can send our own frames back to us.
                return Taken::Ignored;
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
            if self.events.send(ev).await.is_err() {
                return Taken::Closed;
            }
        }
        let ev = LinkEvent::Message {
            header,
            message: Box::new(message),
            origin,
        };
        match self.events.send(ev).await {
            Ok(()) => Taken::Accepted,
            Err(_) => Taken::Closed,
        }
    }

    async fn connected(&self) -> bool {
        // A new connection starts a new sequence: no false losses.
        self.shared.state().1.reset();
        self.events.send(LinkEvent::Connected).await.is_ok()
    }

    async fn lost(&self, reason: String) -> bool {
        self.events
            .send(LinkEvent::Disconnected { reason })
            .await
            .is_ok()
    }

    fn silent(&self, after: Duration) {
        warn!(
            "nothing received on udpout after {after:?}; with \
             link.system_id = \"auto\" uavdiag waits for the autopilot to speak first. \
             If the peer waits for us, set link.system_id to the vehicle's id"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::ATTITUDE_DATA;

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

    const WAIT: Duration = Duration::from_secs(5);

    async fn next_event(link: &mut Link, want: impl Fn(&LinkEvent) -> bool) -> LinkEvent {
        let wait = async {
            loop {
                let e = link.recv().await.expect("the link ended");
                if want(&e) {
                    return e;
                }
            }
        };
        tokio::time::timeout(WAIT, wait)
            .await
            .expect("no such event")
    }

    async fn connect_within(port: u16) -> tokio::net::TcpStream {
        let t0 = tokio::time::Instant::now();
        loop {
            match tokio::net::TcpStream::connect(("127.0.0.1", port)).await {
                Ok(s) => return s,
                Err(e) => {
                    assert!(t0.elapsed() < WAIT, "the link does not listen: {e}");
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            }
        }
    }

    #[tokio::test]
    async fn signing_refuses_unsigned_commands_and_counts_without_false_losses() {
        use mavlink::dialects::ardupilotmega::{
            MavAutopilot, COMMAND_LONG_DATA, GPS_RAW_INT_DATA, HEARTBEAT_DATA,
        };
        use mavlink::{MAVLinkV2MessageRaw, SigningConfig, SigningData};
        let dir = std::env::temp_dir().join(format!("uavdiag-link-signing-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let key = [9u8; 32];
        let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
        std::fs::write(dir.join("key"), hex).unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let cfg = LinkConfig {
            url: format!("tcpin:127.0.0.1:{port}"),
            signing: Some(config::SigningOptions {
                key_file: dir.join("key"),
                timestamp_file: dir.join("ts"),
                sign_outgoing: true,
                accept_unsigned: false,
                accept_unsigned_telemetry: true,
                link_id: 0,
            }),
            ..LinkConfig::default()
        };
        let mut link = Link::open(&cfg).unwrap();
        let mut peer = connect_within(port).await;
        let h = |sys: u32, comp: u8, sequence: u8| MavHeader {
            system_id: sys,
            component_id: comp,
            sequence,
        };
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..HEARTBEAT_DATA::default()
        });
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA::default());
        let mut bytes = Vec::new();
        // The autopilot, unsigned: HEARTBEAT (read), GPS_RAW_INT (not read:
        // refused), ATTITUDE (read), in sequence 0, 1, 2.
        mavlink::write_v2_msg(&mut bytes, h(1, 1, 0), &hb).unwrap();
        let gps = MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA::default());
        mavlink::write_v2_msg(&mut bytes, h(1, 1, 1), &gps).unwrap();
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        mavlink::write_v2_msg(&mut bytes, h(1, 1, 2), &att).unwrap();
        // A ground station: unsigned command (refused), then signed (read).
        mavlink::write_v2_msg(&mut bytes, h(255, 190, 0), &cmd).unwrap();
        let gcs = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let mut signed = MAVLinkV2MessageRaw::new();
        signed.serialize_message_for_signing(h(255, 190, 1), &cmd);
        gcs.sign_message(&mut signed);
        bytes.extend_from_slice(signed.raw_bytes());
        tokio::io::AsyncWriteExt::write_all(&mut peer, &bytes)
            .await
            .unwrap();
        let refused = next_event(&mut link, |e| matches!(e, LinkEvent::Refused { .. })).await;
        let LinkEvent::Refused {
            name,
            command,
            reason,
            ..
        } = refused
        else {
            unreachable!()
        };
        assert_eq!(
            (name, command, reason),
            ("GPS_RAW_INT", false, Refusal::Unsigned)
        );
        let refused = next_event(&mut link, |e| matches!(e, LinkEvent::Refused { .. })).await;
        let LinkEvent::Refused {
            name,
            command,
            reason,
            header,
        } = refused
        else {
            unreachable!()
        };
        assert_eq!(
            (name, command, reason),
            ("COMMAND_LONG", true, Refusal::Unsigned)
        );
        assert_eq!((header.system_id, header.component_id), (255, 190));
        let got = next_event(&mut link, |e| {
            matches!(e, LinkEvent::Message { message, .. } if matches!(**message, MavMessage::COMMAND_LONG(_)))
        })
        .await;
        let LinkEvent::Message { header, .. } = got else {
            unreachable!()
        };
        assert_eq!(header.sequence, 1, "the signed one");
        let s = link.stats();
        assert!(s.signing && s.signing_outgoing);
        assert_eq!(
            (
                s.signing_counts.signed_valid,
                s.signing_counts.unsigned_accepted
            ),
            (1, 2)
        );
        assert_eq!(
            (
                s.signing_counts.refused_unsigned,
                s.signing_counts.refused_commands,
                s.refused()
            ),
            (2, 1, 2)
        );
        assert_eq!(s.lost_frames, 0, "a refused frame is not a lost one");
        assert_eq!(link.autopilot(), Some((1, 1)));
        link.close().await;
        let stored: u64 = std::fs::read_to_string(dir.join("ts"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(stored > 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[tokio::test]
    async fn tcpin_keeps_listening_while_it_backs_off_after_a_client_left() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let cfg = LinkConfig {
            url: format!("tcpin:127.0.0.1:{port}"),
            system_id: SystemId::Fixed(1),
            reconnect_min_s: 1.0,
            reconnect_max_s: 1.0,
            ..LinkConfig::default()
        };
        let mut link = Link::open(&cfg).unwrap();
        let first = connect_within(port).await;
        next_event(&mut link, |e| *e == LinkEvent::Connected).await;
        drop(first);
        next_event(&mut link, |e| matches!(e, LinkEvent::Disconnected { .. })).await;
        // The link waits 1 s before it accepts again; the port listens all
        // along, so this client is queued, not refused.
        let t0 = tokio::time::Instant::now();
        let mut second = tokio::net::TcpStream::connect(("127.0.0.1", port))
            .await
            .expect("the port stopped listening when the client left");
        next_event(&mut link, |e| *e == LinkEvent::Connected).await;
        assert!(
            t0.elapsed() >= Duration::from_millis(500),
            "no backoff seen"
        );
        let mut packet = Vec::new();
        let from_autopilot = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        mavlink::write_v2_msg(&mut packet, from_autopilot, &att).unwrap();
        tokio::io::AsyncWriteExt::write_all(&mut second, &packet)
            .await
            .unwrap();
        next_event(&mut link, |e| {
            matches!(
                e,
                LinkEvent::Message {
                    origin: Origin::Autopilot,
                    ..
                }
            )
        })
        .await;
        assert_eq!((link.stats().connects, link.stats().reconnects), (2, 1));
        link.close().await;
    }
}
