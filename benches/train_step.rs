//! CPU cost of one training optimizer step of the shipped STDGCN (valid
//! padding, Table 3 channels), per window: candle exactly as src/train.rs
//! runs it (`Stdgcn::forward_t(x, true)`, the joint loss, `AdamW::backward_step`,
//! batch 32) next to PyTorch eager's CPU training step of the same network
//! from the same initial weights on the same batches
//! (`benches/pytorch_reference.py --train`, skipped with a message when
//! torch is not importable). Rounds of the two alternate, so load from other
//! processes falls on both alike. Prints one table.
//!
//!     RAYON_NUM_THREADS=1 CANDLE_NUM_THREADS=1 UAVDIAG_PYTHON=/tmp/torchvenv/bin/python \
//!         nice -n 10 cargo bench --bench train_step
//!
//! Environment: UAVDIAG_PYTHON (interpreter with torch, default `python3`),
//! UAVDIAG_BENCH_TRAIN_ROUNDS (default 5), UAVDIAG_BENCH_TRAIN_STEPS (steps
//! per round, default 4), UAVDIAG_BENCH_NO_TORCH=1 (candle only).
//! RAYON_NUM_THREADS and CANDLE_NUM_THREADS default to 1 here, as training runs.

#[path = "common/host.rs"]
mod host;
#[path = "../tests/common/model.rs"]
mod stream_common;

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use candle_core::{DType, Device, Tensor, D};
use candle_nn::{loss, AdamW, Optimizer, ParamsAdamW, VarMap};
use host::{env_usize, loadavg, machine};
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use serde_json::json;
use uavdiag::classes::N_CLASSES;
use uavdiag::model::{
    a_hat, save, seeded_var_builder, ModelConfig, ModelMeta, Provenance, Stdgcn, TemporalPadding,
};
use uavdiag::variables::{Sample, N_VARS};

const BATCH: usize = 32;
/// Distinct batches the steps cycle through (the same on both sides).
const BATCHES: usize = 4;
const WARMUP_STEPS: usize = 2;
/// src/train.rs's defaults.
const LEARNING_RATE: f64 = 1e-3;
const VAR_LOSS_WEIGHT: f64 = 0.5;
/// Steps whose losses the two sides must agree on (same weights, same
/// batches: the same network in train mode, the same optimizer).
const CHECK_STEPS: usize = 3;
const FIRST_LOSS_TOLERANCE: f64 = 1e-4;
/// Relative, after Adam updates (its first steps move every weight by
/// about ±lr whatever the gradient's size, so rounding shows more).
const LATER_LOSS_TOLERANCE: f64 = 1e-3;

/// (user + system CPU time of this process in ms, minor page faults).
fn rusage() -> (f64, i64) {
    // SAFETY: getrusage fills one rusage struct through a valid pointer.
    let r = unsafe {
        let mut r: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut r);
        r
    };
    let ms = |t: libc::timeval| t.tv_sec as f64 * 1e3 + t.tv_usec as f64 / 1e3;
    (ms(r.ru_utime) + ms(r.ru_stime), r.ru_minflt)
}

/// Wall and CPU ms and minor faults of each step (whole batch).
#[derive(Debug, Default, Clone, Deserialize)]
struct Times {
    wall_ms: Vec<f64>,
    cpu_ms: Vec<f64>,
    minflt: Vec<f64>,
}

impl Times {
    fn extend(&mut self, other: Times) {
        self.wall_ms.extend(other.wall_ms);
        self.cpu_ms.extend(other.cpu_ms);
        self.minflt.extend(other.minflt);
    }
}

