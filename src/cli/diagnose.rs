//! `uavdiag diagnose FILE`: the daemon's diagnosis run offline on a log.
//!
//! The log goes through the telemetry import (the daemon's own extractor and
//! resampler), optionally gets sensor faults injected into the imported
//! series (so a user can see a fault found in their own flight), and then
//! every tick goes through the same [`Diagnostician`] as live — window,
//! Decider, disarmed, warmup — with the model run at every full window. The
//! output is a timeline, one line per change of diagnosis, and optionally a
//! PNG of it.
//!
//! A flight recorded by `uavdiag record` can be scored against the SIM_
//! faults it flew (`--recorded-faults`, `autopilot::fault_score`).
//!
//! Arming: in a .tlog the autopilot's HEARTBEATs say when the vehicle was
//! armed, and disarmed stretches are IDLE as they are live. DataFlash logs
//! carry no HEARTBEAT: every tick is diagnosed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use crate::autopilot::fault_score;
use crate::autopilot::sidecar::{self, Sidecar};
use crate::classes::FaultClass;
use crate::cli::inspect::ImportArgs;
use crate::daemon::config::{Config, DecisionConfig, EngineChoice};
use crate::diagnosis::decide::{State, StateChange};
use crate::diagnosis::Diagnostician;
use crate::faults::{self, FaultSpec};
use crate::logs::import::{import_file, ImportConfig, ImportReport, Segment};
use crate::model::Engine;
use crate::plot::{plot_timeline, ShadedSpan, TimelineEntry};
use crate::series::FlightSeries;
use crate::telemetry::resample::Tick;
use crate::telemetry::window::WINDOW_LEN;

/// Arguments of `uavdiag diagnose`.
#[derive(Debug, Clone, clap::Args)]
pub struct DiagnoseArgs {
    /// A .tlog, DataFlash .bin or DataFlash text .log.
    pub file: PathBuf,
    /// Weights file (default: model.path of --config, else models/stdgcn.safetensors).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// A daemon config file: its [decision] settings, and its [telemetry]
    /// gyro_source, rate_hz and max_gap_s unless given below.
    #[arg(long, short, value_name = "PATH")]
    pub config: Option<PathBuf>,
    /// Also draw the timeline as PNG.
    #[arg(long, value_name = "OUT")]
    pub png: Option<PathBuf>,
    /// Also write the timeline as JSON (every change, and the totals).
    #[arg(long, value_name = "OUT")]
    pub json: Option<PathBuf>,
    /// How the model runs (model.engine of --config, else auto).
    #[arg(long, value_name = "ENGINE")]
    pub engine: Option<EngineChoice>,
    /// Vehicle profile from `uavdiag calibrate` (default: vehicle.profile
    /// of --config, else none).
    #[arg(long, value_name = "PROFILE.toml")]
    pub vehicle: Option<PathBuf>,
    /// Inject a fault into the imported series, seconds from its first tick
    /// (repeatable): VAR:KIND@S[+D][*K], e.g. roll_rate:drift@30+20.
    #[arg(long = "fault", value_name = "VAR:KIND@S[+D]")]
    pub faults: Vec<FaultSpec>,
    /// Score the diagnosis against the SIM_ faults `uavdiag record` set in
    /// this flight (read from the .json beside the .tlog).
    #[arg(long)]
    pub recorded_faults: bool,
    /// Diagnose disarmed stretches too (the daemon does not).
    #[arg(long)]
    pub ignore_arming: bool,
    #[command(flatten)]
    pub import: ImportArgs,
}

/// One tick of a log as the diagnosis sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogTick {
    pub tick: Tick,
    /// The vehicle's arming state when the tick was made, if known.
    pub armed: Option<bool>,
}

/// What the diagnosis of a log found.
#[derive(Debug, Clone, Default)]
pub struct Diagnosis {
    /// The first state, then every change, in order.
    pub changes: Vec<StateChange>,
    /// The tick (index into the log's series) of each change: its time in
    /// the log is `tick / rate`, the clock `--fault` counts on (the vehicle
    /// clock may jump or restart within a log).
    pub change_ticks: Vec<usize>,
    /// One entry per tick (for the timeline PNG); ticks without a diagnosis
    /// (warmup, idle) show as healthy with confidence 0.
    pub entries: Vec<TimelineEntry>,
    pub ticks: usize,
    pub inferences: u64,
    pub inference_errors: u64,
    /// Ticks per published state name.
    pub ticks_in: std::collections::BTreeMap<&'static str, u64>,
}

