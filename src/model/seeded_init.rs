//! Reproducible parameter initialisation. Candle's CPU generator cannot be
//! seeded, so a `VarBuilder` over a plain `VarMap` draws different weights on
//! every run. This backend creates each new variable in the `VarMap` itself,
//! from the initialiser the layer asked for (same distributions and bounds as
//! `candle_nn::Init::var`), with a seeded generator. Parameters are created
//! in construction order, so the same seed gives the same weights.

use std::sync::Mutex;

use candle_core::{bail, DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

struct SeededVarMap {
    varmap: VarMap,
    rng: Mutex<StdRng>,
}

/// A `VarBuilder` that creates its variables in `varmap`, drawn from a
/// generator seeded with `seed`.
pub fn seeded_var_builder(
    varmap: &VarMap,
    seed: u64,
    dtype: DType,
    device: &Device,
) -> VarBuilder<'static> {
    let backend = SeededVarMap {
        varmap: varmap.clone(),
        rng: Mutex::new(StdRng::seed_from_u64(seed)),
    };
    VarBuilder::from_backend(Box::new(backend), dtype, device.clone())
}

/// One standard normal draw (Box–Muller).
fn std_normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln stays finite
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Values of `init` for `shape`, drawn from `rng`.
fn draw(init: Init, shape: &Shape, rng: &mut StdRng) -> Vec<f32> {
    let n = shape.elem_count();
    let uniform = |rng: &mut StdRng, lo: f64, up: f64| -> Vec<f32> {
        (0..n).map(|_| rng.random_range(lo..up) as f32).collect()
    };
    let normal = |rng: &mut StdRng, mean: f64, std: f64| -> Vec<f32> {
        (0..n)
            .map(|_| (mean + std * std_normal(rng)) as f32)
            .collect()
    };
    match init {
        Init::Const(c) => vec![c as f32; n],
        Init::Uniform { lo, up } if lo < up => uniform(rng, lo, up),
        Init::Uniform { lo, .. } => vec![lo as f32; n],
        Init::Randn { mean, stdev } => normal(rng, mean, stdev),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    uniform(rng, -bound, bound)
                }
                NormalOrUniform::Normal => normal(rng, 0.0, std),
            }
        }
    }
}

impl SimpleBackend for SeededVarMap {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.varmap.data().lock().expect("varmap lock");
        if let Some(var) = data.get(name) {
            if var.shape() != &s {
                bail!(
                    "parameter {name}: shape {:?} requested, {:?} exists",
                    s.dims(),
                    var.shape().dims()
                );
            }
            return Ok(var.as_tensor().clone());
        }
        let values = draw(h, &s, &mut self.rng.lock().expect("rng lock"));
        let var = Var::from_tensor(&Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?)?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        match self.varmap.data().lock().expect("varmap lock").get(name) {
            Some(var) => Ok(var.as_tensor().clone()),
            None => bail!("parameter {name} does not exist and has no initialiser"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .expect("varmap lock")
            .contains_key(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{a_hat, ModelConfig, Stdgcn};

    fn weights(seed: u64) -> Vec<(String, Vec<f32>)> {
        let dev = Device::Cpu;
        let vm = VarMap::new();
        let cfg = ModelConfig::default();
        Stdgcn::new(
            &cfg,
            &a_hat(cfg.use_graph, &dev).unwrap(),
            seeded_var_builder(&vm, seed, DType::F32, &dev),
        )
        .unwrap();
        let data = vm.data().lock().unwrap();
        let mut out: Vec<(String, Vec<f32>)> = data
            .iter()
            .map(|(k, v)| {
                let t = v.as_tensor().flatten_all().unwrap();
                (k.clone(), t.to_vec1::<f32>().unwrap())
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    #[test]
    fn same_seed_same_weights_other_seed_other_weights() {
        let a = weights(7);
        assert_eq!(a, weights(7));
        let b = weights(8);
        assert_eq!(a.len(), b.len());
        let differing = a.iter().zip(&b).filter(|(x, y)| x.1 != y.1).count();
        // Everything random differs; constant inits (batch norm) do not.
        assert!(differing > a.len() / 2, "{differing} of {}", a.len());
    }

    #[test]
    fn kaiming_normal_has_the_initialiser_spread() {
        let shape = Shape::from((256, 64, 9));
        let mut rng = StdRng::seed_from_u64(1);
        let v = draw(candle_nn::init::DEFAULT_KAIMING_NORMAL, &shape, &mut rng);
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        // ReLU gain √2 over fan-in 64·9.
        let want = 2.0 / (64.0 * 9.0);
        assert!(mean.abs() < 0.002, "mean {mean}");
        assert!((var / want - 1.0).abs() < 0.03, "var {var} want {want}");
        let u = draw(Init::Uniform { lo: -0.5, up: 0.25 }, &shape, &mut rng);
        assert!(u.iter().all(|&x| (-0.5..0.25).contains(&x)));
    }
}
