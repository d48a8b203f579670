//! Resident memory of `uavdiag run` (the real binary) over a loopback
//! session: a simulated flight streamed in real time over TCP while the
//! daemon diagnoses it, once per engine. Prints peak (VmHWM) and current
//! (VmRSS) resident memory and the daemon's CPU use, read from
//! /proc/PID/status and /proc/PID/stat; the target is ≤ 40 MB.
//!
//! `cargo bench --bench daemon_memory` (UAVDIAG_BENCH_SECONDS, default 30,
//! sets the session length). The models are the paper's shape with random
//! weights: memory does not depend on what the weights say.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use std::sync::{Arc, Mutex};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion};
use uavdiag::diagnosis::client;
use uavdiag::diagnosis::status::StatusReport;
use uavdiag::model::{a_hat, save, ModelConfig, ModelMeta, Provenance, Stdgcn, TemporalPadding};
use uavdiag::sim::{fly, Profile, SimConfig};
use uavdiag::variables::N_VARS;

const TARGET_MB: f64 = 40.0;

fn write_model(path: &Path, padding: TemporalPadding) {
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
    let meta = ModelMeta::new(cfg, mean, std, 10.0, Provenance::default());
    save(&vm, &meta, path).unwrap();
}

/// `VmHWM` and `VmRSS` of a process, MB (10^6 bytes).
fn memory_mb(pid: u32) -> (f64, f64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            .map_or(f64::NAN, |kb| kb * 1024.0 / 1e6)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// User + system CPU seconds of a process.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name (which may contain spaces), from field 3.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    ticks / hz
}

struct Row {
    engine: String,
    model: &'static str,
    hwm_mb: f64,
    rss_mb: f64,
    cpu_percent: f64,
    bytes_back: usize,
    status: StatusReport,
    log: String,
}

fn session(uavdiag: &Path, model: &Path, engine: &str, seconds: f64, label: &'static str) -> Row {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut child: Child = Command::new(uavdiag)
        .args(["run", "--link", &format!("tcpout:127.0.0.1:{port}")])
        .args(["--model", model.to_str().unwrap(), "--engine", engine])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    listener.set_nonblocking(false).unwrap();
    let (mut stream, _) = accept_within(&listener, Duration::from_secs(10));
    stream.set_nodelay(true).unwrap();

    // Keep what the daemon sends (its writes never block; the status reply
    // is read from it at the end).
    let mut reader = stream.try_clone().unwrap();
    reader
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let heard = Arc::new(Mutex::new(Vec::<u8>::new()));
    let sink = heard.clone();
    let drain = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        loop {
            match reader.read(&mut buf) {
                Ok(0) => return,
                Ok(k) => sink.lock().unwrap().extend_from_slice(&buf[..k]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(_) => return,
            }
        }
    });

    let flight = fly(SimConfig {
        seed: 5,
        duration_s: seconds,
        profile: Profile::Mixed,
        takeoff: false,
        landing: false,
        truth_every: 0,
        ..SimConfig::default()
    })
    .unwrap();
    let t0 = flight.messages.first().map_or(0.0, |m| m.0);
    let start = Instant::now();
    let cpu0 = cpu_s(pid);
    for (seq, (t, msg)) in flight.messages.iter().enumerate() {
        let due = start + Duration::from_secs_f64(t - t0);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq as u8,
        };
        let mut frame = Vec::with_capacity(300);
        mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, msg).unwrap();
        if stream.write_all(&frame).is_err() {
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = cpu_s(pid) - cpu0;
    let status = query_status(&mut stream, &heard);
    let (hwm_mb, rss_mb) = memory_mb(pid);
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let deadline = Instant::now() + Duration::from_secs(5);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(stream);
    let _ = drain.join();
    let bytes_back = heard.lock().unwrap().len();
    let mut log = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut log);
    }
    Row {
        engine: engine.to_string(),
        model: label,
        hwm_mb,
        rss_mb,
        cpu_percent: 100.0 * cpu / wall,
        bytes_back,
        status,
        log,
    }
}

