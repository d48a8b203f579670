//! What runs the model: one enum over the ways of running it, so the
//! inference thread, `uavdiag diagnose` and the benchmarks need not know which.
//!
//! - [`Engine::Full`]: the whole window through [`Diagnoser`] at every tick.
//! - [`Engine::Streaming`]: [`StreamingStdgcn`], one new column per layer per
//!   tick (valid-padding models only). Later in the same run it pushes the
//!   samples it has not seen yet (the newest one, or the few of ticks skipped
//!   while it was busy); on a new run — the window cleared by a gap, a
//!   reboot, an invalid sample, a disarm or a stale link — it resets and
//!   primes itself from `input.window`. Either way its result is the full
//!   forward of that window.
//!
//! `model.engine = "auto"` picks streaming whenever the model allows it.

use std::path::Path;

use super::engine_config::{EngineChoice, EngineConfig};
use crate::model::{Diagnoser, Inference, ModelError, StreamError, StreamingStdgcn};
use crate::telemetry::window::WINDOW_LEN;
use crate::variables::Sample;

/// One tick's input: the window, oldest first, and where its newest sample
/// sits in the run of consecutive valid ticks.
#[derive(Debug, Clone, Copy)]
pub struct EngineInput<'a> {
    pub window: &'a [Sample],
    /// Changes every time the window is cleared (gap, disarm, stale).
    pub run: u64,
    /// Ticks pushed in this run; the newest sample is tick `index` (from 1).
    pub index: u64,
}

impl EngineInput<'_> {
    /// The sample this tick added.
    pub fn newest(&self) -> Option<&Sample> {
        self.window.last()
    }

    /// True when this input is the tick right after `(run, index)`.
    pub fn follows(&self, previous: (u64, u64)) -> bool {
        previous.0 == self.run && previous.1 + 1 == self.index
    }
}

/// Why the model cannot serve this daemon.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("model.path {path}: {source}")]
    Load {
        path: String,
        #[source]
        source: ModelError,
    },
    #[error(
        "model.path {path} was trained at {model} Hz, but telemetry.rate_hz is {config} Hz: \
         set telemetry.rate_hz = {model} or use a model trained at {config} Hz"
    )]
    Rate {
        path: String,
        model: f64,
        config: f64,
    },
    #[error(
        "model.path {path} takes windows of {model} samples, but the daemon's window is \
         {daemon} samples"
    )]
    Window {
        path: String,
        model: usize,
        daemon: usize,
    },
    #[error(
        "model.engine = \"streaming\", but model.path {path} cannot be streamed: {source} \
         (use model.engine = \"auto\" or \"full\", or a valid-padding model)"
    )]
    NotStreamable {
        path: String,
        #[source]
        source: StreamError,
    },
    #[error(transparent)]
    Profile(#[from] super::vehicle_profile::ProfileError),
}

/// Why one tick's inference failed (the engine stays usable).
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Stream(#[from] StreamError),
    #[error("the window has {got} samples, the model needs {want}")]
    ShortWindow { got: usize, want: usize },
}

/// The streaming runner and what it needs to follow the daemon's ticks.
#[derive(Debug, Clone)]
pub struct Streaming {
    runner: StreamingStdgcn,
    rate_hz: f64,
    /// The (run, index) of the last sample the runner took, when its state
    /// is the window ending there.
    last: Option<(u64, u64)>,
    primes: u64,
}

impl Streaming {
    /// A streaming engine for `diagnoser`'s model (refused unless the model
    /// has valid padding and sees yaw only through its differences).
    pub fn new(diagnoser: &Diagnoser) -> Result<Streaming, StreamError> {
        Ok(Streaming {
            runner: StreamingStdgcn::new(diagnoser)?,
            rate_hz: diagnoser.meta().rate_hz,
            last: None,
            primes: 0,
        })
    }

    pub fn runner(&self) -> &StreamingStdgcn {
        &self.runner
    }

