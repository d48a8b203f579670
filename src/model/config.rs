//! The network's hyper-parameters (the paper's Tables 3 and 4 by default).

use serde::{Deserialize, Serialize};

use crate::classes::N_CLASSES;
use crate::variables::N_VARS;

/// How the temporal operations treat the window's edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TemporalPadding {
    /// The paper: zero padding keeps T = window through every layer.
    #[default]
    Same,
    /// Only samples inside the window: the difference layer yields T − D
    /// columns, each gated convolution T − (K − 1), residuals keep their last
    /// columns. What an exact streaming (one column per tick) runner computes.
    Valid,
}

/// Hyper-parameters of the STDGCN. Serialised into every weights file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Samples per window (T).
    pub window: usize,
    /// Graph nodes (N).
    pub n_vars: usize,
    /// Output classes of the paper's head.
    pub n_classes: usize,
    /// Highest backward-difference order D (channels D + 1).
    pub diff_order: usize,
    /// Output channels of each STGCM, in order.
    pub channels: Vec<usize>,
    /// Channels of the head's gated convolution.
    pub head_channels: usize,
    /// Temporal kernel size K.
    pub kernel: usize,
    /// Width of the hidden fully connected layer.
    pub fc: usize,
    /// false: STDGCN-non-A (self-loops only, Â = I).
    pub use_graph: bool,
    /// false: no difference layer, the input is one channel.
    pub use_difference: bool,
    pub temporal_padding: TemporalPadding,
    /// Feed yaw's level (order-0 channel) to the network. Off by default:
    /// yaw is relative to the window's first sample, an offset that changes
    /// every tick, so with it off every column depends only on yaw's
    /// differences (heading carries no sensor-health information, and an
    /// exact streaming runner needs columns that do not move with the
    /// window). Without a difference layer this removes yaw altogether.
    #[serde(default)]
    pub yaw_level: bool,
    /// A per-node class head beside the paper's: every variable gets its own
    /// 6-class logits (healthy where it is not the faulty one). Dense
    /// supervision for training; the paper's global head stays the reported
    /// answer. Off in files written before it existed.
    #[serde(default)]
    pub node_classes: bool,
    /// Every gated convolution has a bias per node (`[2·C_out, N]`) instead
    /// of one per channel: a learned node identity. Without it every layer
    /// before the head treats the 16 variables alike, so no layer can tie a
    /// variable to a particular neighbour (roll to roll rate, az to the
    /// motors). Off in files written before it existed.
    #[serde(default)]
    pub node_bias: bool,
    /// Two indicator channels after the difference orders: the sample equals
    /// the one before (Δ¹x = 0 exactly: a frozen sensor, a lock) and the
    /// sample is exactly the raw value 0 (a dead output: damage). Noise
    /// makes both nearly impossible on a live signal, but a network reading
    /// z-scored levels and differences cannot tell "exactly" from "about":
    /// roll held at 0 rad looks like roll held near its hover level. Yaw's
    /// zero channel is off (the network sees yaw relative to the window).
    /// Off in files written before it existed.
    #[serde(default)]
    pub stuck_zero: bool,
    /// Learned per-edge channels after the difference layer's (see
    /// [`super::edge_mix`]): this many per node, each a linear combination
    /// of the difference channels at the node and its graph neighbours at
    /// the same tick, so that a layer can form a residual between two tied
    /// variables. 0 (off) in files written before it existed.
    #[serde(default)]
    pub edge_mix: usize,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            window: 100,
            n_vars: N_VARS,
            n_classes: N_CLASSES,
            diff_order: 4,
            channels: vec![32, 64],
            head_channels: 16,
            kernel: 9,
            fc: 256,
            use_graph: true,
            use_difference: true,
            temporal_padding: TemporalPadding::Same,
            yaw_level: false,
            node_classes: false,
            node_bias: false,
            stuck_zero: false,
            edge_mix: 0,
        }
    }
}

impl ModelConfig {
    /// This configuration with the additions a model may gain when it
    /// starts from a file without them (`train --init`): per-node biases and
    /// the stuck and zero channels, each on where the file has it or where
    /// `node_bias` / `stuck_zero` asks for it; and `edge_mix` channels where
    /// the file has none.
    pub fn with_additions(
        &self,
        node_bias: bool,
        stuck_zero: bool,
        edge_mix: usize,
    ) -> ModelConfig {
        ModelConfig {
            node_bias: self.node_bias || node_bias,
            stuck_zero: self.stuck_zero || stuck_zero,
            edge_mix: if self.edge_mix == 0 {
                edge_mix
            } else {
                self.edge_mix
            },
            ..self.clone()
        }
    }

    /// Nodes given their own gated-convolution biases (see `node_bias`).
    pub fn bias_nodes(&self) -> Option<usize> {
        self.node_bias.then_some(self.n_vars)
    }

