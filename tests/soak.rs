//! The soak test (issue 16, part 3): the real `uavdiag run` binary as a
//! child on 127.0.0.1, driven for hours of vehicle time at high speed by a
//! simulated vehicle in this process that, every cycle of 600 s of vehicle
//! time, injects a sensor fault and ends it, floods the link with corrupt
//! frames, garbage, foreign traffic and a NaN, drops the link for longer
//! than the stale timeout, and reboots (its boot clock starts again).
//!
//! What it checks:
//! - the daemon never exits and never panics (its stderr has no
//!   "panicked"), and stops cleanly on SIGTERM at the end;
//! - its resident memory (VmRSS) grows by at most [`Plan::rss_growth_kb`]
//!   from the end of the first cycle (the warm-up: every code path has run
//!   once) to the end, and its open file descriptors (/proc/PID/fd) are the
//!   same number at every sample after the warm-up;
//! - every injected fault is reported (one CRITICAL "DAMAGE c1" inside the
//!   fault) and every clear is seen ("healthy again" before the flood), with
//!   no other fault report; every drop is seen as stale and recovered, every
//!   reboot restarts the window and ends healthy: no stuck state;
//! - the counters add up against what the vehicle sent: corrupt frames,
//!   frames lost from the autopilot's sequence (each bad-CRC frame costs
//!   itself and no later good frame: part 5's rule), foreign messages, NaN
//!   readings, clock resets, telemetry gaps.
//!
//! What it does not check: whether the shipped model detects anything. The
//! daemon runs a model written here whose class answer follows motor 1's
//! PWM (see [`write_c1_following_model`]): the test checks the daemon's
//! plumbing and state machine over a long run, not the network.
//!
//! The short run is the `soak_short` test (1.5 h of vehicle time at 25×,
//! about 3.6 minutes of wall time); `scripts/soak.sh HOURS` runs
//! `soak_long` (ignored here) for HOURS of vehicle time and prints the same
//! figures table.

mod common;

use std::fmt::Write as _;
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use common::child::Reaped;
use common::daemon::{bad_crc_frame, header, undecodable_frame};
use common::e2e::{ap_header, decode_all, encode, text_of, TempDir};
use common::model::new_network;
use common::net::free_udp_port;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavSeverity, ATTITUDE_DATA};
use mavlink::error::MessageReadError;
use mavlink::MavlinkReader;
use uavdiag::classes::FaultClass;
use uavdiag::daemon::status_client;
use uavdiag::diagnosis::status::StatusReport;
use uavdiag::model::{save, ModelConfig, ModelMeta, Provenance, TemporalPadding};
use uavdiag::sim::{fly, Profile, SimConfig, StreamRates};
use uavdiag::variables::{Var, N_VARS};

/// Vehicle seconds of one cycle, and where its events fall in it.
const CYCLE_S: f64 = 600.0;
const FAULT_ON: f64 = 30.0;
const FAULT_OFF: f64 = 90.0;
const FLOOD_FROM: f64 = 150.0;
const FLOOD_TO: f64 = 170.0;
const DROP_AT: f64 = 200.0;
const REBOOT_AT: f64 = 450.0;
/// The boot clock right after a reboot (ArduPilot's first messages).
const BOOT_CLOCK_S: f64 = 5.0;

/// One soak run.
struct Plan {
    vehicle_s: f64,
    speed: f64,
    /// Wall seconds without telemetry at each drop (the daemon's stale
    /// timeout is 1 s).
    drop_wall_s: f64,
    /// Allowed VmRSS growth from the end of the warm-up cycle to the end.
    rss_growth_kb: u64,
}

