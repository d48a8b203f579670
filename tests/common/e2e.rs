//! Helpers of the end-to-end tests: the daemon started in-process on a
//! loopback link, models written to a temporary directory, and a simulated
//! autopilot that sends a flight over UDP in accelerated time (optionally
//! with a sensor fault on its message fields) and records what the daemon
//! sends back.
#![allow(dead_code)] // each test binary uses a different subset

pub use super::mavlink::{decode_all, encode};
pub use super::net::{free_tcp_port, free_udp_port};
pub use super::tempdir::TempDir;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavSeverity, MavState, COMMAND_ACK_DATA,
};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use uavdiag::classes::FaultClass;
use uavdiag::daemon::config::{Config, SystemId};
use uavdiag::daemon::status_client;
use uavdiag::diagnosis::status::StatusReport;
use uavdiag::faults::{FaultSpec, FaultState};
use uavdiag::logs::import::{series_from_messages, ImportConfig};
use uavdiag::model::{save, ModelConfig, ModelMeta, Provenance};
use uavdiag::sim::SimFlight;
use uavdiag::variables::{Var, N_VARS};

/// The trained model (the lead ships it).
pub const TRAINED_MODEL: &str = "models/stdgcn.safetensors";

/// The autopilot's ids in these tests.
pub const AP: (u8, u8) = (1, 1);

/// Plausible normalisation for random models (the values only need to keep
/// the activations finite).
fn rough_norm() -> ([f32; N_VARS], [f32; N_VARS]) {
    let mut mean = [0f32; N_VARS];
    let mut std = [1f32; N_VARS];
    for v in Var::ALL {
        let (m, s) = match v {
            Var::C1 | Var::C2 | Var::C3 | Var::C4 => (1500.0, 100.0),
            Var::Roll | Var::Pitch => (0.0, 0.1),
            Var::Yaw => (0.0, 0.5),
            Var::RollRate | Var::PitchRate | Var::YawRate => (0.0, 0.3),
            Var::RollAcc | Var::PitchAcc | Var::YawAcc => (0.0, 3.0),
            Var::Ax | Var::Ay => (0.0, 1.0),
            Var::Az => (-9.8, 1.0),
        };
        mean[v.index()] = m;
        std[v.index()] = s;
    }
    (mean, std)
}

/// A model of the paper's shape with random weights, trained (as its
/// metadata says) at `rate_hz`. With `class`, its class head always says
/// that class with P ≈ 1 (the last layer's weights zeroed, its bias one-hot)
/// and its variable head always blames c1 (weights zeroed: a uniform
/// softmax, whose first maximum is c1): the plumbing tests know what the
/// daemon must report.
pub fn write_model(path: &Path, rate_hz: f64, class: Option<FaultClass>) {
    write_model_with(path, rate_hz, class, ModelConfig::default())
}

/// [`write_model`] with another network configuration (e.g. valid padding).
pub fn write_model_with(path: &Path, rate_hz: f64, class: Option<FaultClass>, cfg: ModelConfig) {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    super::model::new_network(&cfg, &vm);
    if let Some(class) = class {
        let data = vm.data().lock().unwrap();
        let w = &data["head.fc2.weight"];
        w.set(&w.zeros_like().unwrap()).unwrap();
        let mut bias = vec![-20f32; cfg.n_classes];
        bias[class.index()] = 20.0;
        data["head.fc2.bias"]
            .set(&Tensor::new(bias.as_slice(), &dev).unwrap())
            .unwrap();
        let n = &data["head.node.weight"];
        n.set(&n.zeros_like().unwrap()).unwrap();
    }
    let (mean, std) = rough_norm();
    let meta = ModelMeta::new(
        cfg,
        mean,
        std,
        rate_hz,
        Provenance {
            data: "random weights (end-to-end test)".into(),
            command: "cargo test".into(),
            ..Provenance::default()
        },
    );
    save(&vm, &meta, path).unwrap();
}

