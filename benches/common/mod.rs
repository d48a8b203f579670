//! What the daemon benches share: random-weight models of the paper's
//! shape, the real `uavdiag run` as a child on loopback TCP with every
//! message it sends parsed and timed as it arrives, its CPU time from
//! /proc, and its status reply.

// Each bench prints what it needs of the host.
#[allow(dead_code)]
pub mod host;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use uavdiag::daemon::status_client as client;
use uavdiag::diagnosis::status::StatusReport;
use uavdiag::model::{a_hat, save, ModelConfig, ModelMeta, Provenance, Stdgcn, TemporalPadding};
use uavdiag::variables::N_VARS;

/// The measured part of each session, in seconds: UAVDIAG_BENCH_SECONDS,
/// default 30.
pub fn bench_seconds() -> f64 {
    std::env::var("UAVDIAG_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0)
}

/// A model of the paper's shape with random weights, trained (says its
/// metadata) at `rate_hz`: memory and speed do not depend on the weights.
pub fn write_model(path: &Path, padding: TemporalPadding, rate_hz: f64) {
    let cfg = ModelConfig {
        temporal_padding: padding,
        ..ModelConfig::default()
    };
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
    Stdgcn::new(&cfg, &a_hat(cfg.use_graph, &dev).unwrap(), vb).unwrap();
    let mut mean = [0f32; N_VARS];
    mean[..4].fill(1500.0);
    let mut std = [1f32; N_VARS];
    std[..4].fill(100.0);
    let meta = ModelMeta::new(cfg, mean, std, rate_hz, Provenance::default());
    save(&vm, &meta, path).unwrap();
}

/// User + system CPU seconds of a process.
pub fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name (which may contain spaces), from field 3.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks / hz
}

/// Every message the daemon sent, with the instant it was parsed.
pub type Heard = Arc<Mutex<Vec<(Instant, MavMessage)>>>;

/// `uavdiag run` connected to us over TCP on loopback; we play the autopilot.
pub struct Daemon {
    child: Child,
    pub pid: u32,
    stream: TcpStream,
    heard: Heard,
    reader: JoinHandle<()>,
    /// Reads the log as it is written (a full pipe would block the daemon).
    log: JoinHandle<String>,
    sequence: u8,
}

impl Daemon {
    /// Starts `uavdiag run --link tcpout:127.0.0.1:PORT` plus `args` and
    /// waits for it to connect.
    pub fn start(uavdiag: &Path, args: &[&str]) -> Daemon {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let mut child: Child = Command::new(uavdiag)
            .args(["run", "--link", &format!("tcpout:127.0.0.1:{port}")])
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let pid = child.id();
        let mut stderr = child.stderr.take().unwrap();
        let log = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = stderr.read_to_string(&mut text);
            text
        });
        let Some(stream) = accept_within(&listener, Duration::from_secs(10)) else {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "uavdiag did not connect within 10 s: {}",
                log.join().unwrap()
            );
        };
        stream.set_nodelay(true).unwrap();

        // Parse what the daemon sends as it arrives (its writes never
        // block); the thread ends when the connection does.
        let heard: Heard = Arc::default();
        let sink = heard.clone();
        let mut reader = MavlinkReader::new(stream.try_clone().unwrap());
        let reader = std::thread::spawn(move || loop {
            match reader.read_message::<MavMessage>(MavlinkVersion::V2) {
                Ok((_, m)) => {
                    let at = Instant::now();
                    sink.lock().unwrap().push((at, m));
                }
                Err(MessageReadError::Io(_)) => return,
                Err(_) => {}
            }
        });
        Daemon {
            child,
            pid,
            stream,
            heard,
            reader,
            log,
            sequence: 0,
        }
    }

    /// Sends one message as the autopilot (system 1, component 1); false
    /// once the connection is gone.
    pub fn send(&mut self, msg: &MavMessage) -> bool {
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut frame = Vec::with_capacity(300);
        mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, msg).unwrap();
        self.stream.write_all(&frame).is_ok()
    }

    /// Asks the daemon for its status (MAV_CMD_REQUEST_MESSAGE, as `uavdiag
    /// status` does) and returns the reply's `st_*` values, waiting up to 3 s.
    pub fn status(&mut self) -> StatusReport {
        let mark = self.heard.lock().unwrap().len();
        let req = client::status_request((0, 191), 0);
        let gcs = MavHeader {
            system_id: u32::from(client::GCS_IDS.0),
            component_id: client::GCS_IDS.1,
            sequence: 0,
        };
        let mut frame = Vec::new();
        mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, gcs, &req).unwrap();
        let _ = self.stream.write_all(&frame);
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            let mut r = StatusReport::default();
            for (_, m) in &self.heard.lock().unwrap()[mark..] {
                r.absorb(m);
            }
            if r.is_complete() || Instant::now() > deadline {
                return r;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM (SIGKILL after 5 s); returns the daemon's log (stderr) and
    /// everything it sent.
    pub fn stop(mut self) -> (String, Vec<(Instant, MavMessage)>) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.pid.to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.child.try_wait().unwrap().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
        let _ = self.reader.join();
        let log = self.log.join().unwrap_or_default();
        let heard = std::mem::take(&mut *self.heard.lock().unwrap());
        (log, heard)
    }
}

fn accept_within(listener: &TcpListener, timeout: Duration) -> Option<TcpStream> {
    listener.set_nonblocking(true).unwrap();
    let t0 = Instant::now();
    loop {
        match listener.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false).unwrap();
                return Some(s);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if t0.elapsed() > timeout {
                    return None;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => panic!("accept: {e}"),
        }
    }
}

/// The line of the daemon's log that names its model and engine, from
/// "model ".
pub fn model_line(log: &str) -> Option<&str> {
    let line = log.lines().find(|l| l.contains("inference thread"))?;
    line.find("model ").map(|i| &line[i..])
}
