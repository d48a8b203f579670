//! `[model]` of the configuration: which weights the daemon loads and how
//! it runs them (the network's own shape is [`super::ModelConfig`], in the
//! weights file).

use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// `[model]`: the weights and how inference runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Weights file (safetensors with `uavdiag` metadata).
    pub path: PathBuf,
    /// CPU threads for inference.
    pub threads: usize,
    /// How the model runs: streaming when it can (auto), or forced.
    pub engine: EngineChoice,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            path: PathBuf::from("models/stdgcn.safetensors"),
            threads: 1,
            engine: EngineChoice::Auto,
        }
    }
}

/// `model.engine`: how the model is run at each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EngineChoice {
    /// Streaming when the model has valid padding (and no yaw level), else full.
    #[default]
    Auto,
    /// Recompute the whole window at every tick.
    Full,
    /// One new column per layer per tick; refused for a model that cannot.
    Streaming,
}

impl fmt::Display for EngineChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            EngineChoice::Auto => "auto",
            EngineChoice::Full => "full",
            EngineChoice::Streaming => "streaming",
        })
    }
}
