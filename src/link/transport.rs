//! Opening a link's transport, and opening it again after every loss.
//!
//! - A listening endpoint (`tcpin`, `udpin`) binds its socket once and keeps
//!   it: a client that leaves and comes back finds the port still listening
//!   (it waits in the backlog while the supervisor backs off), and a port 0
//!   stays the port the OS picked.
//! - Every TCP stream, accepted or dialled, has Nagle's algorithm off
//!   (TCP_NODELAY), which the `mavlink` crate leaves on: a burst of small
//!   messages (a report, a replayed second of telemetry) would otherwise wait
//!   for the peer's ACK, up to its delayed-ACK time (40 ms on Linux) or its
//!   next packet (measured by `benches/daemon_latency.rs`: about half the
//!   autopilot's message interval on loopback).
//! - UDP (`udpin`, `udpout`) is read one datagram at a time
//!   ([`DatagramConnection`]), not as the crate's byte stream.
//! - `serial` is opened by the crate.

use std::io;
use std::net::SocketAddr;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{
    AsyncConnectable, AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion, TcpConfig,
};
use tokio::net::{TcpListener, TcpStream};

use super::datagram::DatagramConnection;
use super::endpoint::Endpoint;

/// An open link: a byte stream (TCP, serial: the crate's connection) or
/// UDP datagrams.
pub enum Connection {
    Stream(mavlink::AsyncConnection<MavMessage>),
    Datagram(DatagramConnection),
}

impl Connection {
    /// The next CRC-valid frame.
    pub async fn recv_raw(&self) -> Result<MAVLinkMessageRaw, MessageReadError> {
        match self {
            Connection::Stream(c) => c.recv_raw().await,
            Connection::Datagram(c) => c.recv_raw().await,
        }
    }

    /// The next frame, parsed, without retrying an error.
    pub async fn try_recv(&self) -> Result<(MavHeader, MavMessage), MessageReadError> {
        match self {
            Connection::Stream(c) => c.try_recv().await,
            Connection::Datagram(c) => c.try_recv().await,
        }
    }

    /// Sends `msg` under `header` with the connection's next sequence number.
    pub async fn send(
        &self,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Result<usize, MessageWriteError> {
        match self {
            Connection::Stream(c) => c.send(header, msg).await,
            Connection::Datagram(c) => c.send(header, msg).await,
        }
    }

    /// `udpin`: the sender of the frame last received becomes the address
    /// replies go to (the link calls this for the frames it accepts, so a
    /// refused frame diverts nothing). Nothing to do on a stream.
    pub fn reply_to_last_sender(&self) {
        if let Connection::Datagram(c) = self {
            c.reply_to_last_sender();
        }
    }

    /// Sends a frame as it is.
    pub async fn send_raw(&self, raw: &MAVLinkMessageRaw) -> Result<usize, MessageWriteError> {
        match self {
            Connection::Stream(c) => c.send_raw(raw).await,
            Connection::Datagram(c) => c.send_raw(raw).await,
        }
    }
}

/// A socket bound once for a listening endpoint.
#[derive(Debug)]
enum Bound {
    Tcp(TcpListener),
    Udp(std::net::UdpSocket),
}

/// One endpoint, opened as often as the link needs it.
#[derive(Debug)]
pub struct Transport {
    endpoint: Endpoint,
    bound: Option<Bound>,
}

impl Transport {
    /// Binds nothing yet: see [`Transport::bind`].
    pub fn new(endpoint: Endpoint) -> Transport {
        Transport {
            endpoint,
            bound: None,
        }
    }

    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// UDP: a peer is learnt from what it sends, a receive error is not a loss.
    pub fn is_udp(&self) -> bool {
        self.endpoint.is_udp()
    }

    /// `udpin`: nothing can be sent before a peer has spoken.
    pub fn waits_for_peer(&self) -> bool {
        matches!(self.endpoint, Endpoint::UdpIn(_))
    }

    /// Binds a listening endpoint's socket unless it is bound already, and
    /// returns its address (None for an endpoint that dials). Opening binds
    /// too; binding first makes a bad address an error at once.
    pub async fn bind(&mut self) -> io::Result<Option<SocketAddr>> {
        if self.bound.is_none() {
            self.bound = match &self.endpoint {
                Endpoint::TcpIn(addr) => Some(Bound::Tcp(TcpListener::bind(addr.as_str()).await?)),
                Endpoint::UdpIn(addr) => Some(Bound::Udp(
                    tokio::net::UdpSocket::bind(addr.as_str())
                        .await?
                        .into_std()?,
                )),
                _ => None,
            };
        }
        match &self.bound {
            Some(Bound::Tcp(l)) => l.local_addr().map(Some),
            Some(Bound::Udp(s)) => s.local_addr().map(Some),
            None => Ok(None),
        }
    }

