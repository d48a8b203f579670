//! Per-step inference latency of the Table 3 STDGCN, side by side in one run:
//! the streaming runner (one column per tick), candle's full-window forward
//! (`Diagnoser::infer`, same and valid padding, 1 and 2 threads) and PyTorch
//! eager recomputing the window (`benches/pytorch_reference.py`, skipped with
//! a message when torch is not importable). Random weights, saved to a
//! temporary weights file that both sides load. Prints one table.
//!
//!     cargo bench --bench inference
//!
//! Environment: UAVDIAG_PYTHON (interpreter, default `python3`),
//! UAVDIAG_BENCH_FULL_STEPS (default 300), UAVDIAG_BENCH_STREAM_STEPS
//! (default 3000). RAYON_NUM_THREADS defaults to 1 here, as in the daemon.

#[path = "../tests/common/counting_alloc.rs"]
mod counting_alloc;
#[path = "common/host.rs"]
mod host;
#[path = "../tests/common/model.rs"]
mod stream_common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use host::{env_usize, loadavg, machine};
use serde::Deserialize;
use serde_json::json;
use uavdiag::model::{save, Diagnoser, ModelConfig, StreamingStdgcn, TemporalPadding};
use uavdiag::variables::Sample;

/// Interleaved rounds: load from other processes falls on every path alike.
const ROUNDS: usize = 5;
const WARMUP: usize = 20;
/// Windows on which PyTorch, candle and the streaming runner are compared.
const CHECK_STARTS: [usize; 3] = [0, 37, 250];
const TOLERANCE: f32 = 1e-4;
const CHILD_FLAG: &str = "--full-forward-child";

// Allocator calls of the streaming step are counted (target: none).
#[global_allocator]
static ALLOCATOR: counting_alloc::Counting = counting_alloc::Counting;

/// CPU time of this process in ms (every thread): what a step cost even
/// when other processes preempt it, as they do on a shared machine.
fn cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 / 1e6
}

/// Wall and CPU times of each step, ms.
#[derive(Debug, Default, Clone, serde::Serialize, Deserialize)]
struct Times {
    wall_ms: Vec<f64>,
    cpu_ms: Vec<f64>,
}

impl Times {
    fn with_capacity(n: usize) -> Times {
        Times {
            wall_ms: Vec::with_capacity(n),
            cpu_ms: Vec::with_capacity(n),
        }
    }

    fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let (c0, t0) = (cpu_ms(), Instant::now());
        let out = f();
        self.wall_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        self.cpu_ms.push(cpu_ms() - c0);
        out
    }
}

/// Median and p99 of per-step wall and CPU times, ms.
#[derive(Debug, Clone, Copy)]
struct Stats {
    median: f64,
    p99: f64,
    cpu_median: f64,
    cpu_p99: f64,
    n: usize,
}

