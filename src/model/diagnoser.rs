//! The inference API: a loaded model in eval mode, its metadata and Â.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;

use super::arch::Arch;
use super::error::ModelError;
use super::network::{a_hat, Stdgcn};
use super::output::Inference;
use super::weights::{self, ModelMeta};
use crate::classes::N_CLASSES;
use crate::variables::{Sample, N_VARS};

/// Runs the STDGCN on raw windows of samples. Eval mode: batch norm uses the
/// running statistics, so a window's result does not depend on the rest of
/// its batch.
#[derive(Debug, Clone)]
pub struct Diagnoser {
    model: Stdgcn,
    meta: ModelMeta,
    a_hat: Tensor,
}

impl Diagnoser {
    /// Loads and checks a weights file (see [`weights::load`]).
    /// Refuses a file of another architecture (see [`ModelError::WrongArch`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let (meta, tensors) = weights::load(path)?;
        Self::from_tensors(meta, tensors, &path.display().to_string())
    }

    /// From a loaded and checked file (see [`weights::load`]); `origin` names
    /// it in errors.
    pub fn from_tensors(
        meta: ModelMeta,
        tensors: HashMap<String, Tensor>,
        origin: &str,
    ) -> Result<Self, ModelError> {
        if meta.arch != Arch::Stdgcn {
            return Err(ModelError::WrongArch {
                origin: origin.into(),
                arch: meta.arch,
                runner: "the diagnoser (daemon, diagnose, demo)",
                why: "the others have no faulty-variable head and no streaming runner \
                      (`uavdiag eval` compares them)",
            });
        }
        let dev = Device::Cpu;
        let a_hat = a_hat(meta.config.use_graph, &dev)?;
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &dev);
        let mut model = Stdgcn::new(&meta.config, &a_hat, vb)?;
        model.set_zero_levels(&meta.zero_levels())?;
        Ok(Diagnoser { model, meta, a_hat })
    }

    /// From a model in memory (tests, training); `meta` must pass
    /// [`ModelMeta::check`] and describe `model`'s configuration.
    pub fn from_parts(mut model: Stdgcn, meta: ModelMeta) -> Result<Self, ModelError> {
        meta.check()?;
        if &meta.config != model.config() {
            return Err(ModelError::Mismatch {
                field: "config",
                expected: format!("{:?}", model.config()),
                found: format!("{:?}", meta.config),
            });
        }
        model.set_zero_levels(&meta.zero_levels())?;
        let a_hat = model.a_hat().clone();
        Ok(Diagnoser { model, meta, a_hat })
    }

    /// This model seeing the vehicle of `profile` as it saw the simulator's
    /// (its normalisation moved, no weight changed; see
    /// [`super::vehicle_profile`]).
    pub fn with_profile(
        mut self,
        profile: &super::vehicle_profile::VehicleProfile,
    ) -> Result<Self, ModelError> {
        profile.apply(&mut self.meta);
        self.meta.check()?;
        self.model.set_zero_levels(&self.meta.zero_levels())?;
        Ok(self)
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    pub fn model(&self) -> &Stdgcn {
        &self.model
    }

    /// The normalised adjacency `[16, 16]` the model uses.
    pub fn a_hat(&self) -> &Tensor {
        &self.a_hat
    }

    /// Samples per window the model needs.
    pub fn window(&self) -> usize {
        self.meta.window
    }

    /// Raw windows → model input `[B, window, 16]` (see [`ModelMeta::preprocess`]).
    pub fn preprocess(&self, windows: &[&[Sample]]) -> Result<Tensor, ModelError> {
        self.meta.preprocess(windows)
    }

    /// Diagnoses one window of `window()` samples, oldest first.
    pub fn infer(&self, window: &[Sample]) -> Result<Inference, ModelError> {
        let mut v = self.infer_batch(&[window])?;
        v.pop().ok_or(ModelError::EmptyBatch)
    }

    /// Diagnoses several windows at once (same numbers as one by one).
    pub fn infer_batch(&self, windows: &[&[Sample]]) -> Result<Vec<Inference>, ModelError> {
        let x = self.preprocess(windows)?;
        let (class, node) = self.model.forward_t(&x, false)?;
        let class = candle_nn::ops::softmax_last_dim(&class)?.to_vec2::<f32>()?;
        let node = candle_nn::ops::softmax_last_dim(&node)?.to_vec2::<f32>()?;
        class
            .iter()
            .zip(&node)
            .map(|(c, n)| {
                let shape_err = || {
                    candle_core::Error::Msg(format!(
                        "model output has {} classes and {} nodes",
                        c.len(),
                        n.len()
                    ))
                };
                Ok(Inference {
                    class_probs: <[f32; N_CLASSES]>::try_from(c.as_slice())
                        .map_err(|_| shape_err())?,
                    var_probs: <[f32; N_VARS]>::try_from(n.as_slice()).map_err(|_| shape_err())?,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnoser_can_move_to_an_inference_thread() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<Diagnoser>();
    }

    /// A dead output (raw 0) comes out of the preprocessing bit for bit at
    /// the zero level, squashed or not, and the zero indicator fires on it
    /// and on nothing else; yaw's level is off.
    #[test]
    fn raw_zero_lands_exactly_on_the_zero_level() {
        use crate::model::{ModelConfig, TemporalPadding};
        use crate::variables::{Var, N_VARS};
        use candle_nn::{Module, VarMap};
        let cfg = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            stuck_zero: true,
            ..Default::default()
        };
        let vm = VarMap::new();
        let net = crate::model::test_support::random_network(&vm, &cfg);
        let mean: [f32; N_VARS] = std::array::from_fn(|k| 0.37 * k as f32 - 1.1);
        let std: [f32; N_VARS] = std::array::from_fn(|k| 0.013 + 0.29 * k as f32);
        for squash in [None, Some(2.0)] {
            let mut meta = ModelMeta::new(cfg.clone(), mean, std, 10.0, Default::default());
            meta.input_squash = squash;
            let levels = meta.zero_levels();
            assert!(levels[Var::Yaw.index()].is_nan());
            let d = Diagnoser::from_parts(net.clone(), meta).unwrap();
            // Every variable 0 on even ticks, 0.5 on odd ones.
            let window: Vec<Sample> = (0..100)
                .map(|t| [if t % 2 == 0 { 0.0 } else { 0.5 }; N_VARS])
                .collect();
            let x = d.preprocess(&[&window]).unwrap();
            let row0: Vec<f32> = x.get(0).unwrap().get(0).unwrap().to_vec1().unwrap();
            for k in 0..N_VARS {
                if k != Var::Yaw.index() {
                    assert_eq!(row0[k].to_bits(), levels[k].to_bits(), "var {k}");
                }
            }
            let h = d
                .model()
                .difference()
                .unwrap()
                .forward(&x.unsqueeze(1).unwrap())
                .unwrap();
            // Channel 6 (zero) at the last column (tick 99, odd): 0; at the
            // one before (tick 98, even): 1 but for yaw.
            let zero: Vec<Vec<f32>> = h.get(0).unwrap().get(6).unwrap().to_vec2().unwrap();
            let n = zero.len();
            assert!(zero[n - 1].iter().all(|&v| v == 0.0));
            for (k, &v) in zero[n - 2].iter().enumerate() {
                assert_eq!(v, if k == Var::Yaw.index() { 0.0 } else { 1.0 }, "var {k}");
            }
        }
    }
}
