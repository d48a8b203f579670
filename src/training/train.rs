//! The training loop (the paper's Table 4: cross-entropy, Adam, lr 0.001,
//! batch 32, 50 epochs), with the faulty-variable head trained jointly,
//! a validation split of other flights for early stopping, a checkpoint per
//! epoch and the curves as PNG.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use candle_core::{DType, Device, Tensor, D};
use candle_nn::{loss, AdamW, Optimizer, ParamsAdamW, VarMap};
use indicatif::ProgressBar;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::classes::FaultClass;
use crate::model::arch::ArchSpec;
use crate::model::classifier::{Classifier, WindowClassifier};
use crate::model::output::argmax;
use crate::model::{self, ModelConfig, ModelMeta, Provenance, Stdgcn};
use crate::series::FlightSeries;
use crate::training::blind_spots;
use crate::training::calibration;
use crate::training::dataset::{Dataset, Example};
use crate::training::epoch_data::{Epoch, EpochData};
use crate::training::metrics::Confusion;
use crate::training::network::{Network, Outputs};
use crate::variables::{Sample, Var, N_VARS};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Weight of the faulty-variable loss beside the class loss.
    pub var_loss_weight: f64,
    /// Stop when validation loss has not improved for this many epochs (0: never).
    pub patience: usize,
    pub seed: u64,
    /// Show a progress bar (off in tests).
    pub progress: bool,
    /// Start from this model's weights and normalisation (its configuration
    /// must be the one trained) instead of fresh ones.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Linear warm-up of the learning rate over this many steps, then a
    /// cosine decay to `min_lr_ratio · learning_rate` at the last step
    /// (0: a constant learning rate, the paper's).
    #[serde(default)]
    pub warmup_steps: usize,
    #[serde(default)]
    pub min_lr_ratio: f64,
    /// Clip the gradient's global L2 norm to this (0: no clipping).
    #[serde(default)]
    pub clip_norm: f64,
    /// Weight of the per-node class loss (models with `node_classes`).
    #[serde(default)]
    pub node_loss_weight: f64,
    /// Put the difference orders on one scale during training (see
    /// [`model::input_scale`]); folded into the weights when saved.
    #[serde(default)]
    pub scale_orders: bool,
    /// Fit a softmax temperature for each head on the validation windows and
    /// fold it into the last layers, so that probabilities are calibrated.
    #[serde(default)]
    pub calibrate: bool,
    /// Squash normalised inputs (see `ModelMeta::input_squash`); a model
    /// given by `init` keeps its own.
    #[serde(default)]
    pub input_squash: Option<f32>,
    /// After training, re-estimate the batch-norm running statistics with
    /// the final weights over this many training batches (forward passes in
    /// training mode, no optimizer step). The running averages collected
    /// during training trail weights that kept moving; 0: keep them.
    #[serde(default)]
    pub bn_refresh_batches: usize,
    /// Train this comparison network instead of the STDGCN of the model
    /// configuration (which then gives only window, variables and classes).
    #[serde(default)]
    pub arch: Option<ArchSpec>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 50,
            batch_size: 32,
            learning_rate: 1e-3,
            var_loss_weight: 0.5,
            patience: 8,
            seed: 0,
            progress: true,
            init: None,
            warmup_steps: 0,
            min_lr_ratio: 0.0,
            clip_norm: 0.0,
            node_loss_weight: 0.0,
            scale_orders: false,
            calibrate: false,
            input_squash: None,
            bn_refresh_batches: 0,
            arch: None,
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct EpochStats {
    pub epoch: usize,
    /// Optimizer steps taken by the end of this epoch, and the learning
    /// rate of the last one.
    #[serde(default)]
    pub steps: usize,
    #[serde(default)]
    pub lr: f64,
    pub train_loss: f64,
    pub train_acc: f64,
    pub val_loss: f64,
    pub val_acc: f64,
    pub seconds: f64,
}

