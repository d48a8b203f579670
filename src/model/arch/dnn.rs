//! DNN: a fully connected network on the flattened window (the paper's
//! "deep neural network", its size our choice: see [`super::ArchSizes`]).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use super::Mlp;

/// `[B, T, N]` → flatten (tick-major, t·N + n) → ReLU layers → logits.
/// Tensors `fc1`, `fc2`, … under its `VarBuilder`.
#[derive(Debug, Clone)]
pub struct Dnn {
    mlp: Mlp,
}

impl Dnn {
    pub fn new(input: usize, hidden: &[usize], classes: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Dnn {
            mlp: Mlp::new(input, hidden, classes, vb)?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.mlp.forward(&x.flatten_from(1)?)
    }
}
