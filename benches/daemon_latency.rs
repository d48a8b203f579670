//! Telemetry-in → message-out latency of `uavdiag run` (the real binary) at
//! 10 and 50 Hz, with its CPU use: a simulated flight streamed in real time
//! over TCP on loopback (we play the autopilot), once per engine and rate.
//!
//! `cargo bench --bench daemon_latency` (UAVDIAG_BENCH_SECONDS, default 30,
//! sets the measured part of each session, after the window has filled).
//!
//! Latency of a tick: from writing the telemetry message that completes it
//! to receiving the daemon's `diag_cls` NAMED_VALUE_INT for it. A tick at t
//! is made once every group (PWM, attitude, gyro, accel) has a sample at or
//! after t (`telemetry::resample`), so the message that completes it is the
//! first one after which the resampler emits it; the bench finds it by
//! running the same pipeline and diagnostician on the same messages. The
//! daemon stamps its `diag_*` values with the vehicle time of the tick they
//! are the diagnosis of (`time_boot_ms`), and sends them as each diagnosis
//! is made when `report.named_value_hz` equals the tick rate, as set here:
//! the stamp says which tick a message answers. A tick counts from the
//! second inference of the window on (the first builds the streaming state
//! from the whole window); a tick whose inference was skipped (engine busy)
//! has no answer and is not counted. The bench fails (exit 1) if fewer
//! than 20 ticks, or a quarter of those that wanted an inference, were
//! answered, or if an answer came before its tick was complete.
//!
//! The models are the paper's shape with random weights (latency does not
//! depend on what they say).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use uavdiag::daemon::config::Config;
use uavdiag::daemon::telemetry_pipeline;
use uavdiag::diagnosis::status::StatusReport;
use uavdiag::diagnosis::Diagnostician;
use uavdiag::model::TemporalPadding;
use uavdiag::sim::{fly, Profile, SimConfig, StreamRates};
use uavdiag::telemetry::arming::heartbeat_armed;
use uavdiag::telemetry::window::WINDOW_LEN;

mod common;
use common::host::loadavg;
use common::{bench_seconds, cpu_s, model_line, write_model, Daemon};

/// Fewest ticks a row may rest on, and the smallest share of the ticks
/// that wanted an inference that must have been answered.
const MIN_TICKS: usize = 20;
const MIN_SHARE: f64 = 0.25;

struct Setup {
    engine: &'static str,
    padding: TemporalPadding,
    model: &'static str,
    rate_hz: f64,
}

struct Row {
    setup: Setup,
    /// Ticks that wanted an inference (after the first of the window) and
    /// ticks answered, with their latencies (ms, sorted).
    expected: usize,
    latencies_ms: Vec<f64>,
    cpu_percent: f64,
    status: StatusReport,
}

/// What the daemon is told: everything from the file, the link from the
/// command line.
fn config_text(setup: &Setup, model: &Path) -> String {
    format!(
        "[link]\nsystem_id = 1\n\n\
         [telemetry]\nrate_hz = {rate}\n# The simulated autopilot streams at fixed rates.\nrequest_streams = false\n\n\
         [model]\npath = \"{path}\"\nengine = \"{engine}\"\n\n\
         [report]\n# One report per diagnosis.\nnamed_value_hz = {rate}\n",
        rate = setup.rate_hz,
        path = model.display(),
        engine = setup.engine,
    )
}

fn ms(t_s: f64) -> u32 {
    (t_s * 1e3).round() as u32
}

