//! Running a weights file of any architecture on raw windows, for `eval` and
//! training's validation: the STDGCN through its [`Diagnoser`], a comparison
//! network directly. Only the STDGCN answers which variable is faulty.

use std::path::Path;

use candle_core::{DType, Device};
use candle_nn::VarBuilder;

use super::arch::{Arch, ArchNet};
use super::arch_cost as cost;
use crate::classes::N_CLASSES;
use crate::model::{weights, Diagnoser, ModelError, ModelMeta};
use crate::variables::{Sample, N_VARS};

/// What a network says about one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Classified {
    /// P(class), sums to 1.
    pub class_probs: [f32; N_CLASSES],
    /// P(this variable is the faulty one), for a model with that head.
    pub var_probs: Option<[f32; N_VARS]>,
}

/// A model that classifies raw windows (of `meta().window` samples).
pub trait WindowClassifier {
    fn meta(&self) -> &ModelMeta;
    /// Same numbers for a window whatever the rest of its batch.
    fn classify(&self, windows: &[&[Sample]]) -> Result<Vec<Classified>, ModelError>;
}

impl WindowClassifier for Diagnoser {
    fn meta(&self) -> &ModelMeta {
        Diagnoser::meta(self)
    }

    fn classify(&self, windows: &[&[Sample]]) -> Result<Vec<Classified>, ModelError> {
        Ok(self
            .infer_batch(windows)?
            .into_iter()
            .map(|i| Classified {
                class_probs: i.class_probs,
                var_probs: Some(i.var_probs),
            })
            .collect())
    }
}

/// A loaded model of any architecture, in eval mode.
// One per model file, built once and never moved in a loop: boxing the
// larger variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Classifier {
    Stdgcn(Diagnoser),
    Compare { net: ArchNet, meta: ModelMeta },
}

impl Classifier {
    /// Loads and checks a weights file of any architecture this build knows.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let (meta, tensors) = weights::load(path)?;
        match meta.arch_spec() {
            None => Ok(Classifier::Stdgcn(Diagnoser::from_tensors(
                meta,
                tensors,
                &path.display().to_string(),
            )?)),
            Some(spec) => {
                let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
                let net = ArchNet::new(&spec, &meta.config, vb)?;
                Ok(Classifier::Compare { net, meta })
            }
        }
    }

    /// The STDGCN seeing the vehicle of `profile` (see
    /// [`Diagnoser::with_profile`]); the comparison networks refuse one.
    pub fn with_profile(
        self,
        profile: &super::vehicle_profile::VehicleProfile,
    ) -> Result<Self, ModelError> {
        match self {
            Classifier::Stdgcn(d) => Ok(Classifier::Stdgcn(d.with_profile(profile)?)),
            other => Err(ModelError::WrongArch {
                origin: "--vehicle".into(),
                arch: other.arch(),
                runner: "a vehicle profile",
                why: "it is applied to the STDGCN's normalisation only",
            }),
        }
    }

    pub fn arch(&self) -> Arch {
        WindowClassifier::meta(self).arch
    }

    /// Whether it names the faulty variable (the STDGCN only).
    pub fn has_variable_head(&self) -> bool {
        matches!(self, Classifier::Stdgcn(_))
    }

    /// (trainable parameters, multiply-adds per window), counted.
    pub fn cost(&self) -> (u64, u64) {
        cost::model_cost(WindowClassifier::meta(self))
    }
}

impl WindowClassifier for Classifier {
    fn meta(&self) -> &ModelMeta {
        match self {
            Classifier::Stdgcn(d) => d.meta(),
            Classifier::Compare { meta, .. } => meta,
        }
    }

    fn classify(&self, windows: &[&[Sample]]) -> Result<Vec<Classified>, ModelError> {
        let (net, meta) = match self {
            Classifier::Stdgcn(d) => return d.classify(windows),
            Classifier::Compare { net, meta } => (net, meta),
        };
        let x = meta.preprocess(windows)?;
        let probs = candle_nn::ops::softmax_last_dim(&net.forward(&x)?)?.to_vec2::<f32>()?;
        probs
            .iter()
            .map(|p| {
                let class_probs = <[f32; N_CLASSES]>::try_from(p.as_slice()).map_err(|_| {
                    candle_core::Error::Msg(format!("model output has {} classes", p.len()))
                })?;
                Ok(Classified {
                    class_probs,
                    var_probs: None,
                })
            })
            .collect()
    }
}
