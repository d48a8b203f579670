//! The gated temporal convolution (paper eq. 28): a GLU over time,
//! y = (K1 ∗ x + b1) ⊙ σ(K2 ∗ x + b2), kernel K along time, stride 1, the same
//! kernel for every node.
//!
//! Computed as one matrix product: the K shifted copies of the input are
//! stacked into an im2col matrix [C_in·K, T'·N] (one `Tensor::cat`, row
//! c·K + k, so the weight [2·C_out, C_in, K] is used as it is stored, as
//! [2·C_out, C_in·K]), and both halves of the GLU share it. This is several times
//! faster on CPU than `candle_nn::Conv2d` with a (K, 1) kernel (see
//! PERFORMANCE-NOTES).

use candle_core::{bail, DType, Result, Tensor};
use candle_nn::{Init, VarBuilder};

use super::config::TemporalPadding;

#[derive(Debug, Clone)]
pub struct GatedConv {
    /// `[2·C_out, C_in, K]`: rows `0..C_out` are K1 (the value half), rows
    /// `C_out..` are K2 (the gate half).
    pub(crate) weight: Tensor,
    /// `[2·C_out]`: b1 then b2; or `[2·C_out, N]`, one bias per node (see
    /// [`GatedConv::with_node_bias`]).
    pub(crate) bias: Tensor,
    pub(crate) c_in: usize,
    pub(crate) c_out: usize,
    pub(crate) kernel: usize,
    pub(crate) padding: TemporalPadding,
}

impl GatedConv {
    /// Tensors `weight` and `bias` under `vb`.
    pub fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        padding: TemporalPadding,
        vb: VarBuilder,
    ) -> Result<Self> {
        Self::with_node_bias(c_in, c_out, kernel, padding, None, vb)
    }

    /// [`Self::new`], with `Some(N)`: a bias per node, `[2·C_out, N]`. The
    /// kernel stays shared; the per-node biases let the gates open different
    /// channels on different variables, so later layers can tell the nodes
    /// apart (the graph convolution mixes neighbours with fixed weights and
    /// one channel matrix for all nodes).
    pub fn with_node_bias(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        padding: TemporalPadding,
        nodes: Option<usize>,
        vb: VarBuilder,
    ) -> Result<Self> {
        let fan_in = (c_in * kernel) as f64;
        let weight = vb.get_with_hints(
            (2 * c_out, c_in, kernel),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_NORMAL,
        )?;
        let bound = 1.0 / fan_in.sqrt();
        let bias_shape: candle_core::Shape = match nodes {
            None => (2 * c_out,).into(),
            Some(n) => (2 * c_out, n).into(),
        };
        let bias = vb.get_with_hints(
            bias_shape,
            "bias",
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        Ok(GatedConv {
            weight,
            bias,
            c_in,
            c_out,
            kernel,
            padding,
        })
    }

    /// `[2·C_out, C_in, K]`: K1 rows then K2 rows.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// `[2·C_out]` (b1 then b2) or `[2·C_out, N]` (per node).
    pub fn bias(&self) -> &Tensor {
        &self.bias
    }

    pub fn in_channels(&self) -> usize {
        self.c_in
    }

    pub fn out_channels(&self) -> usize {
        self.c_out
    }

    pub fn kernel(&self) -> usize {
        self.kernel
    }

    /// Time columns lost: 0 (same) or K − 1 (valid).
    pub fn shrink(&self) -> usize {
        match self.padding {
            TemporalPadding::Same => 0,
            TemporalPadding::Valid => self.kernel - 1,
        }
    }

    /// The weight as the im2col product uses it: `[2·C_out, C_in·K]`, column
    /// `c·K + k` multiplies input channel `c` at time offset `k` (a view).
    pub fn im2col_weight(&self) -> Result<Tensor> {
        self.weight
            .reshape((2 * self.c_out, self.c_in * self.kernel))
    }

    /// The im2col matrix `[B, C_in·K, T'·N]` of `x` `[B, C_in, T, N]`: row
    /// `c·K + k`, column `t·N + n` holds `x[c, t + k − pad, n]`.
    pub fn im2col(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, t, n) = x.dims4()?;
        if c != self.c_in {
            bail!(
                "gated convolution expects {} input channels, got {c} (input {:?})",
                self.c_in,
                x.dims()
            );
        }
        let (xp, t_out) = match self.padding {
            TemporalPadding::Same => {
                let p = (self.kernel - 1) / 2;
                (x.pad_with_zeros(2, p, self.kernel - 1 - p)?, t)
            }
            TemporalPadding::Valid => {
                if t < self.kernel {
                    bail!(
                        "valid gated convolution with kernel {} needs at least {} time steps, got {t}",
                        self.kernel,
                        self.kernel
                    );
                }
                (x.clone(), t + 1 - self.kernel)
            }
        };
        let shifted = (0..self.kernel)
            .map(|k| xp.narrow(2, k, t_out))
            .collect::<Result<Vec<_>>>()?;
        // Concatenating along time gives [B, C_in, K·T', N] (contiguous, one
        // block copy per slice), which is [B, C_in·K, T'·N] as it lies in
        // memory. (Stacking on a new axis would come out strided here, and
        // the reshape would then copy it element by element.)
        Tensor::cat(&shifted, 2)?.reshape((b, c * self.kernel, t_out * n))
    }

    /// The GLU of the pre-activations `[B, 2·C_out, L]` → `[B, C_out, L]`.
    pub(crate) fn glu(&self, pre: &Tensor) -> Result<Tensor> {
        let value = pre.narrow(1, 0, self.c_out)?;
        let gate = pre.narrow(1, self.c_out, self.c_out)?;
        value * candle_nn::ops::sigmoid(&gate)?
    }

    /// Zeros before the window's first column: (K − 1)/2 (same) or 0 (valid).
    fn pad_before(&self) -> usize {
        match self.padding {
            TemporalPadding::Same => (self.kernel - 1) / 2,
            TemporalPadding::Valid => 0,
        }
    }

    /// The same layer composed of candle ops (im2col of the whole batch,
    /// broadcast matmul, GLU), each with candle's backward: the reference
    /// the fused op is tested against.
    pub(crate) fn forward_unfused(&self, x: &Tensor) -> Result<Tensor> {
        let (b, _, t, n) = x.dims4()?;
        let cols = self.im2col(x)?;
        let t_out = t - self.shrink();
        let pre = self.im2col_weight()?.broadcast_matmul(&cols)?.reshape((
            b,
            2 * self.c_out,
            t_out,
            n,
        ))?;
        // [2·C_out, 1, 1] or [2·C_out, 1, N] against [B, 2·C_out, T', N].
        let bias = match self.bias.rank() {
            1 => self.bias.reshape((2 * self.c_out, 1, 1))?,
            _ => self.bias.unsqueeze(1)?,
        };
        let pre = pre.broadcast_add(&bias)?;
        self.glu(&pre.reshape((b, 2 * self.c_out, t_out * n))?)?
            .reshape((b, self.c_out, t_out, n))
    }
}