    /// Times the runner was reset and refilled from a whole window (once per
    /// run that reached a full window, plus after refused samples).
    pub fn primes(&self) -> u64 {
        self.primes
    }

    fn infer(&mut self, input: &EngineInput) -> Result<Inference, InferError> {
        let want = self.runner.window();
        if input.window.len() < want {
            return Err(InferError::ShortWindow {
                got: input.window.len(),
                want,
            });
        }
        let window = &input.window[input.window.len() - want..];
        if let Some((run, index)) = self.last {
            // Later in the same run: push the samples it has not seen, the
            // window's last `missed` (one, unless ticks were skipped while the
            // inference thread was busy).
            let missed = input.index.saturating_sub(index) as usize;
            if run == input.run && (1..=want).contains(&missed) {
                self.last = None;
                let mut out = None;
                for s in &window[want - missed..] {
                    out = self.runner.push(s)?;
                }
                if let Some(inf) = out {
                    self.last = Some((input.run, input.index));
                    return Ok(inf);
                }
            }
        }
        // A new run (the window was cleared), a refused sample or a long
        // skip: start over from the window (exact: with valid padding the
        // result depends on it alone).
        self.last = None;
        self.primes += 1;
        self.runner.reset();
        let mut out = None;
        for s in window {
            out = self.runner.push(s)?;
        }
        let inf = out.ok_or(InferError::ShortWindow {
            got: self.runner.samples(),
            want,
        })?;
        self.last = Some((input.run, input.index));
        Ok(inf)
    }
}

/// A way of running the model.
// One per daemon, moved once into the inference thread: boxing the larger
// variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Engine {
    /// The whole window at every tick.
    Full(Diagnoser),
    /// One new column per layer per tick.
    Streaming(Streaming),
}

impl Engine {
    /// Loads the weights at `path` as a full-window engine.
    pub fn load_full(path: &Path) -> Result<Engine, EngineError> {
        Engine::load(path, EngineChoice::Full)
    }

    /// Loads the weights at `path` and runs them as `choice` says: `Auto`
    /// streams when the model allows it, else runs the full window;
    /// `Streaming` on a model that cannot stream is an error naming it.
    pub fn load(path: &Path, choice: EngineChoice) -> Result<Engine, EngineError> {
        Engine::load_for(path, choice, None)
    }

    /// As [`Self::load`], seeing the vehicle of the profile at `vehicle`
    /// (`--vehicle`, `[vehicle] profile`) if one is given.
    pub fn load_for(
        path: &Path,
        choice: EngineChoice,
        vehicle: Option<&Path>,
    ) -> Result<Engine, EngineError> {
        let load_error = |source| EngineError::Load {
            path: path.display().to_string(),
            source,
        };
        let mut d = Diagnoser::load(path).map_err(load_error)?;
        if let Some(v) = vehicle {
            let profile = super::vehicle_profile::VehicleProfile::load(v)?;
            d = d.with_profile(&profile).map_err(load_error)?;
        }
        Engine::from_diagnoser(d, choice).map_err(|source| EngineError::NotStreamable {
            path: path.display().to_string(),
            source,
        })
    }

    /// As [`Self::load`], from a model in memory.
    pub fn from_diagnoser(d: Diagnoser, choice: EngineChoice) -> Result<Engine, StreamError> {
        match choice {
            EngineChoice::Full => Ok(Engine::Full(d)),
            EngineChoice::Streaming => Streaming::new(&d).map(Engine::Streaming),
            EngineChoice::Auto => match Streaming::new(&d) {
                Ok(s) => Ok(Engine::Streaming(s)),
                Err(StreamError::NotValid(_) | StreamError::YawLevel) => Ok(Engine::Full(d)),
                Err(e) => Err(e),
            },
        }
    }

