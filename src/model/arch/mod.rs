//! The six networks the paper compares the STDGCN with (section 5, Figure 14,
//! Tables 5–7): DNN, RNN, GRU, LSTM, CNN and LeNet, in candle.
//!
//! Every one takes the STDGCN's input, the `[batch, 100 ticks, 16 variables]`
//! window of [`super::ModelMeta::preprocess`] (same normalisation, yaw relative
//! to the window's first sample), and ends in the paper's 6 class logits. None
//! has the STDGCN's faulty-variable head, per-node class head or streaming
//! runner: those are reported as absent, never faked.
//!
//! Sizes: the paper gives only the GRU and LSTM's (two layers of 320 units,
//! 100 time steps) and the layer kinds of the CNN and LeNet. The rest is our
//! choice, made in [`ArchSizes::default_for`] and written in
//! `models/README.md`: the convolutional ones near the STDGCN's 226 k
//! parameters, the recurrent ones at the paper's size (two layers of 320).

pub mod conv;
pub mod dnn;
pub mod recurrent;

use std::fmt;
use std::str::FromStr;

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use super::config::ModelConfig;
use conv::ConvNet;
use dnn::Dnn;
use recurrent::{Cell, RecurrentNet};

/// Which network a weights file holds. Files written before there was a
/// choice hold the STDGCN (the serde default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    #[default]
    Stdgcn,
    Dnn,
    Rnn,
    Gru,
    Lstm,
    Cnn,
    Lenet,
}

impl Arch {
    pub const ALL: [Arch; 7] = [
        Arch::Stdgcn,
        Arch::Dnn,
        Arch::Rnn,
        Arch::Gru,
        Arch::Lstm,
        Arch::Cnn,
        Arch::Lenet,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Arch::Stdgcn => "stdgcn",
            Arch::Dnn => "dnn",
            Arch::Rnn => "rnn",
            Arch::Gru => "gru",
            Arch::Lstm => "lstm",
            Arch::Cnn => "cnn",
            Arch::Lenet => "lenet",
        }
    }

    /// Every name, for messages: "stdgcn, dnn, rnn, gru, lstm, cnn, lenet".
    pub fn names() -> String {
        Arch::ALL.map(Arch::name).join(", ")
    }
}

impl fmt::Display for Arch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Arch {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Arch::ALL
            .into_iter()
            .find(|a| a.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| {
                format!(
                    "unknown architecture `{s}`: this build knows {}",
                    Arch::names()
                )
            })
    }
}

/// The layer sizes of a comparison network (the STDGCN's are in
/// [`ModelConfig`]). `fc` is always the hidden fully connected widths before
/// the 6-class output layer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum ArchSizes {
    /// DNN: the flattened window through fully connected ReLU layers.
    Dense { hidden: Vec<usize> },
    /// RNN, GRU, LSTM: `layers` stacked recurrent layers of `hidden` units
    /// over the 100 ticks; the top layer's last state goes to `fc`.
    Recurrent {
        hidden: usize,
        layers: usize,
        fc: Vec<usize>,
    },
    /// CNN, LeNet: the window as a 1-channel image (ticks × variables);
    /// per entry of `channels` a `kernel`×`kernel` convolution (zero padding
    /// keeps the size), ReLU, `pool`×`pool` max-pool; then `fc`.
    Conv {
        channels: Vec<usize>,
        kernel: usize,
        pool: usize,
        fc: Vec<usize>,
    },
}