/// Runs the daemon's per-tick logic and the model over `ticks`.
pub fn diagnose_ticks(
    ticks: impl IntoIterator<Item = LogTick>,
    engine: &mut Engine,
    decision: DecisionConfig,
) -> Diagnosis {
    let mut d = Diagnostician::new(engine.window(), decision);
    let mut out = Diagnosis::default();
    let mut window = Vec::with_capacity(engine.window());
    let mut first = true;
    for lt in ticks {
        let t_s = lt.tick.t_s;
        if first {
            out.change_ticks.push(0);
            out.changes.push(StateChange {
                from: d.state().clone(),
                to: d.state().clone(),
                t_s,
            });
            first = false;
        }
        let mut changes = Vec::new();
        if let Some(armed) = lt.armed {
            // Announced at this tick (the Diagnostician's clock is the last tick's).
            changes.extend(d.set_armed(armed).map(|c| StateChange { t_s, ..c }));
        }
        let step = d.tick(&lt.tick);
        changes.extend(step.change);
        let mut confidence = 0.0;
        if let Some(request) = step.infer {
            let input = d.engine_input(&request, &mut window);
            match engine.infer(&input) {
                Ok(inf) => {
                    out.inferences += 1;
                    changes.extend(d.inference(&request, &inf));
                    confidence = match d.state() {
                        State::Fault { confidence, .. } => *confidence,
                        _ => inf.class_probs[FaultClass::Healthy.index()],
                    };
                }
                Err(e) => {
                    out.inference_errors += 1;
                    tracing::warn!("inference at {t_s:.2} s failed: {e}");
                }
            }
        }
        let (class, var) = match d.state() {
            State::Fault { class, var, .. } => (*class, Some(*var)),
            State::Healthy => (FaultClass::Healthy, None),
            _ => {
                confidence = 0.0;
                (FaultClass::Healthy, None)
            }
        };
        out.entries.push(TimelineEntry {
            t_s,
            class,
            var,
            confidence,
        });
        *out.ticks_in.entry(d.state().name()).or_default() += 1;
        out.change_ticks
            .extend(std::iter::repeat_n(out.ticks, changes.len()));
        out.changes.extend(changes);
        out.ticks += 1;
    }
    out
}

/// The vehicle time of each tick of `series`, on the clock of its segment
/// (a clock reset starts a new one).
pub fn tick_times(series: &FlightSeries, segments: &[Segment]) -> Vec<f64> {
    let dt = 1.0 / series.rate_hz;
    let mut t: Vec<f64> = (0..series.len()).map(|i| series.time_of(i)).collect();
    for s in segments {
        for k in 0..s.len {
            if let Some(x) = t.get_mut(s.first + k) {
                *x = s.t0_s + k as f64 * dt;
            }
        }
    }
    t
}

/// The import settings: the daemon's (the config file's telemetry and
/// autopilot component, mapped as live), then the command line.
fn import_config(cfg: &Config, a: &ImportArgs) -> ImportConfig {
    let (extract, resample) = cfg
        .telemetry
        .pipeline_settings(cfg.link.autopilot_component);
    let mut c = ImportConfig {
        extract,
        resample,
        ..ImportConfig::default()
    };
    let given = a.config();
    if a.gyro.is_some() {
        c.extract.gyro_source = given.extract.gyro_source;
    }
    if a.sysid.is_some() || a.compid.is_some() {
        c.extract.system_id = given.extract.system_id;
        c.extract.component_id = given.extract.component_id;
    }
    if a.rate.is_some() {
        c.resample.rate_hz = given.resample.rate_hz;
    }
    if a.max_gap.is_some() {
        c.resample.max_gap_s = given.resample.max_gap_s;
    }
    if a.max_jump.is_some() {
        c.resample.max_jump_s = given.resample.max_jump_s;
    }
    c.dataflash = given.dataflash;
    c
}