    /// Loads `cfg.path` as `cfg.engine` says and refuses a model made for
    /// another tick rate (`rate_hz`, the telemetry's) or window length.
    pub fn for_config(
        cfg: &EngineConfig,
        rate_hz: f64,
        vehicle: Option<&Path>,
    ) -> Result<Engine, EngineError> {
        let engine = Engine::load_for(&cfg.path, cfg.engine, vehicle)?;
        engine.check(&cfg.path, rate_hz, WINDOW_LEN)?;
        Ok(engine)
    }

    /// The model must have been trained at `rate_hz` on windows of `window`.
    pub fn check(&self, path: &Path, rate_hz: f64, window: usize) -> Result<(), EngineError> {
        let path = path.display().to_string();
        if (self.rate_hz() - rate_hz).abs() > 1e-9 * rate_hz.abs().max(1.0) {
            return Err(EngineError::Rate {
                path,
                model: self.rate_hz(),
                config: rate_hz,
            });
        }
        if self.window() != window {
            return Err(EngineError::Window {
                path,
                model: self.window(),
                daemon: window,
            });
        }
        Ok(())
    }

    pub fn name(&self) -> &'static str {
        match self {
            Engine::Full(_) => "full window",
            Engine::Streaming(_) => "streaming",
        }
    }

    /// Samples per window.
    pub fn window(&self) -> usize {
        match self {
            Engine::Full(d) => d.window(),
            Engine::Streaming(s) => s.runner.window(),
        }
    }

    /// The tick rate the model was trained at, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            Engine::Full(d) => d.meta().rate_hz,
            Engine::Streaming(s) => s.rate_hz,
        }
    }

    /// Drops any state carried between ticks: the next inference starts
    /// from its window alone.
    pub fn forget(&mut self) {
        if let Engine::Streaming(s) = self {
            s.last = None;
            s.runner.reset();
        }
    }

    /// Diagnoses one tick.
    pub fn infer(&mut self, input: &EngineInput) -> Result<Inference, InferError> {
        match self {
            Engine::Full(d) => Ok(d.infer(input.window)?),
            Engine::Streaming(s) => s.infer(input),
        }
    }
}

