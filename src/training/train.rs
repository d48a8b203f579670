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
use crate::model::{self, ModelConfig, ModelMeta, Provenance, Stdgcn};
use crate::training::dataset::{Dataset, Example};
use crate::training::metrics::Confusion;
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
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct EpochStats {
    pub epoch: usize,
    pub train_loss: f64,
    pub train_acc: f64,
    pub val_loss: f64,
    pub val_acc: f64,
    pub seconds: f64,
}

/// What a training run leaves behind.
pub struct Trained {
    pub varmap: VarMap,
    pub model: Stdgcn,
    /// Normalisation, configuration and provenance, ready to save.
    pub meta: ModelMeta,
    pub history: Vec<EpochStats>,
    pub best_epoch: usize,
    pub seconds: f64,
}

impl Trained {
    pub fn diagnoser(&self) -> Result<model::Diagnoser> {
        Ok(model::Diagnoser::from_parts(
            self.model.clone(),
            self.meta.clone(),
        )?)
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
    anyhow::ensure!(!train.is_empty(), "training set is empty");
    let device = Device::Cpu;
    let start = match &cfg.init {
        Some(path) => Some(
            model::weights::load(path)
                .with_context(|| format!("loading the initial model {}", path.display()))?,
        ),
        None => None,
    };
    let (mean, std) = match &start {
        Some((from, _)) => {
            anyhow::ensure!(
                from.config == *model_cfg && (from.rate_hz - rate_hz).abs() < 1e-9,
                "the initial model is {:?} at {} Hz; training asked for {:?} at {rate_hz} Hz",
                from.config,
                from.rate_hz,
                model_cfg
            );
            (from.norm_mean, from.norm_std)
        }
        None => fit_normalization(ds, train),
    };
    let mut meta = ModelMeta::new(model_cfg.clone(), mean, std, rate_hz, provenance);
    let varmap = VarMap::new();
    let vb = model::seeded_var_builder(&varmap, cfg.seed, DType::F32, &device);
    let adj = model::a_hat(model_cfg.use_graph, &device)?;
    let net = Stdgcn::new(model_cfg, &adj, vb)?;
    if let Some((_, tensors)) = &start {
        for (name, var) in varmap.data().lock().expect("varmap lock").iter() {
            let t = tensors
                .get(name)
                .with_context(|| format!("the initial model has no tensor {name}"))?;
            var.set(t)?;
        }
    }
    let mut opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: cfg.learning_rate,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;

    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut history = Vec::new();
    let mut best = (f64::INFINITY, 0usize);
    let started = Instant::now();
    let bar = progress_bar(cfg, train.len());

    for epoch in 1..=cfg.epochs {
        let t0 = Instant::now();
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct, mut seen) = (0.0, 0usize, 0usize);
        if let Some(b) = &bar {
            b.reset();
            b.set_prefix(format!("epoch {epoch}/{}", cfg.epochs));
        }
        for chunk in order.chunks(cfg.batch_size) {
            let batch: Vec<Example> = chunk.iter().map(|&i| train[i]).collect();
            let (x, y, yv, mask) = tensors(ds, &batch, &meta, &device)?;
            let (logits, node_logits) = net.forward_t(&x, true)?;
            let loss = joint_loss(&logits, &node_logits, &y, &yv, &mask, cfg.var_loss_weight)?;
            opt.backward_step(&loss)?;
            let l = loss.to_scalar::<f32>()? as f64;
            loss_sum += l * batch.len() as f64;
            correct += count_correct(&logits, &y)?;
            seen += batch.len();
            if let Some(b) = &bar {
                b.inc(batch.len() as u64);
                b.set_message(format!(
                    "loss {:.4} acc {:.3}",
                    loss_sum / seen as f64,
                    correct as f64 / seen as f64
                ));
            }
        }
        let (val_loss, val_acc) = if val.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            evaluate_loss(&net, ds, val, &meta, cfg, &device)?
        };
        let stats = EpochStats {
            epoch,
            train_loss: loss_sum / seen as f64,
            train_acc: correct as f64 / seen as f64,
            val_loss,
            val_acc,
            seconds: t0.elapsed().as_secs_f64(),
        };
        tracing::info!(
            "epoch {epoch}: train loss {:.4} acc {:.4}, val loss {:.4} acc {:.4} ({:.1} s)",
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
            meta.provenance.metrics =
                serde_json::json!({ "epoch": epoch, "val_acc": val_acc, "val_loss": val_loss });
            model::save(
                &varmap,
                &meta,
                dir.join(format!("epoch-{epoch:03}.safetensors")),
            )
            .with_context(|| format!("writing checkpoint of epoch {epoch}"))?;
            if improved {
                model::save(&varmap, &meta, dir.join("best.safetensors"))?;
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
    // Continue with the best epoch's weights.
    if let Some(dir) = checkpoint_dir {
        let best_path = dir.join("best.safetensors");
        if best_path.exists() {
            varmap_load(&varmap, &best_path)?;
        }
    }
    Ok(Trained {
        varmap,
        model: net,
        meta,
        history,
        best_epoch: best.1,
        seconds: started.elapsed().as_secs_f64(),
    })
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

/// Inputs and labels of a batch: x [B,T,N], class labels [B], variable
/// labels [B] (0 where unknown) and the mask of windows whose variable is known.
fn tensors(
    ds: &Dataset,
    batch: &[Example],
    meta: &ModelMeta,
    device: &Device,
) -> Result<(Tensor, Tensor, Tensor, Tensor)> {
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
    let n = batch.len();
    Ok((
        x,
        Tensor::from_vec(y, n, device)?,
        Tensor::from_vec(yv, n, device)?,
        Tensor::from_vec(mask, n, device)?,
    ))
}

/// Class cross-entropy + w · (variable cross-entropy over the windows whose
/// faulty variable is known).
fn joint_loss(
    logits: &Tensor,
    node_logits: &Tensor,
    y: &Tensor,
    yv: &Tensor,
    mask: &Tensor,
    w: f64,
) -> Result<Tensor> {
    let class_loss = loss::cross_entropy(logits, y)?;
    let known = mask.sum_all()?.to_scalar::<f32>()?;
    if known == 0.0 || w == 0.0 {
        return Ok(class_loss);
    }
    let logp = candle_nn::ops::log_softmax(node_logits, D::Minus1)?;
    let picked = logp.gather(&yv.unsqueeze(1)?, 1)?.squeeze(1)?;
    let var_loss = (picked.mul(mask)?.sum_all()?.neg()? / known as f64)?;
    Ok((class_loss + (var_loss * w)?)?)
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
    net: &Stdgcn,
    ds: &Dataset,
    ex: &[Example],
    meta: &ModelMeta,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(f64, f64)> {
    let (mut loss_sum, mut correct) = (0.0, 0usize);
    for chunk in ex.chunks(cfg.batch_size.max(64)) {
        let (x, y, yv, mask) = tensors(ds, chunk, meta, device)?;
        let (logits, node_logits) = net.forward_t(&x, false)?;
        loss_sum += joint_loss(&logits, &node_logits, &y, &yv, &mask, cfg.var_loss_weight)?
            .to_scalar::<f32>()? as f64
            * chunk.len() as f64;
        correct += count_correct(&logits, &y)?;
    }
    Ok((loss_sum / ex.len() as f64, correct as f64 / ex.len() as f64))
}

/// Confusion matrix of a loaded model over examples, in batches.
pub fn evaluate(
    diag: &model::Diagnoser,
    ds: &Dataset,
    ex: &[Example],
    alarm_threshold: f32,
) -> Result<Confusion> {
    let mut conf = Confusion::default();
    for chunk in ex.chunks(64) {
        let windows: Vec<&[Sample]> = chunk.iter().map(|e| ds.window_of(e)).collect();
        let out = diag.infer_batch(&windows)?;
        for (e, inf) in chunk.iter().zip(out) {
            let (pred, _) = inf.class();
            let fault_prob = 1.0 - inf.class_probs[FaultClass::Healthy.index()];
            let var = e.var.map(|v| (v, inf.variable().0));
            conf.add(e.class, pred, fault_prob, alarm_threshold, var);
            if let (Some((v, named)), Some(ticks)) = (var, ds.fault_ticks(e)) {
                conf.faulty
                    .add(v, e.class, ticks, pred == e.class, named == v);
            }
        }
    }
    Ok(conf)
}
