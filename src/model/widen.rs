//! Starting a model with more input channels from a file without them (the
//! stuck and zero indicators of `config.stuck_zero`, the edge-mix channels
//! of `config.edge_mix`): the weights that read the new channels start at
//! zero, so the network computes exactly what the file did until training
//! finds a use for them.

use std::collections::HashMap;

use candle_core::{bail, Result, Tensor};
use candle_nn::VarMap;

use super::input_scale::READERS;

/// Pads, with zeros along their input-channel axis, the tensors of
/// `tensors` that read the difference layer and that `varmap` holds wider.
/// Returns how many it widened.
pub fn widen(varmap: &VarMap, tensors: &mut HashMap<String, Tensor>) -> Result<usize> {
    let data = super::input_scale::lock_vars(varmap)?;
    let mut widened = 0;
    for (name, axis) in READERS {
        let (Some(t), Some(var)) = (tensors.get(name), data.get(name)) else {
            continue;
        };
        let (have, want) = (t.dim(axis)?, var.dim(axis)?);
        if have == want {
            continue;
        }
        if have > want {
            bail!("{name} reads {have} input channels, the model {want}");
        }
        let padded = t.pad_with_zeros(axis, 0, want - have)?;
        tensors.insert(name.to_string(), padded);
        widened += 1;
    }
    Ok(widened)
}

/// Starting a model with edge-mix channels from a file without them: the
/// layer's own tensors come from `varmap`'s fresh initialisation (so the new
/// channels carry a signal from the first step), and the weights that read
/// them start at zero ([`widen`]), so the network computes
/// what the file did until training finds a use for them. Returns how many
/// tensors it took from `varmap`.
pub fn adopt_fresh(varmap: &VarMap, tensors: &mut HashMap<String, Tensor>) -> Result<usize> {
    let data = super::input_scale::lock_vars(varmap)?;
    let mut taken = 0;
    for (name, var) in data.iter() {
        if name.starts_with("edge_mix.") && !tensors.contains_key(name) {
            tensors.insert(name.clone(), var.as_tensor().copy()?);
            taken += 1;
        }
    }
    Ok(taken)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::input_scale::{assign, snapshot};
    use crate::model::test_support::{max_diff, random_network};
    use crate::model::{ModelConfig, TemporalPadding};
    use candle_core::Device;

    /// A widened file gives the same logits as the file did (the
    /// indicators fire, but nothing reads them yet); training the new
    /// columns then changes them.
    #[test]
    fn widened_model_computes_what_the_file_did() {
        let dev = Device::Cpu;
        let narrow_cfg = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            node_bias: true,
            ..Default::default()
        };
        let wide_cfg = ModelConfig {
            stuck_zero: true,
            ..narrow_cfg.clone()
        };
        let vm = VarMap::new();
        let narrow = random_network(&vm, &narrow_cfg);
        // Windows with a dead and a frozen variable, so both indicators fire.
        let mut x = Tensor::randn(0f32, 1., (2, 100, 16), &dev).unwrap();
        let levels: Vec<f32> = (0..16).map(|k| -1.0 - k as f32 * 0.1).collect();
        let dead = Tensor::full(levels[3], (2, 40, 1), &dev).unwrap();
        x = x.slice_assign(&[0..2, 60..100, 3..4], &dead).unwrap();
        let frozen = Tensor::full(0.5f32, (2, 40, 1), &dev).unwrap();
        x = x.slice_assign(&[0..2, 60..100, 7..8], &frozen).unwrap();
        let before = narrow.forward_t(&x, false).unwrap().0;

        let wide_vm = VarMap::new();
        let mut wide = random_network(&wide_vm, &wide_cfg);
        wide.set_zero_levels(&levels).unwrap();
        let mut t = snapshot(&vm).unwrap();
        assert_eq!(widen(&wide_vm, &mut t).unwrap(), 2);
        assert_eq!(t["stgcm1.temporal1.weight"].dims(), [64, 7, 9]);
        assert_eq!(t["stgcm1.residual.weight"].dims(), [32, 7]);
        assert_eq!(widen(&wide_vm, &mut t).unwrap(), 0, "idempotent");
        assign(&wide_vm, &t).unwrap();
        let after = wide.forward_t(&x, false).unwrap().0;
        assert!(max_diff(&before, &after) < 1e-5);

        // Only the indicator columns move: the change is theirs.
        let w = &t["stgcm1.residual.weight"];
        let ones = Tensor::ones((32, 2), w.dtype(), &dev).unwrap();
        let moved = Tensor::cat(&[&w.narrow(1, 0, 5).unwrap(), &ones], 1).unwrap();
        t.insert("stgcm1.residual.weight".into(), moved);
        assign(&wide_vm, &t).unwrap();
        let trained = wide.forward_t(&x, false).unwrap().0;
        assert!(max_diff(&before, &trained) > 1e-3);
    }
}
