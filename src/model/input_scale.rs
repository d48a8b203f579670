//! Difference orders on one scale, for training.
//!
//! On z-scored input, the backward differences of a noisy signal grow with
//! their order (Δ⁴ of white noise has √70 ≈ 8× its spread) while those of a
//! smooth one shrink, so at the same initialisation one order can drown the
//! others. Training multiplies order k by 1 / RMS(Δᵏ) measured on healthy
//! windows ([`measure`]). The factor is not a parameter: before a model is
//! saved it is folded exactly into the only layers that read the difference
//! layer's output — the first STGCM's first gated convolution and its 1×1
//! residual projection — so weights files, the batch forward and the
//! streaming runner are unchanged ([`fold`]).

use std::collections::HashMap;
use std::sync::MutexGuard;

use candle_core::{bail, Result, Tensor};
use candle_nn::{Module, VarMap};

use super::network::Stdgcn;
use crate::variables::Var;

/// The smallest RMS an order may have before its factor is capped.
const RMS_FLOOR: f32 = 1e-3;

/// Factors `1 / RMS(Δᵏ)` per difference order, over the normalised windows
/// `x` `[B, T, N]` (healthy ones: a fault's zeros or steps would bias it).
/// Yaw's level, which the network never sees, is left out of order 0.
/// `None` for a network without a difference layer.
pub fn measure(net: &Stdgcn, x: &Tensor) -> Result<Option<Vec<f32>>> {
    let Some(diff) = net.difference() else {
        return Ok(None);
    };
    let d = diff.forward(&x.unsqueeze(1)?)?;
    let (_, c, _, n) = d.dims4()?;
    // [C, B·T', N]: one row of values per order.
    let per_order = d.transpose(0, 1)?.contiguous()?.reshape((c, (), n))?;
    let yaw = Var::Yaw.index();
    let hide_yaw = !net.config().yaw_level;
    let mut scale = Vec::with_capacity(c);
    for k in 0..c {
        if k > diff.order() {
            // The stuck and zero indicators are 0 or 1 already, and nearly
            // always 0 on healthy windows: their RMS would blow them up.
            scale.push(1.0);
            continue;
        }
        let rows = per_order.get(k)?.to_vec2::<f32>()?;
        let (mut sq, mut count) = (0f64, 0usize);
        for row in &rows {
            for (node, v) in row.iter().enumerate() {
                if k == 0 && hide_yaw && node == yaw {
                    continue;
                }
                sq += f64::from(*v) * f64::from(*v);
                count += 1;
            }
        }
        if count == 0 {
            bail!("no values to measure the difference orders on");
        }
        let rms = ((sq / count as f64).sqrt() as f32).max(RMS_FLOOR);
        scale.push(1.0 / rms);
    }
    // The edge-mix channels are learned combinations: their scale is the
    // layer's to learn.
    scale.resize(net.config().input_channels(), 1.0);
    Ok(Some(scale))
}

/// Tensors whose input is the difference layer's output, and the axis of
/// their input channel: stgcm1's first gated convolution `[2·C, C_in, K]`
/// and its residual projection `[C, C_in]`.
pub(crate) const READERS: [(&str, usize); 2] = [
    ("stgcm1.temporal1.weight", 1),
    ("stgcm1.residual.weight", 1),
];

/// Folds factors into (`invert` false) or out of (`invert` true) the weights
/// that read the difference orders, so that a network without the factors
/// computes exactly what one with them did.
pub fn fold(tensors: &mut HashMap<String, Tensor>, scale: &[f32], invert: bool) -> Result<()> {
    for (name, axis) in READERS {
        let Some(w) = tensors.get(name) else {
            bail!("cannot fold the input scale: the model has no tensor {name}");
        };
        let dims = w.dims().to_vec();
        if dims.get(axis) != Some(&scale.len()) {
            bail!(
                "cannot fold {} factors into {name} of shape {dims:?}",
                scale.len()
            );
        }
        let mut shape = vec![1; dims.len()];
        shape[axis] = scale.len();
        let factors: Vec<f32> = if invert {
            scale.iter().map(|s| 1.0 / s).collect()
        } else {
            scale.to_vec()
        };
        let f = Tensor::from_vec(factors, shape, w.device())?;
        let folded = w.broadcast_mul(&f)?;
        tensors.insert(name.to_string(), folded);
    }
    Ok(())
}

