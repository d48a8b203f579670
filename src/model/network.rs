//! The STDGCN (paper section 3.2, Figure 6, Table 3): difference layer →
//! STGCM × len(channels) → head, in layout [batch, channels, time, nodes].

use candle_core::{bail, DType, Device, Result, Tensor};
use candle_nn::{Module, VarBuilder};

use super::config::ModelConfig;
use super::difference::Difference;
use super::edge_mix::EdgeMix;
use super::head::Head;
use super::stgcm::Stgcm;
use super::Tap;
use crate::graph::AssociationGraph;

/// Â of the graph a configuration uses, as a `[16, 16]` f32 tensor.
pub fn a_hat(use_graph: bool, device: &Device) -> Result<Tensor> {
    let m = AssociationGraph::for_model(use_graph).normalized();
    let n = m.nrows();
    let values: Vec<f32> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)] as f32)
        .collect();
    Tensor::from_vec(values, (n, n), device)
}

/// The network. Tensor names (under the `VarBuilder` it was built from):
/// `edge_mix.*` (with `config.edge_mix`),
/// `stgcm{1,2,..}.{temporal1,graph,temporal2,bn,residual}.*` and
/// `head.{temporal,fc1,fc2,node}.*`.
#[derive(Debug, Clone)]
pub struct Stdgcn {
    config: ModelConfig,
    a_hat: Tensor,
    pub(crate) difference: Option<Difference>,
    /// `[1, C_diff, 1, N]` ones with zero on yaw's order-0 channel, when
    /// `yaw_level` is off. Applied before the edge mix, which so never sees
    /// yaw's level either.
    pub(crate) yaw_mask: Option<Tensor>,
    /// The learned per-edge channels, appended to the difference layer's.
    pub(crate) edge_mix: Option<EdgeMix>,
    pub(crate) blocks: Vec<Stgcm>,
    pub(crate) head: Head,
    /// Training only: `[1, C_in, 1, 1]` factors on the difference orders,
    /// so that every order enters on one scale. Not a parameter and not in
    /// the weights file: [`super::input_scale::fold`] moves it into the
    /// first STGCM's weights when the model is saved.
    pub(crate) input_scale: Option<Tensor>,
}

/// Every output of one forward pass.
pub struct Heads {
    /// The paper's class logits `[B, classes]`.
    pub class: Tensor,
    /// Faulty-variable logits `[B, N]`.
    pub node: Tensor,
    /// Per-node class logits `[B, N, classes]`, with `config.node_classes`.
    pub node_class: Option<Tensor>,
}

impl Stdgcn {
    /// Builds the network (parameters from `vb`: a `VarMap` to train, a
    /// weights file to run). `a_hat` is `[n_vars, n_vars]`, usually
    /// [`a_hat`]`(config.use_graph, ..)`.
    pub fn new(config: &ModelConfig, a_hat: &Tensor, vb: VarBuilder) -> Result<Self> {
        if let Err(e) = config.validate() {
            bail!("invalid model config: {e}");
        }
        if a_hat.dims() != [config.n_vars, config.n_vars] {
            bail!(
                "Â must be [{n}, {n}], got {:?}",
                a_hat.dims(),
                n = config.n_vars
            );
        }
        let a_hat = a_hat.to_dtype(DType::F32)?;
        let padding = config.temporal_padding;
        let difference = config.use_difference.then(|| {
            let d = Difference::new(config.diff_order, padding);
            if config.stuck_zero {
                d.with_stuck_zero()
            } else {
                d
            }
        });
        let yaw_mask = if config.yaw_level {
            None
        } else {
            let c = config.difference_channels();
            let mut m = vec![1f32; c * config.n_vars];
            m[crate::variables::Var::Yaw.index()] = 0.0;
            Some(Tensor::from_vec(
                m,
                (1, c, 1, config.n_vars),
                a_hat.device(),
            )?)
        };
        let edge_mix = match config.edge_mix {
            0 => None,
            m => Some(EdgeMix::new(
                config.difference_channels(),
                m,
                &a_hat,
                vb.pp("edge_mix"),
            )?),
        };
        let mut blocks = Vec::with_capacity(config.channels.len());
        let mut c_in = config.input_channels();
        for (i, &c_out) in config.channels.iter().enumerate() {
            blocks.push(Stgcm::new(
                c_in,
                c_out,
                config.kernel,
                padding,
                &a_hat,
                config.bias_nodes(),
                vb.pp(format!("stgcm{}", i + 1)),
            )?);
            c_in = c_out;
        }
        let head = Head::new(
            c_in,
            config.head_channels,
            config.n_vars,
            config.kernel,
            config.fc,
            config.n_classes,
            padding,
            config.node_classes,
            config.bias_nodes(),
            vb.pp("head"),
        )?;
        Ok(Stdgcn {
            config: config.clone(),
            a_hat,
            difference,
            yaw_mask,
            edge_mix,
            blocks,
            head,
            input_scale: None,
        })
    }