impl ArchSizes {
    /// The sizes we train (see the module comment); `None` for the STDGCN.
    pub fn default_for(arch: Arch) -> Option<ArchSizes> {
        Some(match arch {
            Arch::Stdgcn => return None,
            // Not given by the paper: two hidden layers, 1600 → 256 → 128 → 6
            // (443 k parameters, most of them in the first layer).
            Arch::Dnn => ArchSizes::Dense {
                hidden: vec![256, 128],
            },
            // The paper: two hidden layers of 320 units over 100 time steps,
            // "fault classification through fully connected layers": ours is
            // one hidden layer of 128 before the output. The RNN is not sized
            // by the paper; it gets the same layout so that the three differ
            // only in their cell.
            Arch::Rnn | Arch::Gru | Arch::Lstm => ArchSizes::Recurrent {
                hidden: 320,
                layers: 2,
                fc: vec![128],
            },
            // The paper: one 2-D convolution, one max-pool, three fully
            // connected layers. Ours: 16 channels of 5×5, pool 4×4
            // (100×16 → 25×4), fully connected 1600 → 120 → 84 → 6 (LeNet's
            // widths), 203 k parameters.
            Arch::Cnn => ArchSizes::Conv {
                channels: vec![16],
                kernel: 5,
                pool: 4,
                fc: vec![120, 84],
            },
            // The paper: two convolutions, two activations, two max-pools,
            // three fully connected layers: LeNet-5's 6 and 16 channels of
            // 5×5 and 120 → 84 → 6, pools of 2×2 (100×16 → 50×8 → 25×4).
            Arch::Lenet => ArchSizes::Conv {
                channels: vec![6, 16],
                kernel: 5,
                pool: 2,
                fc: vec![120, 84],
            },
        })
    }

    /// Whether these sizes describe a network of `arch`; the message says
    /// what is wrong.
    pub fn validate(&self, arch: Arch, cfg: &ModelConfig) -> std::result::Result<(), String> {
        let positive = |what: &str, v: &[usize]| {
            if v.contains(&0) {
                Err(format!("{arch}: {what} must be positive, got {v:?}"))
            } else {
                Ok(())
            }
        };
        match (arch, self) {
            (Arch::Dnn, ArchSizes::Dense { hidden }) => positive("hidden widths", hidden),
            (Arch::Rnn | Arch::Gru | Arch::Lstm, ArchSizes::Recurrent { hidden, layers, fc }) => {
                positive("hidden units and layers", &[*hidden, *layers])?;
                positive("fc widths", fc)
            }
            (
                Arch::Cnn | Arch::Lenet,
                ArchSizes::Conv {
                    channels,
                    kernel,
                    pool,
                    fc,
                },
            ) => {
                let convs = if arch == Arch::Cnn { 1 } else { 2 };
                if channels.len() != convs {
                    return Err(format!(
                        "{arch} has {convs} convolution(s), the sizes give {}",
                        channels.len()
                    ));
                }
                positive("channels", channels)?;
                positive("fc widths", fc)?;
                if kernel.is_multiple_of(2) || *pool == 0 {
                    return Err(format!(
                        "{arch}: kernel must be odd and pool positive, got kernel {kernel}, pool {pool}"
                    ));
                }
                let (h, w) = conv::pooled_size(cfg.window, cfg.n_vars, *pool, convs);
                if h == 0 || w == 0 {
                    return Err(format!(
                        "{arch}: {convs} pool(s) of {pool} leave nothing of a {}×{} window",
                        cfg.window, cfg.n_vars
                    ));
                }
                Ok(())
            }
            _ => Err(format!("{arch} cannot be built from sizes {self:?}")),
        }
    }
}

/// A comparison network to train: which one and its sizes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArchSpec {
    pub arch: Arch,
    pub sizes: ArchSizes,
}

impl ArchSpec {
    /// `arch` at its default sizes; `None` for the STDGCN (not a comparison
    /// network).
    pub fn default_for(arch: Arch) -> Option<ArchSpec> {
        ArchSizes::default_for(arch).map(|sizes| ArchSpec { arch, sizes })
    }
}

/// A built comparison network.
#[derive(Debug, Clone)]
pub enum ArchNet {
    Dnn(Dnn),
    Recurrent(RecurrentNet),
    Conv(ConvNet),
}

