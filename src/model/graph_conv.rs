//! The graph convolution (paper eq. 9): one hop over the association graph,
//! y = Θ·(x Â) + b, applied at every time step: each node takes the
//! Â-weighted sum of itself and its neighbours, then channels are mixed by a
//! learned C_out × C_in matrix.

use candle_core::{bail, Result, Tensor};
use candle_nn::{Init, VarBuilder};

#[derive(Debug, Clone)]
pub struct GraphConv {
    /// Θ, `[C_out, C_in]`.
    pub(crate) weight: Tensor,
    /// `[C_out]`.
    pub(crate) bias: Tensor,
    /// Â = D^-1/2 (A + I) D^-1/2, `[N, N]`, symmetric.
    pub(crate) a_hat: Tensor,
}

/// A `[C_out, C_in]` channel-mixing matrix (Kaiming normal) and its `[C_out]`
/// bias (uniform within ±1/√C_in, as a linear layer's), under `vb`; shared
/// by the graph convolution and the STGCM's pointwise residual.
pub(crate) fn channel_mix_params(
    c_in: usize,
    c_out: usize,
    vb: VarBuilder,
) -> Result<(Tensor, Tensor)> {
    let bound = 1.0 / (c_in as f64).sqrt();
    let weight = vb.get_with_hints(
        (c_out, c_in),
        "weight",
        candle_nn::init::DEFAULT_KAIMING_NORMAL,
    )?;
    let bias = vb.get_with_hints(
        c_out,
        "bias",
        Init::Uniform {
            lo: -bound,
            up: bound,
        },
    )?;
    Ok((weight, bias))
}

impl GraphConv {
    /// Tensors `weight` and `bias` under `vb`; Â is not a parameter.
    pub fn new(c_in: usize, c_out: usize, a_hat: &Tensor, vb: VarBuilder) -> Result<Self> {
        let (n, m) = a_hat.dims2()?;
        if n != m {
            bail!("Â must be square, got {:?}", a_hat.dims());
        }
        let (weight, bias) = channel_mix_params(c_in, c_out, vb)?;
        Ok(GraphConv {
            weight,
            bias,
            a_hat: a_hat.clone(),
        })
    }

    pub fn in_channels(&self) -> usize {
        self.weight.dims()[1]
    }

    pub fn out_channels(&self) -> usize {
        self.weight.dims()[0]
    }
}

impl candle_nn::Module for GraphConv {
    /// `[B, C_in, T, N]` → `[B, C_out, T, N]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, t, n) = x.dims4()?;
        if c != self.in_channels() || n != self.a_hat.dims()[0] {
            bail!(
                "graph convolution expects [B, {}, T, {}], got {:?}",
                self.in_channels(),
                self.a_hat.dims()[0],
                x.dims()
            );
        }
        let c_out = self.out_channels();
        // Â is symmetric, so x·Â aggregates each node's neighbourhood.
        let spread = x.reshape((b * c * t, n))?.matmul(&self.a_hat)?;
        self.weight
            .broadcast_matmul(&spread.reshape((b, c, t * n))?)?
            .broadcast_add(&self.bias.reshape((c_out, 1))?)?
            .reshape((b, c_out, t, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, IndexOp};
    use candle_nn::{Module, VarMap};

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn one_hop_then_channel_mixing() {
        let dev = Device::Cpu;
        // A path 0 — 1 — 2 with self-loops, normalised by hand.
        let d = [2f32, 3., 2.];
        let mut a = [0f32; 9];
        for (i, j) in [(0, 0), (1, 1), (2, 2), (0, 1), (1, 0), (1, 2), (2, 1)] {
            a[i * 3 + j] = 1.0 / (d[i] * d[j]).sqrt();
        }
        let a_hat = Tensor::from_slice(&a, (3, 3), &dev).unwrap();
        let vm = VarMap::new();
        let conv =
            GraphConv::new(2, 4, &a_hat, VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
        let x = Tensor::randn(0f32, 1., (2, 2, 5, 3), &dev).unwrap();
        let y = conv.forward(&x).unwrap();
        assert_eq!(y.dims(), [2, 4, 5, 3]);
        let w = conv.weight.to_vec2::<f32>().unwrap();
        let bias = conv.bias.to_vec1::<f32>().unwrap();
        let xv = |b, c, t, n| x.i((b, c, t, n)).unwrap().to_scalar::<f32>().unwrap();
        for (b, o, t, node) in [(0, 0, 0, 0), (1, 3, 4, 2), (0, 2, 2, 1)] {
            let mut want = bias[o];
            for c in 0..2 {
                for j in 0..3 {
                    want += w[o][c] * a[node * 3 + j] * xv(b, c, t, j);
                }
            }
            let got = y.i((b, o, t, node)).unwrap().to_scalar::<f32>().unwrap();
            assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        }
        // Node 0 does not see node 2: changing node 2 leaves node 0 alone.
        let x2 = (x.clone()
            + Tensor::from_slice(&[0f32, 0., 5.], (1, 1, 1, 3), &dev)
                .unwrap()
                .broadcast_as(x.shape())
                .unwrap())
        .unwrap();
        let y2 = conv.forward(&x2).unwrap();
        let d0 = (y2.i((.., .., .., 0)).unwrap() - y.i((.., .., .., 0)).unwrap())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert_eq!(d0.to_scalar::<f32>().unwrap(), 0.0);
    }
}
