//! The weights file: safetensors whose tensor names mirror the module tree
//! (`stgcm1.temporal1.weight`, `head.fc2.bias`, ...), with metadata key
//! `uavdiag` = JSON of [`ModelMeta`]: what the tensors mean (node order,
//! classes, window, tick rate, normalisation, graph, configuration) and where
//! they came from.
//!
//! Loading refuses anything that does not match this build, naming the field
//! or tensor; it never panics on a file.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use super::arch::{Arch, ArchNet, ArchSizes, ArchSpec};
use super::config::ModelConfig;
use super::error::ModelError;
use super::network::{a_hat, Stdgcn};
use crate::classes;
use crate::graph::AssociationGraph;
use crate::variables::{self, Sample, Var, N_VARS};

/// Version of the metadata layout this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// The safetensors metadata key holding [`ModelMeta`] as JSON.
pub const METADATA_KEY: &str = "uavdiag";

/// Where a model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Provenance {
    /// Training data (files, simulator seeds, protocol).
    pub data: String,
    pub seed: u64,
    /// The command line that trained it.
    pub command: String,
    /// When (ISO 8601).
    pub date: String,
    /// Evaluation results, free-form.
    pub metrics: serde_json::Value,
}

/// Everything a weights file says about its tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelMeta {
    pub format_version: u32,
    /// Variable names in node order (must be [`variables::names`]).
    pub variables: Vec<String>,
    /// Class names in output order (must be [`classes::names`]).
    pub classes: Vec<String>,
    /// Samples per window (= `config.window`).
    pub window: usize,
    /// Tick rate the model was trained at; the daemon compares it with its own.
    pub rate_hz: f64,
    /// Per-variable mean and standard deviation of the training inputs
    /// (after yaw is made relative), in node order.
    pub norm_mean: [f32; N_VARS],
    pub norm_std: [f32; N_VARS],
    /// Yaw is taken relative to each window's first sample before normalising.
    pub yaw_relative: bool,
    /// After normalising, every variable but yaw passes through
    /// z ↦ c·asinh(z / c) with this c: linear within a few deviations,
    /// logarithmic beyond, so a damaged motor output (tens of deviations
    /// from its mean) cannot swamp the batch statistics and every other
    /// signal in the batch. Yaw is left alone: the network sees it only
    /// through differences, which must not depend on where the window starts.
    /// `None` (files written before it existed): no squashing.
    #[serde(default)]
    pub input_squash: Option<f32>,
    /// [`AssociationGraph::to_text`] of the graph the model was trained with.
    pub graph_edges: String,
    /// The STDGCN's hyper-parameters. A comparison network (`arch` other
    /// than stdgcn) uses only its window, variables and classes.
    pub config: ModelConfig,
    /// Which network the tensors are (files written before the choice
    /// existed hold the STDGCN).
    #[serde(default)]
    pub arch: Arch,
    /// The layer sizes of a comparison network; absent for the STDGCN.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arch_sizes: Option<ArchSizes>,
    pub provenance: Provenance,
}

impl ModelMeta {
    /// Metadata for a model of `config` trained on data normalised by
    /// `norm_mean`/`norm_std` at `rate_hz`; the rest follows from this build.
    pub fn new(
        config: ModelConfig,
        norm_mean: [f32; N_VARS],
        norm_std: [f32; N_VARS],
        rate_hz: f64,
        provenance: Provenance,
    ) -> Self {
        ModelMeta {
            format_version: FORMAT_VERSION,
            variables: variables::names().iter().map(|s| s.to_string()).collect(),
            classes: classes::names().iter().map(|s| s.to_string()).collect(),
            window: config.window,
            rate_hz,
            norm_mean,
            norm_std,
            yaw_relative: true,
            input_squash: None,
            graph_edges: AssociationGraph::for_model(config.use_graph).to_text(),
            config,
            arch: Arch::Stdgcn,
            arch_sizes: None,
            provenance,
        }
    }

    /// The comparison network the tensors are, `None` for the STDGCN.
    pub fn arch_spec(&self) -> Option<ArchSpec> {
        self.arch_sizes.clone().map(|sizes| ArchSpec {
            arch: self.arch,
            sizes,
        })
    }

    /// Makes this the metadata of the comparison network `spec`.
    pub fn set_arch(&mut self, spec: Option<&ArchSpec>) {
        self.arch = spec.map_or(Arch::Stdgcn, |s| s.arch);
        self.arch_sizes = spec.map(|s| s.sizes.clone());
    }