/// Per-window figures: median and the spread of the steps (min, max).
struct Stats {
    cpu: [f64; 3],
    wall: [f64; 3],
    faults: f64,
    steps: usize,
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

impl Stats {
    fn of(t: &Times) -> Stats {
        let per_window = |v: &[f64]| {
            let w: Vec<f64> = v.iter().map(|x| x / BATCH as f64).collect();
            let min = w.iter().copied().fold(f64::INFINITY, f64::min);
            let max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            [median(&w), min, max]
        };
        Stats {
            cpu: per_window(&t.cpu_ms),
            wall: per_window(&t.wall_ms),
            faults: median(&t.minflt),
            steps: t.cpu_ms.len(),
        }
    }
}

/// Removes the temporary weights and exchange files however the bench ends.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One batch as src/train.rs builds it: normalised windows `[B, T, N]`,
/// class labels, faulty-variable labels (0 where unknown) and their mask.
struct Batch {
    x: Tensor,
    y: Vec<u32>,
    yv: Vec<u32>,
    mask: Vec<f32>,
}

impl Batch {
    fn tensors(&self, dev: &Device) -> Result<(Tensor, Tensor, Tensor)> {
        Ok((
            Tensor::new(self.y.as_slice(), dev)?,
            Tensor::new(self.yv.as_slice(), dev)?,
            Tensor::new(self.mask.as_slice(), dev)?,
        ))
    }
}

/// `BATCHES` batches of windows cut from one flight-like series, with
/// random labels (a healthy window, class 0, has no faulty variable).
fn batches(meta: &ModelMeta, window: usize) -> Result<Vec<Batch>> {
    let flight: Vec<Sample> = stream_common::flight(window + BATCHES * BATCH * 7, 21);
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut out = Vec::with_capacity(BATCHES);
    for b in 0..BATCHES {
        let windows: Vec<&[Sample]> = (0..BATCH)
            .map(|i| {
                let start = (b * BATCH + i) * 7;
                &flight[start..start + window]
            })
            .collect();
        let x = meta.preprocess(&windows)?;
        let y: Vec<u32> = (0..BATCH)
            .map(|_| rng.random_range(0..N_CLASSES as u32))
            .collect();
        let yv: Vec<u32> = y
            .iter()
            .map(|&c| {
                if c == 0 {
                    0
                } else {
                    rng.random_range(0..N_VARS as u32)
                }
            })
            .collect();
        let mask = y.iter().map(|&c| if c == 0 { 0.0 } else { 1.0 }).collect();
        out.push(Batch { x, y, yv, mask });
    }
    Ok(out)
}

/// src/train.rs's joint loss (private there): class cross-entropy +
/// w · the faulty-variable cross-entropy over the windows whose variable is known.
fn joint_loss(
    logits: &Tensor,
    node_logits: &Tensor,
    y: &Tensor,
    yv: &Tensor,
    mask: &Tensor,
    w: f64,
) -> candle_core::Result<Tensor> {
    let class_loss = loss::cross_entropy(logits, y)?;
    let known = mask.sum_all()?.to_scalar::<f32>()?;
    if known == 0.0 || w == 0.0 {
        return Ok(class_loss);
    }
    let logp = candle_nn::ops::log_softmax(node_logits, D::Minus1)?;
    let picked = logp.gather(&yv.unsqueeze(1)?, 1)?.squeeze(1)?;
    let var_loss = (picked.mul(mask)?.sum_all()?.neg()? / known as f64)?;
    class_loss + (var_loss * w)?
}

/// The candle side: the network and its optimizer, as src/train.rs sets them up.
struct CandleTrainer {
    net: Stdgcn,
    opt: AdamW,
    labels: Vec<(Tensor, Tensor, Tensor)>,
}

impl CandleTrainer {
    /// One optimizer step on batch `i`; returns the loss.
    fn step(&mut self, batches: &[Batch], i: usize) -> Result<f32> {
        let (y, yv, mask) = &self.labels[i];
        let (logits, node_logits) = self.net.forward_t(&batches[i].x, true)?;
        let loss = joint_loss(&logits, &node_logits, y, yv, mask, VAR_LOSS_WEIGHT)?;
        self.opt.backward_step(&loss)?;
        Ok(loss.to_scalar::<f32>()?)
    }

    fn timed_steps(&mut self, batches: &[Batch], from: usize, n: usize) -> Result<Times> {
        let mut t = Times::default();
        for s in from..from + n {
            let (c0, f0) = rusage();
            let w0 = Instant::now();
            std::hint::black_box(self.step(batches, s % BATCHES)?);
            t.wall_ms.push(w0.elapsed().as_secs_f64() * 1e3);
            let (c1, f1) = rusage();
            t.cpu_ms.push(c1 - c0);
            t.minflt.push((f1 - f0) as f64);
        }
        Ok(t)
    }
}

#[derive(Deserialize)]
struct TorchReady {
    torch: String,
    threads: usize,
    losses: Vec<f64>,
}

/// PyTorch's training loop in a child process, driven one round at a time
/// over its stdin/stdout.
struct TorchTrainer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    ready: TorchReady,
}

enum Torch {
    Ran(TorchTrainer),
    Skipped(String),
}

