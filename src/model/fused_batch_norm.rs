//! Training-mode batch normalisation as one candle op with its own backward.
//!
//! candle_nn's `forward_train` transposes the input to channel-major, copies
//! it, and composes mean, centring, square, mean, sqrt, divide, scale and
//! shift (each a pass with its own backward), then transposes back, so
//! that the next layer receives a strided tensor and copies again. Here one
//! pass gathers each channel's statistics, one writes the output, and the
//! backward is the closed form (two passes).

use std::sync::{Arc, Mutex};

use candle_core::{bail, CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use super::fused_support::{f32_slice, with_f32};

/// Per-channel batch statistics of one call.
#[derive(Debug, Clone, Default)]
pub(crate) struct BatchStats {
    pub mean: Vec<f32>,
    /// Biased (divided by the element count), as used for normalising.
    pub var: Vec<f32>,
    /// Elements per channel.
    pub count: usize,
}

struct BatchNormTrainOp {
    eps: f64,
    /// Filled by the forward; read by the caller (running statistics) and
    /// the backward (1/σ).
    stats: Arc<Mutex<BatchStats>>,
}

/// (batch, channels, elements per channel and window) of `[B, C, ...]`.
fn split(dims: &[usize]) -> Result<(usize, usize, usize)> {
    if dims.len() < 2 {
        bail!("batch norm input must have at least two dimensions, got {dims:?}");
    }
    Ok((dims[0], dims[1], dims[2..].iter().product()))
}

impl BatchNormTrainOp {
    fn inv_std(&self, var: f32) -> f32 {
        (1.0 / (var as f64 + self.eps).sqrt()) as f32
    }
}

impl CustomOp3 for BatchNormTrainOp {
    fn name(&self) -> &'static str {
        "fused-batch-norm-train"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, c, inner) = split(l1.dims())?;
        let x = f32_slice(s1, l1, "batch norm input")?;
        let gamma = f32_slice(s2, l2, "batch norm weight")?;
        let beta = f32_slice(s3, l3, "batch norm bias")?;
        if gamma.len() != c || beta.len() != c {
            bail!(
                "batch norm of {c} channels got weight {:?} and bias {:?}",
                l2.dims(),
                l3.dims()
            );
        }
        let count = b * inner;
        // Two passes in f64 (mean, then squared deviations): the same
        // statistics as candle's, without cancellation.
        let mut mean = vec![0f32; c];
        let mut var = vec![0f32; c];
        for ch in 0..c {
            let rows = (0..b).map(|i| &x[(i * c + ch) * inner..][..inner]);
            let sum: f64 = rows
                .clone()
                .map(|r| r.iter().map(|&v| v as f64).sum::<f64>())
                .sum();
            let m = sum / count as f64;
            let sq: f64 = rows
                .map(|r| r.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>())
                .sum();
            mean[ch] = m as f32;
            var[ch] = (sq / count as f64) as f32;
        }
        let mut y = vec![0f32; x.len()];
        for i in 0..b {
            for ch in 0..c {
                let scale = gamma[ch] * self.inv_std(var[ch]);
                let (m, shift) = (mean[ch], beta[ch]);
                let at = (i * c + ch) * inner;
                for (o, &v) in y[at..at + inner].iter_mut().zip(&x[at..at + inner]) {
                    *o = (v - m) * scale + shift;
                }
            }
        }
        *self.stats.lock().expect("batch norm statistics") = BatchStats { mean, var, count };
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, c, inner) = split(x.dims())?;
        let grad = grad.contiguous()?;
        let stats = self.stats.lock().expect("batch norm statistics").clone();
        let n = stats.count as f32;
        let mut dgamma = vec![0f32; c];
        let mut dbeta = vec![0f32; c];
        let mut dx = vec![0f32; x.elem_count()];
        with_f32(&grad, "batch norm output gradient", |dy| {
            with_f32(x, "batch norm input", |x| {
                with_f32(gamma, "batch norm weight", |gamma| {
                    // x̂ = (x − μ)/σ; dβ = Σ dy, dγ = Σ dy·x̂.
                    for ch in 0..c {
                        let (m, inv) = (stats.mean[ch], self.inv_std(stats.var[ch]));
                        let (mut sb, mut sg) = (0f64, 0f64);
                        for i in 0..b {
                            let at = (i * c + ch) * inner;
                            for (&g, &v) in dy[at..at + inner].iter().zip(&x[at..at + inner]) {
                                sb += g as f64;
                                sg += (g * (v - m) * inv) as f64;
                            }
                        }
                        dbeta[ch] = sb as f32;
                        dgamma[ch] = sg as f32;
                    }
                    // dx = γ/σ · (dy − dβ/n − x̂·dγ/n)
                    for i in 0..b {
                        for ch in 0..c {
                            let (m, inv) = (stats.mean[ch], self.inv_std(stats.var[ch]));
                            let k = gamma[ch] * inv;
                            let (mb, mg) = (dbeta[ch] / n, dgamma[ch] / n);
                            let at = (i * c + ch) * inner;
                            let rows = dx[at..at + inner]
                                .iter_mut()
                                .zip(&dy[at..at + inner])
                                .zip(&x[at..at + inner]);
                            for ((o, &g), &v) in rows {
                                *o = k * (g - mb - (v - m) * inv * mg);
                            }
                        }
                    }
                })
            })
        })???;
        let dev = x.device();
        let dx = if x.track_op() {
            Some(Tensor::from_vec(dx, x.shape(), dev)?)
        } else {
            None
        };
        Ok((
            dx,
            Some(Tensor::from_vec(dgamma, gamma.shape(), dev)?),
            Some(Tensor::from_vec(dbeta, beta.shape(), dev)?),
        ))
    }
}