    /// Each variable's normalised value of the raw 0, computed exactly as
    /// [`Self::preprocess`] computes it, so that a dead output equals it bit
    /// for bit (the zero indicator of `config.stuck_zero`). Yaw's is NaN when
    /// yaw is taken relative to the window (`yaw_relative`), where 0 means
    /// nothing.
    pub fn zero_levels(&self) -> [f32; N_VARS] {
        std::array::from_fn(|k| {
            if k == Var::Yaw.index() && self.yaw_relative {
                f32::NAN
            } else {
                self.squash(k, (0.0 - self.norm_mean[k]) / self.norm_std[k])
            }
        })
    }

    /// The input squashing of variable `k` (see [`Self::input_squash`]),
    /// applied to its normalised value `z`.
    pub fn squash(&self, k: usize, z: f32) -> f32 {
        squash(self.input_squash, k, z)
    }

    /// Checks every field against what this build expects.
    pub fn check(&self) -> Result<(), ModelError> {
        let mismatch = |field, expected: String, found: String| {
            Err(ModelError::Mismatch {
                field,
                expected,
                found,
            })
        };
        if self.format_version != FORMAT_VERSION {
            return mismatch(
                "format_version",
                FORMAT_VERSION.to_string(),
                self.format_version.to_string(),
            );
        }
        let names = variables::names();
        if self.variables != names {
            return mismatch("variables", names.join(","), self.variables.join(","));
        }
        let class_names = classes::names();
        if self.classes != class_names {
            return mismatch("classes", class_names.join(","), self.classes.join(","));
        }
        if let Err(e) = self.config.validate() {
            return mismatch("config", "a valid model configuration".into(), e);
        }
        match (self.arch, &self.arch_sizes) {
            (Arch::Stdgcn, None) => {}
            (Arch::Stdgcn, Some(s)) => {
                return mismatch(
                    "arch_sizes",
                    "none for the STDGCN (its sizes are `config`)".into(),
                    format!("{s:?}"),
                )
            }
            (arch, None) => {
                return mismatch(
                    "arch_sizes",
                    format!("the layer sizes of the `{arch}` network"),
                    "none".into(),
                )
            }
            (arch, Some(s)) => {
                if let Err(e) = s.validate(arch, &self.config) {
                    return mismatch("arch_sizes", format!("sizes of a `{arch}` network"), e);
                }
            }
        }
        if self.config.n_vars != N_VARS {
            return mismatch(
                "config.n_vars",
                N_VARS.to_string(),
                self.config.n_vars.to_string(),
            );
        }
        if self.config.n_classes != classes::N_CLASSES {
            return mismatch(
                "config.n_classes",
                classes::N_CLASSES.to_string(),
                self.config.n_classes.to_string(),
            );
        }
        if self.window != self.config.window {
            return mismatch(
                "window",
                format!("config.window = {}", self.config.window),
                self.window.to_string(),
            );
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return mismatch(
                "rate_hz",
                "a positive tick rate".into(),
                self.rate_hz.to_string(),
            );
        }
        if let Some(c) = self.input_squash {
            if !(c.is_finite() && c > 0.0) {
                return mismatch(
                    "input_squash",
                    "a positive finite scale".into(),
                    c.to_string(),
                );
            }
        }
        if let Some(i) = self.norm_mean.iter().position(|m| !m.is_finite()) {
            return mismatch(
                "norm_mean",
                "finite means".into(),
                format!("{} for {}", self.norm_mean[i], names[i]),
            );
        }
        if let Some(i) = self
            .norm_std
            .iter()
            .position(|s| !(s.is_finite() && *s > 0.0))
        {
            return mismatch(
                "norm_std",
                "positive finite deviations".into(),
                format!("{} for {}", self.norm_std[i], names[i]),
            );
        }
        let graph = AssociationGraph::for_model(self.config.use_graph).to_text();
        if self.graph_edges != graph {
            let which = if self.config.use_graph {
                "the quadrotor graph"
            } else {
                "self-loops only"
            };
            return mismatch(
                "graph_edges",
                format!("{which} of this build"),
                edge_diff(&graph, &self.graph_edges),
            );
        }
        Ok(())
    }