/// The trained model's path, or a panic that says where it comes from.
pub fn trained_model() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(TRAINED_MODEL);
    assert!(
        p.exists(),
        "{} is missing: this test judges the trained model, which the training task ships",
        p.display()
    );
    p
}

/// A daemon configuration for loopback tests: `udpin` on `port`, quick
/// reconnection, NAMED_VALUEs at 5 Hz.
pub fn config(url: String, model: &Path) -> Config {
    let mut c = Config::default();
    c.link.url = url;
    c.link.system_id = SystemId::Auto;
    c.link.reconnect_min_s = 0.05;
    c.link.reconnect_max_s = 0.2;
    c.model.path = model.to_path_buf();
    c.report.named_value_hz = 5.0;
    c
}

/// The daemon running in-process; stopped (and checked to stop cleanly) by
/// [`Daemon::stop`].
pub struct Daemon {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: JoinHandle<anyhow::Result<()>>,
}

impl Daemon {
    pub fn start(cfg: Config) -> Daemon {
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(uavdiag::daemon::run(cfg, async move {
            let _ = rx.await;
        }));
        Daemon {
            stop: Some(tx),
            task,
        }
    }

    /// Stops it and returns what `run` returned.
    pub async fn stop(mut self) -> anyhow::Result<()> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        tokio::time::timeout(Duration::from_secs(5), &mut self.task)
            .await
            .expect("the daemon did not stop within 5 s")
            .expect("the daemon task panicked")
    }

    pub fn is_finished(&self) -> bool {
        self.task.is_finished()
    }
}

/// One message the daemon sent.
#[derive(Debug, Clone)]
pub struct Heard {
    /// Wall time it arrived.
    pub at: Instant,
    /// The vehicle clock of the sender when it arrived.
    pub vehicle_s: f64,
    pub header: MavHeader,
    pub msg: MavMessage,
}

impl Heard {
    /// (severity, text) of a STATUSTEXT.
    pub fn statustext(&self) -> Option<(MavSeverity, String)> {
        match &self.msg {
            MavMessage::STATUSTEXT(t) => Some((t.severity, text_of(&t.text))),
            _ => None,
        }
    }

    pub fn named_int(&self, name: &str) -> Option<i32> {
        match &self.msg {
            MavMessage::NAMED_VALUE_INT(v) if text_of(&v.name) == name => Some(v.value),
            _ => None,
        }
    }

    pub fn named_float(&self, name: &str) -> Option<f32> {
        match &self.msg {
            MavMessage::NAMED_VALUE_FLOAT(v) if text_of(&v.name) == name => Some(v.value),
            _ => None,
        }
    }

    pub fn heartbeat_status(&self) -> Option<MavState> {
        match &self.msg {
            MavMessage::HEARTBEAT(h) => Some(h.system_status),
            _ => None,
        }
    }
}

pub fn text_of<const N: usize>(c: &mavlink::types::CharArray<N>) -> String {
    String::from_utf8_lossy(c.split(|&b| b == 0).next().unwrap_or_default()).into_owned()
}

/// A sensor fault on the telemetry's message fields, in the units of the
/// wire (what a faulty sensor would make the autopilot send).
pub struct FieldFault {
    var: Var,
    state: FaultState,
}

impl FieldFault {
    /// `spec.onset_s` on the vehicle clock; `std` of the variable from a
    /// healthy flight; drift per tick of `tick_hz`.
    pub fn new(spec: FaultSpec, std: f32, tick_hz: f64) -> FieldFault {
        assert!(
            spec.var.derived_from().is_none(),
            "{} is derived, not sent",
            spec.var
        );
        FieldFault {
            var: spec.var,
            state: FaultState::new(spec, std, tick_hz).unwrap(),
        }
    }