    /// Opens a connection: accepts the next client, reads from the bound
    /// socket, or dials. MAVLink 2 goes out; 1 is still heard.
    pub async fn open(&mut self) -> io::Result<Connection> {
        let mut conn = match &self.endpoint {
            Endpoint::UdpIn(_) => {
                self.bind().await?;
                let Some(Bound::Udp(socket)) = &self.bound else {
                    return Err(io::Error::other("udpin: no socket bound"));
                };
                return Ok(Connection::Datagram(DatagramConnection::udpin(
                    socket.try_clone()?,
                )?));
            }
            Endpoint::UdpOut(addr) => {
                return Ok(Connection::Datagram(
                    DatagramConnection::udpout(addr).await?,
                ));
            }
            Endpoint::TcpIn(_) | Endpoint::TcpOut(_) => {
                let stream = self.tcp_stream().await?;
                TcpConfig::from_stream(stream.into_std()?)?
                    .connect_async::<MavMessage>()
                    .await?
            }
            Endpoint::Serial { .. } => {
                mavlink::connect_async::<MavMessage>(&self.endpoint.to_string()).await?
            }
        };
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        Ok(Connection::Stream(conn))
    }

    /// The next TCP stream, with Nagle off: accepted on the listener bound
    /// once (`tcpin`), or dialled (`tcpout`).
    async fn tcp_stream(&mut self) -> io::Result<TcpStream> {
        let stream = match &self.endpoint {
            Endpoint::TcpOut(addr) => TcpStream::connect(addr.as_str()).await?,
            Endpoint::TcpIn(_) => {
                self.bind().await?;
                let Some(Bound::Tcp(listener)) = &self.bound else {
                    return Err(io::Error::other("tcpin: no listener bound"));
                };
                listener.accept().await?.0
            }
            other => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("{other} is not a TCP endpoint"),
                ))
            }
        };
        stream.set_nodelay(true)?;
        Ok(stream)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;
    use mavlink::MavHeader;
    use std::time::Duration;
    use tokio::time::timeout;

    const WAIT: Duration = Duration::from_secs(5);

    fn tcpin_any_port() -> Transport {
        Transport::new(Endpoint::TcpIn("127.0.0.1:0".into()))
    }

    #[tokio::test]
    async fn tcp_streams_have_nagle_off_at_both_ends() {
        let mut server = tcpin_any_port();
        let addr = server.bind().await.unwrap().unwrap();
        let mut client = Transport::new(Endpoint::TcpOut(addr.to_string()));
        let (accepted, dialled) = timeout(WAIT, async {
            tokio::join!(server.tcp_stream(), client.tcp_stream())
        })
        .await
        .expect("no TCP connection on loopback");
        let (accepted, dialled) = (accepted.unwrap(), dialled.unwrap());
        assert_eq!(accepted.peer_addr().unwrap(), dialled.local_addr().unwrap());
        assert!(accepted.nodelay().unwrap(), "tcpin: accepted stream");
        assert!(dialled.nodelay().unwrap(), "tcpout: dialled stream");
        // What the check would see without us: the OS default is Nagle on.
        let plain = TcpStream::connect(addr).await.unwrap();
        assert!(!plain.nodelay().unwrap());
    }

    #[tokio::test]
    async fn a_tcpin_listener_is_bound_once_and_outlives_its_clients() {
        let mut t = tcpin_any_port();
        let addr = t.bind().await.unwrap().unwrap();
        for round in 0..3u8 {
            // Connecting before the transport is opened again works only
            // because the port kept listening (the client waits in the backlog).
            let mut client = timeout(WAIT, TcpStream::connect(addr))
                .await
                .unwrap()
                .unwrap_or_else(|e| panic!("round {round}: port not listening: {e}"));
            let conn = timeout(WAIT, t.open()).await.unwrap().unwrap();
            let mut packet = Vec::new();
            let h = MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: round,
            };
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
            mavlink::write_v2_msg(&mut packet, h, &hb).unwrap();
            tokio::io::AsyncWriteExt::write_all(&mut client, &packet)
                .await
                .unwrap();
            let (got, _) = timeout(WAIT, conn.try_recv()).await.unwrap().unwrap();
            assert_eq!(got.sequence, round);
            drop(client);
            assert!(
                timeout(WAIT, conn.try_recv()).await.unwrap().is_err(),
                "round {round}: the client's leaving is seen"
            );
            assert_eq!(t.bind().await.unwrap(), Some(addr), "the same socket");
        }
    }

    #[tokio::test]
    async fn a_bound_udpin_socket_keeps_its_port_across_opens() {
        let mut t = Transport::new(Endpoint::UdpIn("127.0.0.1:0".into()));
        let addr = t.bind().await.unwrap().unwrap();
        assert_ne!(addr.port(), 0);
        let first = t.open().await.unwrap();
        drop(first);
        let conn = t.open().await.unwrap();
        assert_eq!(t.bind().await.unwrap(), Some(addr));
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut packet = Vec::new();
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 9,
        };
        mavlink::write_v2_msg(
            &mut packet,
            h,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        )
        .unwrap();
        peer.send_to(&packet, addr).unwrap();
        let (got, _) = timeout(WAIT, conn.try_recv()).await.unwrap().unwrap();
        assert_eq!(got.sequence, 9);
    }

    #[tokio::test]
    async fn listening_on_a_taken_port_fails_at_bind() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = taken.local_addr().unwrap().port();
        let mut t = Transport::new(Endpoint::TcpIn(format!("127.0.0.1:{port}")));
        assert!(t.bind().await.is_err());
    }
}