impl Stats {
    fn of(t: &Times) -> Stats {
        let quantiles = |times: &[f64]| {
            let mut v = times.to_vec();
            v.sort_by(f64::total_cmp);
            let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
            (at(0.5), at(0.99))
        };
        let (median, p99) = quantiles(&t.wall_ms);
        let (cpu_median, cpu_p99) = quantiles(&t.cpu_ms);
        Stats {
            median,
            p99,
            cpu_median,
            cpu_p99,
            n: t.wall_ms.len(),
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

fn warm_up(models: &[&Diagnoser], flight: &[Sample]) -> Result<()> {
    for d in models {
        for i in 0..WARMUP {
            d.infer(&flight[i..i + d.window()])?;
        }
    }
    Ok(())
}

/// Full-window forwards of each model, `rounds` interleaved rounds of
/// `per_round` steps each, the window sliding along `flight` from its start.
fn time_full(
    models: &[&Diagnoser],
    flight: &[Sample],
    per_round: usize,
    rounds: usize,
    times: &mut [Times],
) -> Result<()> {
    for r in 0..rounds {
        for (d, t) in models.iter().zip(&mut *times) {
            for i in r * per_round..(r + 1) * per_round {
                let window = &flight[i..i + d.window()];
                std::hint::black_box(t.time(|| d.infer(window))?);
            }
        }
    }
    Ok(())
}

/// The child process: full forwards under this process's RAYON_NUM_THREADS
/// (candle sizes its pool once, from the environment). Prints the times as
/// JSON on stdout.
fn child(args: &[String]) -> Result<()> {
    let [steps, flight_len, weights @ ..] = args else {
        bail!("{CHILD_FLAG} STEPS FLIGHT_LEN WEIGHTS...");
    };
    let flight = stream_common::flight(flight_len.parse()?, 12);
    let models = weights
        .iter()
        .map(Diagnoser::load)
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Diagnoser> = models.iter().collect();
    warm_up(&refs, &flight)?;
    let mut times = vec![Times::default(); refs.len()];
    let steps: usize = steps.parse()?;
    time_full(&refs, &flight, steps / ROUNDS, ROUNDS, &mut times)?;
    println!("{}", serde_json::to_string(&times)?);
    Ok(())
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Class and node logits of candle's full forward on the window at `start`.
fn candle_logits(d: &Diagnoser, flight: &[Sample], start: usize) -> Result<Vec<f32>> {
    let x = d.preprocess(&[&flight[start..start + d.window()]])?;
    let (class, node) = d.model().forward_t(&x, false)?;
    let mut v = class.flatten_all()?.to_vec1::<f32>()?;
    v.extend(node.flatten_all()?.to_vec1::<f32>()?);
    Ok(v)
}

#[derive(Deserialize)]
struct TorchCheck {
    start: usize,
    class_logits: Vec<f32>,
    node_logits: Vec<f32>,
}

#[derive(Deserialize)]
struct TorchModel {
    #[serde(flatten)]
    times: Times,
    check: Vec<TorchCheck>,
}

#[derive(Deserialize)]
struct TorchRun {
    torch: String,
    threads: usize,
    models: std::collections::HashMap<String, TorchModel>,
}

/// PyTorch's times per model name, or why there are none.
enum Torch {
    Ran(TorchRun),
    Skipped(String),
}

fn run_pytorch(
    dir: &Path,
    flight: &[Sample],
    models: &[(&str, &Path)],
    steps: usize,
) -> Result<Torch> {
    let python = std::env::var("UAVDIAG_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pytorch_reference.py");
    let input = dir.join("torch_in.json");
    let output = dir.join("torch_out.json");
    let request = json!({
        "samples": flight,
        "models": models.iter().map(|(name, path)| json!({"name": name, "weights": path})).collect::<Vec<_>>(),
        "steps": steps,
        "rounds": ROUNDS,
        "warmup": WARMUP,
        "check_starts": CHECK_STARTS,
    });
    std::fs::write(&input, serde_json::to_vec(&request)?)?;
    let run = match Command::new(&python)
        .arg(&script)
        .arg(&input)
        .arg(&output)
        .env("OMP_NUM_THREADS", "1")
        .output()
    {
        Ok(run) => run,
        Err(e) => return Ok(Torch::Skipped(format!("cannot run {python}: {e}"))),
    };
    ensure!(
        run.status.success(),
        "{} failed ({}):\n{}",
        script.display(),
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let value: serde_json::Value = serde_json::from_slice(&std::fs::read(&output)?)
        .with_context(|| format!("{} wrote no JSON", script.display()))?;
    if let Some(reason) = value.get("skipped").and_then(|v| v.as_str()) {
        return Ok(Torch::Skipped(reason.to_string()));
    }
    Ok(Torch::Ran(serde_json::from_value(value)?))
}

fn row(name: &str, s: Stats, check: &str) {
    println!(
        "{name:<46} {:>7.3} {:>7.3} {:>8.3} {:>8.3} {:>6} {check:>16}",
        s.median, s.p99, s.cpu_median, s.cpu_p99, s.n
    );
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    // Edition 2021: set_var is safe; no other thread has started yet.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    uavdiag::model::alloc_tuning::keep_large_allocations();
    if let Some(i) = args.iter().position(|a| a == CHILD_FLAG) {
        return child(&args[i + 1..]);
    }

    let full_steps = env_usize("UAVDIAG_BENCH_FULL_STEPS", 300)?.max(ROUNDS);
    let stream_steps = env_usize("UAVDIAG_BENCH_STREAM_STEPS", 3000)?.max(ROUNDS);
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_default();
    let load_before = loadavg();

    // The Table 3 network in both paddings, random weights, via a weights file.
    let dir = TempDir(std::env::temp_dir().join(format!("uavdiag-bench-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0)?;
    let mut paths = Vec::new();
    for (name, padding) in [
        ("same", TemporalPadding::Same),
        ("valid", TemporalPadding::Valid),
    ] {
        let cfg = ModelConfig {
            temporal_padding: padding,
            ..Default::default()
        };
        let (vm, d) = stream_common::random_model(&cfg, 7);
        let path = dir.0.join(format!("{name}.safetensors"));
        save(&vm, d.meta(), &path)?;
        paths.push((name, path));
    }
    let same = Diagnoser::load(&paths[0].1)?;
    let valid = Diagnoser::load(&paths[1].1)?;
    let window = valid.window();
    let stream_warmup = window + 200;
    let flight_len = (stream_warmup + stream_steps).max(window + full_steps.max(WARMUP) + 300);
    let flight = stream_common::flight(flight_len, 12);

    // The streaming runner and candle's full forward agree on the same window.
    let mut stream_check = 0f32;
    for &start in &CHECK_STARTS {
        let mut s = StreamingStdgcn::new(&valid)?;
        for x in &flight[..start + window] {
            s.push(x)?;
        }
        let (c, n) = s
            .logits()
            .context("no streaming result after a full window")?;
        let got: Vec<f32> = c.iter().chain(n.iter()).copied().collect();
        stream_check =
            stream_check.max(max_abs_diff(&got, &candle_logits(&valid, &flight, start)?));
    }
    ensure!(
        stream_check <= TOLERANCE,
        "streaming logits differ from the full forward by {stream_check:e}"
    );

    // Streaming steps and full forwards, interleaved.
    let mut stream = StreamingStdgcn::new(&valid)?;
    for x in &flight[..stream_warmup] {
        stream.push(x)?;
    }
    let mut stream_times = Times::with_capacity(stream_steps);
    let mut allocations = 0u64;
    let stream_round = stream_steps / ROUNDS;
    let full_round = full_steps / ROUNDS;
    warm_up(&[&same, &valid], &flight)?;
    let mut full_times = vec![Times::with_capacity(full_steps); 2];
    for r in 0..ROUNDS {
        for x in &flight[stream_warmup + r * stream_round..][..stream_round] {
            // Counting only the step itself, not the recording of its time.
            let (out, n) = stream_times.time(|| counting_alloc::counted(|| stream.push(x)));
            allocations += n;
            ensure!(matches!(out, Ok(Some(_))), "streaming step gave {out:?}");
        }
        let from = &flight[r * full_round..];
        time_full(&[&same, &valid], from, full_round, 1, &mut full_times)?;
    }
    let streaming = Stats::of(&stream_times);
    let full_same = Stats::of(&full_times[0]);
    let full_valid = Stats::of(&full_times[1]);

    // Two candle threads, in a child process (the pool is sized at start).
    let child_out = Command::new(std::env::current_exe()?)
        .arg(CHILD_FLAG)
        .arg(full_steps.to_string())
        .arg(flight_len.to_string())
        .args(paths.iter().map(|(_, p)| p))
        .env("RAYON_NUM_THREADS", "2")
        .output()?;
    ensure!(
        child_out.status.success(),
        "2-thread child failed: {}",
        String::from_utf8_lossy(&child_out.stderr)
    );
    let two: Vec<Times> = serde_json::from_slice(&child_out.stdout)?;
    let (two_same, two_valid) = (Stats::of(&two[0]), Stats::of(&two[1]));

    let named: Vec<(&str, &Path)> = paths.iter().map(|(n, p)| (*n, p.as_path())).collect();
    let torch = run_pytorch(&dir.0, &flight, &named, full_steps)?;

    println!();
    println!("STDGCN, Table 3 network (channels 32,64, K 9, window {window}, 16 variables), batch 1, random weights");
    println!(
        "{}; RAYON_NUM_THREADS={threads}; load average {load_before} before, {} after",
        machine(),
        loadavg()
    );
    println!(
        "{:<46} {:>15} {:>17} {:>6} {:>16}",
        "per step", "wall ms", "CPU ms (process)", "", ""
    );
    println!(
        "{:<46} {:>7} {:>7} {:>8} {:>8} {:>6} {:>16}",
        "", "median", "p99", "median", "p99", "steps", "max|Δlogit|"
    );
    let check = format!("{stream_check:.1e} vs full");
    row(
        &format!("candle streaming step, valid ({:?})", stream.isa()),
        streaming,
        &check,
    );
    row("candle full forward, same, 1 thread", full_same, "");
    row("candle full forward, valid, 1 thread", full_valid, "");
    row("candle full forward, same, 2 threads", two_same, "");
    row("candle full forward, valid, 2 threads", two_valid, "");
    let mut torch_stats = None;
    match &torch {
        Torch::Skipped(reason) => println!("PyTorch eager: skipped: {reason}"),
        Torch::Ran(run) => {
            let mut stats = Vec::new();
            for (name, d) in [("same", &same), ("valid", &valid)] {
                let m = run
                    .models
                    .get(name)
                    .with_context(|| format!("PyTorch gave no result for {name}"))?;
                let mut diff = 0f32;
                for c in &m.check {
                    let mut got = c.class_logits.clone();
                    got.extend(&c.node_logits);
                    diff = diff.max(max_abs_diff(&got, &candle_logits(d, &flight, c.start)?));
                }
                ensure!(
                    m.check.len() == CHECK_STARTS.len() && diff <= TOLERANCE,
                    "PyTorch's {name} network differs from candle's by {diff:e}: not the same network"
                );
                let s = Stats::of(&m.times);
                row(
                    &format!(
                        "PyTorch {} eager, {name}, {} thread(s)",
                        run.torch, run.threads
                    ),
                    s,
                    &format!("{diff:.1e} vs candle"),
                );
                stats.push(s);
            }
            torch_stats = Some((stats[0], stats[1]));
        }
    }

    let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
    println!("ratios of medians:");
    println!(
        "  full same / streaming              {:>7.1}x",
        full_same.median / streaming.median
    );
    println!(
        "  full same, 2 threads / 1 thread    {:>7.2}x",
        two_same.median / full_same.median
    );
    println!(
        "  full valid, 2 threads / 1 thread   {:>7.2}x",
        two_valid.median / full_valid.median
    );
    if let Some((t_same, t_valid)) = torch_stats {
        let speedup = t_valid.median / streaming.median;
        println!(
            "  PyTorch valid / streaming          {speedup:>7.1}x   (target >= 10x: {})",
            verdict(speedup >= 10.0)
        );
        println!(
            "  PyTorch same / streaming           {:>7.1}x",
            t_same.median / streaming.median
        );
        for (name, full, t) in [("same", full_same, t_same), ("valid", full_valid, t_valid)] {
            let r = full.median / t.median;
            println!(
                "  candle full {name:<5} / PyTorch {name:<5}  {r:>7.2}x   (target <= 1.5x: {})",
                verdict(r <= 1.5)
            );
        }
    }
    println!(
        "streaming step p99 {:.3} ms wall (target <= 0.5 ms: {}), {:.3} ms CPU ({}); {} of {} steps over 0.5 ms wall, {} over 0.5 ms CPU",
        streaming.p99,
        verdict(streaming.p99 <= 0.5),
        streaming.cpu_p99,
        verdict(streaming.cpu_p99 <= 0.5),
        stream_times.wall_ms.iter().filter(|&&t| t > 0.5).count(),
        streaming.n,
        stream_times.cpu_ms.iter().filter(|&&t| t > 0.5).count(),
    );
    println!(
        "allocator calls in {} streaming steps: {allocations} (target 0: {})",
        streaming.n,
        verdict(allocations == 0)
    );
    Ok(())
}