    /// Multiplies difference order k by `scale[k]` in every later forward
    /// (training; see [`Self::input_scale`]). `None` removes it.
    pub fn set_input_scale(&mut self, scale: Option<&[f32]>) -> Result<()> {
        self.input_scale = match scale {
            None => None,
            Some(s) => {
                let c = self.config.input_channels();
                if s.len() != c {
                    bail!("input scale needs {c} factors, got {}", s.len());
                }
                Some(Tensor::from_slice(s, (1, c, 1, 1), self.a_hat.device())?)
            }
        };
        Ok(())
    }

    /// Tells the difference layer where each node's raw 0 lies after
    /// normalisation ([`super::ModelMeta::zero_levels`]); needed before a
    /// forward when `config.stuck_zero` is on, ignored otherwise.
    pub fn set_zero_levels(&mut self, levels: &[f32]) -> Result<()> {
        let device = self.a_hat.device().clone();
        match &mut self.difference {
            Some(d) if d.stuck_zero() => d.set_zero_levels(levels, &device),
            _ => Ok(()),
        }
    }

    /// The factors set by [`Self::set_input_scale`].
    pub fn input_scale(&self) -> Result<Option<Vec<f32>>> {
        self.input_scale
            .as_ref()
            .map(|t| t.flatten_all()?.to_vec1::<f32>())
            .transpose()
    }