/// What the run measured.
#[derive(Default, Debug)]
struct Figures {
    wall_s: f64,
    rss_start_kb: u64,
    rss_end_kb: u64,
    rss_max_kb: u64,
    fd_start: usize,
    fd_end: usize,
    fd_min: usize,
    fd_max: usize,
    samples: usize,
    good: u64,
    bad_crc: u64,
    undecodable: u64,
    garbage: u64,
    /// Foreign frames that junk datagrams happen to hold (a start byte, a
    /// known id, a CRC that matches by chance), read by the crate's reader
    /// datagram by datagram, as the daemon reads UDP.
    garbage_frames: u64,
    foreign: u64,
    nan: u64,
    status_requests: u64,
    heard: u64,
    faults: u64,
    reports: u64,
    clears: u64,
    drops: u64,
    stales: u64,
    reboots: u64,
    floods: u64,
    panics: usize,
    kernel_drops: u64,
}

impl Figures {
    fn table(&self, plan: &Plan) -> String {
        let mut s = String::from("| figure | value |\n|---|---|\n");
        let mut row = |k: &str, v: String| {
            let _ = writeln!(s, "| {k} | {v} |");
        };
        row("vehicle time", format!("{:.1} h", plan.vehicle_s / 3600.0));
        row("speed", format!("{}×", plan.speed));
        row("wall time", format!("{:.0} s", self.wall_s));
        row(
            "VmRSS after warm-up / end / max",
            format!(
                "{} / {} / {} kB (growth {} kB)",
                self.rss_start_kb,
                self.rss_end_kb,
                self.rss_max_kb,
                self.rss_end_kb as i64 - self.rss_start_kb as i64
            ),
        );
        row(
            "open FDs after warm-up / end (min–max)",
            format!(
                "{} / {} ({}–{}, {} samples)",
                self.fd_start, self.fd_end, self.fd_min, self.fd_max, self.samples
            ),
        );
        row(
            "sent: good / bad CRC / undecodable / garbage / foreign / NaN",
            format!(
                "{} / {} / {} / {} / {} / {}",
                self.good, self.bad_crc, self.undecodable, self.garbage, self.foreign, self.nan
            ),
        );
        row(
            "foreign frames junk datagrams held",
            self.garbage_frames.to_string(),
        );
        row("messages heard from the daemon", self.heard.to_string());
        row(
            "faults injected / reported / clears seen",
            format!("{} / {} / {}", self.faults, self.reports, self.clears),
        );
        row(
            "link drops / seen stale",
            format!("{} / {}", self.drops, self.stales),
        );
        row(
            "reboots / floods",
            format!("{} / {}", self.reboots, self.floods),
        );
        row(
            "kernel UDP receive drops (whole host)",
            self.kernel_drops.to_string(),
        );
        row("panics", self.panics.to_string());
        s
    }
}