/// Sets the inference thread count for candle (RAYON_NUM_THREADS, read by
/// its matmul and by the rayon pool when it starts) unless the user set it.
/// Call before the first inference. Returns the count in force.
pub fn set_inference_threads(threads: usize) -> usize {
    const VAR: &str = "RAYON_NUM_THREADS";
    match std::env::var(VAR)
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        Some(n) if n > 0 => n,
        _ => {
            // Edition 2021: set_var is safe; it runs before any model thread starts.
            std::env::set_var(VAR, threads.max(1).to_string());
            threads.max(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_input_follows_the_previous_tick_of_its_run_only() {
        let w = vec![[0f32; crate::variables::N_VARS]; 3];
        let input = EngineInput {
            window: &w,
            run: 2,
            index: 7,
        };
        assert!(input.follows((2, 6)));
        assert!(!input.follows((2, 5)), "a skipped tick");
        assert!(!input.follows((1, 6)), "another run");
        assert_eq!(input.newest(), Some(&w[2]));
    }

    use crate::model::{a_hat, ModelConfig, ModelMeta, Provenance, Stdgcn, TemporalPadding};
    use crate::variables::N_VARS;
    use candle_core::{DType, Device};
    use candle_nn::{VarBuilder, VarMap};
    use rand::{Rng, SeedableRng};

    fn tiny(padding: TemporalPadding) -> Diagnoser {
        let cfg = ModelConfig {
            window: 30,
            channels: vec![4, 6],
            head_channels: 4,
            kernel: 3,
            fc: 8,
            temporal_padding: padding,
            ..ModelConfig::default()
        };
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let model = Stdgcn::new(&cfg, &a_hat(cfg.use_graph, &dev).unwrap(), vb).unwrap();
        let meta = ModelMeta::new(
            cfg,
            [0.0; N_VARS],
            [1.0; N_VARS],
            10.0,
            Provenance::default(),
        );
        Diagnoser::from_parts(model, meta).unwrap()
    }

    fn samples(n: usize, seed: u64) -> Vec<Sample> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(-2.0..2.0)))
            .collect()
    }

    fn close(a: &Inference, b: &Inference) -> f32 {
        let c = a.class_probs.iter().zip(&b.class_probs);
        let v = a.var_probs.iter().zip(&b.var_probs);
        c.chain(v).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    #[test]
    fn auto_streams_a_valid_padding_model_and_runs_a_same_padding_one_in_full() {
        let valid = Engine::from_diagnoser(tiny(TemporalPadding::Valid), EngineChoice::Auto);
        assert_eq!(valid.unwrap().name(), "streaming");
        let same = Engine::from_diagnoser(tiny(TemporalPadding::Same), EngineChoice::Auto);
        assert_eq!(same.unwrap().name(), "full window");
        let forced = Engine::from_diagnoser(tiny(TemporalPadding::Valid), EngineChoice::Full);
        assert_eq!(forced.unwrap().name(), "full window");
        let refused = Engine::from_diagnoser(tiny(TemporalPadding::Same), EngineChoice::Streaming);
        assert!(
            matches!(refused, Err(StreamError::NotValid(_))),
            "{refused:?}"
        );
    }

    /// Runs of consecutive ticks, a skipped tick, new runs (what a gap, a
    /// reboot, an invalid sample or a stale link make) and a refused sample:
    /// streaming says what the full window says, and primes only when it must.
    #[test]
    fn streaming_follows_runs_skips_and_refusals_like_the_full_window() {
        let d = tiny(TemporalPadding::Valid);
        let w = d.window();
        let mut full = Engine::Full(d.clone());
        let mut stream = Engine::from_diagnoser(d, EngineChoice::Streaming).unwrap();
        let data = samples(200, 7);
        // (run, first tick index of the run in `data`, ticks with inference)
        let mut worst = 0f32;
        let mut check = |run: u64, start: usize, indices: &[u64]| {
            for &index in indices {
                let end = start + index as usize;
                let input = EngineInput {
                    window: &data[end - w..end],
                    run,
                    index,
                };
                let a = full.infer(&input).unwrap();
                let b = stream.infer(&input).unwrap();
                worst = worst.max(close(&a, &b));
            }
        };
        let n = w as u64;
        check(0, 0, &[n, n + 1, n + 2, n + 4, n + 5]); // skipped n + 3
        check(1, 37, &[n, n + 1, n + 2]); // a cleared window: a new run
        check(2, 37, &[n + 10, n + 11]); // same data, another run
        assert!(
            worst < 1e-5,
            "streaming differs from the full window by {worst}"
        );
        let Engine::Streaming(s) = &stream else {
            unreachable!()
        };
        assert_eq!(
            s.primes(),
            3,
            "primes: the first window and two new runs (a skip catches up)"
        );

        // A NaN sample is refused; the next tick starts over and agrees again.
        let mut bad = data[100 - w..100].to_vec();
        bad[w - 1][3] = f32::NAN;
        fn input(window: &[Sample], index: u64) -> EngineInput<'_> {
            EngineInput {
                window,
                run: 5,
                index,
            }
        }
        stream.infer(&input(&data[99 - w..99], n)).unwrap();
        let e = stream.infer(&input(&bad, n + 1)).unwrap_err();
        assert!(e.to_string().contains("not a finite number"), "{e}");
        let next = &data[101 - w..101];
        let a = full.infer(&input(next, n + 2)).unwrap();
        let b = stream.infer(&input(next, n + 2)).unwrap();
        assert!(close(&a, &b) < 1e-5);
        let short = stream.infer(&input(&data[..w - 1], n + 3)).unwrap_err();
        assert!(short.to_string().contains("needs"), "{short}");
    }

    #[test]
    fn a_missing_model_file_is_named() {
        let e = Engine::load_full(Path::new("/nonexistent/stdgcn.safetensors")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("model.path /nonexistent/stdgcn.safetensors: cannot read"),
            "{msg}"
        );
    }
}
