//! The spatial-temporal graph convolutional module (paper section 3.4,
//! Figure 7): gated conv → graph conv → gated conv, plus a residual path,
//! then batch normalisation (the module's last layer in Table 3):
//! y = BN(G2(GC(G1(x))) + R(x)).

use candle_core::{bail, DType, Result, Tensor, Var};
use candle_nn::{BatchNorm, BatchNormConfig, ModuleT, VarBuilder};

use super::fused_batch_norm;
use super::gated_conv::GatedConv;
use super::graph_conv::{channel_mix_params, GraphConv};
use super::Tap;
use crate::model::config::TemporalPadding;

/// Batch-norm epsilon (PyTorch's default; the NumPy reference uses the same).
pub const BN_EPS: f64 = 1e-5;
/// Weight of the new batch statistics in the running averages.
pub const BN_MOMENTUM: f64 = 0.1;

/// A 1×1 convolution: channel mixing at every (time, node).
#[derive(Debug, Clone)]
pub struct Pointwise {
    /// `[C_out, C_in]`.
    pub(crate) weight: Tensor,
    /// `[C_out]`.
    pub(crate) bias: Tensor,
}

impl Pointwise {
    pub fn new(c_in: usize, c_out: usize, vb: VarBuilder) -> Result<Self> {
        let (weight, bias) = channel_mix_params(c_in, c_out, vb)?;
        Ok(Pointwise { weight, bias })
    }
}

impl candle_nn::Module for Pointwise {
    /// `[B, C_in, T, N]` → `[B, C_out, T, N]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, t, n) = x.dims4()?;
        let c_out = self.weight.dims()[0];
        self.weight
            .broadcast_matmul(&x.reshape((b, c, t * n))?)?
            .broadcast_add(&self.bias.reshape((c_out, 1))?)?
            .reshape((b, c_out, t, n))
    }
}

#[derive(Debug, Clone)]
pub struct Stgcm {
    pub(crate) temporal1: GatedConv,
    pub(crate) graph: GraphConv,
    pub(crate) temporal2: GatedConv,
    pub(crate) bn: BatchNorm,
    /// 1×1 projection of the input when the channel count changes, else identity.
    pub(crate) residual: Option<Pointwise>,
}