    /// The model input for raw windows: `[B, window, N]`, yaw relative to each
    /// window's first sample (if `yaw_relative`), then (x − mean)/std per
    /// variable, then the squashing of `input_squash` if set. Training and
    /// inference both go through here.
    pub fn preprocess(&self, windows: &[&[Sample]]) -> Result<Tensor, ModelError> {
        if windows.is_empty() {
            return Err(ModelError::EmptyBatch);
        }
        let yaw = Var::Yaw.index();
        let mut data = Vec::with_capacity(windows.len() * self.window * N_VARS);
        for (w, window) in windows.iter().enumerate() {
            if window.len() != self.window {
                return Err(ModelError::WindowLength {
                    window: w,
                    expected: self.window,
                    found: window.len(),
                });
            }
            let yaw0 = if self.yaw_relative {
                window[0][yaw]
            } else {
                0.0
            };
            for (tick, sample) in window.iter().enumerate() {
                for (k, &x) in sample.iter().enumerate() {
                    let shifted = if k == yaw { x - yaw0 } else { x };
                    let z = self.squash(k, (shifted - self.norm_mean[k]) / self.norm_std[k]);
                    if !x.is_finite() || !z.is_finite() {
                        let value = if x.is_finite() { z } else { x };
                        return Err(ModelError::NonFinite {
                            window: w,
                            tick,
                            var: Var::ALL[k].name(),
                            value,
                        });
                    }
                    data.push(z);
                }
            }
        }
        Ok(Tensor::from_vec(
            data,
            (windows.len(), self.window, N_VARS),
            &Device::Cpu,
        )?)
    }
}

/// z ↦ c·asinh(z / c) for every variable but yaw, when `c` is set (see
/// [`ModelMeta::input_squash`]); the batch and streaming paths share it.
pub fn squash(c: Option<f32>, k: usize, z: f32) -> f32 {
    match c {
        Some(c) if k != Var::Yaw.index() => c * (z / c).asinh(),
        _ => z,
    }
}

/// What differs between two edge lists, for an error message.
fn edge_diff(expected: &str, found: &str) -> String {
    let e: BTreeSet<&str> = expected.split_whitespace().collect();
    let f: BTreeSet<&str> = found.split_whitespace().collect();
    let missing: Vec<&str> = e.difference(&f).copied().collect();
    let extra: Vec<&str> = f.difference(&e).copied().collect();
    if missing.is_empty() && extra.is_empty() {
        return "the same edges in another order or spacing".into();
    }
    let show = |v: &[&str]| {
        let head: Vec<&str> = v.iter().take(8).copied().collect();
        let more = if v.len() > 8 {
            format!(" (+{} more)", v.len() - 8)
        } else {
            String::new()
        };
        format!("{}{more}", head.join(" "))
    };
    format!(
        "{} edges, missing [{}], extra [{}]",
        f.len(),
        show(&missing),
        show(&extra)
    )
}

/// Names and shapes of every tensor an STDGCN of `config` has.
pub fn expected_tensors(config: &ModelConfig) -> Result<BTreeMap<String, Vec<usize>>, ModelError> {
    expected_tensors_of(config, None)
}

/// Names and shapes of every tensor of the comparison network `spec`, or of
/// the STDGCN of `config` when `spec` is `None`.
pub fn expected_tensors_of(
    config: &ModelConfig,
    spec: Option<&ArchSpec>,
) -> Result<BTreeMap<String, Vec<usize>>, ModelError> {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
    match spec {
        None => {
            Stdgcn::new(config, &a_hat(config.use_graph, &dev)?, vb)?;
        }
        Some(spec) => {
            ArchNet::new(spec, config, vb)?;
        }
    }
    let data = super::input_scale::lock_vars(&vm)?;
    Ok(data
        .iter()
        .map(|(k, v)| (k.clone(), v.dims().to_vec()))
        .collect())
}

/// Checks a set of named shapes against what the network of `meta` needs.
fn check_shapes(meta: &ModelMeta, found: &BTreeMap<String, Vec<usize>>) -> Result<(), ModelError> {
    let expected = expected_tensors_of(&meta.config, meta.arch_spec().as_ref())?;
    for (name, shape) in &expected {
        match found.get(name) {
            None => {
                return Err(ModelError::MissingTensor {
                    name: name.clone(),
                    shape: shape.clone(),
                })
            }
            Some(s) if s != shape => {
                return Err(ModelError::TensorShape {
                    name: name.clone(),
                    expected: shape.clone(),
                    found: s.clone(),
                })
            }
            Some(_) => {}
        }
    }
    if let Some(name) = found.keys().find(|k| !expected.contains_key(*k)) {
        return Err(ModelError::UnexpectedTensor { name: name.clone() });
    }
    Ok(())
}