    pub fn apply(&mut self, t_s: f64, msg: &mut MavMessage) {
        let st = &mut self.state;
        let mut on_f32 = |x: &mut f32| *x = st.apply(t_s, *x);
        match (self.var, &mut *msg) {
            (Var::Roll, MavMessage::ATTITUDE(m)) => on_f32(&mut m.roll),
            (Var::Pitch, MavMessage::ATTITUDE(m)) => on_f32(&mut m.pitch),
            (Var::Yaw, MavMessage::ATTITUDE(m)) => on_f32(&mut m.yaw),
            _ => {}
        }
        let st = &mut self.state;
        // Integer fields carry SI × scale.
        let mut on_i16 = |x: &mut i16, scale: f64| {
            let si = (*x as f64 / scale) as f32;
            let y = st.apply(t_s, si) as f64 * scale;
            *x = y.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        };
        const MRAD: f64 = 1000.0;
        const MILLI_G: f64 = 1000.0 / 9.80665;
        match (self.var, &mut *msg) {
            (Var::RollRate, MavMessage::RAW_IMU(m)) => on_i16(&mut m.xgyro, MRAD),
            (Var::PitchRate, MavMessage::RAW_IMU(m)) => on_i16(&mut m.ygyro, MRAD),
            (Var::YawRate, MavMessage::RAW_IMU(m)) => on_i16(&mut m.zgyro, MRAD),
            (Var::Ax, MavMessage::RAW_IMU(m)) => on_i16(&mut m.xacc, MILLI_G),
            (Var::Ay, MavMessage::RAW_IMU(m)) => on_i16(&mut m.yacc, MILLI_G),
            (Var::Az, MavMessage::RAW_IMU(m)) => on_i16(&mut m.zacc, MILLI_G),
            _ => {}
        }
        let st = &mut self.state;
        let mut on_u16 = |x: &mut u16| {
            let y = st.apply(t_s, *x as f32);
            *x = y.round().clamp(0.0, u16::MAX as f32) as u16;
        };
        match (self.var, msg) {
            (Var::C1, MavMessage::SERVO_OUTPUT_RAW(m)) => on_u16(&mut m.servo1_raw),
            (Var::C2, MavMessage::SERVO_OUTPUT_RAW(m)) => on_u16(&mut m.servo2_raw),
            (Var::C3, MavMessage::SERVO_OUTPUT_RAW(m)) => on_u16(&mut m.servo3_raw),
            (Var::C4, MavMessage::SERVO_OUTPUT_RAW(m)) => on_u16(&mut m.servo4_raw),
            _ => {}
        }
    }
}

/// The autopilot's header for a message.
pub fn ap_header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(AP.0),
        component_id: AP.1,
        sequence: seq,
    }
}

/// Per-variable std of a simulated flight as the pipeline resamples it
/// (what the fault formulas scale by).
pub fn flight_std(flight: &SimFlight, rate_hz: f64) -> [f32; N_VARS] {
    let mut cfg = ImportConfig::default();
    cfg.resample.rate_hz = rate_hz;
    let msgs = flight
        .messages
        .iter()
        .map(|(_, m)| (ap_header(0), m.clone()));
    let (series, _) = series_from_messages(msgs, &cfg).unwrap();
    series.mean_std().1
}

/// Where the vehicle's bytes go.
enum Out {
    Udp {
        sock: Arc<UdpSocket>,
        to: std::net::SocketAddr,
    },
    Tcp(tokio::sync::Mutex<tokio::net::tcp::OwnedWriteHalf>),
}

impl Out {
    async fn send_raw(&self, bytes: &[u8]) -> std::io::Result<()> {
        match self {
            Out::Udp { sock, to } => sock.send_to(bytes, *to).await.map(|_| ()),
            Out::Tcp(w) => {
                use tokio::io::AsyncWriteExt;
                w.lock().await.write_all(bytes).await
            }
        }
    }
}

struct Shared {
    out: Out,
    /// One sequence for everything the vehicle sends (its ACKs too): no false gaps.
    seq: AtomicU8,
    /// The vehicle clock (f64 bits) at the latest send.
    clock: AtomicU64,
    heard: Mutex<Vec<Heard>>,
}