/// A model of the paper's shape (valid padding, so the daemon runs its
/// streaming engine) whose answer is a known function of motor 1's PWM: every
/// weight is zero but one path that carries c1's normalised level (the
/// difference layer's order 0) through both STGCMs' residuals and the head's
/// gated convolution to the pooled features; its class logits are
/// healthy = 10 and damage = 5·max(0, −mean of c1's normalised level over
/// the window). With c1 normalised as (PWM − 1500)/100, a hovering vehicle
/// (PWM 1450–1700) is healthy with P > 0.99; c1 at 0 µs (damaged) on more
/// than about 17 % of the window says DAMAGE with P > 0.9, and the window
/// is healthy again (P ≥ 0.7) once less than about 12 % of it is damaged.
/// The variable head is zero: a uniform softmax, whose first maximum is c1.
fn write_c1_following_model(path: &Path) {
    let cfg = ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..ModelConfig::default()
    };
    let dev = Device::Cpu;
    let vm = VarMap::new();
    new_network(&cfg, &vm);
    let n = cfg.n_vars;
    let c1 = Var::C1.index();
    {
        let data = vm.data().lock().unwrap();
        for (name, var) in data.iter() {
            let ones = name.ends_with("running_var") || name.ends_with("bn.weight");
            let t = if ones {
                var.ones_like().unwrap()
            } else {
                var.zeros_like().unwrap()
            };
            var.set(&t).unwrap();
        }
        // Sets one element of a tensor.
        let set = |name: &str, index: &[usize], value: f32| {
            let var = &data[name];
            let dims = var.dims().to_vec();
            let mut v: Vec<f32> = var.flatten_all().unwrap().to_vec1().unwrap();
            let mut flat = 0;
            for (i, d) in index.iter().zip(&dims) {
                flat = flat * d + i;
            }
            v[flat] = value;
            var.set(&Tensor::from_vec(v, dims, &dev).unwrap()).unwrap();
        };
        for b in 1..=cfg.channels.len() {
            set(&format!("stgcm{b}.residual.weight"), &[0, 0], 1.0);
        }
        let hc = cfg.head_channels;
        set("head.temporal.weight", &[0, 0, cfg.kernel - 1], 1.0);
        // The gate half's biases open the gates (sigmoid(20) ≈ 1).
        let bias = &data["head.temporal.bias"];
        let dims = bias.dims().to_vec();
        let per_row: usize = dims.iter().skip(1).product();
        let mut v = vec![0f32; dims.iter().product()];
        v[hc * per_row..].fill(20.0);
        bias.set(&Tensor::from_vec(v, dims, &dev).unwrap()).unwrap();
        // Pooled features flatten channel-major: channel 0 of c1 is at c1.
        set("head.fc1.weight", &[0, c1], -1.0);
        set("head.fc2.weight", &[FaultClass::Damage.index(), 0], 5.0);
        set("head.fc2.bias", &[FaultClass::Healthy.index()], 10.0);
        assert!(c1 < n);
    }
    let mut mean = [0f32; N_VARS];
    let mut std = [1f32; N_VARS];
    for m in [Var::C1, Var::C2, Var::C3, Var::C4] {
        mean[m.index()] = 1500.0;
        std[m.index()] = 100.0;
    }
    let meta = ModelMeta::new(
        cfg,
        mean,
        std,
        10.0,
        Provenance {
            data: "hand-set weights: the class follows c1's level (soak test)".into(),
            command: "cargo test --test soak".into(),
            ..Provenance::default()
        },
    );
    save(&vm, &meta, path).unwrap();
}

/// The message with its time fields on the boot clock `boot_s`.
fn restamp(msg: &mut MavMessage, boot_s: f64, unix_s: f64) {
    let ms = (boot_s * 1e3) as u32;
    let us = (boot_s * 1e6) as u64;
    match msg {
        MavMessage::ATTITUDE(m) => m.time_boot_ms = ms,
        MavMessage::RAW_IMU(m) => m.time_usec = us,
        MavMessage::SCALED_IMU(m) => m.time_boot_ms = ms,
        // A u32 of microseconds: it wraps every 71.6 min, as ArduPilot's does.
        MavMessage::SERVO_OUTPUT_RAW(m) => m.time_usec = us as u32,
        MavMessage::SYSTEM_TIME(m) => {
            m.time_boot_ms = ms;
            m.time_unix_usec = (unix_s * 1e6) as u64;
        }
        _ => {}
    }
}

fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .expect("VmRSS in /proc/PID/status")
}

fn fd_count(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .count()
}

/// UDP datagrams the kernel dropped for full receive buffers, on the whole
/// host (`RcvbufErrors` of /proc/net/snmp).
fn udp_rcvbuf_errors() -> u64 {
    let s = std::fs::read_to_string("/proc/net/snmp").unwrap();
    let mut udp = s.lines().filter(|l| l.starts_with("Udp:"));
    let (names, values) = (udp.next().unwrap(), udp.next().unwrap());
    names
        .split_whitespace()
        .zip(values.split_whitespace())
        .find_map(|(n, v)| (n == "RcvbufErrors").then(|| v.parse().unwrap()))
        .unwrap()
}