/// The ticks that want an inference, as the daemon makes them from
/// `messages`: (index of the message that completes the tick, its stamp in
/// ms, whether it is the first inference of its window run).
fn expected_ticks(cfg: &Config, messages: &[(f64, MavMessage)]) -> Vec<(usize, u32, bool)> {
    let mut pipeline = telemetry_pipeline(cfg).unwrap();
    let mut diag = Diagnostician::new(WINDOW_LEN, cfg.decision.clone());
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut out = Vec::new();
    for (i, (_, msg)) in messages.iter().enumerate() {
        if let MavMessage::HEARTBEAT(hb) = msg {
            diag.set_armed(heartbeat_armed(hb));
        }
        pipeline.push(&header, msg);
        while let Some(tick) = pipeline.poll() {
            if let Some(req) = diag.tick(&tick).infer {
                out.push((i, ms(tick.t_s), req.index == WINDOW_LEN as u64));
            }
        }
    }
    out
}

fn session(uavdiag: &Path, dir: &Path, setup: Setup, seconds: f64) -> Result<Row, String> {
    let name = format!("{}-{:?}-{}hz", setup.engine, setup.padding, setup.rate_hz);
    let model = dir.join(format!("{name}.safetensors"));
    write_model(&model, setup.padding, setup.rate_hz);
    let text = config_text(&setup, &model);
    let cfg_path = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg_path, &text).unwrap();
    let cfg = Config::parse(&text, &cfg_path).map_err(|e| e.to_string())?;

    // Streams at twice the tick rate (what the daemon would ask for), the
    // window's fill on top of the measured part.
    let rate = setup.rate_hz;
    let warmup_s = (WINDOW_LEN + 2) as f64 / rate + 1.0;
    let flight = fly(SimConfig {
        seed: 5,
        duration_s: warmup_s + seconds,
        profile: Profile::Mixed,
        takeoff: false,
        landing: false,
        truth_every: 0,
        rates: StreamRates {
            attitude_hz: 2.0 * rate,
            servo_output_raw_hz: 2.0 * rate,
            raw_imu_hz: 2.0 * rate,
            scaled_imu_hz: 0.0,
            ..StreamRates::default()
        },
        ..SimConfig::default()
    })
    .map_err(|e| e.to_string())?;
    let ticks = expected_ticks(&cfg, &flight.messages);
    let first_inference = ticks.first().map(|t| t.0);

    let mut daemon = Daemon::start(uavdiag, &["--config", cfg_path.to_str().unwrap()]);
    let t0 = flight.messages.first().map_or(0.0, |m| m.0);
    let start = Instant::now();
    let mut written = Vec::with_capacity(flight.messages.len());
    let mut cpu_from = None;
    for (i, (t, msg)) in flight.messages.iter().enumerate() {
        let due = start + Duration::from_secs_f64(t - t0);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        if Some(i) == first_inference {
            cpu_from = Some((Instant::now(), cpu_s(daemon.pid)));
        }
        written.push(Instant::now());
        if !daemon.send(msg) {
            break;
        }
    }
    let (from, cpu0) = cpu_from.unwrap_or((start, 0.0));
    let cpu_percent = 100.0 * (cpu_s(daemon.pid) - cpu0) / from.elapsed().as_secs_f64();
    // Time for the last answers.
    std::thread::sleep(Duration::from_millis(300));
    let status = daemon.status();
    let (log, heard) = daemon.stop();

    // First arrival of each stamp.
    let mut answered: HashMap<u32, Instant> = HashMap::new();
    for (at, m) in &heard {
        if let MavMessage::NAMED_VALUE_INT(v) = m {
            if v.name.to_str().is_ok_and(|n| n == "diag_cls") {
                answered.entry(v.time_boot_ms).or_insert(*at);
            }
        }
    }
    let counted: Vec<_> = ticks
        .iter()
        .filter(|&&(i, _, first)| !first && i < written.len())
        .collect();
    let mut latencies_ms = Vec::with_capacity(counted.len());
    let mut premature = 0;
    for &&(i, stamp, _) in &counted {
        if let Some(got) = answered.get(&stamp) {
            match got.checked_duration_since(written[i]) {
                Some(d) => latencies_ms.push(d.as_secs_f64() * 1e3),
                None => premature += 1,
            }
        }
    }
    latencies_ms.sort_by(f64::total_cmp);
    let expected = counted.len();
    let n = latencies_ms.len();
    if premature > 0 {
        return Err(format!(
            "{name}: {premature} ticks answered before the message that completes them was              written: the diag_* stamps are not the ticks' vehicle times (an older uavdiag?)"
        ));
    }
    if n < MIN_TICKS || (n as f64) < MIN_SHARE * expected as f64 {
        return Err(format!(
            "{name}: only {n} of {expected} ticks answered (need {MIN_TICKS} and {:.0} %); \
             {} messages heard, {} diag_cls stamps; the daemon's log:\n{log}",
            100.0 * MIN_SHARE,
            heard.len(),
            answered.len(),
        ));
    }
    if let Some(l) = model_line(&log) {
        println!("  {l}");
    }
    Ok(Row {
        setup,
        expected,
        latencies_ms,
        cpu_percent,
        status,
    })
}

