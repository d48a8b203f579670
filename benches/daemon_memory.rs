//! Resident memory of `uavdiag run` (the real binary) over a loopback
//! session: a simulated flight streamed in real time over TCP while the
//! daemon diagnoses it, once per engine. Prints peak (VmHWM) and current
//! (VmRSS) resident memory and the daemon's CPU use, read from
//! /proc/PID/status and /proc/PID/stat; the target is ≤ 40 MB.
//!
//! `cargo bench --bench daemon_memory` (UAVDIAG_BENCH_SECONDS, default 30,
//! sets the session length). The models are the paper's shape with random
//! weights: memory does not depend on what the weights say.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use uavdiag::diagnosis::status::StatusReport;
use uavdiag::model::TemporalPadding;
use uavdiag::sim::{fly, Profile, SimConfig};

mod common;
use common::{bench_seconds, cpu_s, model_line, write_model, Daemon};

const TARGET_MB: f64 = 40.0;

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

struct Row {
    engine: String,
    model: &'static str,
    hwm_mb: f64,
    rss_mb: f64,
    cpu_percent: f64,
    messages_back: usize,
    status: StatusReport,
    log: String,
}

fn session(uavdiag: &Path, model: &Path, engine: &str, seconds: f64, label: &'static str) -> Row {
    let mut daemon = Daemon::start(
        uavdiag,
        &["--model", model.to_str().unwrap(), "--engine", engine],
    );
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
    let cpu0 = cpu_s(daemon.pid);
    for (t, msg) in &flight.messages {
        let due = start + Duration::from_secs_f64(t - t0);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        if !daemon.send(msg) {
            break;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = cpu_s(daemon.pid) - cpu0;
    let status = daemon.status();
    let (hwm_mb, rss_mb) = memory_mb(daemon.pid);
    let (log, heard) = daemon.stop();
    Row {
        engine: engine.to_string(),
        model: label,
        hwm_mb,
        rss_mb,
        cpu_percent: 100.0 * cpu / wall,
        messages_back: heard.len(),
        status,
        log,
    }
}

fn main() {
    let seconds = bench_seconds();
    let uavdiag = PathBuf::from(env!("CARGO_BIN_EXE_uavdiag"));
    let dir = std::env::temp_dir().join(format!("uavdiag-memory-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let same = dir.join("same.safetensors");
    let valid = dir.join("valid.safetensors");
    write_model(&same, TemporalPadding::Same, 10.0);
    write_model(&valid, TemporalPadding::Valid, 10.0);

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
        if let Some(l) = model_line(&r.log) {
            println!("           {l}");
        }
        if r.messages_back == 0 {
            println!(
                "           (the daemon sent nothing: its log follows)\n{}",
                r.log
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