/// What the vehicle hears from the daemon: its STATUSTEXTs stamped with
/// the soak clock, and its complete status replies.
#[derive(Default)]
struct Heard {
    texts: Vec<(f64, MavSeverity, String)>,
    replies: Vec<StatusReport>,
    building: Option<StatusReport>,
    count: u64,
}

/// A small deterministic generator for garbage bytes.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// A datagram of junk: random bytes, sometimes a MAVLink 2 start byte
    /// and a length that promises more than follows.
    fn garbage(&mut self) -> Vec<u8> {
        let len = 1 + (self.next() % 120) as usize;
        let mut v: Vec<u8> = (0..len).map(|_| self.next() as u8).collect();
        if self.next().is_multiple_of(2) {
            v[0] = 0xFD;
        }
        v
    }
}

/// Frames the crate's reader finds in one datagram with neither the
/// autopilot's ids nor the daemon's (its default component 191): what the
/// daemon counts as foreign. A CRC-valid frame that does not parse is
/// skipped, as the daemon skips it.
fn foreign_frames(bytes: &[u8]) -> u64 {
    let ap = ap_header(0);
    let ours = [(ap.system_id, ap.component_id), (ap.system_id, 191)];
    let mut r = MavlinkReader::new(bytes);
    let mut n = 0;
    loop {
        match r.read_any_message::<MavMessage>() {
            Ok((h, _)) if !ours.contains(&(h.system_id, h.component_id)) => n += 1,
            Ok(_) | Err(MessageReadError::Parse(_)) => {}
            Err(MessageReadError::Io(_)) => return n,
        }
    }
}

fn body(t: &str) -> &str {
    t.strip_prefix("uavdiag: ").unwrap_or(t)
}

