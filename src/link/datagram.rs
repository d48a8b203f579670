//! MAVLink over UDP, one datagram at a time.
//!
//! The `mavlink` crate reads a UDP socket as one byte stream: a datagram
//! that ends in the start of a frame (junk, a truncated packet) is joined to
//! the next datagram, and when the bytes so joined happen to pass the CRC
//! (about 1 in 65,536 candidates) the next datagram's good frame is lost
//! with them. The soak test measured it: one good frame lost in 24 h of
//! vehicle time with 443,528 junk datagrams. Every MAVLink sender puts
//! whole frames in a datagram, so here each datagram is parsed alone and
//! whatever it leaves over is dropped with it: a bad datagram costs only
//! itself.
//!
//! Semantics otherwise follow the crate's, but for one thing: `udpin`
//! replies to the sender of the last frame the link *accepted*
//! ([`DatagramConnection::reply_to_last_sender`]), where the crate takes
//! any datagram's sender, so that an unsigned or refused frame cannot
//! divert the daemon's messages. `udpin` sends nothing before a peer has
//! spoken (`Ok(0)`); `udpout` sends to its address and hears anyone;
//! outgoing frames are MAVLink 2 with our own sequence numbers; MAVLink 1
//! and 2 are both heard.

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Mutex, MutexGuard};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion};
use tokio::net::UdpSocket;

use super::frame;

/// The largest UDP payload.
const MAX_DATAGRAM: usize = 65_535;

/// A UDP socket read datagram by datagram.
pub struct DatagramConnection {
    socket: UdpSocket,
    /// Where replies go: fixed for `udpout`, the last sender for `udpin`.
    peer: Mutex<Option<SocketAddr>>,
    /// `udpin`: learn the peer from the frames the link accepts.
    learns_peer: bool,
    /// Frames of the last datagram not handed out yet, and its sender.
    pending: Mutex<VecDeque<(MAVLinkMessageRaw, SocketAddr)>>,
    /// The sender of the frame `recv_raw` returned last.
    last_sender: Mutex<Option<SocketAddr>>,
    /// The receive buffer, held across the wait (hence tokio's mutex).
    buf: tokio::sync::Mutex<Vec<u8>>,
    sequence: AtomicU8,
}

impl DatagramConnection {
    /// `udpin` on a bound socket: replies go to whoever spoke last.
    pub fn udpin(socket: std::net::UdpSocket) -> io::Result<DatagramConnection> {
        Self::new(socket, None, true)
    }

    /// `udpout` to `addr`, from an ephemeral port.
    pub async fn udpout(addr: &str) -> io::Result<DatagramConnection> {
        let dest = tokio::net::lookup_host(addr).await?.next().ok_or_else(|| {
            io::Error::new(io::ErrorKind::InvalidInput, format!("{addr}: no address"))
        })?;
        let local: SocketAddr = if dest.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = std::net::UdpSocket::bind(local)?;
        Self::new(socket, Some(dest), false)
    }

    fn new(
        socket: std::net::UdpSocket,
        peer: Option<SocketAddr>,
        learns_peer: bool,
    ) -> io::Result<DatagramConnection> {
        socket.set_nonblocking(true)?;
        Ok(DatagramConnection {
            socket: UdpSocket::from_std(socket)?,
            peer: Mutex::new(peer),
            learns_peer,
            pending: Mutex::new(VecDeque::new()),
            last_sender: Mutex::new(None),
            buf: tokio::sync::Mutex::new(vec![0; MAX_DATAGRAM]),
            sequence: AtomicU8::new(0),
        })
    }

    /// The next CRC-valid frame. Cancel-safe: a datagram is either not
    /// received yet or its frames are queued.
    pub async fn recv_raw(&self) -> Result<MAVLinkMessageRaw, MessageReadError> {
        loop {
            if let Some((frame, from)) = self.pending_frames().pop_front() {
                *lock(&self.last_sender) = Some(from);
                return Ok(frame);
            }
            let mut buf = self.buf.lock().await;
            let (n, from) = self.socket.recv_from(&mut buf).await?;
            let frames = frames_of(&buf[..n]);
            self.pending_frames()
                .extend(frames.into_iter().map(|f| (f, from)));
        }
    }