impl TorchTrainer {
    fn start(dir: &Path, weights: &Path, batches: &[Batch]) -> Result<Torch> {
        if std::env::var_os("UAVDIAG_BENCH_NO_TORCH").is_some() {
            return Ok(Torch::Skipped("UAVDIAG_BENCH_NO_TORCH is set".into()));
        }
        let python = std::env::var("UAVDIAG_PYTHON").unwrap_or_else(|_| "python3".into());
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pytorch_reference.py");
        let input = dir.join("torch_train_in.json");
        let request = json!({
            "weights": weights,
            "batches": batches.iter().map(|b| Ok(json!({
                "x": b.x.to_vec3::<f32>()?,
                "y": b.y,
                "yv": b.yv,
                "mask": b.mask,
            }))).collect::<Result<Vec<_>>>()?,
            "learning_rate": LEARNING_RATE,
            "var_loss_weight": VAR_LOSS_WEIGHT,
            "check_steps": CHECK_STEPS,
            "warmup": WARMUP_STEPS,
        });
        std::fs::write(&input, serde_json::to_vec(&request)?)?;
        let mut child = match Command::new(&python)
            .arg(&script)
            .arg("--train")
            .arg(&input)
            .env("OMP_NUM_THREADS", "1")
            .env("MKL_NUM_THREADS", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
        {
            Ok(c) => c,
            Err(e) => return Ok(Torch::Skipped(format!("cannot run {python}: {e}"))),
        };
        let stdin = child.stdin.take().context("child stdin")?;
        let mut stdout = BufReader::new(child.stdout.take().context("child stdout")?);
        let line = read_line(&mut stdout, &script)?;
        let value: serde_json::Value = serde_json::from_str(&line)
            .with_context(|| format!("{} said {line:?}", script.display()))?;
        if let Some(reason) = value.get("skipped").and_then(|v| v.as_str()) {
            let _ = child.wait();
            return Ok(Torch::Skipped(reason.to_string()));
        }
        let ready = serde_json::from_value(value)?;
        Ok(Torch::Ran(TorchTrainer {
            child,
            stdin,
            stdout,
            ready,
        }))
    }

    fn timed_steps(&mut self, from: usize, n: usize) -> Result<Times> {
        writeln!(self.stdin, "{from} {n}")?;
        self.stdin.flush()?;
        let line = read_line(&mut self.stdout, Path::new("pytorch_reference.py"))?;
        Ok(serde_json::from_str(&line)?)
    }

    fn finish(mut self) -> Result<()> {
        drop(self.stdin);
        let status = self.child.wait()?;
        ensure!(status.success(), "pytorch_reference.py --train: {status}");
        Ok(())
    }
}

fn read_line(r: &mut impl BufRead, script: &Path) -> Result<String> {
    let mut line = String::new();
    if r.read_line(&mut line)? == 0 {
        bail!("{} ended without an answer", script.display());
    }
    Ok(line)
}

fn row(name: &str, s: &Stats) {
    println!(
        "{name:<40} {:>7.2} {:>7.2} {:>7.2} {:>8.2} {:>7.2} {:>7.2} {:>8.0} {:>6}",
        s.cpu[0], s.cpu[1], s.cpu[2], s.wall[0], s.wall[1], s.wall[2], s.faults, s.steps
    );
}

fn main() -> Result<()> {
    // Edition 2021: set_var is safe; no other thread has started yet, and
    // candle reads both once, on first use.
    for var in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(var).is_none() {
            std::env::set_var(var, "1");
        }
    }
    // As the binary's main does before training.
    uavdiag::model::alloc_tuning::keep_large_allocations();
    let rounds = env_usize("UAVDIAG_BENCH_TRAIN_ROUNDS", 5)?.max(1);
    let per_round = env_usize("UAVDIAG_BENCH_TRAIN_STEPS", 4)?.max(1);
    let load_before = loadavg();

