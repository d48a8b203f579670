//! Learned per-edge input channels (`config.edge_mix`): M channels per node,
//! each a learned linear combination of the difference layer's channels at
//! the node and at its graph neighbours, at the same tick:
//!
//!   e[m, i, t] = b[m, i] + Σ_{j ∈ N(i) ∪ {i}} Σ_c W[c·N + j, m·N + i] · h[c, j, t]
//!
//! Why: the graph convolution mixes a node with its neighbours through the
//! fixed Â and one channel matrix shared by all nodes, so no layer can form a
//! node-pair-specific difference such as roll rate minus the roll angle's
//! first difference (eq. 21 at small angles), or ay against the roll level.
//! Those residuals are where a bias or a scale fault on a quiet signal shows.
//! A weight exists only where the association graph has an edge or a
//! self-loop (the mask), so the channels stay on the paper's prior graph.

use candle_core::{bail, Result, Tensor};
use candle_nn::{Init, VarBuilder};

#[derive(Debug, Clone)]
pub struct EdgeMix {
    /// `[C_in·N, M·N]`, row c·N + j (input channel, neighbour), column
    /// m·N + i (output channel, node). Entries off the mask are never used.
    pub(crate) weight: Tensor,
    /// `[M·N]`.
    pub(crate) bias: Tensor,
    /// `[C_in·N, M·N]`: 1 where node i has j as itself or a neighbour.
    pub(crate) mask: Tensor,
    c_in: usize,
    channels: usize,
    nodes: usize,
}

impl EdgeMix {
    /// `channels` output channels over `c_in` input ones; the graph's
    /// pattern is Â's non-zero entries (`[N, N]`). Tensors `weight`, `bias`
    /// under `vb`.
    pub fn new(c_in: usize, channels: usize, a_hat: &Tensor, vb: VarBuilder) -> Result<Self> {
        let (n, m) = a_hat.dims2()?;
        if n != m {
            bail!("Â must be square, got {:?}", a_hat.dims());
        }
        let pattern = mask_of(a_hat)?;
        let mut mask = vec![0f32; c_in * n * channels * n];
        for c in 0..c_in {
            for j in 0..n {
                for o in 0..channels {
                    for i in 0..n {
                        mask[(c * n + j) * channels * n + o * n + i] = pattern[i * n + j];
                    }
                }
            }
        }
        let mask = Tensor::from_vec(mask, (c_in * n, channels * n), a_hat.device())?;
        // Fan-in of one output: the input channels at the node and its
        // neighbours (the mean degree of A + I).
        let degree = pattern.iter().sum::<f32>() / n as f32;
        let fan_in = (c_in as f64 * f64::from(degree)).max(1.0);
        let weight = vb.get_with_hints(
            (c_in * n, channels * n),
            "weight",
            Init::Randn {
                mean: 0.0,
                stdev: 1.0 / fan_in.sqrt(),
            },
        )?;
        let bias = vb.get_with_hints(channels * n, "bias", Init::Const(0.0))?;
        Ok(EdgeMix {
            weight,
            bias,
            mask,
            c_in,
            channels,
            nodes: n,
        })
    }

    /// The weights actually used: the parameter times the mask.
    pub fn masked_weight(&self) -> Result<Tensor> {
        self.weight.mul(&self.mask)
    }
}

/// Â's pattern, row-major `[N·N]`: 1.0 where Â is non-zero.
pub(crate) fn mask_of(a_hat: &Tensor) -> Result<Vec<f32>> {
    Ok(a_hat
        .flatten_all()?
        .to_vec1::<f32>()?
        .iter()
        .map(|&a| if a != 0.0 { 1.0 } else { 0.0 })
        .collect())
}

impl candle_nn::Module for EdgeMix {
    /// `[B, C_in, T, N]` → `[B, M, T, N]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, t, n) = x.dims4()?;
        if c != self.c_in || n != self.nodes {
            bail!(
                "edge mix expects [B, {}, T, {}], got {:?}",
                self.c_in,
                self.nodes,
                x.dims()
            );
        }
        // [B·T, C·N] rows, one per tick, channel-major like the weight's rows.
        let rows = x
            .permute((0, 2, 1, 3))?
            .contiguous()?
            .reshape((b * t, c * n))?;
        let y = rows
            .matmul(&self.masked_weight()?)?
            .broadcast_add(&self.bias.unsqueeze(0)?)?;
        y.reshape((b, t, self.channels, n))?
            .permute((0, 2, 1, 3))?
            .contiguous()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::a_hat;
    use candle_core::{DType, Device};
    use candle_nn::{Module, VarMap};

    fn layer(c_in: usize, m: usize) -> (EdgeMix, VarMap) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let a = a_hat(true, &dev).unwrap();
        let e = EdgeMix::new(c_in, m, &a, VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
        (e, vm)
    }

