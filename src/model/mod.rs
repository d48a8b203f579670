//! The STDGCN (Li et al., Machines 2024, 12(10), 716) in candle: its layers,
//! the network, the weights file and the inference API.
//!
//! Layout inside the network is `[batch, channels, time, nodes]`; the input
//! of [`Stdgcn::forward_t`] is `[batch, time, nodes]` normalised, that of
//! [`Diagnoser`] raw SI samples.
//!
//! Choices the paper leaves open, made here (the NumPy reference in
//! `tests/python/reference_forward.py` implements the same):
//! - Difference layer, same padding: Δᵏ is zero at the first k ticks, where
//!   it is undefined (so its last T − D columns equal the valid output).
//! - Same padding of the gated convolutions is symmetric zero padding
//!   ((K − 1)/2 each side), as `padding=4` in PyTorch or Paddle.
//! - The graph convolution is linear (Θ·xÂ + b, eq. 9); the GLUs carry the
//!   non-linearity.
//! - STGCM: y = BN(G2(GC(G1(x))) + R(x)), batch norm last as in Table 3; R
//!   is a 1×1 convolution when the channel count changes, else identity.
//! - Batch norm: ε = 1e-5, momentum 0.1 (PyTorch's defaults).
//! - The faulty-variable head (ours, not the paper's) is one linear
//!   `head_channels → 1` shared by all nodes on the pooled features.

pub mod alloc_tuning;
pub mod arch;
/// Parameters and multiply-adds of the comparison networks.
pub mod arch_cost;
/// A weights file of any architecture, run on raw windows.
pub mod classifier;
pub mod config;
pub mod diagnoser;
pub mod difference;
pub mod edge_mix;
pub mod engine;
pub mod engine_config;
pub mod error;
mod fused_batch_norm;
mod fused_gated_conv;
mod fused_support;
pub mod gated_conv;
pub mod graph_conv;
pub mod head;
pub mod info;
pub mod input_scale;
pub mod network;
pub mod node_bias;
mod seeded_init;
pub mod stgcm;
pub mod vehicle_profile;
pub mod weights;
pub mod widen;

// The incremental (one column per tick) runner.
mod column_ring;
pub mod stream;
pub mod stream_error;
pub mod stream_kernel;

pub mod output;
pub use output::Inference;

pub use arch::{Arch, ArchSizes, ArchSpec};
pub use classifier::Classifier;
pub use config::{ModelConfig, TemporalPadding};
pub use diagnoser::Diagnoser;
pub use engine::{Engine, EngineError, EngineInput, InferError, Streaming};
pub use engine_config::{EngineChoice, EngineConfig};
pub use error::ModelError;
pub use network::{a_hat, Heads, Stdgcn};
pub use seeded_init::seeded_var_builder;
pub use stream::StreamingStdgcn;
pub use stream_error::StreamError;
pub use weights::{save, ModelMeta, Provenance};

/// Observer of intermediate outputs: `(stage name, tensor)`.
pub(crate) type Tap<'a> = &'a mut dyn FnMut(&str, &candle_core::Tensor);

/// Helpers shared by the model's unit tests.
#[cfg(test)]
pub(crate) mod test_support {
    use candle_core::{DType, Device, Tensor};
    use candle_nn::{VarBuilder, VarMap};

    use super::{a_hat, ModelConfig, Stdgcn};

    /// A freshly initialised network of `cfg` on the association graph,
    /// its parameters in `vm`.
    pub fn random_network(vm: &VarMap, cfg: &ModelConfig) -> Stdgcn {
        let dev = Device::Cpu;
        Stdgcn::new(
            cfg,
            &a_hat(true, &dev).unwrap(),
            VarBuilder::from_varmap(vm, DType::F32, &dev),
        )
        .unwrap()
    }

    /// Checks `grad` (the backward pass's gradient of the loss with respect
    /// to `t`) against central finite differences at the flat indices
    /// `coords`; `loss_at(moved)` is the loss with `t` replaced by `moved`.
    pub fn assert_gradient_matches(
        what: &str,
        t: &Tensor,
        grad: &Tensor,
        coords: &[usize],
        loss_at: impl Fn(Tensor) -> f32,
    ) {
        let h = 1e-2f32;
        let g = grad.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for &i in coords {
            let at = |delta: f32| {
                let mut v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                v[i] += delta;
                loss_at(Tensor::from_vec(v, t.shape(), t.device()).unwrap())
            };
            let numeric = (at(h) - at(-h)) / (2.0 * h);
            assert!(
                (numeric - g[i]).abs() < 2e-2 * numeric.abs().max(1.0),
                "{what}[{i}]: backward {} vs finite differences {numeric}",
                g[i]
            );
        }
    }

    /// The largest absolute element-wise difference of two tensors.
    pub fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }
}