/// The variables of `varmap`, locked: a poisoned lock is an error, not a
/// panic.
pub fn lock_vars(varmap: &VarMap) -> Result<MutexGuard<'_, HashMap<String, candle_core::Var>>> {
    varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("VarMap lock poisoned".into()))
}

/// The tensors of `varmap` as a map (copies of the current values).
pub fn snapshot(varmap: &VarMap) -> Result<HashMap<String, Tensor>> {
    let data = lock_vars(varmap)?;
    data.iter()
        .map(|(k, v)| Ok((k.clone(), v.as_tensor().copy()?)))
        .collect()
}

/// A new `VarMap` holding `tensors` (to save a folded copy).
pub fn varmap_of(tensors: HashMap<String, Tensor>) -> Result<VarMap> {
    let vm = VarMap::new();
    {
        let mut data = lock_vars(&vm)?;
        for (k, t) in tensors {
            data.insert(k, candle_core::Var::from_tensor(&t)?);
        }
    }
    Ok(vm)
}

/// Sets every variable of `varmap` found in `tensors` to its value there.
pub fn assign(varmap: &VarMap, tensors: &HashMap<String, Tensor>) -> Result<()> {
    let data = lock_vars(varmap)?;
    for (name, var) in data.iter() {
        if let Some(t) = tensors.get(name) {
            var.set(t)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::random_network;
    use crate::model::{ModelConfig, TemporalPadding};
    use candle_core::Device;

    use crate::model::test_support::max_diff;

    /// A network trained with the factors and saved with them folded in
    /// gives the same outputs without them, and unfolding restores it.
    #[test]
    fn folding_is_exact_and_invertible() {
        let dev = Device::Cpu;
        for padding in [TemporalPadding::Valid, TemporalPadding::Same] {
            let cfg = ModelConfig {
                temporal_padding: padding,
                ..Default::default()
            };
            let vm = VarMap::new();
            let mut net = random_network(&vm, &cfg);
            let x = Tensor::randn(0f32, 1., (3, 100, 16), &dev).unwrap();
            let scale = measure(&net, &x).unwrap().unwrap();
            assert_eq!(scale.len(), 5);
            // Random-walk-free noise: higher orders spread more, so shrink.
            assert!(scale[4] < scale[1] && scale[1] < scale[0], "{scale:?}");
            net.set_input_scale(Some(&scale)).unwrap();
            let with = net.forward_t(&x, false).unwrap().0;

            let mut t = snapshot(&vm).unwrap();
            fold(&mut t, &scale, false).unwrap();
            let vm2 = varmap_of(t.clone()).unwrap();
            let plain = random_network(&vm2, &cfg);
            assert!(plain.input_scale().unwrap().is_none());
            let folded = plain.forward_t(&x, false).unwrap().0;
            assert!(max_diff(&with, &folded) < 1e-4, "{padding:?}");

            fold(&mut t, &scale, true).unwrap();
            let orig = snapshot(&vm).unwrap();
            for (name, w) in &orig {
                assert!(max_diff(w, &t[name]) < 1e-5, "{name}");
            }
        }
    }

    #[test]
    fn wrong_factor_count_is_refused() {
        let vm = VarMap::new();
        let mut net = random_network(&vm, &ModelConfig::default());
        assert!(net.set_input_scale(Some(&[1.0, 2.0])).is_err());
        let mut t = snapshot(&vm).unwrap();
        let e = fold(&mut t, &[1.0; 3], false).unwrap_err().to_string();
        assert!(e.contains("stgcm1.temporal1.weight"), "{e}");
        t.remove("stgcm1.residual.weight");
        let e = fold(&mut t, &[1.0; 5], false).unwrap_err().to_string();
        assert!(e.contains("no tensor stgcm1.residual.weight"), "{e}");
    }
}