/// What a training run leaves behind.
pub struct Trained {
    pub varmap: VarMap,
    pub net: Network,
    /// Normalisation, configuration and provenance, ready to save.
    pub meta: ModelMeta,
    pub history: Vec<EpochStats>,
    pub best_epoch: usize,
    pub seconds: f64,
    /// Training windows seen over all epochs (for CPU per window).
    pub windows_seen: usize,
    /// The fitted temperatures (class head, variable head), when calibrated.
    pub temperatures: Option<(f64, f64)>,
}

/// Where each epoch's training windows come from.
pub enum TrainWindows<'a> {
    /// The same windows every epoch, reshuffled.
    Fixed {
        ds: &'a Dataset,
        examples: &'a [Example],
    },
    /// New flights and fault placements every epoch, beside the fixed
    /// training flights (which get new faults too).
    Fresh {
        data: &'a EpochData,
        fixed: &'a [FlightSeries],
    },
}

impl Trained {
    /// The trained STDGCN as a diagnoser (a comparison network has none:
    /// see [`Self::classifier`]).
    pub fn diagnoser(&self) -> Result<model::Diagnoser> {
        match &self.net {
            Network::Stdgcn(net) => Ok(model::Diagnoser::from_parts(
                net.clone(),
                self.meta.clone(),
            )?),
            Network::Compare(_) => anyhow::bail!(
                "a `{}` network has no diagnoser (the STDGCN only); use classifier()",
                self.meta.arch
            ),
        }
    }

    /// The trained network, of any architecture, for evaluation.
    pub fn classifier(&self) -> Result<Classifier> {
        Ok(match &self.net {
            Network::Stdgcn(_) => Classifier::Stdgcn(self.diagnoser()?),
            Network::Compare(net) => Classifier::Compare {
                net: net.clone(),
                meta: self.meta.clone(),
            },
        })
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        model::save(&self.varmap, &self.meta, path)
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// Per-variable mean and standard deviation of the healthy training windows,
/// after the preprocessing the model applies (yaw relative to the window
/// start). Faulty windows are left out: the zeros of *damage* and the offsets
/// of *bias* would widen the spread and squeeze healthy variation. Only a
/// training set without a single healthy window is fitted whole.
pub fn fit_normalization(ds: &Dataset, train: &[Example]) -> ([f32; N_VARS], [f32; N_VARS]) {
    let healthy: Vec<&Example> = train
        .iter()
        .filter(|e| e.class == FaultClass::Healthy)
        .collect();
    let fitted: Vec<&Example> = if healthy.is_empty() {
        train.iter().collect()
    } else {
        healthy
    };
    let yaw = Var::Yaw.index();
    let mut sum = [0f64; N_VARS];
    let mut sq = [0f64; N_VARS];
    let mut n = 0f64;
    for e in fitted {
        let w = ds.window_of(e);
        let yaw0 = w[0][yaw];
        for s in w {
            for k in 0..N_VARS {
                let x = if k == yaw { s[k] - yaw0 } else { s[k] } as f64;
                sum[k] += x;
                sq[k] += x * x;
            }
        }
        n += w.len() as f64;
    }
    let mut mean = [0f32; N_VARS];
    let mut std = [1f32; N_VARS];
    if n > 0.0 {
        for k in 0..N_VARS {
            let m = sum[k] / n;
            mean[k] = m as f32;
            // A floor keeps a constant variable from dividing by zero.
            std[k] = ((sq[k] / n - m * m).max(0.0).sqrt() as f32).max(1e-6);
        }
    }
    (mean, std)
}

impl TrainWindows<'_> {
    /// A fresh source's windows for epoch `epoch` (1-based); `None` for a
    /// fixed source, whose windows do not change.
    fn draw(&self, epoch: usize, seed: u64) -> Result<Option<Epoch>> {
        match self {
            TrainWindows::Fixed { .. } => Ok(None),
            TrainWindows::Fresh { data, fixed } => Ok(Some(data.epoch(epoch, fixed, seed)?)),
        }
    }

    /// The dataset and windows to train on: the fixed ones, or those of
    /// `drawn` (what [`Self::draw`] gave) for a fresh source.
    fn windows<'s>(&'s self, drawn: Option<&'s Epoch>) -> Result<(&'s Dataset, &'s [Example])> {
        match (self, drawn) {
            (TrainWindows::Fixed { ds, examples }, _) => Ok((ds, examples)),
            (TrainWindows::Fresh { .. }, Some(e)) => Ok((&e.dataset, &e.examples)),
            (TrainWindows::Fresh { .. }, None) => {
                anyhow::bail!("a fresh training source needs the windows drawn for the epoch")
            }
        }
    }
}