    /// The next frame, parsed.
    pub async fn try_recv(&self) -> Result<(MavHeader, MavMessage), MessageReadError> {
        let raw = self.recv_raw().await?;
        Ok((frame::header(&raw), frame::message(&raw)?))
    }

    /// Sends `msg` as MAVLink 2 with our next sequence number; `Ok(0)`
    /// while there is no one to send to.
    pub async fn send(
        &self,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Result<usize, MessageWriteError> {
        let Some(peer) = self.peer() else {
            return Ok(0); // no sequence number spent
        };
        let header = MavHeader {
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
            ..*header
        };
        let mut bytes = Vec::with_capacity(280);
        mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, msg)?;
        self.send_to(&bytes, peer).await
    }

    /// Sends a frame as it is (a signed one).
    pub async fn send_raw(&self, raw: &MAVLinkMessageRaw) -> Result<usize, MessageWriteError> {
        match self.peer() {
            Some(peer) => self.send_to(frame::bytes(raw), peer).await,
            None => Ok(0),
        }
    }

    /// `udpin`: replies go from now on to the sender of the frame last
    /// received. `udpout` keeps its address.
    pub fn reply_to_last_sender(&self) {
        if self.learns_peer {
            if let Some(from) = *lock(&self.last_sender) {
                *lock(&self.peer) = Some(from);
            }
        }
    }

    fn peer(&self) -> Option<SocketAddr> {
        *lock(&self.peer)
    }

    async fn send_to(&self, bytes: &[u8], peer: SocketAddr) -> Result<usize, MessageWriteError> {
        let n = self.socket.send_to(bytes, peer).await?;
        if n != bytes.len() {
            return Err(io::Error::new(io::ErrorKind::WriteZero, "datagram sent in part").into());
        }
        Ok(n)
    }

    fn pending_frames(&self) -> MutexGuard<'_, VecDeque<(MAVLinkMessageRaw, SocketAddr)>> {
        lock(&self.pending)
    }
}