impl Stgcm {
    /// Sub-modules `temporal1`, `graph`, `temporal2`, `bn` and (when
    /// `c_in != c_out`) `residual` under `vb`; `bias_nodes`: per-node biases
    /// in both gated convolutions.
    pub fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        padding: TemporalPadding,
        a_hat: &Tensor,
        bias_nodes: Option<usize>,
        vb: VarBuilder,
    ) -> Result<Self> {
        let bn_cfg = BatchNormConfig {
            eps: BN_EPS,
            remove_mean: true,
            affine: true,
            momentum: BN_MOMENTUM,
        };
        Ok(Stgcm {
            temporal1: GatedConv::with_node_bias(
                c_in,
                c_out,
                kernel,
                padding,
                bias_nodes,
                vb.pp("temporal1"),
            )?,
            graph: GraphConv::new(c_out, c_out, a_hat, vb.pp("graph"))?,
            temporal2: GatedConv::with_node_bias(
                c_out,
                c_out,
                kernel,
                padding,
                bias_nodes,
                vb.pp("temporal2"),
            )?,
            bn: candle_nn::batch_norm(c_out, bn_cfg, vb.pp("bn"))?,
            residual: if c_in != c_out {
                Some(Pointwise::new(c_in, c_out, vb.pp("residual"))?)
            } else {
                None
            },
        })
    }

    pub fn in_channels(&self) -> usize {
        self.temporal1.in_channels()
    }

    pub fn out_channels(&self) -> usize {
        self.temporal2.out_channels()
    }

    /// Time columns lost (0 with same padding).
    pub fn shrink(&self) -> usize {
        self.temporal1.shrink() + self.temporal2.shrink()
    }

    /// The residual path for an output of `t_out` columns: the input's last
    /// `t_out` columns, projected if the channel count changes.
    pub(crate) fn residual(&self, x: &Tensor, t_out: usize) -> Result<Tensor> {
        let t = x.dim(2)?;
        let kept = if t == t_out {
            x.clone()
        } else {
            x.narrow(2, t - t_out, t_out)?
        };
        match &self.residual {
            Some(p) => candle_nn::Module::forward(p, &kept),
            None => Ok(kept),
        }
    }

    /// Training: batch statistics, running-stat update, differentiable (the
    /// fused op on the CPU, candle's `forward_train` elsewhere). Eval: the
    /// same affine map with the running statistics, as one per-channel scale
    /// and shift (two passes, not four).
    pub(crate) fn batch_norm(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        if train {
            if !x.device().is_cpu() || x.dtype() != DType::F32 {
                return self.bn.forward_train(x);
            }
            return self.batch_norm_train(x);
        }
        let (scale, shift) = self.bn_scale_shift()?;
        let c = scale.dim(0)?;
        x.broadcast_mul(&scale.reshape((1, c, 1, 1))?)?
            .broadcast_add(&shift.reshape((1, c, 1, 1))?)
    }

    /// Training batch norm as candle's `forward_train` computes it, with
    /// the fused op: normalise with the batch statistics, then move the
    /// running averages by `momentum` (the variance unbiased, n/(n − 1)).
    fn batch_norm_train(&self, x: &Tensor) -> Result<Tensor> {
        let (gamma, beta) = self.bn.weight_and_bias().ok_or_else(|| {
            candle_core::Error::Msg("batch norm without affine parameters".into())
        })?;
        let (y, stats) = fused_batch_norm::batch_norm_train(x, gamma, beta, self.bn.eps())?;
        let n = stats.count as f64;
        let m = self.bn.momentum();
        let c = stats.mean.len();
        let dev = x.device();
        let mean = Tensor::from_vec(stats.mean, c, dev)?;
        let var = Tensor::from_vec(stats.var, c, dev)?;
        let running_mean = ((self.bn.running_mean() * (1.0 - m))? + (mean * m)?)?;
        let running_var = ((self.bn.running_var() * (1.0 - m))? + (var * (m * n / (n - 1.0)))?)?;
        // The running statistics are candle `Var`s: this writes through to
        // the ones the batch norm (and the VarMap) holds.
        Var::from_tensor(self.bn.running_mean())?.set(&running_mean)?;
        Var::from_tensor(self.bn.running_var())?.set(&running_var)?;
        Ok(y)
    }

    /// Eval batch norm as y = x·scale + shift per channel:
    /// scale = γ/√(running_var + ε), shift = β − running_mean·scale.
    pub fn bn_scale_shift(&self) -> Result<(Tensor, Tensor)> {
        let (gamma, beta) = self.bn.weight_and_bias().ok_or_else(|| {
            candle_core::Error::Msg("batch norm without affine parameters".into())
        })?;
        let var = self.bn.running_var().detach();
        let mean = self.bn.running_mean().detach();
        let scale = (gamma / (var + self.bn.eps())?.sqrt()?)?;
        let shift = (beta - (mean * &scale)?)?;
        Ok((scale, shift))
    }

    pub(crate) fn forward_tapped(
        &self,
        x: &Tensor,
        train: bool,
        name: &str,
        tap: Tap,
    ) -> Result<Tensor> {
        use candle_nn::Module;
        if x.dim(1)? != self.in_channels() {
            bail!(
                "{name} expects {} channels, got {:?}",
                self.in_channels(),
                x.dims()
            );
        }
        let h = self.temporal1.forward(x)?;
        tap(&format!("{name}.temporal1"), &h);
        let h = self.graph.forward(&h)?;
        tap(&format!("{name}.graph"), &h);
        let h = self.temporal2.forward(&h)?;
        tap(&format!("{name}.temporal2"), &h);
        let r = self.residual(x, h.dim(2)?)?;
        let y = self.batch_norm(&(h + r)?, train)?;
        tap(&format!("{name}.bn"), &y);
        Ok(y)
    }
}

impl ModuleT for Stgcm {
    /// `[B, C_in, T, N]` → `[B, C_out, T − shrink, N]`. `train`: batch
    /// statistics (and running-stat updates), else the running statistics.
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.forward_tapped(x, train, "stgcm", &mut |_, _| {})
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::max_diff;
    use candle_core::{DType, Device};
    use candle_nn::{Module, VarMap};