    /// Channels out of the difference layer: the orders, then the stuck
    /// and zero indicators (see `stuck_zero`); 1 without the layer.
    pub fn difference_channels(&self) -> usize {
        if self.use_difference {
            self.diff_order + 1 + if self.stuck_zero { 2 } else { 0 }
        } else {
            1
        }
    }

    /// Channels entering the first STGCM: the difference layer's, then the
    /// edge-mix channels (see `edge_mix`).
    pub fn input_channels(&self) -> usize {
        self.difference_channels() + self.edge_mix
    }

    /// Time columns after the difference layer.
    pub fn time_after_difference(&self) -> usize {
        match (self.temporal_padding, self.use_difference) {
            (TemporalPadding::Valid, true) => self.window.saturating_sub(self.diff_order),
            _ => self.window,
        }
    }

    /// Time columns lost by one gated convolution.
    pub fn conv_shrink(&self) -> usize {
        match self.temporal_padding {
            TemporalPadding::Same => 0,
            TemporalPadding::Valid => self.kernel.saturating_sub(1),
        }
    }

    /// Time columns the head pools over.
    pub fn time_at_head(&self) -> usize {
        let convs = 2 * self.channels.len() + 1;
        self.time_after_difference()
            .saturating_sub(convs * self.conv_shrink())
    }

    /// The shortest window that leaves at least one column at the head.
    pub fn min_window(&self) -> usize {
        let diff = match (self.temporal_padding, self.use_difference) {
            (TemporalPadding::Valid, true) => self.diff_order,
            _ => 0,
        };
        diff + (2 * self.channels.len() + 1) * self.conv_shrink() + 1
    }

    /// Checks the configuration can be built; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("window", self.window),
            ("n_vars", self.n_vars),
            ("n_classes", self.n_classes),
            ("head_channels", self.head_channels),
            ("kernel", self.kernel),
            ("fc", self.fc),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(format!("{name} must be positive"));
            }
        }
        if self.channels.is_empty() || self.channels.contains(&0) {
            return Err(format!(
                "channels must be a non-empty list of positive widths, got {:?}",
                self.channels
            ));
        }
        if self.use_difference && self.diff_order == 0 {
            return Err("diff_order must be at least 1 with use_difference".into());
        }
        if self.stuck_zero && !self.use_difference {
            return Err("stuck_zero needs the difference layer (use_difference)".into());
        }
        if self.temporal_padding == TemporalPadding::Same && self.kernel.is_multiple_of(2) {
            return Err(format!(
                "kernel must be odd for same padding, got {}",
                self.kernel
            ));
        }
        if self.time_at_head() == 0 {
            return Err(format!(
                "window {} is too short for valid padding: at least {} samples are needed",
                self.window,
                self.min_window()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_paper() {
        let c = ModelConfig::default();
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.input_channels(), 5);
        assert_eq!(c.time_at_head(), 100);
    }

    #[test]
    fn valid_padding_shrinks_every_temporal_op() {
        let c = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            ..Default::default()
        };
        assert_eq!(c.time_after_difference(), 96);
        assert_eq!(c.time_at_head(), 96 - 5 * 8);
        let short = ModelConfig {
            window: 44,
            ..c.clone()
        };
        let err = short.validate().unwrap_err();
        assert!(err.contains("window 44"), "{err}");
        assert!(ModelConfig { window: 45, ..c }.validate().is_ok());
    }

    #[test]
    fn serde_round_trip_and_unknown_fields_refused() {
        let c = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            use_graph: false,
            ..Default::default()
        };
        let json = serde_json::to_string(&c).unwrap();
        assert!(json.contains("\"temporal_padding\":\"valid\""), "{json}");
        assert_eq!(serde_json::from_str::<ModelConfig>(&json).unwrap(), c);
        let extra = json.replace("{", "{\"dropout\":0.5,");
        assert!(serde_json::from_str::<ModelConfig>(&extra).is_err());
    }

    #[test]
    fn bad_values_name_the_field() {
        let c = ModelConfig {
            kernel: 8,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("kernel"));
        let c = ModelConfig {
            channels: vec![],
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("channels"));
        let c = ModelConfig {
            stuck_zero: true,
            use_difference: false,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("stuck_zero"));
    }

    #[test]
    fn stuck_zero_adds_two_input_channels() {
        let c = ModelConfig {
            stuck_zero: true,
            ..Default::default()
        };
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.input_channels(), 7);
    }

    #[test]
    fn edge_mix_channels_follow_the_difference_layer() {
        let c = ModelConfig {
            stuck_zero: true,
            edge_mix: 4,
            ..Default::default()
        };
        assert_eq!((c.difference_channels(), c.input_channels()), (7, 11));
        let file = ModelConfig::default();
        assert_eq!(file.with_additions(false, true, 4), c);
        // A file's own edge channels are kept: --edge-mix does not resize them.
        assert_eq!(c.with_additions(false, false, 8).edge_mix, 4);
    }
}
