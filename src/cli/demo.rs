//! `uavdiag demo` on the command line: the real daemon
//! ([`crate::daemon::run`], the built-in configuration — the defaults of
//! `config/uavdiag.toml` — on a free loopback port) against the simulated
//! vehicle, as [`run_demo`] plays it.
//!
//! The exit status says whether the system worked (vehicle, daemon, link);
//! a missed or wrong diagnosis is printed, not turned into a failure, unless
//! `--strict` asks for that.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::autopilot::demo::run_autopilot_demo;
use crate::daemon;
use crate::daemon::config::Config;
use crate::faults::FaultSpec;
use crate::model::{Diagnoser, ModelMeta};
use crate::vehicle::demo::{run_demo, DemoPlan, DemoReport};
use crate::vehicle::demo_score;

/// Slack on top of the daemon's window and clearing time in which it may
/// still report a fault that has ended (link, debounce).
const MEMORY_SLACK_S: f64 = 3.0;
/// The fastest the demo is offered at: beyond it the daemon's inference
/// (one whole window per tick) skips most ticks on a small CPU.
const MAX_SPEED: f64 = 50.0;
/// SITL's speed-up when --speed is not given with --autopilot.
const SITL_SPEED: f64 = 5.0;

/// `uavdiag demo` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Weights file of the daemon's model (`uavdiag train` makes one).
    #[arg(long, value_name = "PATH", default_value = "models/stdgcn.safetensors")]
    pub model: PathBuf,
    /// Seed of the simulated flight (airframe, wind, pilot, mission, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Faults to inject instead of the standard sequence:
    /// VAR:KIND@SECONDS[+DURATION][*MAGNITUDE], SECONDS from the start of the
    /// flight; comma-separated or repeated, e.g. roll_rate:damage@60+30.
    #[arg(long, value_name = "SPEC", value_delimiter = ',')]
    pub faults: Vec<FaultSpec>,
    /// Vehicle time per wall-clock time (default 10: the 450 s flight takes
    /// about 45 s; at most 50). With --autopilot, SITL's speed-up (default
    /// 5, which a 2-core machine keeps up with).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Length of the flight, take-off to landing (s). Shorter than 450 s,
    /// the standard sequence keeps the faults that fit.
    #[arg(long, value_name = "SECONDS", default_value_t = demo_score::FLIGHT_S)]
    pub duration: f64,
    /// Exit with an error unless every fault is diagnosed with the right
    /// class and there is no false alarm.
    #[arg(long)]
    pub strict: bool,
    /// Fly a real autopilot instead of the built-in vehicle: an ArduCopter
    /// SITL binary (`copter.parm` beside it), e.g. ../shared/sitl/arducopter.
    /// Gyro/accelerometer biases and gyro scales go in through its SIM_
    /// parameters, the other faults into the telemetry fields.
    #[arg(long, value_name = "PATH")]
    pub autopilot: Option<PathBuf>,
    /// A daemon config file whose [decision] settings the demo's daemon
    /// uses (thresholds, debounce, hysteresis); its link and model are the
    /// demo's own.
    #[arg(long, short, value_name = "PATH")]
    pub config: Option<PathBuf>,
}

/// What the demo runs: the plan and the daemon's configuration (its
/// `link.url` is filled in by [`run_demo`]'s port).
#[derive(Debug, Clone)]
pub struct Prepared {
    pub plan: DemoPlan,
    pub daemon: Config,
    pub model: ModelMeta,
}

fn no_model_help(path: &Path) -> String {
    format!(
        "the demo's daemon needs a trained model and {} does not exist. Train one with\n  \
         cargo run --release -- train --out {}\n\
         (the shipped recipe), or a smaller throwaway for a first look (it diagnoses \
         poorly; 31 min measured on two busy cores):\n  \
         cargo run --release -- train --flights 6 --duration 120 --epochs 2 --quiet --out /tmp/demo.safetensors\n  \
         cargo run --release -- demo --model /tmp/demo.safetensors",
        path.display(),
        path.display()
    )
}

