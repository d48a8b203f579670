//! A UDP relay between an autopilot and uavdiag that records every MAVLink
//! frame crossing it, decoded by the mavlink crate: what each side really
//! sent, seen from the wire.
//!
//! The autopilot sends to `autopilot_port()` (e.g. SITL's
//! `--serial1 udpclient:127.0.0.1:PORT`); the relay passes each datagram on
//! to uavdiag listening on `daemon_port` (`udpin`) from a socket of its own,
//! and what uavdiag answers there back to where the autopilot last sent from.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;

use super::mavlink::decode_all;

/// Which way a frame went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    ToDaemon,
    ToAutopilot,
}

/// One recorded frame: direction, wall seconds since the tap started.
#[derive(Debug, Clone)]
pub struct Frame {
    pub dir: Dir,
    pub t_s: f64,
    pub header: MavHeader,
    pub message: MavMessage,
}

pub struct UdpTap {
    autopilot_side: UdpSocket,
    frames: Arc<Mutex<Vec<Frame>>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl UdpTap {
    pub fn start(daemon_port: u16) -> UdpTap {
        let autopilot_side = UdpSocket::bind("127.0.0.1:0").unwrap();
        let daemon_side = UdpSocket::bind("127.0.0.1:0").unwrap();
        daemon_side.connect(("127.0.0.1", daemon_port)).unwrap();
        for s in [&autopilot_side, &daemon_side] {
            s.set_read_timeout(Some(Duration::from_millis(100)))
                .unwrap();
        }
        let frames = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let autopilot_addr: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
        let t0 = Instant::now();
        let up = {
            let (from, to) = (
                autopilot_side.try_clone().unwrap(),
                daemon_side.try_clone().unwrap(),
            );
            let (frames, stop, addr) = (frames.clone(), stop.clone(), autopilot_addr.clone());
            std::thread::spawn(move || {
                let mut buf = vec![0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, src)) = from.recv_from(&mut buf) else {
                        continue;
                    };
                    *addr.lock().unwrap() = Some(src);
                    // uavdiag not listening yet: the datagram is lost, as without a relay.
                    let _ = to.send(&buf[..n]);
                    record(&frames, Dir::ToDaemon, t0, &buf[..n]);
                }
            })
        };
        let down = {
            let (from, to) = (
                daemon_side.try_clone().unwrap(),
                autopilot_side.try_clone().unwrap(),
            );
            let (frames, stop, addr) = (frames.clone(), stop.clone(), autopilot_addr);
            std::thread::spawn(move || {
                let mut buf = vec![0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    let Ok(n) = from.recv(&mut buf) else { continue };
                    if let Some(a) = *addr.lock().unwrap() {
                        let _ = to.send_to(&buf[..n], a);
                    }
                    record(&frames, Dir::ToAutopilot, t0, &buf[..n]);
                }
            })
        };
        UdpTap {
            autopilot_side,
            frames,
            stop,
            threads: vec![up, down],
        }
    }

    /// The port the autopilot sends to.
    pub fn autopilot_port(&self) -> u16 {
        self.autopilot_side.local_addr().unwrap().port()
    }

    /// Every frame so far, in arrival order per direction.
    pub fn frames(&self) -> Vec<Frame> {
        self.frames.lock().unwrap().clone()
    }
}

fn record(frames: &Mutex<Vec<Frame>>, dir: Dir, t0: Instant, bytes: &[u8]) {
    let t_s = t0.elapsed().as_secs_f64();
    let mut f = frames.lock().unwrap();
    for (header, message) in decode_all(bytes) {
        f.push(Frame {
            dir,
            t_s,
            header,
            message,
        });
    }
}

impl Drop for UdpTap {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