fn state_columns(s: &State) -> (String, String, String, String) {
    let dash = || "-".to_string();
    match s {
        State::Warmup { .. } => ("warmup".into(), dash(), dash(), dash()),
        State::Healthy => ("healthy".into(), "healthy".into(), dash(), dash()),
        State::Fault {
            class,
            var,
            confidence,
        } => (
            "FAULT".into(),
            class.name().into(),
            var.name().into(),
            format!("{:.0}%", (confidence * 100.0).clamp(0.0, 100.0)),
        ),
        State::Stale { reason } => ("stale".into(), dash(), reason.clone(), dash()),
        State::Idle => ("idle".into(), "(disarmed)".into(), dash(), dash()),
    }
}

/// One state as JSON: `{"state", "class", "variable", "confidence"}` (the
/// last three null where they do not apply).
fn state_json(s: &State) -> serde_json::Value {
    use serde_json::json;
    match s {
        State::Warmup { .. } => json!({"state": "warmup"}),
        State::Healthy => json!({"state": "healthy", "class": "healthy"}),
        State::Fault {
            class,
            var,
            confidence,
        } => json!({
            "state": "fault",
            "class": class.name(),
            "variable": var.name(),
            "confidence": confidence,
        }),
        State::Stale { reason } => json!({"state": "stale", "reason": reason}),
        State::Idle => json!({"state": "idle"}),
    }
}

/// The timeline as JSON: every change with vehicle and log time, and the
/// totals the text prints.
pub fn timeline_json(d: &Diagnosis, rate_hz: f64) -> serde_json::Value {
    let changes: Vec<serde_json::Value> = d
        .changes
        .iter()
        .zip(&d.change_ticks)
        .map(|(c, tick)| {
            let mut v = state_json(&c.to);
            v["vehicle_s"] = c.t_s.into();
            v["log_s"] = (*tick as f64 / rate_hz).into();
            v["tick"] = (*tick).into();
            v
        })
        .collect();
    let seconds: serde_json::Map<String, serde_json::Value> = d
        .ticks_in
        .iter()
        .map(|(k, n)| (k.to_string(), (*n as f64 / rate_hz).into()))
        .collect();
    serde_json::json!({
        "rate_hz": rate_hz,
        "ticks": d.ticks,
        "inferences": d.inferences,
        "inference_errors": d.inference_errors,
        "fault_reports": d.changes.iter().filter(|c| c.to.is_fault()).count(),
        "seconds_in": seconds,
        "changes": changes,
    })
}

/// The timeline as text: one line per change, at its vehicle time and at
/// its time in the log (seconds from the first tick, as `--fault` counts).
pub fn render_timeline(d: &Diagnosis, rate_hz: f64) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{:>10} {:>9}  {:<8} {:<10} {:<10} {:>5}",
        "vehicle_s", "log_s", "state", "class", "variable", "conf"
    );
    for (c, tick) in d.changes.iter().zip(&d.change_ticks) {
        let (state, class, var, conf) = state_columns(&c.to);
        let _ = writeln!(
            o,
            "{:>10.2} {:>9.2}  {state:<8} {class:<10} {var:<10} {conf:>5}",
            c.t_s,
            *tick as f64 / rate_hz,
        );
    }
    let dt = 1.0 / rate_hz;
    let parts: Vec<String> = d
        .ticks_in
        .iter()
        .map(|(k, n)| format!("{k} {:.1} s", *n as f64 * dt))
        .collect();
    let faults = d.changes.iter().filter(|c| c.to.is_fault()).count();
    let _ = writeln!(
        o,
        "{} ticks ({}), {} inferences{}, {faults} fault report(s)",
        d.ticks,
        parts.join(", "),
        d.inferences,
        if d.inference_errors > 0 {
            format!(", {} failed", d.inference_errors)
        } else {
            String::new()
        }
    );
    o
}

