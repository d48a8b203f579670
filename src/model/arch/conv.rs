//! CNN and LeNet: the window as a one-channel image of ticks × variables,
//! 2-D convolutions each followed by ReLU and a max-pool, then fully
//! connected layers. The paper's CNN has one convolution, its LeNet two; both
//! end in three fully connected layers.

use candle_core::{Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Module, VarBuilder};

use super::Mlp;

/// Height and width left of a `t`×`n` image by `convs` size-keeping
/// convolutions, each followed by a `pool`×`pool` max-pool (floor, as
/// candle's and PyTorch's pooling).
pub fn pooled_size(t: usize, n: usize, pool: usize, convs: usize) -> (usize, usize) {
    (0..convs).fold((t, n), |(h, w), _| (h / pool.max(1), w / pool.max(1)))
}

/// Tensors `conv{1,2,..}.{weight,bias}` and `fc{1,2,..}.*` under its
/// `VarBuilder`.
#[derive(Debug, Clone)]
pub struct ConvNet {
    convs: Vec<Conv2d>,
    pool: usize,
    mlp: Mlp,
}

impl ConvNet {
    /// `channels[i]` output channels of convolution i (kernel × kernel, zero
    /// padding (kernel − 1)/2 so that only the pools shrink the image).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        t: usize,
        n: usize,
        channels: &[usize],
        kernel: usize,
        pool: usize,
        fc: &[usize],
        classes: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let cfg = Conv2dConfig {
            padding: kernel / 2,
            ..Default::default()
        };
        let mut convs = Vec::with_capacity(channels.len());
        let mut c_in = 1;
        for (i, &c) in channels.iter().enumerate() {
            convs.push(candle_nn::conv2d(
                c_in,
                c,
                kernel,
                cfg,
                vb.pp(format!("conv{}", i + 1)),
            )?);
            c_in = c;
        }
        let (h, w) = pooled_size(t, n, pool, channels.len());
        Ok(ConvNet {
            convs,
            pool,
            mlp: Mlp::new(c_in * h * w, fc, classes, vb)?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.unsqueeze(1)?;
        for conv in &self.convs {
            h = conv.forward(&h)?.relu()?.max_pool2d(self.pool)?;
        }
        self.mlp.forward(&h.flatten_from(1)?)
    }
}