    fn block(c_in: usize, c_out: usize, padding: TemporalPadding) -> (VarMap, Stgcm) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let a_hat = Tensor::eye(4, DType::F32, &dev).unwrap();
        let s = Stgcm::new(
            c_in,
            c_out,
            3,
            padding,
            &a_hat,
            None,
            VarBuilder::from_varmap(&vm, DType::F32, &dev),
        )
        .unwrap();
        (vm, s)
    }

    #[test]
    fn residual_projection_only_when_channels_change() {
        let (vm, s) = block(2, 6, TemporalPadding::Same);
        assert!(s.residual.is_some());
        assert!(vm.data().lock().unwrap().contains_key("residual.weight"));
        let (vm, s) = block(6, 6, TemporalPadding::Same);
        assert!(s.residual.is_none());
        assert!(!vm
            .data()
            .lock()
            .unwrap()
            .keys()
            .any(|k| k.starts_with("residual")));
    }

    #[test]
    fn output_is_bn_of_branch_plus_cropped_residual() {
        let (_vm, s) = block(2, 6, TemporalPadding::Valid);
        let x = Tensor::randn(0f32, 1., (3, 2, 10, 4), &Device::Cpu).unwrap();
        let y = s.forward_t(&x, false).unwrap();
        assert_eq!(y.dims(), [3, 6, 6, 4]);
        let h = s
            .temporal2
            .forward(&s.graph.forward(&s.temporal1.forward(&x).unwrap()).unwrap())
            .unwrap();
        let r = s
            .residual
            .as_ref()
            .unwrap()
            .forward(&x.narrow(2, 4, 6).unwrap())
            .unwrap();
        // Fresh running stats (mean 0, var 1, γ 1, β 0): BN is x/√(1+ε).
        let want = ((h + r).unwrap() / (1.0 + BN_EPS).sqrt()).unwrap();
        let d = max_diff(&y, &want);
        assert!(d < 1e-5, "{d}");
    }

    #[test]
    fn eval_batch_norm_is_candles_with_running_statistics() {
        let (vm, s) = block(2, 6, TemporalPadding::Same);
        let dev = Device::Cpu;
        {
            let data = vm.data().lock().unwrap();
            let set = |name: &str, lo: f32, hi: f32| {
                let v = Tensor::rand(lo, hi, 6, &dev).unwrap();
                data[name].set(&v).unwrap();
            };
            set("bn.running_mean", -1.0, 1.0);
            set("bn.running_var", 0.2, 3.0);
            set("bn.weight", 0.5, 1.5);
            set("bn.bias", -0.5, 0.5);
        }
        let x = Tensor::randn(0f32, 2., (2, 6, 7, 4), &dev).unwrap();
        let ours = s.batch_norm(&x, false).unwrap();
        let candle = s.bn.forward_t(&x, false).unwrap();
        let d = max_diff(&ours, &candle);
        assert!(d < 1e-5, "{d}");
    }

    /// The fused training batch norm gives candle's output and moves the
    /// running statistics as candle's `forward_train` does.
    #[test]
    fn training_batch_norm_is_candles() {
        let (vm, s) = block(2, 6, TemporalPadding::Same);
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 2., (3, 6, 7, 4), &dev)
            .unwrap()
            .affine(1.5, 0.7)
            .unwrap();
        let stats = |name: &str| vm.data().lock().unwrap()[name].as_tensor().copy().unwrap();
        let start = [stats("bn.running_mean"), stats("bn.running_var")];
        let ours = s.batch_norm(&x, true).unwrap();
        let after_ours = [stats("bn.running_mean"), stats("bn.running_var")];
        {
            let data = vm.data().lock().unwrap();
            data["bn.running_mean"].set(&start[0]).unwrap();
            data["bn.running_var"].set(&start[1]).unwrap();
        }
        let candle = s.bn.forward_train(&x).unwrap();
        let after_candle = [stats("bn.running_mean"), stats("bn.running_var")];
        let diff = crate::model::test_support::max_diff;
        assert!(diff(&ours, &candle) < 1e-5);
        for i in 0..2 {
            assert!(
                diff(&after_ours[i], &start[i]) > 1e-3,
                "statistic {i} did not move"
            );
            assert!(
                diff(&after_ours[i], &after_candle[i]) < 1e-6,
                "statistic {i}"
            );
        }
    }

    #[test]
    fn training_normalises_with_batch_statistics_and_updates_running_stats() {
        let (_vm, s) = block(2, 6, TemporalPadding::Same);
        let x = Tensor::randn(0f32, 1., (4, 2, 10, 4), &Device::Cpu)
            .unwrap()
            .affine(3.0, 1.0)
            .unwrap();
        let before = s.bn.running_mean().to_vec1::<f32>().unwrap();
        let y = s.forward_t(&x, true).unwrap();
        let after = s.bn.running_mean().to_vec1::<f32>().unwrap();
        assert_ne!(before, after);
        // Per channel: mean 0, variance 1 over (batch, time, node).
        let per_channel = y.transpose(0, 1).unwrap().flatten_from(1).unwrap();
        let mean = per_channel.mean(1).unwrap().to_vec1::<f32>().unwrap();
        let var = per_channel
            .sqr()
            .unwrap()
            .mean(1)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for c in 0..6 {
            assert!(
                mean[c].abs() < 1e-4 && (var[c] - 1.0).abs() < 1e-2,
                "channel {c}: {} {}",
                mean[c],
                var[c]
            );
        }
    }
}