/// Nearest-rank quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

fn main() {
    let seconds = bench_seconds();
    let built = PathBuf::from(env!("CARGO_BIN_EXE_uavdiag"));
    let dir = std::env::temp_dir().join(format!("uavdiag-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Every session runs this copy: a build into the same target directory
    // meanwhile cannot swap the binary between sessions.
    let uavdiag = dir.join("uavdiag");
    std::fs::copy(&built, &uavdiag).unwrap();
    let load_before = loadavg();
    println!(
        "uavdiag run, {seconds:.0} s measured per session after the window fills \
         (simulated flight over TCP on loopback, real time), {}",
        built.display()
    );
    let mut rows = Vec::new();
    for rate_hz in [10.0, 50.0] {
        for (engine, padding, model) in [
            ("streaming", TemporalPadding::Valid, "valid padding"),
            ("full", TemporalPadding::Valid, "valid padding"),
            ("full", TemporalPadding::Same, "paper (same padding)"),
        ] {
            let setup = Setup {
                engine,
                padding,
                model,
                rate_hz,
            };
            match session(&uavdiag, &dir, setup, seconds) {
                Ok(r) => rows.push(r),
                Err(e) => {
                    eprintln!("daemon_latency: FAILED: {e}");
                    let _ = std::fs::remove_dir_all(&dir);
                    std::process::exit(1);
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "load average (1, 5, 15 min): {load_before} before, {} after",
        loadavg()
    );
    println!(
        "{:<10} {:<21} {:>5} {:>9} {:>8} {:>8} {:>8} {:>6} {:>8} {:>8} {:>7}",
        "engine",
        "model",
        "Hz",
        "ticks",
        "lat med",
        "lat p99",
        "lat max",
        "CPU %",
        "inf med",
        "inf p99",
        "skipped"
    );
    for r in &rows {
        let l = &r.latencies_ms;
        let ms = |k: &str| {
            r.status
                .floats
                .get(k)
                .map_or("-".into(), |v| format!("{v:.3}"))
        };
        println!(
            "{:<10} {:<21} {:>5} {:>9} {:>8.2} {:>8.2} {:>8.2} {:>6.1} {:>8} {:>8} {:>7}",
            r.setup.engine,
            r.setup.model,
            r.setup.rate_hz,
            format!("{}/{}", l.len(), r.expected),
            quantile(l, 0.5),
            quantile(l, 0.99),
            l[l.len() - 1],
            r.cpu_percent,
            ms("st_inf_med"),
            ms("st_inf_p99"),
            r.status
                .ints
                .get("st_skipped")
                .map_or("-".into(), |v| v.to_string()),
        );
    }
    println!(
        "latency: ms from writing the telemetry message that completes a tick to receiving \
         its diag_cls; ticks: answered / wanting an inference; CPU: the daemon's user+system \
         time over wall time from the first inference on; inf: the daemon's own inference \
         time (status reply, whole session), ms"
    );
}