    /// All heads at once (training and calibration).
    pub fn forward_heads(&self, x: &Tensor, train: bool) -> Result<Heads> {
        let mut pooled = None;
        let (class, node) = self.forward_tapped(x, train, &mut |name, t| {
            if name == "head.pool" {
                pooled = Some(t.clone());
            }
        })?;
        let node_class = match pooled {
            Some(p) => self.head.node_class_logits(&p.squeeze(2)?)?,
            None => None,
        };
        Ok(Heads {
            class,
            node,
            node_class,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The normalised adjacency the graph convolutions use.
    pub fn a_hat(&self) -> &Tensor {
        &self.a_hat
    }

    /// The difference layer, if the configuration has one.
    pub fn difference(&self) -> Option<&Difference> {
        self.difference.as_ref()
    }

    /// The per-edge channels, if the configuration has them.
    pub fn edge_mix(&self) -> Option<&EdgeMix> {
        self.edge_mix.as_ref()
    }

    /// The STGCMs in order.
    pub fn blocks(&self) -> &[Stgcm] {
        &self.blocks
    }

    pub fn head(&self) -> &Head {
        &self.head
    }

    /// `x`: `[B, window, n_vars]`, already normalised (see
    /// [`super::Diagnoser::preprocess`]). Returns (class logits `[B, n_classes]`,
    /// node logits `[B, n_vars]`). `train`: batch norm uses batch statistics
    /// and updates its running statistics; otherwise the running statistics.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        self.forward_tapped(x, train, &mut |_, _| {})
    }

    /// [`Self::forward_t`], calling `tap(stage, output)` after every stage.
    pub(crate) fn forward_tapped(
        &self,
        x: &Tensor,
        train: bool,
        tap: Tap,
    ) -> Result<(Tensor, Tensor)> {
        let c = &self.config;
        if x.rank() != 3 || x.dims()[1] != c.window || x.dims()[2] != c.n_vars {
            bail!(
                "model input must be [batch, {} time steps, {} variables], got {:?}",
                c.window,
                c.n_vars,
                x.dims()
            );
        }
        tap("input", x);
        let mut h = x.to_dtype(DType::F32)?.unsqueeze(1)?;
        if let Some(d) = &self.difference {
            h = d.forward(&h)?;
            tap("difference", &h);
        }
        if let Some(mask) = &self.yaw_mask {
            h = h.broadcast_mul(mask)?;
        }
        if let Some(e) = &self.edge_mix {
            let mixed = e.forward(&h)?;
            tap("edge_mix", &mixed);
            h = Tensor::cat(&[&h, &mixed], 1)?;
        }
        if let Some(scale) = &self.input_scale {
            h = h.broadcast_mul(scale)?;
        }
        for (i, block) in self.blocks.iter().enumerate() {
            h = block.forward_tapped(&h, train, &format!("stgcm{}", i + 1), tap)?;
        }
        self.head.forward_tapped(&h, tap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::max_diff;
    use crate::model::TemporalPadding;
    use candle_nn::VarMap;

    /// A freshly initialised network of `cfg` on the association graph.
    fn random_model(cfg: &ModelConfig) -> Stdgcn {
        crate::model::test_support::random_network(&VarMap::new(), cfg)
    }

    fn stages(model: &Stdgcn, x: &Tensor) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        model
            .forward_tapped(x, false, &mut |name, t| {
                // Every 4-D stage but the pooling (one column, the mean).
                if t.rank() == 4 && name != "head.pool" {
                    out.push((name.to_string(), t.clone()))
                }
            })
            .unwrap();
        out
    }

    /// With `yaw_level` off the network sees yaw only through its
    /// differences: a constant yaw offset changes nothing; with it on, it does.
    #[test]
    fn yaw_level_off_ignores_a_yaw_offset() {
        let dev = Device::Cpu;
        let cases = [
            (true, false, 0),
            (false, false, 0),
            (true, false, 3),
            (true, true, 0),
            (true, true, 3),
        ];
        for (use_difference, yaw_level, edge_mix) in cases {
            let cfg = ModelConfig {
                use_difference,
                yaw_level,
                edge_mix,
                ..Default::default()
            };
            let model = random_model(&cfg);
            let x = Tensor::randn(0f32, 1., (2, 100, 16), &dev).unwrap();
            let mut offset = vec![0f32; 16];
            offset[crate::variables::Var::Yaw.index()] = 3.0;
            let shifted = x
                .broadcast_add(&Tensor::from_vec(offset, (1, 1, 16), &dev).unwrap())
                .unwrap();
            let (a, _) = model.forward_t(&x, false).unwrap();
            let (b, _) = model.forward_t(&shifted, false).unwrap();
            let d = max_diff(&a, &b);
            if yaw_level {
                assert!(d > 1e-4, "yaw level on: the offset should matter ({d})");
            } else {
                assert!(
                    d < 1e-5,
                    "yaw level off (difference {use_difference}): offset changed logits by {d}"
                );
            }
        }
    }

    /// What a streaming runner relies on: with valid padding, every column of
    /// every stage depends only on the samples up to it, so sliding the
    /// window by one tick slides every stage by one column.
    #[test]
    fn valid_stages_slide_with_the_window() {
        let dev = Device::Cpu;
        for (use_difference, edge_mix) in [(true, 0), (false, 0), (true, 2)] {
            let cfg = ModelConfig {
                temporal_padding: TemporalPadding::Valid,
                use_difference,
                edge_mix,
                ..Default::default()
            };
            let model = random_model(&cfg);
            let series = Tensor::randn(0f32, 1., (1, 101, 16), &dev).unwrap();
            let a = stages(&model, &series.narrow(1, 0, 100).unwrap());
            let b = stages(&model, &series.narrow(1, 1, 100).unwrap());
            assert_eq!(a.len(), b.len());
            for ((name, a), (_, b)) in a.iter().zip(&b) {
                let t = a.dim(2).unwrap();
                let d = max_diff(
                    &a.narrow(2, 1, t - 1).unwrap(),
                    &b.narrow(2, 0, t - 1).unwrap(),
                );
                assert!(d < 1e-5, "{name}: {d}");
            }
        }
    }

    #[test]
    fn wrong_input_shape_is_an_error() {
        let dev = Device::Cpu;
        let cfg = ModelConfig::default();
        let model = random_model(&cfg);
        for shape in [vec![1, 99, 16], vec![1, 100, 15], vec![100, 16]] {
            let x = Tensor::zeros(shape.clone(), DType::F32, &dev).unwrap();
            let e = model.forward_t(&x, false).unwrap_err().to_string();
            assert!(
                e.contains("[batch, 100 time steps, 16 variables]"),
                "{shape:?}: {e}"
            );
        }
        let bad_a = Tensor::eye(15, DType::F32, &dev).unwrap();
        let vm = VarMap::new();
        assert!(Stdgcn::new(&cfg, &bad_a, VarBuilder::from_varmap(&vm, DType::F32, &dev)).is_err());
    }
}
