//! The STDGCN (Li et al., Machines 2024, 12(10), 716) in candle: its layers,
//! the network, the weights file and the inference API.
//!
//! Layout inside the network is `[batch, channels, time, nodes]`; the input
//! of [`Stdgcn::forward_t`] is `[batch, time, nodes]` normalised, that of
//! [`Diagnoser`] raw SI samples.

pub mod config;
pub mod diagnoser;
pub mod difference;
pub mod error;
pub mod gated_conv;
pub mod graph_conv;
pub mod head;
pub mod info;
pub mod network;
pub mod stgcm;
pub mod weights;

pub mod output;
pub use output::Inference;

pub use config::{ModelConfig, TemporalPadding};
pub use diagnoser::Diagnoser;
pub use error::ModelError;
pub use network::{a_hat, Stdgcn};
pub use weights::{save, ModelMeta, Provenance};

/// Observer of intermediate outputs: `(stage name, tensor)`.
pub(crate) type Tap<'a> = &'a mut dyn FnMut(&str, &candle_core::Tensor);