/// A lock that a panic elsewhere does not poison for good.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Every CRC-valid frame in one datagram, in order; a partial frame at its
/// end is dropped.
pub fn frames_of(datagram: &[u8]) -> Vec<MAVLinkMessageRaw> {
    let mut reader = MavlinkReader::new(datagram);
    let mut out = Vec::new();
    loop {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => out.push(raw),
            // Not a frame after all: the reader has moved past it.
            Err(MessageReadError::Parse(_)) => {}
            // The datagram's end.
            Err(MessageReadError::Io(_)) => return out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};
    use std::time::Duration;
    use tokio::time::timeout;

    const WAIT: Duration = Duration::from_secs(5);

    fn frame(seq: u8, msg: &MavMessage) -> Vec<u8> {
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        let mut v = Vec::new();
        mavlink::write_v2_msg(&mut v, h, msg).unwrap();
        v
    }

    fn attitude(seq: u8) -> Vec<u8> {
        frame(seq, &MavMessage::ATTITUDE(ATTITUDE_DATA::default()))
    }

    #[test]
    fn a_datagram_gives_its_whole_frames_and_drops_a_partial_one() {
        let mut d = attitude(1);
        d.extend(b"junk");
        d.extend(attitude(2));
        let third = attitude(3);
        d.extend(&third[..third.len() - 3]);
        let seqs: Vec<u8> = frames_of(&d).iter().map(|f| f.sequence()).collect();
        assert_eq!(seqs, [1, 2]);
        assert!(frames_of(&[]).is_empty());
    }

    #[tokio::test]
    async fn a_datagram_that_ends_in_a_frame_start_costs_the_next_one_nothing() {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = sock.local_addr().unwrap();
        let conn = DatagramConnection::udpin(sock).unwrap();
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        // The start of a frame whose length runs past the datagram: read as
        // a stream, it would swallow the next datagram's first bytes.
        let good = attitude(7);
        let mut cut = attitude(6);
        cut.truncate(5);
        peer.send_to(&cut, addr).unwrap();
        peer.send_to(&good, addr).unwrap();
        let (h, msg) = timeout(WAIT, conn.try_recv()).await.unwrap().unwrap();
        assert_eq!(h.sequence, 7);
        assert!(matches!(msg, MavMessage::ATTITUDE(_)));
    }

    #[tokio::test]
    async fn udpin_replies_to_the_last_sender_and_waits_for_one() {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = sock.local_addr().unwrap();
        let conn = DatagramConnection::udpin(sock).unwrap();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        let ours = MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0,
        };
        assert_eq!(conn.send(&ours, &hb).await.unwrap(), 0, "no peer yet");
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        peer.set_read_timeout(Some(WAIT)).unwrap();
        peer.send_to(&frame(0, &hb), addr).unwrap();
        timeout(WAIT, conn.recv_raw()).await.unwrap().unwrap();
        assert_eq!(conn.send(&ours, &hb).await.unwrap(), 0, "not accepted yet");
        conn.reply_to_last_sender();
        for _ in 0..2 {
            assert!(conn.send(&ours, &hb).await.unwrap() > 0);
        }
        let mut buf = [0u8; 512];
        let mut seqs = Vec::new();
        for _ in 0..2 {
            let n = peer.recv(&mut buf).unwrap();
            let f = frames_of(&buf[..n]);
            assert_eq!(f.len(), 1);
            assert_eq!(f[0].component_id(), 191);
            seqs.push(f[0].sequence());
        }
        assert_eq!(seqs, [0, 1], "our own sequence numbers");
    }

    #[tokio::test]
    async fn a_frame_not_accepted_diverts_no_reply() {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = sock.local_addr().unwrap();
        let conn = DatagramConnection::udpin(sock).unwrap();
        let (gcs, intruder) = (
            std::net::UdpSocket::bind("127.0.0.1:0").unwrap(),
            std::net::UdpSocket::bind("127.0.0.1:0").unwrap(),
        );
        gcs.set_read_timeout(Some(WAIT)).unwrap();
        intruder
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        gcs.send_to(&attitude(1), addr).unwrap();
        timeout(WAIT, conn.recv_raw()).await.unwrap().unwrap();
        conn.reply_to_last_sender();
        // The intruder's frame is read and, say, refused: not accepted.
        intruder.send_to(&attitude(2), addr).unwrap();
        timeout(WAIT, conn.recv_raw()).await.unwrap().unwrap();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(conn.send(&MavHeader::default(), &hb).await.unwrap() > 0);
        let mut buf = [0u8; 512];
        assert!(gcs.recv(&mut buf).is_ok(), "the reply goes to the GCS");
        assert!(intruder.recv(&mut buf).is_err(), "and not to the intruder");
    }

    #[tokio::test]
    async fn udpout_sends_to_its_address_and_hears_the_reply() {
        let server = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        server.set_read_timeout(Some(WAIT)).unwrap();
        let conn = DatagramConnection::udpout(&server.local_addr().unwrap().to_string())
            .await
            .unwrap();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        let h = MavHeader::default();
        assert!(conn.send(&h, &hb).await.unwrap() > 0);
        let mut buf = [0u8; 512];
        let (n, from) = server.recv_from(&mut buf).unwrap();
        assert_eq!(frames_of(&buf[..n]).len(), 1);
        server.send_to(&attitude(4), from).unwrap();
        let (got, _) = timeout(WAIT, conn.try_recv()).await.unwrap().unwrap();
        assert_eq!(got.sequence, 4);
    }
}