/// `uavdiag diagnose`.
pub fn run_cli(args: DiagnoseArgs) -> anyhow::Result<()> {
    let cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let model = args.model.clone().unwrap_or_else(|| cfg.model.path.clone());
    let icfg = import_config(&cfg, &args.import);
    let vehicle = args.vehicle.clone().or_else(|| cfg.vehicle.profile.clone());
    let mut engine = Engine::load_for(
        &model,
        args.engine.unwrap_or(cfg.model.engine),
        vehicle.as_deref(),
    )?;
    engine
        .check(&model, icfg.resample.rate_hz, WINDOW_LEN)
        .map_err(|e| {
            anyhow::anyhow!("{e} (the tick rate here is --rate or telemetry.rate_hz of --config)")
        })?;
    let (mut series, report) = import_file(&args.file, &icfg)?;
    let times = tick_times(&series, &report.segments);
    let arming = if args.ignore_arming {
        None
    } else {
        report.armed.clone()
    };
    let mut spans = Vec::new();
    for spec in &args.faults {
        faults::inject(&mut series, spec).with_context(|| format!("--fault {spec}"))?;
        let t_last = series.time_of(series.len() - 1);
        spans.push(ShadedSpan {
            var: Some(spec.var),
            start_s: series.t0_s + spec.onset_s,
            end_s: (series.t0_s + spec.end_s()).min(t_last),
            label: spec.to_string(),
        });
    }
    say(&header(
        &report,
        &series,
        &model,
        &engine,
        &args,
        arming.is_some(),
    ))?;

    let ticks = (0..series.len()).map(|i| LogTick {
        tick: Tick {
            t_s: times[i],
            sample: series.samples[i],
            valid: series.valid[i],
        },
        armed: arming.as_ref().and_then(|a| a[i]),
    });
    let d = diagnose_ticks(ticks, &mut engine, cfg.decision.clone());
    say(&render_timeline(&d, series.rate_hz))?;
    if args.recorded_faults {
        let flight = Sidecar::read(&sidecar::path_of(&args.file))
            .context("--recorded-faults: the flight's record")?;
        say(&fault_score::render(&fault_score::score(
            &d.changes,
            &flight,
            fault_score::MEMORY_S,
        )?))?;
    }
    if let Some(json) = &args.json {
        let text = serde_json::to_string_pretty(&timeline_json(&d, series.rate_hz))?;
        std::fs::write(json, text + "\n").with_context(|| format!("--json {}", json.display()))?;
        say(&format!("json:     {}\n", json.display()))?;
    }
    if let Some(png) = &args.png {
        if d.entries.is_empty() {
            bail!("--png {}: the log made no tick to plot", png.display());
        }
        // The plot's clock is the series' (continuous across clock resets).
        let mut entries = d.entries.clone();
        for (i, e) in entries.iter_mut().enumerate() {
            e.t_s = series.time_of(i);
        }
        plot_timeline(&series, &entries, &spans, png)
            .with_context(|| format!("--png {}", png.display()))?;
        say(&format!("timeline: {}\n", png.display()))?;
    }
    Ok(())
}

/// Writes to stdout; a closed pipe (`| head`) is not an error worth a panic.
fn say(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

fn header(
    r: &ImportReport,
    s: &FlightSeries,
    model: &Path,
    engine: &Engine,
    args: &DiagnoseArgs,
    arming: bool,
) -> String {
    let mut o = String::new();
    let valid = s.valid.iter().filter(|v| **v).count();
    let _ = writeln!(o, "file:     {} ({})", r.source, r.format);
    let _ = writeln!(
        o,
        "series:   {} ticks at {} Hz ({:.1} s), {valid} valid, {} segment(s)",
        s.len(),
        s.rate_hz,
        s.duration_s(),
        r.segments.len()
    );
    // DataFlash logs name their IMU instance instead (no MAVLink extract).
    if let Some(x) = &r.extract {
        let src = crate::cli::inspect::gyro_source_text(r.config.extract.gyro_source, x);
        let _ = writeln!(o, "gyro:     {src}");
    }
    let _ = writeln!(
        o,
        "model:    {} ({}, {} samples)",
        model.display(),
        engine.name(),
        engine.window()
    );
    let arming = if args.ignore_arming {
        "ignored (--ignore-arming): every tick diagnosed"
    } else if arming {
        "from the log (HEARTBEAT, or DataFlash EV/ARM records): disarmed stretches are idle"
    } else {
        "unknown (no HEARTBEAT or arming record): every tick diagnosed"
    };
    let _ = writeln!(o, "arming:   {arming}");
    for f in &args.faults {
        let _ = writeln!(o, "injected: {f} (seconds from the first tick)");
    }
    o
}
