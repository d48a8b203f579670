//! Turning a file without per-node biases (`config.node_bias` off) into the
//! start of a model with them: every node gets its channel's bias, so the
//! network computes exactly what the file did until training moves them.

use std::collections::HashMap;

use candle_core::{Result, Tensor};
use candle_nn::VarMap;

/// Replaces each `[R]` tensor of `tensors` that `varmap` holds as `[R, N]`
/// with its values repeated over the N nodes. Returns how many it spread.
pub fn spread(varmap: &VarMap, tensors: &mut HashMap<String, Tensor>) -> Result<usize> {
    let data = super::input_scale::lock_vars(varmap)?;
    let mut spread = 0;
    for (name, var) in data.iter() {
        let Some(t) = tensors.get(name) else { continue };
        if let (&[rows], &[want_rows, nodes]) = (t.dims(), var.dims()) {
            if rows == want_rows {
                let per_node = t.unsqueeze(1)?.broadcast_as((rows, nodes))?.contiguous()?;
                tensors.insert(name.clone(), per_node);
                spread += 1;
            }
        }
    }
    Ok(spread)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::{max_diff, random_network};
    use crate::model::{ModelConfig, TemporalPadding};
    use candle_core::Device;

    /// Spread biases give the same logits as the shared ones; a trained
    /// per-node bias then changes them (so they are really used).
    #[test]
    fn spread_biases_keep_the_function_and_then_matter() {
        let dev = Device::Cpu;
        let base = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            ..Default::default()
        };
        let old_vm = VarMap::new();
        let old = random_network(&old_vm, &base);
        let mut tensors: HashMap<String, Tensor> = old_vm
            .data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect();
        let new_vm = VarMap::new();
        let cfg = ModelConfig {
            node_bias: true,
            ..base
        };
        let new = random_network(&new_vm, &cfg);
        // Two per STGCM and the head's.
        assert_eq!(spread(&new_vm, &mut tensors).unwrap(), 5);
        crate::model::input_scale::assign(&new_vm, &tensors).unwrap();
        let x = Tensor::randn(0f32, 1., (3, 100, 16), &dev).unwrap();
        let (a, na) = old.forward_t(&x, false).unwrap();
        let (b, nb) = new.forward_t(&x, false).unwrap();
        assert!(max_diff(&a, &b) < 1e-5 && max_diff(&na, &nb) < 1e-5);

        let name = "stgcm1.temporal1.bias";
        let bias = new_vm.data().lock().unwrap()[name].clone();
        let nudged =
            (bias.as_tensor() + Tensor::randn(0f32, 0.5, bias.shape(), &dev).unwrap()).unwrap();
        bias.set(&nudged).unwrap();
        let (c, _) = new.forward_t(&x, false).unwrap();
        assert!(max_diff(&a, &c) > 1e-3);
    }
}