/// Checks the arguments and the model and builds the plan and the daemon's
/// configuration, as `uavdiag demo` runs them.
pub fn prepare(args: &DemoArgs) -> anyhow::Result<Prepared> {
    let speed = args.speed.unwrap_or(if args.autopilot.is_some() {
        SITL_SPEED
    } else {
        10.0
    });
    if !(speed.is_finite() && speed > 0.0 && speed <= MAX_SPEED) {
        anyhow::bail!(
            "--speed {speed}: must be more than 0 and at most {MAX_SPEED} (vehicle seconds per wall-clock second)"
        );
    }
    if let Some(p) = &args.autopilot {
        crate::autopilot::sitl::locate(p).context("--autopilot")?;
    }
    if !(args.duration.is_finite() && (30.0..=3600.0).contains(&args.duration)) {
        anyhow::bail!("--duration {}: must be 30..3600 s", args.duration);
    }
    if !args.model.exists() {
        anyhow::bail!(no_model_help(&args.model));
    }
    let model = Diagnoser::load(&args.model)
        .with_context(|| {
            format!(
                "loading the model {} (train a new one with `uavdiag train`)",
                args.model.display()
            )
        })?
        .meta()
        .clone();
    let faults = if args.faults.is_empty() {
        let s = demo_score::schedule_for(args.duration);
        if s.is_empty() {
            anyhow::bail!(
                "--duration {} s leaves no room for the standard faults (the first runs {:.0}–{:.0} s \
                 and needs {:.0} s of healthy flight after it: at least {:.0} s); give a longer \
                 --duration or your own --faults",
                args.duration,
                demo_score::FIRST_ONSET_S,
                demo_score::FIRST_ONSET_S + demo_score::FAULT_S,
                demo_score::HEALTHY_S,
                demo_score::shortest_flight_s()
            );
        }
        s
    } else {
        args.faults.clone()
    };
    for f in &faults {
        f.validate().map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
        if f.onset_s >= args.duration {
            anyhow::bail!(
                "--faults {f}: the onset is after the end of the {} s flight (--duration)",
                args.duration
            );
        }
    }
    let mut cfg = Config::default();
    if let Some(p) = &args.config {
        cfg.decision = Config::load(p)?.decision;
    }
    cfg.model.path = args.model.clone();
    // The daemon refuses a model trained at another rate: follow the model.
    cfg.telemetry.rate_hz = model.rate_hz;
    cfg.validate()
        .with_context(|| format!("the daemon's configuration for {}", args.model.display()))?;
    let mut plan = DemoPlan::new(args.seed, speed);
    plan.sim.duration_s = args.duration;
    plan.faults = faults;
    plan.tick_hz = model.rate_hz;
    plan.prefix = cfg.report.statustext_prefix.clone();
    // The window still holds faulty samples after the end, then the daemon
    // needs its clearing ticks.
    plan.memory_s = (model.window as f64 + f64::from(cfg.decision.clear_ticks)) / model.rate_hz
        + MEMORY_SLACK_S;
    Ok(Prepared {
        plan,
        daemon: cfg,
        model,
    })
}

/// Runs the prepared demo with the real daemon, printing to `out`.
pub async fn run_prepared(
    prepared: &Prepared,
    out: &mut (dyn std::io::Write + Send),
) -> anyhow::Result<DemoReport> {
    let cfg = prepared.daemon.clone();
    run_demo(
        &prepared.plan,
        move |url, stop| {
            let mut cfg = cfg;
            cfg.link.url = url;
            daemon::run(cfg, stop)
        },
        out,
    )
    .await
}

/// `uavdiag demo`.
pub fn run_cli(args: DemoArgs) -> anyhow::Result<()> {
    let prepared = prepare(&args)?;
    // Before any thread exists: candle reads it when its pool starts.
    crate::model::engine::set_inference_threads(prepared.daemon.model.threads);
    let m = &prepared.model;
    println!(
        "model {}: {} samples at {} Hz; trained on {}",
        args.model.display(),
        m.window,
        m.rate_hz,
        if m.provenance.data.is_empty() {
            "(not recorded)"
        } else {
            &m.provenance.data
        }
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let mut out = std::io::stdout();
    let (score, wall_s) = match &args.autopilot {
        Some(autopilot) => {
            let cfg = prepared.daemon.clone();
            let daemon = move |url, stop| {
                let mut cfg: Config = cfg;
                cfg.link.url = url;
                daemon::run(cfg, stop)
            };
            let r = rt.block_on(run_autopilot_demo(
                &prepared.plan,
                autopilot,
                daemon,
                &mut out,
            ))?;
            (r.score, r.wall_s)
        }
        None => {
            let r = rt.block_on(run_prepared(&prepared, &mut out))?;
            (r.score, r.wall_s)
        }
    };
    println!("wall-clock time: {wall_s:.1} s");
    if args.strict && !score.passed() {
        anyhow::bail!("--strict: the diagnosis was not right every time (see the table)");
    }
    Ok(())
}
