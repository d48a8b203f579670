//! The classification layer (paper Table 3) and the faulty-variable head.
//!
//! gated conv to `head_channels` → global average pooling over time →
//! `[B, head_channels, N]`, shared by:
//! - the paper's head: flatten (channel-major, c·N + n) → FC `fc` → ReLU → FC classes;
//! - the node head: one linear `head_channels → 1` applied to every node,
//!   giving a logit per variable ("which variable is faulty").

use candle_core::{Result, Tensor};
use candle_nn::{Linear, Module, VarBuilder};

use super::gated_conv::GatedConv;
use super::Tap;
use crate::model::config::TemporalPadding;

#[derive(Debug, Clone)]
pub struct Head {
    pub(crate) temporal: GatedConv,
    pub(crate) fc1: Linear,
    pub(crate) fc2: Linear,
    /// The per-node linear of the faulty-variable head.
    pub(crate) node: Linear,
    /// The per-node class head (`head_channels → classes`, shared by all
    /// nodes), when the configuration has one.
    pub(crate) node_class: Option<Linear>,
}

impl Head {
    /// Sub-modules `temporal`, `fc1`, `fc2` and `node` under `vb`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        c_in: usize,
        head_channels: usize,
        n_vars: usize,
        kernel: usize,
        fc: usize,
        n_classes: usize,
        padding: TemporalPadding,
        node_classes: bool,
        bias_nodes: Option<usize>,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Head {
            temporal: GatedConv::with_node_bias(
                c_in,
                head_channels,
                kernel,
                padding,
                bias_nodes,
                vb.pp("temporal"),
            )?,
            fc1: candle_nn::linear(head_channels * n_vars, fc, vb.pp("fc1"))?,
            fc2: candle_nn::linear(fc, n_classes, vb.pp("fc2"))?,
            node: candle_nn::linear(head_channels, 1, vb.pp("node"))?,
            node_class: if node_classes {
                Some(candle_nn::linear(
                    head_channels,
                    n_classes,
                    vb.pp("node_class"),
                )?)
            } else {
                None
            },
        })
    }

    /// Per-node class logits `[B, N, classes]` from the pooled features
    /// `[B, head_channels, N]`, if the head has them.
    pub fn node_class_logits(&self, pooled: &Tensor) -> Result<Option<Tensor>> {
        match &self.node_class {
            None => Ok(None),
            // contiguous(): see node_logits.
            Some(l) => Ok(Some(l.forward(&pooled.transpose(1, 2)?.contiguous()?)?)),
        }
    }

    /// Global average pooling over time of the head's gated convolution:
    /// `[B, C, T, N]` → `[B, head_channels, N]`.
    pub fn pooled(&self, x: &Tensor) -> Result<Tensor> {
        self.temporal.forward(x)?.mean(2)
    }

    /// Both heads from the pooled features `[B, head_channels, N]`:
    /// (class logits `[B, classes]`, node logits `[B, N]`).
    pub fn from_pooled(&self, pooled: &Tensor) -> Result<(Tensor, Tensor)> {
        let class = self
            .fc2
            .forward(&self.fc1.forward(&pooled.flatten_from(1)?)?.relu()?)?;
        let node = self.node_logits(pooled)?;
        Ok((class, node))
    }

    /// `[B, head_channels, N]` → `[B, N]`.
    fn node_logits(&self, pooled: &Tensor) -> Result<Tensor> {
        // contiguous(): candle 0.11.1's batched matmul folds a transposed lhs
        // against a broadcast rhs wrongly (silently wrong numbers for B > 1).
        let per_node = pooled.transpose(1, 2)?.contiguous()?;
        self.node.forward(&per_node)?.squeeze(2)
    }

    pub(crate) fn forward_tapped(&self, x: &Tensor, tap: Tap) -> Result<(Tensor, Tensor)> {
        let h = self.temporal.forward(x)?;
        tap("head.temporal", &h);
        let pooled = h.mean_keepdim(2)?;
        tap("head.pool", &pooled);
        let pooled = pooled.squeeze(2)?;
        let hidden = self.fc1.forward(&pooled.flatten_from(1)?)?;
        tap("head.fc1", &hidden);
        let class = self.fc2.forward(&hidden.relu()?)?;
        tap("head.fc2", &class);
        let node = self.node_logits(&pooled)?;
        tap("head.node", &node);
        Ok((class, node))
    }

    /// `[B, C, T, N]` → (class logits, node logits).
    pub fn forward(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        self.forward_tapped(x, &mut |_, _| {})
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::max_diff;
    use candle_core::{DType, Device, IndexOp};
    use candle_nn::VarMap;

    #[test]
    fn node_head_is_one_linear_shared_by_all_nodes() {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let head = Head::new(
            8,
            4,
            5,
            3,
            16,
            6,
            TemporalPadding::Same,
            false,
            None,
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        let x = Tensor::randn(0f32, 1., (2, 8, 10, 5), &dev).unwrap();
        let (class, node) = head.forward(&x).unwrap();
        assert_eq!(class.dims(), [2, 6]);
        assert_eq!(node.dims(), [2, 5]);
        let pooled = head.pooled(&x).unwrap();
        assert_eq!(pooled.dims(), [2, 4, 5]);
        let w = head
            .node
            .weight()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let b = head.node.bias().unwrap().to_vec1::<f32>().unwrap()[0];
        for (bi, n) in [(0, 0), (1, 4), (0, 3)] {
            let feats = pooled.i((bi, .., n)).unwrap().to_vec1::<f32>().unwrap();
            let want: f32 = b + feats.iter().zip(&w).map(|(f, w)| f * w).sum::<f32>();
            let got = node.i((bi, n)).unwrap().to_scalar::<f32>().unwrap();
            assert!((got - want).abs() < 1e-5, "({bi},{n}): {got} vs {want}");
        }
        // The class head flattens channel-major: feature c·N + n.
        let flat = pooled.flatten_from(1).unwrap();
        assert_eq!(
            flat.i((1, 2 * 5 + 3)).unwrap().to_scalar::<f32>().unwrap(),
            pooled.i((1, 2, 3)).unwrap().to_scalar::<f32>().unwrap()
        );
        let (c2, n2) = head.from_pooled(&pooled).unwrap();
        let d = max_diff(&c2, &class);
        let dn = max_diff(&n2, &node);
        assert!(d == 0.0 && dn == 0.0);
    }
}
