//! A UDP relay between a real autopilot and the daemon that faults the
//! telemetry fields on the way, for the faults ArduPilot cannot simulate
//! itself (a dead gyro axis, one frozen axis, a drifting attitude, a
//! miscalibrated motor output): the autopilot sends to [`FaultRelay::
//! autopilot_port`] (SITL's `--serial1 udpclient:127.0.0.1:PORT`), the relay
//! passes each datagram on to the daemon's `udpin` port from a socket of its
//! own, and the daemon's answers back to where the autopilot last sent from.
//!
//! - The fault clock is flight time: vehicle seconds (the messages' own
//!   boot times) since [`FaultRelay::set_origin`].
//! - From the origin until the faults are armed, the relay keeps what it
//!   passes on, so that each variable's std over this flight's healthy start
//!   ([`FaultRelay::healthy_std`]) sizes the paper's bias, drift and lock.
//! - A frame an active fault rewrites is encoded again (MAVLink 2, its own
//!   header); every other frame passes byte for byte.
//! - What the daemon sends is also handed to the caller, stamped in flight
//!   time, as a ground station would show it.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};

use anyhow::Context;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use crate::daemon::requests::boot_time_ms;
use crate::link::datagram::frames_of;
use crate::link::frame;
use crate::logs::import::{series_from_messages, ImportConfig};
use crate::variables::N_VARS;
use crate::vehicle::field_faults::FieldFaults;
/// A message of the daemon as it crossed the relay, at flight time.
pub use crate::vehicle::sim_vehicle::Heard;

#[derive(Default)]
struct State {
    latest_ms: u32,
    origin_ms: Option<u32>,
    kept: Vec<(MavHeader, MavMessage)>,
    keeping: bool,
    faults: Option<FieldFaults>,
    autopilot: Option<SocketAddr>,
    faulted: u64,
}

impl State {
    fn flight_s(&self) -> f64 {
        self.origin_ms
            .map_or(0.0, |o| (f64::from(self.latest_ms) - f64::from(o)) / 1000.0)
    }
}

fn lock(s: &Mutex<State>) -> MutexGuard<'_, State> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

pub struct FaultRelay {
    autopilot_port: u16,
    state: Arc<Mutex<State>>,
    tasks: Vec<JoinHandle<()>>,
}

impl FaultRelay {
    /// Binds the autopilot's side on 127.0.0.1 and relays to the daemon's
    /// `udpin` on `daemon_port`; the daemon's messages come out of the
    /// receiver.
    pub async fn start(
        daemon_port: u16,
    ) -> anyhow::Result<(FaultRelay, mpsc::UnboundedReceiver<Heard>)> {
        let up = Arc::new(UdpSocket::bind("127.0.0.1:0").await?);
        let down = Arc::new(UdpSocket::bind("127.0.0.1:0").await?);
        down.connect(("127.0.0.1", daemon_port))
            .await
            .with_context(|| format!("the daemon's port {daemon_port}"))?;
        let autopilot_port = up.local_addr()?.port();
        let state = Arc::new(Mutex::new(State::default()));
        let (heard_tx, heard) = mpsc::unbounded_channel();
        let to_daemon = tokio::spawn(relay_up(up.clone(), down.clone(), state.clone()));
        let to_autopilot = tokio::spawn(relay_down(up, down, state.clone(), heard_tx));
        Ok((
            FaultRelay {
                autopilot_port,
                state,
                tasks: vec![to_daemon, to_autopilot],
            },
            heard,
        ))
    }

    pub fn autopilot_port(&self) -> u16 {
        self.autopilot_port
    }

    /// Flight time starts at vehicle time `boot_ms`; from now on the relay
    /// keeps what it passes, for [`FaultRelay::healthy_std`].
    pub fn set_origin(&self, boot_ms: u32) {
        let mut s = lock(&self.state);
        s.origin_ms = Some(boot_ms);
        s.keeping = true;
    }

    pub fn flight_s(&self) -> f64 {
        lock(&self.state).flight_s()
    }

    /// Frames an active fault rewrote.
    pub fn faulted(&self) -> u64 {
        lock(&self.state).faulted
    }

    /// Each variable's std over what was relayed since the origin, resampled
    /// at `tick_hz` as the daemon resamples it.
    pub fn healthy_std(&self, tick_hz: f64) -> anyhow::Result<[f32; N_VARS]> {
        let kept = lock(&self.state).kept.clone();
        let mut cfg = ImportConfig::default();
        cfg.resample.rate_hz = tick_hz;
        let (series, _) = series_from_messages(kept, &cfg)
            .context("resampling the flight's healthy start for std(x)")?;
        Ok(series.mean_std().1)
    }

    /// From now on `faults` act on what passes (and nothing more is kept).
    pub fn arm(&self, faults: FieldFaults) {
        let mut s = lock(&self.state);
        s.faults = Some(faults);
        s.keeping = false;
        s.kept = Vec::new();
    }
}

impl Drop for FaultRelay {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// The vehicle time a message carries (ms), IMU and servo messages included.
fn vehicle_ms(msg: &MavMessage) -> Option<u32> {
    match msg {
        MavMessage::RAW_IMU(m) => Some((m.time_usec / 1000) as u32),
        MavMessage::SERVO_OUTPUT_RAW(m) => Some(m.time_usec / 1000),
        MavMessage::HIGHRES_IMU(m) => Some((m.time_usec / 1000) as u32),
        m => boot_time_ms(m),
    }
}

/// Autopilot → daemon, faulted on the way.
async fn relay_up(up: Arc<UdpSocket>, down: Arc<UdpSocket>, state: Arc<Mutex<State>>) {
    let mut buf = vec![0u8; 65_536];
    let mut out = Vec::with_capacity(2048);
    loop {
        let Ok((n, from)) = up.recv_from(&mut buf).await else {
            continue;
        };
        out.clear();
        {
            let mut s = lock(&state);
            s.autopilot = Some(from);
            for raw in frames_of(&buf[..n]) {
                let parsed = frame::message(&raw);
                let Ok(mut msg) = parsed else {
                    out.extend_from_slice(frame::bytes(&raw));
                    continue;
                };
                if let Some(t) = vehicle_ms(&msg) {
                    s.latest_ms = s.latest_ms.max(t);
                }
                let header = frame::header(&raw);
                if s.keeping {
                    s.kept.push((header, msg.clone()));
                }
                let t = s.flight_s();
                let changed = s.faults.as_mut().is_some_and(|f| f.apply(t, &mut msg));
                if changed
                    && mavlink::write_versioned_msg(&mut out, MavlinkVersion::V2, header, &msg)
                        .is_ok()
                {
                    s.faulted += 1;
                } else {
                    out.extend_from_slice(frame::bytes(&raw));
                }
            }
        }
        let _ = down.send(&out).await;
    }
}

/// Daemon → autopilot, and heard by the caller.
async fn relay_down(
    up: Arc<UdpSocket>,
    down: Arc<UdpSocket>,
    state: Arc<Mutex<State>>,
    heard: mpsc::UnboundedSender<Heard>,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        // A daemon not listening yet answers with ICMP: a receive error.
        let Ok(n) = down.recv(&mut buf).await else {
            continue;
        };
        let (to, flight_s) = {
            let s = lock(&state);
            (s.autopilot, s.flight_s())
        };
        for raw in frames_of(&buf[..n]) {
            if let Ok(message) = frame::message(&raw) {
                let _ = heard.send(Heard {
                    flight_s,
                    header: frame::header(&raw),
                    message,
                });
            }
        }
        if let Some(to) = to {
            let _ = up.send_to(&buf[..n], to).await;
        }
    }
}
