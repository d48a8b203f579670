//! The network a training run trains: the STDGCN or one of the comparison
//! networks (`train --arch`), behind one forward so that the training loop,
//! its loss, validation and checkpoints are the same for all.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use crate::model::arch::{ArchNet, ArchSpec};
use crate::model::{self, ModelConfig, Stdgcn};

// One per training run: boxing the larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Network {
    Stdgcn(Stdgcn),
    Compare(ArchNet),
}

/// The outputs a loss can use. Only the STDGCN has the node heads.
pub struct Outputs {
    /// Class logits `[B, classes]`.
    pub class: Tensor,
    /// Faulty-variable logits `[B, N]`.
    pub node: Option<Tensor>,
    /// Per-node class logits `[B, N, classes]`.
    pub node_class: Option<Tensor>,
}

impl Network {
    /// The comparison network `arch`, or the STDGCN of `cfg` when `None`.
    pub fn new(cfg: &ModelConfig, arch: Option<&ArchSpec>, vb: VarBuilder) -> Result<Self> {
        Ok(match arch {
            None => {
                let adj = model::a_hat(cfg.use_graph, vb.device())?;
                Network::Stdgcn(Stdgcn::new(cfg, &adj, vb)?)
            }
            Some(spec) => Network::Compare(ArchNet::new(spec, cfg, vb)?),
        })
    }

    /// `train`: batch norm (the STDGCN's) in training mode.
    pub fn outputs(&self, x: &Tensor, train: bool) -> Result<Outputs> {
        match self {
            Network::Stdgcn(net) => {
                let h = net.forward_heads(x, train)?;
                Ok(Outputs {
                    class: h.class,
                    node: Some(h.node),
                    node_class: h.node_class,
                })
            }
            Network::Compare(net) => Ok(Outputs {
                class: net.forward(x)?,
                node: None,
                node_class: None,
            }),
        }
    }

    pub fn stdgcn(&self) -> Option<&Stdgcn> {
        match self {
            Network::Stdgcn(n) => Some(n),
            Network::Compare(_) => None,
        }
    }

    pub fn stdgcn_mut(&mut self) -> Option<&mut Stdgcn> {
        match self {
            Network::Stdgcn(n) => Some(n),
            Network::Compare(_) => None,
        }
    }
}
