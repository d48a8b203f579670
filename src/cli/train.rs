//! `uavdiag dataset`, `uavdiag train` and `uavdiag eval`: flights in,
//! model and honest numbers out. Evaluation always uses flights the model
//! never saw: other simulator seeds (hence other random airframes), other
//! profiles, or the user's logs.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

pub use crate::cli::flight_source::{DatasetArgs, FlightSource};
use crate::model::arch::{Arch, ArchSpec};
use crate::model::classifier::{Classifier, WindowClassifier};
use crate::model::{self, ModelConfig, Provenance, TemporalPadding};
use crate::series::FlightSeries;
use crate::sim::SimDomain;
use crate::training::baseline::cpu_time;
use crate::training::dataset::{self, Dataset, Example};
use crate::training::epoch_data::EpochData;
use crate::training::metrics::Confusion;
use crate::training::train::{self, TrainConfig};

#[derive(Args, Debug)]
pub struct BuildDatasetArgs {
    #[command(flatten)]
    pub source: FlightSource,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Folder to write the healthy flights to (CSV, one per flight), for
    /// `train --data` and `plot`.
    #[arg(short, long)]
    pub out: Option<PathBuf>,
}

pub fn run_dataset(args: BuildDatasetArgs) -> Result<()> {
    let flights = args.source.load(true)?;
    let ds = Dataset::build(&flights, &args.dataset.config())?;
    println!("{} flights, {} windows", flights.len(), ds.len());
    for (c, n) in crate::classes::FaultClass::ALL
        .iter()
        .zip(ds.class_counts())
    {
        println!("  {:>8}: {n}", c.name());
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (i, f) in flights.iter().enumerate() {
            crate::logs::series_csv::write_csv(f, dir.join(format!("flight{i:04}.csv")))?;
        }
        println!("wrote {} flights to {}", flights.len(), dir.display());
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub source: FlightSource,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Where to write the model.
    #[arg(short, long, default_value = "models/stdgcn.safetensors")]
    pub out: PathBuf,
    /// The network: the STDGCN, or one of the six the paper compares it
    /// with (dnn, rnn, gru, lstm, cnn, lenet; sizes in models/README.md),
    /// trained the same way. The STDGCN's options (--padding, --no-graph,
    /// --no-difference, --node-bias, --node-loss, --scale-orders,
    /// --calibrate, --bn-refresh, --init) do not apply to the others.
    #[arg(long, default_value = "stdgcn")]
    pub arch: Arch,
    #[arg(long, default_value_t = 50)]
    pub epochs: usize,
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Early stop after this many epochs without a better validation loss (0: never).
    #[arg(long, default_value_t = 8)]
    pub patience: usize,
    /// Share of flights held out for validation (early stopping).
    #[arg(long, default_value_t = 0.15)]
    pub val_fraction: f64,
    /// Seed of initialisation and shuffling.
    #[arg(long, default_value_t = 0)]
    pub train_seed: u64,
    /// Temporal padding: same (the paper) or valid (exact streaming).
    #[arg(long, value_enum, default_value_t = PaddingArg::Valid)]
    pub padding: PaddingArg,
    /// STDGCN-non-A: self-loops only.
    #[arg(long)]
    pub no_graph: bool,
    /// No difference layer.
    #[arg(long)]
    pub no_difference: bool,
    /// The paper's random 80/20 split of windows (paper protocol only;
    /// windows of one flight land in both sets).
    #[arg(long)]
    pub random_split: bool,
    /// Start from this model instead of fresh weights: its weights, its
    /// configuration (so not with --padding, --no-graph, --no-difference) and
    /// its normalisation. To train further, or to fine-tune a model on your
    /// own logs. Adam's state starts afresh.
    #[arg(long, conflicts_with_all = ["padding", "no_graph", "no_difference"])]
    pub init: Option<PathBuf>,
    /// Keep every epoch's checkpoint here (epoch-NNN.safetensors, and
    /// best.safetensors for the best validation loss); without it they go to
    /// a temporary folder removed at the end.
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    /// New simulated flights every epoch (0: train on the fixed flights
    /// only). The fixed flights (`--flights`/`--log`/`--data`) are split
    /// into training and validation as without it; every epoch then flies
    /// this many flights it has never flown, and faults them and the fixed
    /// training flights afresh.
    #[arg(long, default_value_t = 0)]
    pub epoch_flights: u64,
    /// Real logs that only ever train (with --epoch-flights): every epoch
    /// faults them afresh beside its new flights; none of their windows is
    /// used for validation, which stays on the fixed flights.
    #[arg(long = "train-log")]
    pub train_logs: Vec<PathBuf>,
    /// First seed of the per-epoch flights: epoch e flies
    /// SEED + (e − 1)·epoch-flights onwards. Keep it away from the seeds you
    /// evaluate on.
    #[arg(long, default_value_t = 1_000_000)]
    pub epoch_seed: u64,
    /// Sensor range of the per-epoch flights (`nominal`, `fitted` or `mixed`), apart
    /// from the fixed flights' `--sim-domain`: train on fitted sensors while
    /// validating on the nominal ones.
    #[arg(long, default_value_t = SimDomain::Nominal)]
    pub epoch_domain: SimDomain,
    /// Healthy windows kept per window of the rarest fault class, with
    /// --epoch-flights (the fault classes are balanced to the rarest).
    #[arg(long, default_value_t = 1.5)]
    pub healthy_ratio: f64,
    /// Learning-rate warm-up (steps), then cosine decay to
    /// lr · --min-lr-ratio (0 and 0: a constant learning rate).
    #[arg(long, default_value_t = 0)]
    pub warmup: usize,
    #[arg(long, default_value_t = 0.0)]
    pub min_lr_ratio: f64,
    /// Clip the gradient's global norm (0: off).
    #[arg(long, default_value_t = 0.0)]
    pub clip: f64,
    /// Add the per-node class head and train it with this weight (0: no
    /// such head).
    #[arg(long, default_value_t = 0.0)]
    pub node_loss: f64,
    /// Put the difference orders on one scale (measured on healthy
    /// windows, folded into the weights when saved).
    #[arg(long)]
    pub scale_orders: bool,
    /// A bias per node in every gated convolution (config.node_bias): the
    /// layers can then tell the variables apart. With --init of a file
    /// without them, its biases are copied to every node.
    #[arg(long)]
    pub node_bias: bool,
    /// Two more input channels (config.stuck_zero): the sample equals the
    /// one before, the sample is exactly 0. With --init of a file without
    /// them, their weights start at zero (the file's function is kept).
    #[arg(long)]
    pub stuck_zero: bool,
    /// M learned per-edge input channels per node (config.edge_mix): linear
    /// combinations of the difference channels at a node and its graph
    /// neighbours, so a layer can see the residual between two tied
    /// variables. With --init of a file without them, the weights that read
    /// them start at zero (the file's function is kept); a file's own
    /// channels are kept as they are.
    #[arg(long, default_value_t = 0, value_name = "M")]
    pub edge_mix: usize,
    /// Fit softmax temperatures on the validation flights and fold them
    /// into the model.
    #[arg(long)]
    pub calibrate: bool,
    /// Squash normalised inputs beyond about C deviations (c·asinh(z/c);
    /// every variable but yaw), so that a damaged signal cannot swamp the
    /// batch statistics. Stored in the model; the daemon applies it too.
    #[arg(long, value_name = "C")]
    pub squash: Option<f32>,
    /// After training, re-estimate batch-norm statistics with the final
    /// weights over this many training batches (0: off). With --init and
    /// --epochs 0 this post-processes a saved model (with --calibrate).
    #[arg(long, default_value_t = 0)]
    pub bn_refresh: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PaddingArg {
    Same,
    Valid,
}

pub fn run_train(args: TrainArgs) -> Result<()> {
    let started = std::time::Instant::now();
    if args.arch != Arch::Stdgcn {
        let stdgcn_only = [
            ("--no-graph", args.no_graph),
            ("--no-difference", args.no_difference),
            ("--node-bias", args.node_bias),
            ("--stuck-zero", args.stuck_zero),
            ("--edge-mix", args.edge_mix > 0),
        ];
        if let Some((flag, _)) = stdgcn_only.iter().find(|(_, on)| *on) {
            bail!(
                "{flag} applies to the STDGCN only, not to --arch {}",
                args.arch
            );
        }
    }
    let flights = args.source.load(!args.quiet)?;
    let ds_cfg = args.dataset.config();
    let ds = Dataset::build(&flights, &ds_cfg)?;
    let (train_flights, val_flights) =
        dataset::split_flights(flights.len(), args.val_fraction, args.train_seed);
    let (train_ex, val_ex) = if args.random_split {
        ds.random_window_split(args.val_fraction, args.train_seed)
    } else {
        (
            ds.subset_flights(&train_flights),
            ds.subset_flights(&val_flights),
        )
    };
    tracing::info!(
        "{} flights → {} training and {} validation windows",
        flights.len(),
        train_ex.len(),
        val_ex.len()
    );
    let model_cfg = match &args.init {
        Some(path) => {
            let (meta, _) =
                model::weights::load(path).with_context(|| format!("--init {}", path.display()))?;
            meta.config
                .with_additions(args.node_bias, args.stuck_zero, args.edge_mix)
        }
        None => ModelConfig {
            use_graph: !args.no_graph,
            use_difference: !args.no_difference,
            temporal_padding: match args.padding {
                PaddingArg::Same => TemporalPadding::Same,
                PaddingArg::Valid => TemporalPadding::Valid,
            },
            node_classes: args.node_loss > 0.0,
            node_bias: args.node_bias,
            stuck_zero: args.stuck_zero,
            edge_mix: args.edge_mix,
            ..ModelConfig::default()
        },
    };
    let cfg = TrainConfig {
        init: args.init.clone(),
        epochs: args.epochs,
        batch_size: args.batch,
        learning_rate: args.lr,
        patience: args.patience,
        seed: args.train_seed,
        progress: !args.quiet,
        warmup_steps: args.warmup,
        min_lr_ratio: args.min_lr_ratio,
        clip_norm: args.clip,
        node_loss_weight: args.node_loss,
        scale_orders: args.scale_orders,
        calibrate: args.calibrate,
        input_squash: args.squash,
        bn_refresh_batches: args.bn_refresh,
        arch: ArchSpec::default_for(args.arch),
        ..TrainConfig::default()
    };
    let out_dir = args
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let ckpt = match &args.checkpoints {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            dir.clone()
        }
        None => tempdir_beside(&args.out)?,
    };
    let provenance = Provenance {
        data: format!(
            "{}{}; protocol {:?}, {} windows",
            args.source.describe(),
            args.train_logs
                .iter()
                .map(|l| format!("; training only: {}", l.display()))
                .collect::<String>(),
            ds_cfg.protocol,
            ds.len()
        ),
        seed: args.train_seed,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        date: today(),
        metrics: serde_json::Value::Null,
    };
    anyhow::ensure!(
        args.train_logs.is_empty() || args.epoch_flights > 0,
        "--train-log needs --epoch-flights (without it, give the logs as --log: they are split with the other flights)"
    );
    let mut fixed_train: Vec<FlightSeries> =
        train_flights.iter().map(|&i| flights[i].clone()).collect();
    let import_cfg = args.source.import.config();
    for log in &args.train_logs {
        fixed_train.push(crate::training::flights::from_log(log, &import_cfg)?);
    }
    let epoch_data = EpochData {
        flights: args.epoch_flights,
        first_seed: args.epoch_seed,
        duration_s: args.source.duration,
        profiles: args.source.profiles()?,
        rate_hz: args.source.rate(),
        domain: args.epoch_domain,
        dataset: ds_cfg.clone(),
        healthy_ratio: args.healthy_ratio,
    };
    let windows = if args.epoch_flights > 0 {
        anyhow::ensure!(
            !args.random_split,
            "--epoch-flights trains on new flights every epoch; --random-split does not apply"
        );
        train::TrainWindows::Fresh {
            data: &epoch_data,
            fixed: &fixed_train,
        }
    } else {
        train::TrainWindows::Fixed {
            ds: &ds,
            examples: &train_ex,
        }
    };
    let mut trained = train::train_windows(
        windows,
        &ds,
        &val_ex,
        &model_cfg,
        &cfg,
        Some(&ckpt),
        args.source.rate(),
        provenance,
    )?;
    let classifier = trained.classifier()?;
    let val = train::evaluate(&classifier, &ds, &val_ex, 0.9)?;
    println!(
        "validation ({} windows of held-out flights):\n{}",
        val_ex.len(),
        val.to_text()
    );
    trained.meta.provenance.metrics = serde_json::json!({
        "validation": summary(&val),
        "best_epoch": trained.best_epoch,
        "epochs_run": trained.history.len(),
        "train_seconds": trained.seconds,
        "windows_seen": trained.windows_seen,
        "temperatures": trained.temperatures,
        "total_seconds": started.elapsed().as_secs_f64(),
    });
    trained.save(&args.out)?;
    let curves = args.out.with_extension("curves.png");
    let history: Vec<crate::plot::EpochStats> = trained
        .history
        .iter()
        .map(|h| crate::plot::EpochStats {
            epoch: h.epoch,
            train_loss: h.train_loss as f32,
            train_acc: h.train_acc as f32,
            val_loss: h.val_loss as f32,
            val_acc: h.val_acc as f32,
        })
        .collect();
    if !history.is_empty() {
        crate::plot::plot_training_curves(&history, &curves)?;
    }
    if args.checkpoints.is_none() {
        let _ = std::fs::remove_dir_all(&ckpt);
    }
    // No epochs (`--epochs 0`, post-processing a model): no curves to draw.
    let curves_note = if history.is_empty() {
        String::new()
    } else {
        format!(" and {}", curves.display())
    };
    println!(
        "wrote {}{curves_note} ({:.0} s training, {:.0} s in all)",
        args.out.display(),
        trained.seconds,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The models to evaluate. With more than one, all see the same windows
    /// and a comparison table follows their reports (e.g. same vs valid
    /// padding, or an ablation beside the full network).
    #[arg(default_value = "models/stdgcn.safetensors", num_args = 1..)]
    pub models: Vec<PathBuf>,
    #[command(flatten)]
    pub source: FlightSource,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Probability above which the daemon alarms (counts healthy windows above it).
    #[arg(long, default_value_t = 0.9)]
    pub alarm_threshold: f32,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw the confusion matrix here (with several models, one file per
    /// model: the model's file stem is appended to this name).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Draw the class head's reliability diagram here (accuracy against
    /// confidence; one file per model as with --png).
    #[arg(long)]
    pub reliability_png: Option<PathBuf>,
    /// Vehicle profile from `uavdiag calibrate`, applied to every model
    /// evaluated (STDGCN only).
    #[arg(long, value_name = "PROFILE.toml")]
    pub vehicle: Option<PathBuf>,
    #[command(flatten)]
    pub baseline: crate::cli::baseline::BaselineArgs,
}

pub fn run_eval(args: EvalArgs) -> Result<()> {
    let mut models = Vec::with_capacity(args.models.len());
    for path in &args.models {
        let mut diag =
            Classifier::load(path).with_context(|| format!("loading {}", path.display()))?;
        if let Some(v) = &args.vehicle {
            let profile = crate::model::vehicle_profile::VehicleProfile::load(v)?;
            diag = diag
                .with_profile(&profile)
                .with_context(|| format!("{} with {}", path.display(), v.display()))?;
        }
        if (diag.meta().rate_hz - args.source.rate()).abs() > 1e-9 {
            bail!(
                "model {} was trained at {} Hz, the flights would be resampled at {} Hz (--rate)",
                path.display(),
                diag.meta().rate_hz,
                args.source.rate()
            );
        }
        models.push((path, diag));
    }
    let baseline = args
        .baseline
        .baseline
        .then(|| {
            crate::cli::baseline::fit_for_eval(&args.baseline, &args.source, &args.dataset.config())
        })
        .transpose()?;
    let flights = args.source.load(true)?;
    let ds = Dataset::build(&flights, &args.dataset.config())?;
    let mut results = Vec::with_capacity(models.len());
    let mut cpu_ms = Vec::with_capacity(models.len() + 1);
    let mut costs: Vec<Option<ModelCost>> =
        models.iter().map(|(_, d)| Some(ModelCost::of(d))).collect();
    for (path, diag) in &models {
        let (conf, cpu) =
            cpu_time::measure(|| train::evaluate(diag, &ds, &ds.examples, args.alarm_threshold))?;
        cpu_ms.push(per_window_ms(cpu, ds.len()));
        println!(
            "{} — {}\n{}",
            path.display(),
            args.source.describe(),
            conf.to_text()
        );
        if !conf.faulty.is_empty() {
            println!("{}", conf.faulty.to_text(ds.window));
        }
        println!("{}", conf.reliability.to_text());
        if let Some(p) = &args.reliability_png {
            let p = if models.len() > 1 {
                png_for(p, path)
            } else {
                p.clone()
            };
            crate::plot::plot_reliability(
                &conf.reliability.points(),
                crate::training::calibration::BINS,
                conf.reliability.ece(),
                &path.display().to_string(),
                &p,
            )?;
        }
        if let Some(p) = &args.png {
            let p = if models.len() > 1 {
                png_for(p, path)
            } else {
                p.clone()
            };
            let labels = crate::classes::names();
            crate::plot::plot_confusion(&conf.matrix, &labels, "held-out flights", &p)?;
        }
        results.push(conf);
    }
    let mut names: Vec<String> = models
        .iter()
        .map(|(p, _)| p.display().to_string())
        .collect();
    let mut baseline_json = serde_json::Value::Null;
    if let Some(b) = &baseline {
        let (conf, cpu) =
            cpu_time::measure(|| b.evaluate(&ds, &ds.examples, args.alarm_threshold))?;
        println!(
            "{BASELINE_NAME} — {}\n{}",
            args.source.describe(),
            conf.to_text()
        );
        cpu_ms.push(per_window_ms(cpu, ds.len()));
        baseline_json = serde_json::json!({
            "model": BASELINE_NAME,
            "fit_seconds": b.fit_seconds,
            "cpu_ms_per_window": cpu_ms.last(),
            "metrics": summary(&conf),
            "faulty_windows": conf.faulty.to_json(ds.window),
        });
        names.push(BASELINE_NAME.to_string());
        results.push(conf);
        costs.push(None);
    }
    if names.len() > 1 {
        println!("{}", comparison_table(&names, &results, &cpu_ms, &costs));
        println!("{}", per_class_f1_table(&names, &results));
    }
    if let Some(p) = &args.json {
        let per_model: Vec<serde_json::Value> = models
            .iter()
            .zip(&results)
            .zip(&cpu_ms)
            .map(|(((path, diag), conf), cpu)| {
                let cost = ModelCost::of(diag);
                serde_json::json!({
                    "model": path.display().to_string(),
                    "arch": diag.arch(),
                    "variable_head": diag.has_variable_head(),
                    "parameters": cost.parameters,
                    "multiply_adds": cost.multiply_adds,
                    "train_seconds": cost.train_seconds,
                    "padding": diag.meta().config.temporal_padding,
                    "cpu_ms_per_window": cpu,
                    "metrics": summary(conf),
                    "faulty_windows": conf.faulty.to_json(ds.window),
                })
            })
            .collect();
        let report = serde_json::json!({
            "flights": args.source.describe(),
            "protocol": args.dataset.protocol,
            "alarm_threshold": args.alarm_threshold,
            "models": per_model,
            "baseline": baseline_json,
        });
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// `confusion.png` + `models/a.safetensors` → `confusion-a.png`.
fn png_for(png: &Path, model: &Path) -> PathBuf {
    let stem = png
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("confusion");
    let tag = model
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("model");
    png.with_file_name(format!("{stem}-{tag}.png"))
}

/// The comparison table's name for the feature baseline.
pub const BASELINE_NAME: &str = "baseline (GBT on window features)";

/// Process CPU milliseconds per window.
fn per_window_ms(cpu_seconds: f64, windows: usize) -> f64 {
    1e3 * cpu_seconds / windows.max(1) as f64
}

/// What a model costs: counted parameters and multiply-adds per window,
/// and its training time as its file records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelCost {
    pub parameters: u64,
    pub multiply_adds: u64,
    /// `provenance.metrics.train_seconds` (wall time of the training loop),
    /// when the file has it.
    pub train_seconds: Option<f64>,
}

impl ModelCost {
    pub fn of(c: &Classifier) -> ModelCost {
        let (parameters, multiply_adds) = c.cost();
        ModelCost {
            parameters,
            multiply_adds,
            train_seconds: c.meta().provenance.metrics["train_seconds"].as_f64(),
        }
    }
}

/// One line per model, on the same windows; `cpu_ms` is each one's process
/// CPU per window scored (features included for the baseline), `costs` its
/// size (none for the baseline). "-" where a model has no such figure (no
/// faulty-variable head, no recorded training time).
pub fn comparison_table(
    names: &[String],
    results: &[Confusion],
    cpu_ms: &[f64],
    costs: &[Option<ModelCost>],
) -> String {
    let width = names.iter().map(|n| n.len()).max().unwrap_or(5).max(5);
    let mut s = format!(
        "comparison on the same {} windows\n{:<width$} {:>9} {:>9} {:>9} {:>9} {:>10} {:>15} {:>11} {:>10} {:>9} {:>9}\n",
        results.first().map_or(0, |c| c.total()),
        "model",
        "accuracy",
        "macro P",
        "macro R",
        "macro F1",
        "variable",
        "healthy alarms",
        "CPU ms/win",
        "params",
        "M MACs",
        "train s",
    );
    for (i, (name, c)) in names.iter().zip(results).enumerate() {
        let cost = costs.get(i).copied().flatten();
        let params = cost.map_or("-".to_string(), |c| c.parameters.to_string());
        let macs = cost.map_or("-".to_string(), |c| {
            format!("{:.2}", c.multiply_adds as f64 / 1e6)
        });
        let train_s = cost
            .and_then(|c| c.train_seconds)
            .map_or("-".to_string(), |t| format!("{t:.1}"));
        let var = if c.var_total > 0 {
            format!("{:.4}", c.var_accuracy())
        } else {
            "-".to_string()
        };
        let cpu = cpu_ms
            .get(i)
            .map_or("-".to_string(), |ms| format!("{ms:.3}"));
        s.push_str(&format!(
            "{name:<width$} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {var:>10} {:>15} {cpu:>11} {params:>10} {macs:>9} {train_s:>9}\n",
            c.accuracy(),
            c.macro_precision(),
            c.macro_recall(),
            c.macro_f1(),
            c.healthy_alarms
        ));
    }
    s
}

/// Per-class F1 of every model on the same windows, one line per model.
pub fn per_class_f1_table(names: &[String], results: &[Confusion]) -> String {
    let width = names.iter().map(|n| n.len()).max().unwrap_or(5).max(5);
    let mut s = format!("per-class F1\n{:<width$}", "model");
    for c in crate::classes::names() {
        s.push_str(&format!(" {c:>8}"));
    }
    s.push('\n');
    for (name, c) in names.iter().zip(results) {
        s.push_str(&format!("{name:<width$}"));
        for m in c.per_class() {
            s.push_str(&format!(" {:>8.4}", m.f1));
        }
        s.push('\n');
    }
    s
}

/// The numbers a report keeps.
pub fn summary(c: &Confusion) -> serde_json::Value {
    serde_json::json!({
        "windows": c.total(),
        "accuracy": c.accuracy(),
        "macro_precision": c.macro_precision(),
        "macro_recall": c.macro_recall(),
        "macro_f1": c.macro_f1(),
        "per_class": c.per_class(),
        "faulty_variable_accuracy": c.var_accuracy(),
        "faulty_windows_with_variable": c.var_total,
        "healthy_alarms": c.healthy_alarms,
        "healthy_max_fault_prob": c.healthy_max_fault_prob,
        "confusion": c.matrix,
        "expected_calibration_error": c.reliability.ece(),
        "visible_accuracy": c.visible_accuracy(),
        "blind_spot_windows": c.blind_windows,
        "reliability": c.reliability.points(),
    })
}

/// Evaluate on examples of a dataset (for tests and ablations).
pub fn evaluate_examples(
    diag: &model::Diagnoser,
    ds: &Dataset,
    ex: &[Example],
) -> Result<Confusion> {
    train::evaluate(diag, ds, ex, 0.9)
}

fn tempdir_beside(out: &Path) -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "uavdiag-train-{}-{}",
        std::process::id(),
        out.file_stem().and_then(|s| s.to_str()).unwrap_or("model")
    ));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

fn today() -> String {
    // Days since the epoch → civil date (Howard Hinnant's algorithm), to
    // avoid a date crate for one field.
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::FaultClass;
    use crate::variables::Var;

    #[test]
    fn comparison_has_a_row_per_model_with_its_own_numbers() {
        let mut a = Confusion::default();
        a.add(
            FaultClass::Bias,
            FaultClass::Bias,
            0.95,
            0.9,
            Some((Var::Roll, Var::Roll)),
        );
        a.add(FaultClass::Healthy, FaultClass::Healthy, 0.1, 0.9, None);
        let mut b = Confusion::default();
        b.add(
            FaultClass::Bias,
            FaultClass::Lock,
            0.95,
            0.9,
            Some((Var::Roll, Var::Pitch)),
        );
        b.add(FaultClass::Healthy, FaultClass::Drift, 0.97, 0.9, None);
        let names = vec![
            "same.safetensors".to_string(),
            "valid.safetensors".to_string(),
        ];
        let cost = ModelCost {
            parameters: 1234,
            multiply_adds: 5_600_000,
            train_seconds: None,
        };
        let t = comparison_table(&names, &[a, b], &[0.5, 1.25], &[None, Some(cost)]);
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[0].contains("same 2 windows"), "{t}");
        assert!(lines[2].starts_with("same.safetensors") && lines[2].contains("1.0000"));
        let last: Vec<&str> = lines[3].split_whitespace().collect();
        assert_eq!(
            last,
            [
                "valid.safetensors",
                "0.0000",
                "0.0000",
                "0.0000",
                "0.0000",
                "0.0000",
                "1",
                "1.250",
                "1234",
                "5.60",
                "-"
            ]
        );
    }

    #[test]
    fn one_confusion_png_per_model() {
        assert_eq!(
            png_for(
                Path::new("out/cmp.png"),
                Path::new("models/valid.safetensors")
            ),
            PathBuf::from("out/cmp-valid.png")
        );
    }
}
