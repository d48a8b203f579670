//! The one supervisor of a MAVLink link, for the daemon (framed messages it
//! writes with its own header) and the simulated vehicle (whole packets sent
//! byte for byte): a background task that opens the [`Transport`], reopens it
//! with a [`Backoff`] after every loss, drops (and counts) what is queued
//! while the link is down, writes it while the link is up, and runs the read
//! loop. What differs between the two ends is a [`LinkSide`].

use std::future::Future;
use std::io::ErrorKind;
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{MAVLinkMessageRaw, MavHeader};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tracing::{debug, info, warn};

use super::backoff::Backoff;
use super::counters::{Counter, LinkCounters};
use super::frame;
use super::transport::{Connection, Transport};

/// What a side did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Taken {
    Accepted,
    /// Refused (an unsigned command, say) or an echo of our own: its
    /// sender does not become the `udpin` reply address.
    Ignored,
    /// Nobody takes frames any more.
    Closed,
}

/// What one end of a link does with what goes out and what comes in.
pub trait LinkSide: Send + Sync + 'static {
    /// What is queued to go out: a message, or a whole packet.
    type Out: Send + Sync + 'static;

    /// The counters the supervisor keeps for this link.
    fn counters(&self) -> &LinkCounters;

    /// Hands one item to the connection. None when the side dropped it
    /// before the transport (and counted why).
    fn send(
        &self,
        conn: &Connection,
        item: &Self::Out,
    ) -> impl Future<Output = Option<Result<usize, MessageWriteError>>> + Send;

    /// A frame that decoded, with its bytes (for its signature): taken,
    /// ignored, or nobody takes frames any more (the link then ends).
    fn frame(
        &self,
        header: MavHeader,
        message: MavMessage,
        raw: MAVLinkMessageRaw,
    ) -> impl Future<Output = Taken> + Send;

    /// The transport is open (again); false ends the link.
    fn connected(&self) -> impl Future<Output = bool> + Send {
        async { true }
    }

    /// The transport was lost; false ends the link.
    fn lost(&self, _reason: String) -> impl Future<Output = bool> + Send {
        async { true }
    }

    /// Nothing arrived within [`Settings::silence_warning`] of opening.
    fn silent(&self, _after: Duration) {}
}

/// How the supervisor treats the transport.
#[derive(Debug, Clone)]
pub struct Settings {
    pub backoff: Backoff,
    /// A write that takes longer means the peer stopped reading: the link is
    /// lost. None: a write waits for the transport as long as it takes.
    pub send_timeout: Option<Duration>,
    /// How long what is queued may take to go out on close.
    pub flush_timeout: Duration,
    /// Tell the side once when nothing arrives this long after opening.
    pub silence_warning: Option<Duration>,
}

/// A running supervisor: [`LinkTask::close`] stops it after sending what is
/// queued; dropping it aborts it (and the socket is released).
#[derive(Debug)]
pub struct LinkTask {
    stop: watch::Sender<bool>,
    up: watch::Receiver<bool>,
    task: Option<JoinHandle<()>>,
}

impl LinkTask {
    /// Whether what is sent can go somewhere now: the transport is open and,
    /// on `udpin`, a peer has spoken.
    pub fn is_up(&self) -> bool {
        *self.up.borrow()
    }

    /// Waits until the link is up; false once the supervisor has ended.
    pub async fn wait_up(&mut self) -> bool {
        self.up.wait_for(|up| *up).await.is_ok()
    }

    pub async fn close(mut self) {
        let _ = self.stop.send(true);
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }
}

impl Drop for LinkTask {
    fn drop(&mut self) {
        if let Some(task) = self.task.take() {
            task.abort();
        }
    }
}

/// Starts the supervisor (call inside a Tokio runtime). It opens the
/// transport in the background and keeps reopening it until closed, or
/// until `out`'s senders are all gone.
pub fn spawn<S: LinkSide>(
    transport: Transport,
    settings: Settings,
    side: Arc<S>,
    out: mpsc::Receiver<S::Out>,
) -> LinkTask {
    let (stop_tx, stop_rx) = watch::channel(false);
    let (up_tx, up_rx) = watch::channel(false);
    let task = tokio::spawn(supervise(Supervisor {
        transport,
        settings,
        side,
        queue: Queue { out, stop: stop_rx },
        up: up_tx,
    }));
    LinkTask {
        stop: stop_tx,
        up: up_rx,
        task: Some(task),
    }
}

struct Supervisor<S: LinkSide> {
    transport: Transport,
    settings: Settings,
    side: Arc<S>,
    queue: Queue<S::Out>,
    up: watch::Sender<bool>,
}

/// What goes out, and the order to stop.
struct Queue<T> {
    out: mpsc::Receiver<T>,
    stop: watch::Receiver<bool>,
}

/// Why a wait of the supervisor ended.
enum Wake<T> {
    Done(T),
    Stop,
}

impl<T> Queue<T> {
    /// Awaits `fut`, dropping (and counting) what is queued meanwhile.
    async fn while_down<F: Future>(&mut self, dropped: &Counter, fut: F) -> Wake<F::Output> {
        tokio::pin!(fut);
        loop {
            tokio::select! {
                r = &mut fut => return Wake::Done(r),
                item = self.out.recv() => match item {
                    Some(_) => dropped.inc(),
                    None => return Wake::Stop,
                },
                _ = self.stop.changed() => return Wake::Stop,
            }
        }
    }
}