    let dev = Device::Cpu;
    let cfg = ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..Default::default()
    };
    let varmap = VarMap::new();
    let net = Stdgcn::new(
        &cfg,
        &a_hat(cfg.use_graph, &dev)?,
        seeded_var_builder(&varmap, 0, DType::F32, &dev),
    )?;
    let (mean, std) = stream_common::normalisation();
    let meta = ModelMeta::new(
        cfg.clone(),
        mean,
        std,
        stream_common::RATE_HZ,
        Provenance::default(),
    );
    let batches = batches(&meta, cfg.window)?;

    // The initial weights, for PyTorch to start from.
    let dir =
        TempDir(std::env::temp_dir().join(format!("uavdiag-train-bench-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0)?;
    let weights = dir.0.join("init.safetensors");
    save(&varmap, &meta, &weights)?;
    let torch = TorchTrainer::start(&dir.0, &weights, &batches)?;

    let opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: LEARNING_RATE,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let labels = batches
        .iter()
        .map(|b| b.tensors(&dev))
        .collect::<Result<Vec<_>>>()?;
    let mut candle = CandleTrainer { net, opt, labels };
    // The first steps are the check (the same steps PyTorch took), then warm-up.
    let mut losses = Vec::new();
    for s in 0..CHECK_STEPS.max(WARMUP_STEPS) {
        losses.push(candle.step(&batches, s % BATCHES)? as f64);
    }
    let mut loss_check = None;
    let mut torch = match torch {
        Torch::Ran(t) => {
            ensure!(
                t.ready.losses.len() == CHECK_STEPS,
                "PyTorch gave {} check losses, expected {CHECK_STEPS}",
                t.ready.losses.len()
            );
            let mut worst = 0f64;
            for (s, (c, p)) in losses.iter().zip(&t.ready.losses).enumerate() {
                let d = (c - p).abs();
                if s == 0 {
                    ensure!(
                        d <= FIRST_LOSS_TOLERANCE,
                        "first-step loss: candle {c}, PyTorch {p}: not the same network"
                    );
                } else {
                    ensure!(
                        d <= LATER_LOSS_TOLERANCE * p.abs().max(1.0),
                        "loss of step {}: candle {c}, PyTorch {p}: not the same training",
                        s + 1
                    );
                }
                worst = worst.max(d);
            }
            loss_check = Some(worst);
            Some(t)
        }
        Torch::Skipped(reason) => {
            println!("PyTorch training step: skipped: {reason}");
            None
        }
    };

    let mut candle_times = Times::default();
    let mut torch_times = Times::default();
    let mut next = CHECK_STEPS.max(WARMUP_STEPS);
    for _ in 0..rounds {
        candle_times.extend(candle.timed_steps(&batches, next, per_round)?);
        if let Some(t) = &mut torch {
            torch_times.extend(t.timed_steps(next, per_round)?);
        }
        next += per_round;
    }

    println!();
    println!(
        "STDGCN training step (valid padding, channels {:?}, K {}, window {}, {} variables), \
         batch {BATCH}, Adam lr {LEARNING_RATE}, train-mode batch norm",
        cfg.channels, cfg.kernel, cfg.window, cfg.n_vars
    );
    println!(
        "{}; RAYON_NUM_THREADS={} CANDLE_NUM_THREADS={}; load average {load_before} before, {} after",
        machine(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_default(),
        std::env::var("CANDLE_NUM_THREADS").unwrap_or_default(),
        loadavg()
    );
    println!(
        "{:<40} {:>23} {:>24} {:>8} {:>6}",
        "per window (step / 32)", "CPU ms (process)", "wall ms", "faults", ""
    );
    println!(
        "{:<40} {:>7} {:>7} {:>7} {:>8} {:>7} {:>7} {:>8} {:>6}",
        "", "median", "min", "max", "median", "min", "max", "/step", "steps"
    );
    let c = Stats::of(&candle_times);
    row("candle 0.11.1 (forward_t, joint loss, AdamW)", &c);
    if let Some(t) = torch {
        let p = Stats::of(&torch_times);
        row(
            &format!(
                "PyTorch {} eager, {} thread(s)",
                t.ready.torch, t.ready.threads
            ),
            &p,
        );
        println!(
            "candle / PyTorch, median CPU per window: {:.2}x (target <= 1: {}); \
             first {CHECK_STEPS} losses agree within {:.1e}",
            c.cpu[0] / p.cpu[0],
            if c.cpu[0] <= p.cpu[0] {
                "met"
            } else {
                "MISSED"
            },
            loss_check.unwrap_or(f64::NAN)
        );
        t.finish()?;
    }
    println!(
        "candle median CPU per window {:.2} ms (target <= 15 ms: {})",
        c.cpu[0],
        if c.cpu[0] <= 15.0 { "met" } else { "MISSED" }
    );
    Ok(())
}