impl Shared {
    /// Records a frame from the daemon; accepts its SET_MESSAGE_INTERVAL
    /// requests with a COMMAND_ACK, as ArduPilot does.
    async fn take(&self, header: MavHeader, msg: MavMessage) {
        let at = Instant::now();
        let vehicle_s = f64::from_bits(self.clock.load(Ordering::Relaxed));
        if let MavMessage::COMMAND_LONG(c) = &msg {
            if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                && (c.target_system, c.target_component) == AP
            {
                let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result: MavResult::MAV_RESULT_ACCEPTED,
                });
                let h = ap_header(self.seq.fetch_add(1, Ordering::Relaxed));
                let _ = self.out.send_raw(&encode(h, &ack)).await;
            }
        }
        self.heard.lock().unwrap().push(Heard {
            at,
            vehicle_s,
            header,
            msg,
        });
    }
}

/// A simulated autopilot: sends to the daemon (UDP, or a TCP connection the
/// daemon made to it) and records what the daemon sends back.
pub struct Vehicle {
    shared: Arc<Shared>,
    reader: JoinHandle<()>,
}

impl Drop for Vehicle {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

impl Vehicle {
    fn shared(out: Out) -> Arc<Shared> {
        Arc::new(Shared {
            out,
            seq: AtomicU8::new(0),
            clock: AtomicU64::new(0f64.to_bits()),
            heard: Mutex::new(Vec::new()),
        })
    }

    /// Sends to a daemon listening with `udpin` on `daemon_port`.
    pub async fn new(daemon_port: u16) -> Vehicle {
        let sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let shared = Vehicle::shared(Out::Udp {
            sock: sock.clone(),
            to: ([127, 0, 0, 1], daemon_port).into(),
        });
        let s = shared.clone();
        let reader = tokio::spawn(async move {
            let mut buf = vec![0u8; 4096];
            while let Ok((n, _)) = sock.recv_from(&mut buf).await {
                for (header, msg) in decode_all(&buf[..n]) {
                    s.take(header, msg).await;
                }
            }
        });
        Vehicle { shared, reader }
    }

    /// Talks over a TCP connection the daemon (`tcpout`) opened to us.
    pub fn tcp(stream: tokio::net::TcpStream) -> Vehicle {
        let (r, w) = stream.into_split();
        let shared = Vehicle::shared(Out::Tcp(tokio::sync::Mutex::new(w)));
        let s = shared.clone();
        let reader = tokio::spawn(async move {
            let mut r = mavlink::AsyncMavlinkReader::new(r);
            loop {
                match r.read_message::<MavMessage>(MavlinkVersion::V2).await {
                    Ok((header, msg)) => s.take(header, msg).await,
                    Err(mavlink::error::MessageReadError::Parse(_)) => continue,
                    Err(mavlink::error::MessageReadError::Io(_)) => break,
                }
            }
        });
        Vehicle { shared, reader }
    }

    pub fn set_clock(&self, t_s: f64) {
        self.shared.clock.store(t_s.to_bits(), Ordering::Relaxed);
    }

    /// Sends bytes as they are (corrupt frames); a closed TCP peer is ignored.
    pub async fn send_raw(&self, bytes: &[u8]) {
        let _ = self.shared.out.send_raw(bytes).await;
    }

    /// The next sequence number of the autopilot.
    pub fn next_seq(&self) -> u8 {
        self.shared.seq.fetch_add(1, Ordering::Relaxed)
    }

    /// Sends as the autopilot (system 1, component 1), MAVLink 2.
    pub async fn send(&self, msg: &MavMessage) {
        let h = ap_header(self.next_seq());
        self.send_raw(&encode(h, msg)).await;
    }

    /// Sends with another header (foreign systems, components).
    pub async fn send_as(&self, header: MavHeader, msg: &MavMessage) {
        self.send_raw(&encode(header, msg)).await;
    }