/// Writes the model's tensors (all of `varmap`, batch-norm running
/// statistics included) and `meta` to `path` (via a temporary file and a
/// rename, so a reader never sees half a file). Refuses a `meta` that does
/// not pass [`ModelMeta::check`] or a `varmap` that is not a model of
/// `meta.config`.
pub fn save(varmap: &VarMap, meta: &ModelMeta, path: impl AsRef<Path>) -> Result<(), ModelError> {
    let path = path.as_ref();
    meta.check()?;
    let mut tensors: BTreeMap<String, (Vec<usize>, Vec<u8>)> = BTreeMap::new();
    {
        let data = super::input_scale::lock_vars(varmap)?;
        for (name, var) in data.iter() {
            let values = var
                .as_tensor()
                .to_dtype(DType::F32)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            if values.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NonFiniteTensor { name: name.clone() });
            }
            let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            tensors.insert(name.clone(), (var.dims().to_vec(), bytes));
        }
    }
    let shapes = tensors
        .iter()
        .map(|(k, (s, _))| (k.clone(), s.clone()))
        .collect();
    check_shapes(meta, &shapes)?;
    let views = tensors
        .iter()
        .map(|(name, (shape, bytes))| {
            TensorView::new(Dtype::F32, shape.clone(), bytes).map(|v| (name.as_str(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| candle_core::Error::Msg(format!("safetensors view: {e}")))?;
    let json = serde_json::to_string(meta)
        .map_err(|e| candle_core::Error::Msg(format!("metadata JSON: {e}")))?;
    let info = HashMap::from([(METADATA_KEY.to_string(), json)]);
    let buffer = safetensors::tensor::serialize(views, Some(info))
        .map_err(|e| candle_core::Error::Msg(format!("safetensors: {e}")))?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let write_err = |source| ModelError::Write {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, &buffer).map_err(write_err)?;
    std::fs::rename(&tmp, path).map_err(write_err)
}

/// Reads and checks a weights file: its metadata (every field, see
/// [`ModelMeta::check`]) and its tensors (all present, no others, F32, the
/// right shapes, finite).
pub fn load(path: impl AsRef<Path>) -> Result<(ModelMeta, HashMap<String, Tensor>), ModelError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    load_bytes(&bytes, &path.display().to_string())
}

/// [`load`] from memory; `origin` names the source in errors.
pub fn load_bytes(
    bytes: &[u8],
    origin: &str,
) -> Result<(ModelMeta, HashMap<String, Tensor>), ModelError> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| ModelError::NotSafetensors {
        origin: origin.into(),
        reason: e.to_string(),
    })?;
    let (_, header) =
        SafeTensors::read_metadata(bytes).map_err(|e| ModelError::NotSafetensors {
            origin: origin.into(),
            reason: e.to_string(),
        })?;
    let json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(METADATA_KEY))
        .ok_or_else(|| ModelError::Foreign {
            origin: origin.into(),
        })?;
    let meta = parse_meta(json, origin)?;
    meta.check()?;

    let mut shapes = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(ModelError::TensorDtype {
                name,
                found: format!("{:?}", view.dtype()),
            });
        }
        shapes.insert(name, view.shape().to_vec());
    }
    check_shapes(&meta, &shapes)?;

    let mut tensors = HashMap::new();
    for (name, view) in st.tensors() {
        let t = Tensor::from_raw_buffer(view.data(), DType::F32, view.shape(), &Device::Cpu)?;
        if t.flatten_all()?
            .to_vec1::<f32>()?
            .iter()
            .any(|v| !v.is_finite())
        {
            return Err(ModelError::NonFiniteTensor { name });
        }
        tensors.insert(name, t);
    }
    Ok((meta, tensors))
}

/// The version first, so that a file from another format version is named
/// as such rather than as a JSON error.
fn parse_meta(json: &str, origin: &str) -> Result<ModelMeta, ModelError> {
    let bad = |reason: String| ModelError::BadMetadata {
        origin: origin.into(),
        reason,
    };
    let value: serde_json::Value = serde_json::from_str(json).map_err(|e| bad(e.to_string()))?;
    match value.get("format_version").and_then(|v| v.as_u64()) {
        Some(v) if v == u64::from(FORMAT_VERSION) => {}
        Some(v) => {
            return Err(ModelError::Mismatch {
                field: "format_version",
                expected: FORMAT_VERSION.to_string(),
                found: v.to_string(),
            })
        }
        None => return Err(bad("no format_version".into())),
    }
    // The architecture next, so that a network this build does not know is
    // named as such rather than as a JSON error.
    if let Some(found) = value.get("arch") {
        let name = found.as_str();
        if !Arch::ALL.iter().any(|a| Some(a.name()) == name) {
            return Err(ModelError::UnknownArch {
                origin: origin.into(),
                found: name.map_or_else(|| found.to_string(), str::to_string),
                known: Arch::names(),
            });
        }
    }
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}