impl candle_nn::Module for GatedConv {
    /// `[B, C_in, T, N]` → `[B, C_out, T', N]`, T' = T (same) or T − K + 1 (valid).
    /// One fused op on the CPU (see `fused_gated_conv`), the candle
    /// composition elsewhere.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (_, c, t, _) = x.dims4()?;
        if c != self.c_in {
            bail!(
                "gated convolution expects {} input channels, got {c} (input {:?})",
                self.c_in,
                x.dims()
            );
        }
        if t < self.kernel && self.padding == TemporalPadding::Valid {
            bail!(
                "valid gated convolution with kernel {} needs at least {} time steps, got {t}",
                self.kernel,
                self.kernel
            );
        }
        if !x.device().is_cpu() || x.dtype() != DType::F32 {
            return self.forward_unfused(x);
        }
        let x = x.contiguous()?;
        super::fused_gated_conv::gated_conv(
            &x,
            &self.weight,
            &self.bias,
            self.pad_before(),
            t - self.shrink(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, IndexOp};
    use candle_nn::{Module, VarMap};

    /// Direct evaluation of the definition at one output position.
    #[allow(clippy::needless_range_loop)]
    fn direct(conv: &GatedConv, x: &Tensor, b: usize, o: usize, t: usize, n: usize) -> f32 {
        let w = conv.weight.to_vec3::<f32>().unwrap();
        let bias = conv.bias.to_vec1::<f32>().unwrap();
        let xs = x.to_dtype(DType::F32).unwrap();
        let (_, c_in, t_len, _) = xs.dims4().unwrap();
        let offset = match conv.padding {
            TemporalPadding::Same => (conv.kernel - 1) / 2,
            TemporalPadding::Valid => 0,
        } as isize;
        let (mut a, mut g) = (bias[o], bias[conv.c_out + o]);
        for c in 0..c_in {
            for k in 0..conv.kernel {
                let ti = t as isize + k as isize - offset;
                if ti < 0 || ti >= t_len as isize {
                    continue;
                }
                let v = xs
                    .i((b, c, ti as usize, n))
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                a += w[o][c][k] * v;
                g += w[conv.c_out + o][c][k] * v;
            }
        }
        a / (1.0 + (-g).exp())
    }

    fn check(padding: TemporalPadding) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let conv = GatedConv::new(3, 4, 5, padding, vb).unwrap();
        let x = Tensor::randn(0f32, 1., (2, 3, 12, 6), &dev).unwrap();
        let y = conv.forward(&x).unwrap();
        let t_out = 12 - conv.shrink();
        assert_eq!(y.dims(), [2, 4, t_out, 6]);
        for &(b, o, t, n) in &[
            (0, 0, 0, 0),
            (1, 3, t_out - 1, 5),
            (0, 2, 5, 3),
            (1, 1, 1, 2),
        ] {
            let got = y.i((b, o, t, n)).unwrap().to_scalar::<f32>().unwrap();
            let want = direct(&conv, &x, b, o, t, n);
            assert!(
                (got - want).abs() < 1e-5,
                "{padding:?} ({b},{o},{t},{n}): {got} vs {want}"
            );
        }
    }

    #[test]
    fn matches_the_definition_same() {
        check(TemporalPadding::Same);
    }

    #[test]
    fn matches_the_definition_valid() {
        check(TemporalPadding::Valid);
    }

    #[test]
    fn valid_is_the_interior_of_same() {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let same = GatedConv::new(2, 3, 9, TemporalPadding::Same, vb.clone()).unwrap();
        let valid = GatedConv {
            padding: TemporalPadding::Valid,
            ..same.clone()
        };
        let x = Tensor::randn(0f32, 1., (1, 2, 30, 4), &dev).unwrap();
        let a = same.forward(&x).unwrap().narrow(2, 4, 22).unwrap();
        let b = valid.forward(&x).unwrap();
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
        assert!(d.to_scalar::<f32>().unwrap() < 1e-6);
    }

    #[test]
    fn wrong_channels_is_an_error() {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let conv = GatedConv::new(3, 4, 5, TemporalPadding::Same, vb).unwrap();
        let x = Tensor::zeros((1, 2, 12, 6), DType::F32, &dev).unwrap();
        assert!(conv
            .forward(&x)
            .unwrap_err()
            .to_string()
            .contains("3 input channels"));
    }
}
