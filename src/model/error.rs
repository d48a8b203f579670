//! What can go wrong loading, saving or running the model.

use std::path::PathBuf;

/// Errors of the weights file and of the inference API. Input errors
/// (`WindowLength`, `NonFinite`, `EmptyBatch`) concern one request; the
/// others mean the weights file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read weights file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write weights file {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{origin} is not a valid safetensors file (truncated or corrupt?): {reason}")]
    NotSafetensors { origin: String, reason: String },
    #[error("{origin} is not a uavdiag weights file: it has no `uavdiag` metadata")]
    Foreign { origin: String },
    #[error("{origin}: the `uavdiag` metadata is not valid: {reason}")]
    BadMetadata { origin: String, reason: String },
    #[error(
        "{origin} holds a network of architecture `{found}`, which this build of uavdiag \
         does not know (it knows {known})"
    )]
    UnknownArch {
        origin: String,
        found: String,
        known: String,
    },
    #[error("{origin} holds a `{arch}` network; {runner} runs only the STDGCN (`stdgcn`): {why}")]
    WrongArch {
        origin: String,
        arch: super::arch::Arch,
        runner: &'static str,
        why: &'static str,
    },
    #[error("weights metadata `{field}` does not match this build of uavdiag: expected {expected}, found {found}")]
    Mismatch {
        field: &'static str,
        expected: String,
        found: String,
    },
    #[error("weights file lacks tensor `{name}` (expected shape {shape:?})")]
    MissingTensor { name: String, shape: Vec<usize> },
    #[error("weights file has a tensor `{name}` that this model does not use")]
    UnexpectedTensor { name: String },
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    TensorShape {
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("tensor `{name}` is {found}, expected F32")]
    TensorDtype { name: String, found: String },
    #[error("tensor `{name}` holds NaN or infinite values")]
    NonFiniteTensor { name: String },
    #[error("window {window}: {found} samples, the model needs {expected}")]
    WindowLength {
        window: usize,
        expected: usize,
        found: usize,
    },
    #[error("window {window}, tick {tick}: `{var}` is {value}, not a finite number")]
    NonFinite {
        window: usize,
        tick: usize,
        var: &'static str,
        value: f32,
    },
    #[error("no window to diagnose (empty batch)")]
    EmptyBatch,
    #[error("model: {0}")]
    Candle(#[from] candle_core::Error),
}