impl<S: LinkSide> Supervisor<S> {
    /// Err (why) only when the transport is lost: a failed TCP or serial
    /// write, or one that blocked for the send timeout.
    async fn write(&self, conn: &Connection, item: &S::Out) -> Result<(), String> {
        let c = self.side.counters();
        let sending = self.side.send(conn, item);
        let r = match self.settings.send_timeout {
            None => sending.await,
            Some(limit) => match tokio::time::timeout(limit, sending).await {
                Ok(r) => r,
                Err(_) => {
                    c.send_errors.inc();
                    return Err(format!("send blocked for {limit:?}"));
                }
            },
        };
        match r {
            None => {}
            // The crate sends nothing (and returns 0) while udpin has no peer.
            Some(Ok(0)) => c.dropped_no_peer.inc(),
            Some(Ok(_)) => c.sent.inc(),
            Some(Err(e)) => {
                c.send_errors.inc();
                if !self.transport.is_udp() {
                    return Err(format!("send failed: {e}"));
                }
                debug!("udp send failed: {e}");
            }
        }
        Ok(())
    }

    /// Sends what is queued, for at most the flush timeout.
    async fn flush(&mut self, conn: &Connection) {
        let deadline = tokio::time::Instant::now() + self.settings.flush_timeout;
        while let Ok(item) = self.queue.out.try_recv() {
            if tokio::time::Instant::now() >= deadline {
                self.side.counters().dropped_link_down.inc();
                continue;
            }
            let _ = self.write(conn, &item).await;
        }
    }
}

async fn supervise<S: LinkSide>(mut s: Supervisor<S>) {
    let url = s.transport.endpoint().to_string();
    let side = s.side.clone();
    let dropped = &side.counters().dropped_link_down;
    let mut connected_before = false;
    let mut failures = 0u32;
    loop {
        let opened = match s.queue.while_down(dropped, s.transport.open()).await {
            Wake::Done(r) => r,
            Wake::Stop => return,
        };
        let conn = match opened {
            Ok(c) => c,
            Err(e) => {
                failures += 1;
                let delay = s.settings.backoff.next_delay();
                if failures == 1 {
                    warn!("cannot open {url}: {e}; retrying");
                } else {
                    debug!("cannot open {url} (attempt {failures}): {e}");
                }
                match s.queue.while_down(dropped, tokio::time::sleep(delay)).await {
                    Wake::Done(()) => continue,
                    Wake::Stop => return,
                }
            }
        };
        failures = 0;
        s.settings.backoff.reset();
        let c = side.counters();
        c.connects.inc();
        if connected_before {
            c.reconnects.inc();
        }
        connected_before = true;
        info!("link open: {url}");
        if !side.connected().await {
            return;
        }
        if !s.transport.waits_for_peer() {
            s.up.send_replace(true);
        }
        let conn = Arc::new(conn);
        let mut reader = tokio::spawn(read_loop(
            conn.clone(),
            s.transport.is_udp(),
            s.settings.silence_warning,
            side.clone(),
            s.up.clone(),
        ));
        // However the supervisor ends (returned, aborted), the reader goes too
        // and the socket is released.
        let _reader_guard = AbortOnDrop(reader.abort_handle());
        let reason = loop {
            tokio::select! {
                r = &mut reader => break r.unwrap_or_else(|e| format!("reader failed: {e}")),
                item = s.queue.out.recv() => match item {
                    Some(item) => {
                        if let Err(reason) = s.write(&conn, &item).await {
                            break reason;
                        }
                    }
                    None => return,
                },
                _ = s.queue.stop.changed() => {
                    s.flush(&conn).await;
                    return;
                }
            }
        };
        s.up.send_replace(false);
        warn!("link lost ({url}): {reason}");
        if !side.lost(reason).await {
            return;
        }
        let delay = s.settings.backoff.next_delay();
        if let Wake::Stop = s.queue.while_down(dropped, tokio::time::sleep(delay)).await {
            return;
        }
    }
}

struct AbortOnDrop(tokio::task::AbortHandle);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Reads until the transport fails; returns why.
async fn read_loop<S: LinkSide>(
    conn: Arc<Connection>,
    udp: bool,
    silence_warning: Option<Duration>,
    side: Arc<S>,
    up: watch::Sender<bool>,
) -> String {
    let c = side.counters();
    // Until something arrives (or the silence was told once).
    let mut waiting = silence_warning;
    loop {
        let r = match waiting {
            // recv_raw is cancel-safe: a partial frame stays buffered.
            Some(after) => match tokio::time::timeout(after, conn.recv_raw()).await {
                Ok(r) => r,
                Err(_) => {
                    side.silent(after);
                    waiting = None;
                    continue;
                }
            },
            None => conn.recv_raw().await,
        };
        match r {
            Ok(raw) => {
                waiting = None;
                // A udpin peer is known from its first packet on.
                up.send_if_modified(|up| !std::mem::replace(up, true));
                // Frames come whole (good CRC) and are decoded here, so the
                // side also gets the bytes: their signature.
                let header = frame::header(&raw);
                match frame::message(&raw) {
                    Ok(message) => {
                        c.received.inc();
                        match side.frame(header, message, raw).await {
                            Taken::Accepted => conn.reply_to_last_sender(),
                            Taken::Ignored => {}
                            Taken::Closed => return "closed".into(),
                        }
                    }
                    Err(e) => {
                        c.corrupt_frames.inc();
                        debug!("undecodable frame: {e}");
                    }
                }
            }
            Err(MessageReadError::Parse(e)) => {
                c.corrupt_frames.inc();
                debug!("undecodable frame: {e}");
            }
            Err(MessageReadError::Io(e)) => {
                // A UDP socket survives an empty datagram (read as EOF by the
                // crate) or an ICMP error from a peer not (or no longer) listening.
                if udp
                    && matches!(
                        e.kind(),
                        ErrorKind::UnexpectedEof
                            | ErrorKind::ConnectionRefused
                            | ErrorKind::ConnectionReset
                            | ErrorKind::Interrupted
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