fn soak(plan: &Plan) -> Figures {
    let dir = TempDir::new("soak");
    let model = dir.file("c1.safetensors");
    write_c1_following_model(&model);
    let port = free_udp_port();
    let config = dir.file("soak.toml");
    std::fs::write(
        &config,
        format!(
            "[link]\nurl = \"udpin:127.0.0.1:{port}\"\n\
             [model]\npath = \"{}\"\nengine = \"auto\"\nthreads = 1\n\
             [decision]\nstale_timeout_s = 1.0\n",
            model.display()
        ),
    )
    .unwrap();
    let log_path = dir.file("daemon.log");
    // UAVDIAG_SOAK_BIN: another build of the daemon (scripts/soak.sh runs
    // the release build); by default the one cargo built for the tests.
    let bin = std::env::var_os("UAVDIAG_SOAK_BIN")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_uavdiag").into());
    let mut daemon = Reaped::spawn(
        Command::new(&bin)
            .args(["run", "--config"])
            .arg(&config)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log_path).unwrap()),
        "uavdiag run",
    );
    let pid = daemon.pid();

    // The base flight, looped with a continuous clock.
    let flight = fly(SimConfig {
        seed: 16,
        duration_s: 120.0,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        truth_every: 0,
        rates: StreamRates {
            scaled_imu_hz: 0.0,
            ..StreamRates::default()
        },
        ..SimConfig::default()
    })
    .unwrap();
    let t0 = flight.messages[0].0;
    let loop_s = flight.messages.last().unwrap().0 - t0 + 0.05;

    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let daemon_addr: std::net::SocketAddr = ([127, 0, 0, 1], port).into();
    let clock = Arc::new(AtomicU64::new(0f64.to_bits()));
    let heard = Arc::new(Mutex::new(Heard::default()));
    let stop = Arc::new(AtomicBool::new(false));
    let reader = {
        let sock = sock.try_clone().unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let (clock, heard, stop) = (clock.clone(), heard.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut buf = vec![0u8; 65536];
            while !stop.load(Ordering::Relaxed) {
                let Ok(n) = sock.recv(&mut buf) else { continue };
                let at = f64::from_bits(clock.load(Ordering::Relaxed));
                let mut h = heard.lock().unwrap();
                for (_, msg) in decode_all(&buf[..n]) {
                    h.count += 1;
                    // A reply burst starts with the request's COMMAND_ACK.
                    if let MavMessage::COMMAND_ACK(a) = &msg {
                        if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE {
                            h.building = Some(StatusReport::default());
                        }
                    }
                    if let Some(r) = h.building.as_mut() {
                        r.absorb(&msg);
                        if r.is_complete() {
                            let r = h.building.take().unwrap();
                            h.replies.push(r);
                        }
                        continue;
                    }
                    if let MavMessage::STATUSTEXT(t) = &msg {
                        h.texts.push((at, t.severity, text_of(&t.text)));
                    }
                }
            }
        })
    };

    let mut fig = Figures::default();
    let mut seq: u8 = 0;
    let send = |bytes: &[u8]| {
        let _ = sock.send_to(bytes, daemon_addr);
    };
    let send_ap = |msg: &MavMessage, seq: &mut u8| {
        let f = encode(ap_header(*seq), msg);
        *seq = seq.wrapping_add(1);
        send(&f);
    };

    // Until the daemon answers (its socket is bound): a HEARTBEAT every 100 ms.
    let hb = flight
        .messages
        .iter()
        .find(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
        .unwrap()
        .1
        .clone();
    let t_wait = Instant::now();
    while heard.lock().unwrap().count == 0 {
        assert!(
            t_wait.elapsed() < Duration::from_secs(10),
            "the daemon did not answer within 10 s"
        );
        assert!(
            daemon.child.try_wait().unwrap().is_none(),
            "the daemon exited at start"
        );
        send_ap(&hb, &mut seq);
        fig.good += 1;
        std::thread::sleep(Duration::from_millis(100));
    }

    let kernel0 = udp_rcvbuf_errors();
    let start = Instant::now();
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
    let mut boot_base = -BOOT_CLOCK_S;
    let mut next_sample = Instant::now();
    let mut rss_fd: Vec<(f64, u64, usize)> = Vec::new();
    let drop_vehicle_s = plan.drop_wall_s * plan.speed;
    let mut lap = 0u64;
    let mut flooded_cycle = u64::MAX;
    let mut dropped_cycle = u64::MAX;
    let mut rebooted_cycle = u64::MAX;
    let mut faulted_cycle = u64::MAX;
    'run: loop {
        for (i, (tb, msg)) in flight.messages.iter().enumerate() {
            let t = lap as f64 * loop_s + (tb - t0);
            if t >= plan.vehicle_s {
                break 'run;
            }
            let cycle = (t / CYCLE_S) as u64;
            let ct = t - cycle as f64 * CYCLE_S;
            if (DROP_AT..DROP_AT + drop_vehicle_s).contains(&ct) {
                if dropped_cycle != cycle {
                    dropped_cycle = cycle;
                    fig.drops += 1;
                }
                continue; // the radio is out: nothing arrives
            }
            if ct >= REBOOT_AT && rebooted_cycle != cycle {
                rebooted_cycle = cycle;
                fig.reboots += 1;
                boot_base = t - BOOT_CLOCK_S;
            }
            let due = start + Duration::from_secs_f64(t / plan.speed);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            clock.store(t.to_bits(), Ordering::Relaxed);
            let mut msg = msg.clone();
            restamp(&mut msg, t - boot_base, 1.7e9 + t);
            let faulty = (FAULT_ON..FAULT_OFF).contains(&ct);
            if faulty {
                if faulted_cycle != cycle {
                    faulted_cycle = cycle;
                    fig.faults += 1;
                }
                if let MavMessage::SERVO_OUTPUT_RAW(m) = &mut msg {
                    m.servo1_raw = 0;
                }
            }
            send_ap(&msg, &mut seq);
            fig.good += 1;
            if (FLOOD_FROM..FLOOD_TO).contains(&ct) {
                if flooded_cycle != cycle {
                    flooded_cycle = cycle;
                    fig.floods += 1;
                    // One NaN reading per flood.
                    let nan = MavMessage::ATTITUDE(ATTITUDE_DATA {
                        time_boot_ms: ((t - boot_base) * 1e3) as u32,
                        roll: f32::NAN,
                        ..Default::default()
                    });
                    send_ap(&nan, &mut seq);
                    fig.good += 1;
                    fig.nan += 1;
                }
                match i % 4 {
                    0 => {
                        // Damaged in transit: its sequence number is lost.
                        send(&bad_crc_frame(ap_header(seq), &msg));
                        seq = seq.wrapping_add(1);
                        fig.bad_crc += 1;
                    }
                    1 => {
                        send(&undecodable_frame(ap_header(seq)));
                        seq = seq.wrapping_add(1);
                        fig.undecodable += 1;
                    }
                    2 => {
                        // A burst of junk datagrams.
                        for _ in 0..8 {
                            let junk = rng.garbage();
                            // Random bytes can hold a valid frame, which is a
                            // frame to the daemon too (2 in the 24 h run).
                            fig.garbage_frames += foreign_frames(&junk);
                            send(&junk);
                            fig.garbage += 1;
                        }
                    }
                    _ => {
                        send(&encode(header(2, 1, 0), &msg));
                        fig.foreign += 1;
                    }
                }
            }
            if Instant::now() >= next_sample {
                next_sample += Duration::from_secs(1);
                assert!(
                    daemon.child.try_wait().unwrap().is_none(),
                    "the daemon exited at vehicle time {t:.0} s: {}",
                    std::fs::read_to_string(&log_path).unwrap_or_default()
                );
                rss_fd.push((t, rss_kb(pid), fd_count(pid)));
            }
        }
        lap += 1;
    }
    let last_t = f64::from_bits(clock.load(Ordering::Relaxed));
    rss_fd.push((last_t, rss_kb(pid), fd_count(pid)));
    fig.wall_s = start.elapsed().as_secs_f64();

    // The status reply comes after everything sent before the request (its
    // STATUSTEXT of the state is not one of the run's).
    let n_texts = heard.lock().unwrap().texts.len();
    let gcs = header(status_client::GCS_IDS.0, status_client::GCS_IDS.1, 0);
    let req = encode(gcs, &status_client::status_request((0, 191), 0));
    let _ = sock.send_to(&req, daemon_addr);
    fig.status_requests += 1;
    let t_req = Instant::now();
    let status = loop {
        if let Some(r) = heard.lock().unwrap().replies.last().cloned() {
            break r;
        }
        assert!(
            t_req.elapsed() < Duration::from_secs(3),
            "no status reply within 3 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    fig.kernel_drops = udp_rcvbuf_errors() - kernel0;
    let exit = daemon.terminate(Duration::from_secs(5));
    stop.store(true, Ordering::Relaxed);
    reader.join().unwrap();
    let log = std::fs::read_to_string(&log_path).unwrap();
    fig.panics = log.matches("panicked").count();

    // Memory and descriptors after the warm-up cycle.
    let after: Vec<&(f64, u64, usize)> = rss_fd.iter().filter(|s| s.0 >= CYCLE_S).collect();
    assert!(
        after.len() >= 2,
        "too few samples after warm-up: {rss_fd:?}"
    );
    fig.samples = after.len();
    fig.rss_start_kb = after[0].1;
    fig.rss_end_kb = after.last().unwrap().1;
    fig.rss_max_kb = rss_fd.iter().map(|s| s.1).max().unwrap();
    fig.fd_start = after[0].2;
    fig.fd_end = after.last().unwrap().2;
    fig.fd_min = after.iter().map(|s| s.2).min().unwrap();
    fig.fd_max = after.iter().map(|s| s.2).max().unwrap();

    let mut h = heard.lock().unwrap();
    h.texts.truncate(n_texts);
    fig.heard = h.count;
    let texts = &h.texts;
    let is_report = |s: &MavSeverity, t: &str| {
        *s == MavSeverity::MAV_SEVERITY_CRITICAL && body(t).starts_with("DAMAGE c1")
    };
    fig.reports = texts.iter().filter(|(_, s, t)| is_report(s, t)).count() as u64;
    fig.clears = texts
        .iter()
        .filter(|(_, _, t)| body(t) == "healthy again")
        .count() as u64;
    fig.stales = texts
        .iter()
        .filter(|(_, _, t)| body(t).starts_with("telemetry stale"))
        .count() as u64;

    println!("{}", fig.table(plan));
    println!("status at the end:\n{}", status.render());
    let cycles = (plan.vehicle_s / CYCLE_S).ceil() as u64;
    let first: Vec<String> = texts
        .iter()
        .take_while(|(t, _, _)| *t < CYCLE_S)
        .map(|(t, s, b)| format!("{t:.1} {s:?} {}", body(b)))
        .collect();
    println!("first cycle's STATUSTEXTs:\n  {}", first.join("\n  "));

    // Alive to the end, no panic, a clean stop.
    assert_eq!(fig.panics, 0, "the daemon panicked:\n{log}");
    assert!(
        exit.success(),
        "the daemon's exit on SIGTERM: {exit:?}\n{log}"
    );

    // Memory and descriptors flat.
    let growth = fig.rss_end_kb.saturating_sub(fig.rss_start_kb);
    assert!(
        growth <= plan.rss_growth_kb,
        "VmRSS grew by {growth} kB (bound {} kB): {rss_fd:?}",
        plan.rss_growth_kb
    );
    assert_eq!(
        (fig.fd_min, fig.fd_max),
        (fig.fd_start, fig.fd_start),
        "open FDs changed after warm-up: {rss_fd:?}"
    );

    // Every event of every cycle, seen as the state machine must see it.
    let cycle_texts = |c: u64, from: f64, to: f64| -> Vec<(MavSeverity, &str)> {
        let base = c as f64 * CYCLE_S;
        texts
            .iter()
            .filter(|(t, _, _)| (base + from..base + to).contains(t))
            .map(|(_, s, t)| (*s, body(t)))
            .collect()
    };
    for c in 0..cycles {
        if plan.vehicle_s - (c as f64) * CYCLE_S < CYCLE_S {
            break; // a partial last cycle is not judged event by event
        }
        let during = cycle_texts(c, FAULT_ON, FAULT_OFF);
        assert!(
            matches!(during.as_slice(), [(s, t)] if is_report(s, t)),
            "cycle {c}: one DAMAGE c1 report during the fault, got {during:?}"
        );
        let clear = cycle_texts(c, FAULT_OFF, FLOOD_FROM);
        assert_eq!(
            clear,
            [(MavSeverity::MAV_SEVERITY_NOTICE, "healthy again")],
            "cycle {c}: the clear"
        );
        // The stale notice is stamped with the vehicle clock of the last
        // message before the drop: just before DROP_AT.
        let flood = cycle_texts(c, FLOOD_FROM, DROP_AT - 1.0);
        assert!(flood.is_empty(), "cycle {c}: the flood said {flood:?}");
        let drop: Vec<&str> = cycle_texts(c, DROP_AT - 1.0, REBOOT_AT)
            .into_iter()
            .map(|x| x.1)
            .collect();
        assert_eq!(
            drop,
            [
                "telemetry stale (no telemetry)",
                "telemetry back, warming up",
                "healthy"
            ],
            "cycle {c}: the link drop"
        );
        let reboot: Vec<&str> = cycle_texts(c, REBOOT_AT, CYCLE_S)
            .into_iter()
            .map(|x| x.1)
            .collect();
        assert_eq!(
            reboot,
            ["warming up (0/100)", "healthy"],
            "cycle {c}: the reboot"
        );
    }
    assert_eq!(fig.reports, fig.faults, "every fault reported, once");
    assert_eq!(fig.clears, fig.faults, "every clear seen");
    assert_eq!(fig.stales, fig.drops, "every drop seen stale");

    // The counters add up.
    let st = &status.ints;
    let n = |k: &str| st[k] as u64;
    assert_eq!(n("st_state"), 1, "healthy at the end:\n{}", status.render());
    assert_eq!(n("st_corrupt"), fig.undecodable, "{}", status.render());
    // Lost from the autopilot's sequence: each bad-CRC and each undecodable
    // frame (both carry a sequence number the parser never hands on), and
    // nothing else unless the kernel dropped datagrams: a bad frame costs
    // only itself, no later good frame.
    let bad = fig.bad_crc + fig.undecodable;
    assert!(
        (bad..=bad + fig.kernel_drops).contains(&n("st_lost")),
        "a bad frame costs only itself: lost {} for {bad} bad frames, {} kernel drops",
        n("st_lost"),
        fig.kernel_drops
    );
    assert_eq!(n("st_nan"), fig.nan, "{}", status.render());
    // The clock goes back at each reboot and jumps forward over each drop
    // (the vehicle's clock ran on while nothing arrived).
    assert_eq!(
        n("st_clkrst"),
        fig.reboots + fig.drops,
        "{}",
        status.render()
    );
    // Foreign: the foreign frames sent, any the junk held by chance, and the
    // status request; fewer only if the kernel dropped datagrams.
    let foreign = fig.foreign + fig.garbage_frames + fig.status_requests;
    assert!(
        (foreign.saturating_sub(fig.kernel_drops)..=foreign).contains(&n("st_foreign")),
        "foreign {} for {} sent, {} formed by junk, {} status request(s), {} kernel drops",
        n("st_foreign"),
        fig.foreign,
        fig.garbage_frames,
        fig.status_requests,
        fig.kernel_drops
    );
    assert!(
        n("st_infer") > 0 && n("st_inf_err") == 0,
        "{}",
        status.render()
    );
    fig
}

/// Hours of vehicle time for the long run: UAVDIAG_SOAK_HOURS, default 24.
fn soak_hours() -> f64 {
    std::env::var("UAVDIAG_SOAK_HOURS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(24.0)
}

/// Vehicle time per wall second for the long run: UAVDIAG_SOAK_SPEED,
/// default 50.
fn soak_speed() -> f64 {
    std::env::var("UAVDIAG_SOAK_SPEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(50.0)
}

/// The CI run: 1.5 h of vehicle time (9 cycles) at 25×, about 3.6 min of
/// wall time. 25× and not 50×: the test build of the daemon is unoptimised
/// (`opt-level` 0 for uavdiag itself), and at 50× on a loaded 2-core
/// machine it skipped half its inferences and reported up to 50 s of
/// vehicle time late.
#[test]
fn soak_short() {
    soak(&Plan {
        vehicle_s: 1.5 * 3600.0,
        speed: 25.0,
        drop_wall_s: 4.0,
        rss_growth_kb: 1024,
    });
}

/// The long run (`scripts/soak.sh HOURS`): the target, 24 h of
/// vehicle time with at most 1 MB of RSS growth.
#[test]
#[ignore = "hours of wall time: scripts/soak.sh"]
fn soak_long() {
    let speed = soak_speed();
    soak(&Plan {
        vehicle_s: soak_hours() * 3600.0,
        speed,
        // 125 s of vehicle time at 50×: more than the stale timeout (1 s of
        // wall time), less than the cycle's room after the drop.
        drop_wall_s: (125.0 / speed).max(1.5),
        rss_growth_kb: 1024,
    });
}