impl ArchNet {
    /// Builds `spec` for windows of `cfg` (window, variables, classes);
    /// parameters from `vb`.
    pub fn new(spec: &ArchSpec, cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        if let Err(e) = spec.sizes.validate(spec.arch, cfg) {
            candle_core::bail!("invalid {} sizes: {e}", spec.arch);
        }
        let (t, n, classes) = (cfg.window, cfg.n_vars, cfg.n_classes);
        Ok(match (&spec.sizes, spec.arch) {
            (ArchSizes::Dense { hidden }, _) => ArchNet::Dnn(Dnn::new(t * n, hidden, classes, vb)?),
            (ArchSizes::Recurrent { hidden, layers, fc }, arch) => {
                let cell = match arch {
                    Arch::Rnn => Cell::Tanh,
                    Arch::Gru => Cell::Gru,
                    _ => Cell::Lstm,
                };
                ArchNet::Recurrent(RecurrentNet::new(
                    cell, n, *hidden, *layers, fc, classes, vb,
                )?)
            }
            (
                ArchSizes::Conv {
                    channels,
                    kernel,
                    pool,
                    fc,
                },
                _,
            ) => ArchNet::Conv(ConvNet::new(
                t, n, channels, *kernel, *pool, fc, classes, vb,
            )?),
        })
    }

    /// Class logits `[B, classes]` of normalised windows `[B, T, N]`. No
    /// layer behaves differently in training (no batch norm, no dropout).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        if x.rank() != 3 {
            candle_core::bail!(
                "model input must be [batch, time steps, variables], got {:?}",
                x.dims()
            );
        }
        match self {
            ArchNet::Dnn(m) => m.forward(x),
            ArchNet::Recurrent(m) => m.forward(x),
            ArchNet::Conv(m) => m.forward(x),
        }
    }
}

/// Fully connected ReLU layers of `widths` from `input`, then a linear layer
/// to `outputs`, named `fc1`, `fc2`, … under `vb` (shared by every network's
/// classifier).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<candle_nn::Linear>,
}

impl Mlp {
    pub fn new(input: usize, widths: &[usize], outputs: usize, vb: VarBuilder) -> Result<Self> {
        let mut layers = Vec::with_capacity(widths.len() + 1);
        let mut c_in = input;
        for (i, &w) in widths.iter().chain(std::iter::once(&outputs)).enumerate() {
            layers.push(candle_nn::linear(c_in, w, vb.pp(format!("fc{}", i + 1)))?);
            c_in = w;
        }
        Ok(Mlp { layers })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        use candle_nn::Module;
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i < last {
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_an_unknown_one_is_named() {
        for a in Arch::ALL {
            assert_eq!(a.name().parse::<Arch>(), Ok(a));
            let json = serde_json::to_string(&a).unwrap();
            assert_eq!(json, format!("\"{a}\""));
        }
        let e = "transformer".parse::<Arch>().unwrap_err();
        assert!(e.contains("`transformer`") && e.contains("lenet"), "{e}");
    }

    #[test]
    fn default_sizes_are_valid_and_mismatches_are_refused() {
        let cfg = ModelConfig::default();
        for a in Arch::ALL.into_iter().skip(1) {
            let s = ArchSizes::default_for(a).unwrap();
            assert_eq!(s.validate(a, &cfg), Ok(()), "{a}");
        }
        let cnn = ArchSizes::default_for(Arch::Cnn).unwrap();
        assert!(cnn
            .validate(Arch::Lenet, &cfg)
            .unwrap_err()
            .contains("2 convolution"));
        assert!(cnn.validate(Arch::Gru, &cfg).is_err());
        let big_pool = ArchSizes::Conv {
            channels: vec![4, 4],
            kernel: 3,
            pool: 8,
            fc: vec![],
        };
        assert!(big_pool
            .validate(Arch::Lenet, &cfg)
            .unwrap_err()
            .contains("leave nothing"));
    }
}