/// Train on `train`, early-stop on `val` (examples of other flights).
// Each argument is a different input of a training run; bundling them into
// a struct would only rename the call site.
#[allow(clippy::too_many_arguments)]
pub fn train(
    ds: &Dataset,
    train: &[Example],
    val: &[Example],
    model_cfg: &ModelConfig,
    cfg: &TrainConfig,
    checkpoint_dir: Option<&Path>,
    rate_hz: f64,
    provenance: Provenance,
) -> Result<Trained> {
    train_windows(
        TrainWindows::Fixed {
            ds,
            examples: train,
        },
        ds,
        val,
        model_cfg,
        cfg,
        checkpoint_dir,
        rate_hz,
        provenance,
    )
}

/// Train on the windows `source` gives each epoch, early-stop on `val`
/// (examples of `val_ds`, flights never trained on).
#[allow(clippy::too_many_arguments)]
pub fn train_windows(
    source: TrainWindows,
    val_ds: &Dataset,
    val: &[Example],
    model_cfg: &ModelConfig,
    cfg: &TrainConfig,
    checkpoint_dir: Option<&Path>,
    rate_hz: f64,
    provenance: Provenance,
) -> Result<Trained> {
    let device = Device::Cpu;
    if let Some(spec) = &cfg.arch {
        // What only the STDGCN has: refused rather than silently skipped.
        let stdgcn_only = [
            ("an initial model (--init)", cfg.init.is_some()),
            ("difference-order scaling", cfg.scale_orders),
            ("temperature calibration", cfg.calibrate),
            ("the per-node class loss", cfg.node_loss_weight != 0.0),
            ("batch-norm refresh", cfg.bn_refresh_batches > 0),
        ];
        if let Some((what, _)) = stdgcn_only.iter().find(|(_, on)| *on) {
            anyhow::bail!(
                "{what} applies to the STDGCN only, not to a `{}` network",
                spec.arch
            );
        }
    }
    let start = match &cfg.init {
        Some(path) => Some(
            model::weights::load(path)
                .with_context(|| format!("loading the initial model {}", path.display()))?,
        ),
        None => None,
    };
    // Epoch 1's windows come first: a fresh source's normalisation and
    // order scales are measured on them.
    let first = source.draw(1, cfg.seed)?;
    let (fit_ds, fit_ex) = source.windows(first.as_ref())?;
    anyhow::ensure!(!fit_ex.is_empty(), "training set is empty");
    let (mean, std) = match &start {
        Some((from, _)) => {
            // A file without per-node biases or the indicator channels may
            // start a model with them.
            let from_cfg = from.config.with_additions(
                model_cfg.node_bias,
                model_cfg.stuck_zero,
                model_cfg.edge_mix,
            );
            anyhow::ensure!(
                from_cfg == *model_cfg && (from.rate_hz - rate_hz).abs() < 1e-9,
                "the initial model is {:?} at {} Hz; training asked for {:?} at {rate_hz} Hz",
                from.config,
                from.rate_hz,
                model_cfg
            );
            (from.norm_mean, from.norm_std)
        }
        None => fit_normalization(fit_ds, fit_ex),
    };
    let mut meta = ModelMeta::new(model_cfg.clone(), mean, std, rate_hz, provenance);
    meta.set_arch(cfg.arch.as_ref());
    meta.input_squash = match &start {
        Some((from, _)) => from.input_squash,
        None => cfg.input_squash,
    };
    let varmap = VarMap::new();
    let vb = model::seeded_var_builder(&varmap, cfg.seed, DType::F32, &device);
    let mut net = Network::new(model_cfg, cfg.arch.as_ref(), vb)?;
    if let Some(stdgcn) = net.stdgcn_mut() {
        stdgcn.set_zero_levels(&meta.zero_levels())?;
    }
    let scale = match (cfg.scale_orders, net.stdgcn()) {
        (true, Some(stdgcn)) => {
            let x = healthy_inputs(fit_ds, fit_ex, &meta)?;
            model::input_scale::measure(stdgcn, &x)?
        }
        _ => None,
    };
    if let Some((from, tensors)) = &start {
        let mut tensors = tensors.clone();
        if model_cfg.node_bias && !from.config.node_bias {
            let n = model::node_bias::spread(&varmap, &mut tensors)?;
            tracing::info!("{n} gated-convolution biases spread to every node");
        }
        // New channels are appended: the file's must all come first.
        anyhow::ensure!(
            from.config.edge_mix == 0
                || from.config.difference_channels() == model_cfg.difference_channels(),
            "the initial model has edge-mix channels over {} difference channels; \
             the stuck and zero channels cannot be added under them",
            from.config.difference_channels()
        );
        if model_cfg.edge_mix > 0 && from.config.edge_mix == 0 {
            let n = model::widen::adopt_fresh(&varmap, &mut tensors)?;
            tracing::info!("{n} edge-mix tensors start fresh");
        }
        if model_cfg.input_channels() != from.config.input_channels() {
            let n = model::widen::widen(&varmap, &mut tensors)?;
            tracing::info!("{n} input weights widened to the new input channels");
        }
        for name in varmap.data().lock().expect("varmap lock").keys() {
            anyhow::ensure!(
                tensors.contains_key(name),
                "the initial model has no tensor {name}"
            );
        }
        if let Some(s) = &scale {
            // The file holds the factors folded in; take them out again.
            model::input_scale::fold(&mut tensors, s, true)?;
        }
        model::input_scale::assign(&varmap, &tensors)?;
    }
    if let (Some(s), Some(stdgcn)) = (&scale, net.stdgcn_mut()) {
        tracing::info!("difference orders scaled by {s:.3?}");
        stdgcn.set_input_scale(Some(s))?;
    }
    let mut opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: cfg.learning_rate,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let vars = varmap.all_vars();

    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let mut history = Vec::new();
    let mut best = (f64::INFINITY, 0usize);
    let started = Instant::now();
    let per_epoch = first.as_ref().map_or_else(
        || match &source {
            TrainWindows::Fixed { examples, .. } => examples.len(),
            TrainWindows::Fresh { .. } => 0,
        },
        |e| e.examples.len(),
    );
    let schedule = Schedule {
        peak: cfg.learning_rate,
        min: cfg.learning_rate * cfg.min_lr_ratio,
        warmup: cfg.warmup_steps,
        total: cfg.epochs * per_epoch.div_ceil(cfg.batch_size.max(1)),
    };
    let bar = progress_bar(cfg, per_epoch);
    let mut next = first;
    let (mut step, mut windows_seen) = (0usize, 0usize);
    let mut lr = cfg.learning_rate;

    for epoch in 1..=cfg.epochs {
        let t0 = Instant::now();
        let fresh = match next.take() {
            Some(e) => Some(e),
            None => source.draw(epoch, cfg.seed)?,
        };
        let (ds, examples) = source.windows(fresh.as_ref())?;
        let mut examples = examples.to_vec();
        // A fresh epoch comes shuffled; the fixed windows are reshuffled.
        if fresh.is_none() {
            examples.shuffle(&mut rng);
        }
        let (mut loss_sum, mut correct, mut seen) = (0.0, 0usize, 0usize);
        if let Some(b) = &bar {
            b.reset();
            b.set_length(examples.len() as u64);
            b.set_prefix(format!("epoch {epoch}/{}", cfg.epochs));
        }
        for batch in examples.chunks(cfg.batch_size) {
            step += 1;
            if cfg.warmup_steps > 0 || cfg.min_lr_ratio > 0.0 {
                lr = schedule.at(step);
                opt.set_learning_rate(lr);
            }
            let b = tensors(ds, batch, &meta, &device)?;
            let heads = net.outputs(&b.x, true)?;
            let loss = joint_loss(&heads, &b, cfg)?;
            let mut grads = loss.backward()?;
            if cfg.clip_norm > 0.0 {
                clip_gradients(&mut grads, &vars, cfg.clip_norm)?;
            }
            opt.step(&grads)?;
            let l = loss.to_scalar::<f32>()? as f64;
            loss_sum += l * batch.len() as f64;
            correct += count_correct(&heads.class, &b.y)?;
            seen += batch.len();
            if let Some(b) = &bar {
                b.inc(batch.len() as u64);
                b.set_message(format!(
                    "loss {:.4} acc {:.3} lr {lr:.2e}",
                    loss_sum / seen as f64,
                    correct as f64 / seen as f64
                ));
            }
        }
        windows_seen += seen;
        let (val_loss, val_acc) = if val.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            evaluate_loss(&net, val_ds, val, &meta, cfg, &device)?
        };
        let stats = EpochStats {
            epoch,
            steps: step,
            lr,
            train_loss: loss_sum / seen.max(1) as f64,
            train_acc: correct as f64 / seen.max(1) as f64,
            val_loss,
            val_acc,
            seconds: t0.elapsed().as_secs_f64(),
        };
        tracing::info!(
            "epoch {epoch} ({} windows, step {step}, lr {lr:.2e}): train loss {:.4} acc {:.4}, val loss {:.4} acc {:.4} ({:.1} s)",
            seen,
            stats.train_loss,
            stats.train_acc,
            stats.val_loss,
            stats.val_acc,
            stats.seconds
        );
        history.push(stats);
        let score = if val.is_empty() {
            stats.train_loss
        } else {
            val_loss
        };
        let improved = score < best.0;
        if improved {
            best = (score, epoch);
        }
        if let Some(dir) = checkpoint_dir {
            meta.provenance.metrics = serde_json::json!({ "epoch": epoch, "step": step, "val_acc": val_acc, "val_loss": val_loss });
            save_folded(
                &varmap,
                scale.as_deref(),
                &meta,
                &dir.join(format!("epoch-{epoch:03}.safetensors")),
            )
            .with_context(|| format!("writing checkpoint of epoch {epoch}"))?;
            if improved {
                save_folded(
                    &varmap,
                    scale.as_deref(),
                    &meta,
                    &dir.join("best.safetensors"),
                )?;
            }
        }
        if cfg.patience > 0 && epoch - best.1 >= cfg.patience {
            tracing::info!(
                "early stop after epoch {epoch}: no improvement since epoch {}",
                best.1
            );
            break;
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    // From here on the weights hold the order scales (checkpoints are
    // written folded; the live weights are folded now).
    if let (Some(s), Some(stdgcn)) = (&scale, net.stdgcn_mut()) {
        let mut t = model::input_scale::snapshot(&varmap)?;
        model::input_scale::fold(&mut t, s, false)?;
        model::input_scale::assign(&varmap, &t)?;
        stdgcn.set_input_scale(None)?;
    }
    // Continue with the best epoch's weights.
    if let Some(dir) = checkpoint_dir {
        let best_path = dir.join("best.safetensors");
        if best_path.exists() {
            varmap_load(&varmap, &best_path)?;
        }
    }
    if cfg.bn_refresh_batches > 0 {
        let fresh = source.draw(cfg.epochs + 1, cfg.seed)?;
        let (ds, ex) = source.windows(fresh.as_ref())?;
        let n = refresh_batch_norm(&net, ds, ex, &meta, cfg, &device)?;
        tracing::info!("batch-norm statistics re-estimated over {n} training windows");
    }
    let temperatures = match (cfg.calibrate && !val.is_empty(), net.stdgcn()) {
        (true, Some(stdgcn)) => {
            let t = calibrate(&varmap, stdgcn, val_ds, val, &meta, &device)?;
            tracing::info!(
                "calibrated on {} validation windows: temperature {:.3} (class), {:.3} (variable)",
                val.len(),
                t.0,
                t.1
            );
            Some(t)
        }
        _ => None,
    };
    Ok(Trained {
        varmap,
        net,
        meta,
        history,
        best_epoch: best.1,
        seconds: started.elapsed().as_secs_f64(),
        windows_seen,
        temperatures,
    })
}

/// Forward passes in training mode over up to `cfg.bn_refresh_batches`
/// batches of `ex`, so that the batch-norm running averages (momentum
/// [`model::stgcm::BN_MOMENTUM`]) settle on the final weights. Returns the
/// windows used.
fn refresh_batch_norm(
    net: &Network,
    ds: &Dataset,
    ex: &[Example],
    meta: &ModelMeta,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<usize> {
    let mut used = 0;
    for chunk in ex
        .chunks(cfg.batch_size.max(2))
        .take(cfg.bn_refresh_batches)
    {
        let b = tensors(ds, chunk, meta, device)?;
        net.outputs(&b.x.detach(), true)?;
        used += chunk.len();
    }
    Ok(used)
}

/// The learning rate at a step (1-based): linear warm-up, then cosine decay.
struct Schedule {
    peak: f64,
    min: f64,
    warmup: usize,
    total: usize,
}

impl Schedule {
    fn at(&self, step: usize) -> f64 {
        if step <= self.warmup {
            return self.peak * step as f64 / self.warmup.max(1) as f64;
        }
        let span = self.total.saturating_sub(self.warmup).max(1) as f64;
        let p = ((step - self.warmup) as f64 / span).min(1.0);
        self.min + (self.peak - self.min) * 0.5 * (1.0 + (std::f64::consts::PI * p).cos())
    }
}

/// Scales the gradients so that their global L2 norm is at most `max`.
fn clip_gradients(
    grads: &mut candle_core::backprop::GradStore,
    vars: &[candle_core::Var],
    max: f64,
) -> Result<()> {
    let mut sq = 0f64;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sq.sqrt();
    if norm > max && norm.is_finite() {
        let k = max / norm;
        for v in vars {
            if let Some(g) = grads.remove(v.as_tensor()) {
                grads.insert(v.as_tensor(), (g * k)?);
            }
        }
    }
    Ok(())
}

/// Up to 512 healthy windows of a training set as model input (where the
/// order scales are measured).
fn healthy_inputs(ds: &Dataset, ex: &[Example], meta: &ModelMeta) -> Result<Tensor> {
    let mut windows: Vec<&[Sample]> = ex
        .iter()
        .filter(|e| e.class == FaultClass::Healthy)
        .take(512)
        .map(|e| ds.window_of(e))
        .collect();
    if windows.is_empty() {
        windows = ex.iter().take(512).map(|e| ds.window_of(e)).collect();
    }
    Ok(meta.preprocess(&windows)?)
}

/// Saves `varmap` with the order scales (if any) folded into a copy.
fn save_folded(
    varmap: &VarMap,
    scale: Option<&[f32]>,
    meta: &ModelMeta,
    path: &Path,
) -> Result<()> {
    match scale {
        None => model::save(varmap, meta, path)?,
        Some(s) => {
            let mut t = model::input_scale::snapshot(varmap)?;
            model::input_scale::fold(&mut t, s, false)?;
            model::save(&model::input_scale::varmap_of(t)?, meta, path)?;
        }
    }
    Ok(())
}

/// Fits a temperature to each head on `val` and folds it into the head's
/// last linear (logits / T = (W/T)·h + b/T), so that the saved model's
/// probabilities are calibrated with no change to how it runs.
fn calibrate(
    varmap: &VarMap,
    net: &Stdgcn,
    ds: &Dataset,
    val: &[Example],
    meta: &ModelMeta,
    device: &Device,
) -> Result<(f64, f64)> {
    let (mut class_logits, mut labels) = (Vec::new(), Vec::new());
    let (mut var_logits, mut var_labels) = (Vec::new(), Vec::new());
    for chunk in val.chunks(64) {
        let b = tensors(ds, chunk, meta, device)?;
        let (c, n) = net.forward_t(&b.x, false)?;
        let c = c.to_vec2::<f32>()?;
        let n = n.to_vec2::<f32>()?;
        for ((e, c), n) in chunk.iter().zip(c).zip(n) {
            class_logits.push(c);
            labels.push(e.class.index());
            if let Some(v) = e.var {
                var_logits.push(n);
                var_labels.push(v.index());
            }
        }
    }
    let t_class = calibration::fit_temperature(&class_logits, &labels);
    let t_var = if var_labels.is_empty() {
        1.0
    } else {
        calibration::fit_temperature(&var_logits, &var_labels)
    };
    let mut t = model::input_scale::snapshot(varmap)?;
    for (layer, temp) in [("head.fc2", t_class), ("head.node", t_var)] {
        for part in ["weight", "bias"] {
            let name = format!("{layer}.{part}");
            let w = t
                .get(&name)
                .with_context(|| format!("calibration: no tensor {name}"))?;
            let scaled = (w / temp)?;
            t.insert(name, scaled);
        }
    }
    model::input_scale::assign(varmap, &t)?;
    Ok((t_class, t_var))
}

fn varmap_load(varmap: &VarMap, path: &Path) -> Result<()> {
    let tensors = candle_core::safetensors::load(path, &Device::Cpu)?;
    for (name, var) in varmap.data().lock().expect("varmap lock").iter() {
        if let Some(t) = tensors.get(name) {
            var.set(t)?;
        }
    }
    Ok(())
}

fn progress_bar(cfg: &TrainConfig, n: usize) -> Option<ProgressBar> {
    cfg.progress
        .then(|| crate::training::progress::bar(n as u64, "epoch"))
}

/// Inputs and labels of a batch.
struct Batch {
    /// `[B, T, N]`, normalised.
    x: Tensor,
    /// Class labels `[B]`.
    y: Tensor,
    /// Faulty-variable labels `[B]` (0 where unknown) and the mask of the
    /// windows whose variable is known `[B]`.
    yv: Tensor,
    mask: Tensor,
    /// Per-node class labels `[B·N]` (the class on the faulty variable,
    /// healthy elsewhere; every node when all are faulted) and their weights
    /// `[B·N]`: a faulty node counts as much as all the healthy nodes of its
    /// window, so "healthy everywhere" does not swamp it.
    node_y: Tensor,
    node_w: Tensor,
}

fn tensors(ds: &Dataset, batch: &[Example], meta: &ModelMeta, device: &Device) -> Result<Batch> {
    let windows: Vec<&[Sample]> = batch.iter().map(|e| ds.window_of(e)).collect();
    let x = meta.preprocess(&windows)?;
    let y: Vec<u32> = batch.iter().map(|e| e.class.index() as u32).collect();
    let yv: Vec<u32> = batch
        .iter()
        .map(|e| e.var.map_or(0, |v| v.index() as u32))
        .collect();
    let mask: Vec<f32> = batch
        .iter()
        .map(|e| if e.var.is_some() { 1.0 } else { 0.0 })
        .collect();
    let healthy = FaultClass::Healthy.index() as u32;
    let mut node_y = Vec::with_capacity(batch.len() * N_VARS);
    let mut node_w = Vec::with_capacity(batch.len() * N_VARS);
    for e in batch {
        let class = e.class.index() as u32;
        for k in 0..N_VARS {
            let faulty = match e.var {
                Some(v) => v.index() == k,
                None => e.class.is_fault(),
            };
            node_y.push(if faulty { class } else { healthy });
            let lone_fault = faulty && e.var.is_some();
            node_w.push(if lone_fault { (N_VARS - 1) as f32 } else { 1.0 });
        }
    }
    let n = batch.len();
    Ok(Batch {
        x,
        y: Tensor::from_vec(y, n, device)?,
        yv: Tensor::from_vec(yv, n, device)?,
        mask: Tensor::from_vec(mask, n, device)?,
        node_y: Tensor::from_vec(node_y, n * N_VARS, device)?,
        node_w: Tensor::from_vec(node_w, n * N_VARS, device)?,
    })
}

/// Class cross-entropy + w · (variable cross-entropy over the windows whose
/// faulty variable is known) + w_node · (weighted per-node class
/// cross-entropy, for models with that head).
fn joint_loss(heads: &Outputs, b: &Batch, cfg: &TrainConfig) -> Result<Tensor> {
    let mut total = loss::cross_entropy(&heads.class, &b.y)?;
    let known = b.mask.sum_all()?.to_scalar::<f32>()?;
    if let (Some(node), true) = (&heads.node, known > 0.0 && cfg.var_loss_weight != 0.0) {
        let logp = candle_nn::ops::log_softmax(node, D::Minus1)?;
        let picked = logp.gather(&b.yv.unsqueeze(1)?, 1)?.squeeze(1)?;
        let var_loss = (picked.mul(&b.mask)?.sum_all()?.neg()? / known as f64)?;
        total = (total + (var_loss * cfg.var_loss_weight)?)?;
    }
    if let (Some(nc), true) = (&heads.node_class, cfg.node_loss_weight != 0.0) {
        let classes = nc.dim(2)?;
        let logp = candle_nn::ops::log_softmax(&nc.reshape(((), classes))?, D::Minus1)?;
        let picked = logp.gather(&b.node_y.unsqueeze(1)?, 1)?.squeeze(1)?;
        let w_sum = b.node_w.sum_all()?.to_scalar::<f32>()? as f64;
        let node_loss = (picked.mul(&b.node_w)?.sum_all()?.neg()? / w_sum)?;
        total = (total + (node_loss * cfg.node_loss_weight)?)?;
    }
    Ok(total)
}

fn count_correct(logits: &Tensor, y: &Tensor) -> Result<usize> {
    let pred = logits.argmax(D::Minus1)?;
    Ok(pred
        .eq(y)?
        .to_dtype(DType::U32)?
        .sum_all()?
        .to_scalar::<u32>()? as usize)
}

fn evaluate_loss(
    net: &Network,
    ds: &Dataset,
    ex: &[Example],
    meta: &ModelMeta,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(f64, f64)> {
    let (mut loss_sum, mut correct) = (0.0, 0usize);
    for chunk in ex.chunks(cfg.batch_size.max(64)) {
        let b = tensors(ds, chunk, meta, device)?;
        let heads = net.outputs(&b.x, false)?;
        loss_sum += joint_loss(&heads, &b, cfg)?.to_scalar::<f32>()? as f64 * chunk.len() as f64;
        correct += count_correct(&heads.class, &b.y)?;
    }
    Ok((loss_sum / ex.len() as f64, correct as f64 / ex.len() as f64))
}

/// Confusion matrix of a loaded model over examples, in batches. A model
/// without a faulty-variable head leaves the variable tallies and the
/// per-variable breakdown empty.
pub fn evaluate<C: WindowClassifier + ?Sized>(
    diag: &C,
    ds: &Dataset,
    ex: &[Example],
    alarm_threshold: f32,
) -> Result<Confusion> {
    let mut conf = Confusion::default();
    for chunk in ex.chunks(64) {
        let windows: Vec<&[Sample]> = chunk.iter().map(|e| ds.window_of(e)).collect();
        let out = diag.classify(&windows)?;
        for (e, inf) in chunk.iter().zip(out) {
            let (pred, confidence) = argmax(&inf.class_probs);
            let pred = FaultClass::from_index(pred).context("class index out of range")?;
            conf.reliability.add(confidence, pred == e.class);
            let fault_prob = 1.0 - inf.class_probs[FaultClass::Healthy.index()];
            let named = inf.var_probs.map(|p| Var::ALL[argmax(&p).0]);
            let var = e.var.zip(named);
            conf.add(e.class, pred, fault_prob, alarm_threshold, var);
            if let (Some(v), Some(ticks)) = (e.var, ds.fault_ticks(e)) {
                if let Some(named) = named {
                    conf.faulty
                        .add(v, e.class, ticks, pred == e.class, named == v);
                }
                let yaw_level = diag.meta().config.yaw_level;
                if blind_spots::blind_spot(v, e.class, ticks, ds.window, yaw_level).is_some() {
                    conf.blind_windows += 1;
                    conf.blind_correct += u64::from(pred == e.class);
                }
            }
        }
    }
    Ok(conf)
}