/// Asks the daemon for its status (MAV_CMD_REQUEST_MESSAGE, as `uavdiag
/// status` does) and returns the reply's `st_*` values, waiting up to 3 s.
fn query_status(stream: &mut TcpStream, heard: &Mutex<Vec<u8>>) -> StatusReport {
    let mark = heard.lock().unwrap().len();
    let req = client::status_request((0, 191), 0);
    let gcs = MavHeader {
        system_id: u32::from(client::GCS_IDS.0),
        component_id: client::GCS_IDS.1,
        sequence: 0,
    };
    let mut frame = Vec::new();
    mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, gcs, &req).unwrap();
    let _ = stream.write_all(&frame);
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let mut r = StatusReport::default();
        {
            let bytes = heard.lock().unwrap();
            let mut reader = MavlinkReader::new(&bytes[mark..]);
            while let Ok((_, m)) = reader.read_message::<MavMessage>(MavlinkVersion::V2) {
                r.absorb(&m);
            }
        }
        if r.is_complete() || Instant::now() > deadline {
            return r;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn accept_within(listener: &TcpListener, timeout: Duration) -> (TcpStream, std::net::SocketAddr) {
    listener.set_nonblocking(true).unwrap();
    let t0 = Instant::now();
    loop {
        match listener.accept() {
            Ok((s, a)) => {
                s.set_nonblocking(false).unwrap();
                return (s, a);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                assert!(
                    t0.elapsed() < timeout,
                    "uavdiag did not connect within {timeout:?}"
                );
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => panic!("accept: {e}"),
        }
    }
}

fn main() {
    let seconds: f64 = std::env::var("UAVDIAG_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    let uavdiag = PathBuf::from(env!("CARGO_BIN_EXE_uavdiag"));
    let dir = std::env::temp_dir().join(format!("uavdiag-memory-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let same = dir.join("same.safetensors");
    let valid = dir.join("valid.safetensors");
    write_model(&same, TemporalPadding::Same);
    write_model(&valid, TemporalPadding::Valid);

    println!(
        "uavdiag run, {seconds:.0} s loopback session each (simulated flight over TCP, real time), {}",
        uavdiag.display()
    );
    let rows = [
        session(&uavdiag, &same, "full", seconds, "paper (same padding)"),
        session(&uavdiag, &valid, "full", seconds, "valid padding"),
        session(&uavdiag, &valid, "streaming", seconds, "valid padding"),
    ];
    println!(
        "{:<10} {:<22} {:>9} {:>9} {:>6} {:>7} {:>7} {:>8} {:>8}  target ≤ {TARGET_MB} MB",
        "engine", "model", "VmHWM MB", "VmRSS MB", "CPU %", "infer", "skipped", "med ms", "p99 ms"
    );
    for r in &rows {
        let int = |k: &str| r.status.ints.get(k).map_or("-".into(), |v| v.to_string());
        let ms = |k: &str| {
            r.status
                .floats
                .get(k)
                .map_or("-".into(), |v| format!("{v:.3}"))
        };
        println!(
            "{:<10} {:<22} {:>9.1} {:>9.1} {:>6.1} {:>7} {:>7} {:>8} {:>8}  {}",
            r.engine,
            r.model,
            r.hwm_mb,
            r.rss_mb,
            r.cpu_percent,
            int("st_infer"),
            int("st_skipped"),
            ms("st_inf_med"),
            ms("st_inf_p99"),
            if r.hwm_mb <= TARGET_MB { "ok" } else { "OVER" }
        );
        let infer_line = r.log.lines().find(|l| l.contains("inference thread"));
        if let Some(l) = infer_line.and_then(|l| l.find("model ").map(|i| &l[i..])) {
            println!("           {l}");
        }
        if r.bytes_back == 0 {
            println!(
                "           (the daemon sent nothing: its log follows)\n{}",
                r.log
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