    /// The formula, element by element, against the batched forward.
    #[test]
    fn forward_is_the_masked_sum_over_neighbours() {
        let (e, _vm) = layer(3, 2);
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1., (2, 3, 5, 16), &dev).unwrap();
        let y = e.forward(&x).unwrap();
        assert_eq!(y.dims(), [2, 2, 5, 16]);
        let w = e.weight.to_vec2::<f32>().unwrap();
        let bias = e.bias.to_vec1::<f32>().unwrap();
        let pattern = mask_of(&a_hat(true, &dev).unwrap()).unwrap();
        let xs: Vec<f32> = x.flatten_all().unwrap().to_vec1().unwrap();
        let ys: Vec<f32> = y.flatten_all().unwrap().to_vec1().unwrap();
        let at =
            |b: usize, c: usize, t: usize, n: usize, ch: usize| ((b * ch + c) * 5 + t) * 16 + n;
        for b in 0..2 {
            for m in 0..2 {
                for t in 0..5 {
                    for i in 0..16 {
                        let mut want = bias[m * 16 + i];
                        for c in 0..3 {
                            for j in 0..16 {
                                if pattern[i * 16 + j] != 0.0 {
                                    want += w[c * 16 + j][m * 16 + i] * xs[at(b, c, t, j, 3)];
                                }
                            }
                        }
                        let got = ys[at(b, m, t, i, 2)];
                        assert!(
                            (got - want).abs() < 1e-4,
                            "{b} {m} {t} {i}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    /// c1 and roll share no edge: moving roll leaves c1's channels alone,
    /// while roll_rate (a neighbour) sees it.
    #[test]
    fn a_node_reads_only_its_neighbours() {
        use crate::variables::Var;
        let (e, _vm) = layer(2, 3);
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1., (1, 2, 4, 16), &dev).unwrap();
        let mut bump = vec![0f32; 2 * 4 * 16];
        bump[Var::Roll.index()] = 5.0;
        let moved = (&x + Tensor::from_vec(bump, (1, 2, 4, 16), &dev).unwrap()).unwrap();
        let (a, b) = (e.forward(&moved).unwrap(), e.forward(&x).unwrap());
        let node = |v: Var| {
            let at = |t: &Tensor| t.narrow(3, v.index(), 1).unwrap();
            crate::model::test_support::max_diff(&at(&a), &at(&b))
        };
        assert_eq!(node(Var::C1), 0.0);
        assert!(node(Var::RollRate) > 1e-3);
        assert!(node(Var::Roll) > 1e-3);
    }

    /// A file without the channels, adopted: same logits as the file (the
    /// new channels carry a signal, but nothing reads them yet); and the
    /// fresh edge weights are the model's own, not zeros.
    #[test]
    fn adopted_model_computes_what_the_file_did() {
        use crate::model::input_scale::{assign, snapshot};
        use crate::model::test_support::{max_diff, random_network};
        use crate::model::{ModelConfig, TemporalPadding};
        let dev = Device::Cpu;
        let narrow_cfg = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            node_bias: true,
            stuck_zero: true,
            ..Default::default()
        };
        let wide_cfg = ModelConfig {
            edge_mix: 4,
            ..narrow_cfg.clone()
        };
        let levels = [-2f32; 16];
        let vm = VarMap::new();
        let mut narrow = random_network(&vm, &narrow_cfg);
        narrow.set_zero_levels(&levels).unwrap();
        let x = Tensor::randn(0f32, 1., (2, 100, 16), &dev).unwrap();
        let before = narrow.forward_t(&x, false).unwrap().0;

        let wide_vm = VarMap::new();
        let mut wide = random_network(&wide_vm, &wide_cfg);
        wide.set_zero_levels(&levels).unwrap();
        let mut t = snapshot(&vm).unwrap();
        assert_eq!(
            crate::model::widen::adopt_fresh(&wide_vm, &mut t).unwrap(),
            2
        );
        assert_eq!(crate::model::widen::widen(&wide_vm, &mut t).unwrap(), 2);
        assert_eq!(t["stgcm1.temporal1.weight"].dims(), [64, 11, 9]);
        assign(&wide_vm, &t).unwrap();
        let after = wide.forward_t(&x, false).unwrap().0;
        assert!(max_diff(&before, &after) < 1e-5);
        let mixed = wide
            .edge_mix()
            .unwrap()
            .forward(&Tensor::randn(0f32, 1., (1, 7, 3, 16), &dev).unwrap());
        let spread = mixed.unwrap().abs().unwrap().max_all().unwrap();
        assert!(
            spread.to_scalar::<f32>().unwrap() > 1e-2,
            "fresh weights, not zeros"
        );
    }

    #[test]
    fn wrong_shape_is_an_error() {
        let (e, _vm) = layer(3, 2);
        let x = Tensor::zeros((1, 4, 5, 16), DType::F32, &Device::Cpu).unwrap();
        assert!(e
            .forward(&x)
            .unwrap_err()
            .to_string()
            .contains("[B, 3, T, 16]"));
    }
}
