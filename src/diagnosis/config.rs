//! `[decision]` of the configuration: how per-tick inferences become a
//! diagnosis (the [`super::decide::Decider`]'s thresholds and counts).

use serde::{Deserialize, Serialize};

/// `[decision]`: how per-tick inferences become a diagnosis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionConfig {
    /// A tick votes for a fault when that class's probability reaches this.
    pub alarm_threshold: f32,
    /// Consecutive fault ticks (same class) before a fault is raised or changed.
    pub raise_ticks: u32,
    /// A tick votes healthy when P(healthy) reaches this. 0.5 (healthy
    /// more likely than every fault together): the calibrated models were
    /// trained on about one healthy window in four, so a healthy window
    /// seldom reaches 0.7, and at 0.7 the demo never saw a fault clear.
    pub clear_threshold: f32,
    /// Consecutive healthy ticks before a raised fault clears; also the
    /// consecutive ticks without a fault vote after which a full window is
    /// HEALTHY ("no fault found") from WARMUP, STALE or IDLE.
    pub clear_ticks: u32,
    /// Seconds without a needed telemetry stream before the diagnosis goes STALE.
    pub stale_timeout_s: f64,
}

impl Default for DecisionConfig {
    fn default() -> Self {
        DecisionConfig {
            alarm_threshold: 0.9,
            raise_ticks: 5,
            clear_threshold: 0.5,
            clear_ticks: 20,
            stale_timeout_s: 1.0,
        }
    }
}