    /// Sends `messages` (vehicle time, message) paced at `speed` × real
    /// time, `fault` applied to their fields; `extra` is called after each
    /// message with its index (more traffic: floods, corrupt frames).
    pub async fn fly_with<F, Fut>(
        &self,
        messages: &[(f64, MavMessage)],
        speed: f64,
        mut fault: Option<&mut FieldFault>,
        mut extra: F,
    ) where
        F: FnMut(usize, f64) -> Fut,
        Fut: std::future::Future<Output = ()>,
    {
        let Some(&(t0, _)) = messages.first() else {
            return;
        };
        let start = Instant::now();
        for (i, (t, msg)) in messages.iter().enumerate() {
            let due = start + Duration::from_secs_f64(((t - t0) / speed).max(0.0));
            if due > Instant::now() + Duration::from_millis(1) {
                tokio::time::sleep_until(due).await;
            }
            self.set_clock(*t);
            let mut msg = msg.clone();
            if let Some(f) = fault.as_deref_mut() {
                f.apply(*t, &mut msg);
            }
            self.send(&msg).await;
            extra(i, *t).await;
        }
    }

    /// [`Self::fly_with`] without extra traffic.
    pub async fn fly(
        &self,
        messages: &[(f64, MavMessage)],
        speed: f64,
        fault: Option<&mut FieldFault>,
    ) {
        self.fly_with(messages, speed, fault, |_, _| async {}).await
    }

    /// Everything heard so far.
    pub fn heard(&self) -> Vec<Heard> {
        self.shared.heard.lock().unwrap().clone()
    }

    /// How many messages were heard so far.
    pub fn heard_len(&self) -> usize {
        self.shared.heard.lock().unwrap().len()
    }

    /// The STATUSTEXTs heard so far, in order: (vehicle time, severity, text).
    pub fn statustexts(&self) -> Vec<(f64, MavSeverity, String)> {
        self.heard()
            .iter()
            .filter_map(|h| h.statustext().map(|(s, t)| (h.vehicle_s, s, t)))
            .collect()
    }

    /// Waits (at most `wait`) for a message `pick` accepts among those heard
    /// from index `from` on.
    pub async fn wait_for<T>(
        &self,
        from: usize,
        wait: Duration,
        mut pick: impl FnMut(&Heard) -> Option<T>,
    ) -> Option<T> {
        let t0 = Instant::now();
        loop {
            {
                let h = self.shared.heard.lock().unwrap();
                if let Some(x) = h.iter().skip(from).find_map(&mut pick) {
                    return Some(x);
                }
            }
            if t0.elapsed() > wait {
                return None;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Asks the daemon for its status as a ground station would (system
    /// 255, component 190) and gathers the reply burst.
    pub async fn query_status(&self) -> StatusReport {
        let mark = self.heard_len();
        let req = status_client::status_request((0, 191), 0);
        let gcs = MavHeader {
            system_id: u32::from(status_client::GCS_IDS.0),
            component_id: status_client::GCS_IDS.1,
            sequence: 0,
        };
        self.send_as(gcs, &req).await;
        let done = self
            .wait_for(mark, Duration::from_secs(3), |h| {
                h.named_int("st_uptime").map(|_| ())
            })
            .await;
        assert!(done.is_some(), "no status reply within 3 s");
        let mut r = StatusReport::default();
        for h in self.heard().iter().skip(mark) {
            r.absorb(&h.msg);
        }
        assert!(r.is_complete(), "incomplete status reply: {r:?}");
        r
    }
}

/// A STATUSTEXT body without the "uavdiag: " prefix.
pub fn body(text: &str) -> &str {
    text.strip_prefix("uavdiag: ").unwrap_or(text)
}

/// Writes a simulated flight as a .tlog (system 1, component 1, MAVLink 2),
/// stamped with the Unix time the flight says.
pub fn write_tlog(path: &Path, flight: &SimFlight) {
    use uavdiag::logs::tlog::TlogWriter;
    let file = std::fs::File::create(path).unwrap();
    let mut w = TlogWriter::new(std::io::BufWriter::new(file));
    for (seq, (t, msg)) in flight.messages.iter().enumerate() {
        let unix_us = flight.unix_at_boot_us + (t * 1e6).round() as u64;
        w.write(unix_us, MavlinkVersion::V2, ap_header(seq as u8), msg)
            .unwrap();
    }
    w.flush().unwrap();
}