/// Batch norm of `x` `[B, C, ...]` (f32, CPU) with its batch statistics,
/// scaled by `gamma` and shifted by `beta` (`[C]` each): (output, the
/// statistics, for the running averages).
pub(crate) fn batch_norm_train(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    eps: f64,
) -> Result<(Tensor, BatchStats)> {
    let stats = Arc::new(Mutex::new(BatchStats::default()));
    let op = BatchNormTrainOp {
        eps,
        stats: stats.clone(),
    };
    let y = x
        .contiguous()?
        .apply_op3(&gamma.contiguous()?, &beta.contiguous()?, op)?;
    let stats = stats.lock().expect("batch norm statistics").clone();
    Ok((y, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::{BatchNormConfig, VarBuilder, VarMap};

    use crate::model::test_support::{assert_gradient_matches, max_diff};

    /// candle's training batch norm with random affine parameters, an input
    /// variable with an offset and scale per channel, and a random
    /// projection of the output (the loss is Σ y·r).
    fn setup() -> (candle_nn::BatchNorm, Var, Tensor) {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let cfg = BatchNormConfig {
            eps: 1e-5,
            remove_mean: true,
            affine: true,
            momentum: 0.1,
        };
        let bn =
            candle_nn::batch_norm(5, cfg, VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
        {
            let data = vm.data().lock().unwrap();
            data["weight"]
                .set(&Tensor::rand(0.5f32, 1.5, 5, &dev).unwrap())
                .unwrap();
            data["bias"]
                .set(&Tensor::rand(-0.5f32, 0.5, 5, &dev).unwrap())
                .unwrap();
        }
        let shift = Tensor::new(&[3f32, -1., 0., 10., 0.5], &dev)
            .unwrap()
            .reshape((1, 5, 1, 1))
            .unwrap();
        let x = Tensor::randn(0f32, 2., (3, 5, 4, 6), &dev)
            .unwrap()
            .broadcast_add(&shift)
            .unwrap();
        let r = Tensor::randn(0f32, 1., (3, 5, 4, 6), &dev).unwrap();
        (bn, Var::from_tensor(&x).unwrap(), r)
    }

    fn loss(y: &Tensor, r: &Tensor) -> Tensor {
        (y * r).unwrap().sum_all().unwrap()
    }

    #[test]
    fn matches_candles_training_batch_norm_and_its_gradients() {
        let (bn, x, r) = setup();
        let (gamma, beta) = bn.weight_and_bias().unwrap();
        let (fused, stats) = batch_norm_train(&x, gamma, beta, bn.eps()).unwrap();
        let candle = bn.forward_train(&x).unwrap();
        assert!(max_diff(&fused, &candle) < 1e-5);
        // candle's running mean after one step from 0 is momentum · μ.
        let mean = Tensor::new(stats.mean.as_slice(), x.device()).unwrap();
        assert!(max_diff(&(mean * bn.momentum()).unwrap(), bn.running_mean()) < 1e-6);
        assert_eq!(stats.count, 3 * 4 * 6);
        let gf = loss(&fused, &r).backward().unwrap();
        let gc = loss(&candle, &r).backward().unwrap();
        for (name, t) in [("x", x.as_tensor()), ("gamma", gamma), ("beta", beta)] {
            let (a, b) = (gf.get(t).unwrap(), gc.get(t).unwrap());
            assert_eq!(a.dims(), t.dims());
            assert!(max_diff(a, b) < 1e-4, "d{name}: {}", max_diff(a, b));
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let (bn, x, r) = setup();
        let (gamma, beta) = bn.weight_and_bias().unwrap();
        let (y, _) = batch_norm_train(&x, gamma, beta, bn.eps()).unwrap();
        let grads = loss(&y, &r).backward().unwrap();
        let cases: [(usize, &Tensor, &[usize]); 3] = [
            (0, x.as_tensor(), &[0, 29, 77, 359]),
            (1, gamma, &[0, 2, 4]),
            (2, beta, &[1, 3]),
        ];
        for (which, t, coords) in cases {
            let what = format!("argument {which}");
            assert_gradient_matches(&what, t, grads.get(t).unwrap(), coords, |moved| {
                let mut args = [x.as_tensor().clone(), gamma.clone(), beta.clone()];
                args[which] = moved;
                let (y, _) = batch_norm_train(&args[0], &args[1], &args[2], 1e-5).unwrap();
                loss(&y, &r).to_scalar::<f32>().unwrap()
            });
        }
    }
}
