//! What runs the model: one enum over the ways of running it, so the
//! inference thread, `uavdiag diagnose` and the benchmarks need not know which.
//!
//! - [`Engine::Full`]: the whole window through [`Diagnoser`] at every tick.
//! - A streaming runner (one new column per layer per tick) is meant to be a
//!   second variant: its `infer` arm takes `input.newest()` when
//!   `input.follows(previous)` and otherwise primes itself from
//!   `input.window` (after a skipped tick or a cleared window), so skipping
//!   an inference never desynchronises it.

use std::path::Path;

use crate::config::Config;
use crate::model::{Diagnoser, Inference, ModelError};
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
}

/// A way of running the model.
#[derive(Debug)]
pub enum Engine {
    /// The whole window at every tick.
    Full(Diagnoser),
}

impl Engine {
    /// Loads the weights at `path` as a full-window engine.
    pub fn load_full(path: &Path) -> Result<Engine, EngineError> {
        Diagnoser::load(path)
            .map(Engine::Full)
            .map_err(|source| EngineError::Load {
                path: path.display().to_string(),
                source,
            })
    }

    /// Loads `cfg.model.path` and refuses a model made for another tick rate
    /// or window length.
    pub fn for_config(cfg: &Config) -> Result<Engine, EngineError> {
        let engine = Engine::load_full(&cfg.model.path)?;
        engine.check(&cfg.model.path, cfg.telemetry.rate_hz, WINDOW_LEN)?;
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
        }
    }

    /// Samples per window.
    pub fn window(&self) -> usize {
        match self {
            Engine::Full(d) => d.window(),
        }
    }

    /// The tick rate the model was trained at, Hz.
    pub fn rate_hz(&self) -> f64 {
        match self {
            Engine::Full(d) => d.meta().rate_hz,
        }
    }

    /// Diagnoses one tick.
    pub fn infer(&mut self, input: &EngineInput) -> Result<Inference, ModelError> {
        match self {
            Engine::Full(d) => d.infer(input.window),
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
