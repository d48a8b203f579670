//! What can go wrong building or feeding the streaming runner.

use super::config::TemporalPadding;
use super::error::ModelError;

#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    #[error(
        "streaming needs a model with valid temporal padding, this one has {0:?}: with same \
         padding every column depends on the zero padding at the window's edges, so when the \
         window slides every column changes and one new column per tick cannot reproduce the \
         full forward (run it with Diagnoser::infer instead)"
    )]
    NotValid(TemporalPadding),
    #[error(
        "streaming needs a model that sees yaw only through its differences (config.yaw_level = \
         false): this one sees yaw's level relative to the window's first sample, an offset that \
         changes every tick and with it every column"
    )]
    YawLevel,
    #[error(
        "sample {sample} since the last reset: `{var}` is {value}, not a finite number; the \
         sample was not used and the runner is unchanged"
    )]
    NonFinite {
        sample: usize,
        var: &'static str,
        value: f32,
    },
    #[error(
        "sample {sample} since the last reset: `{var}` = {raw} is {value} after normalisation \
         (the weights file's mean and std), not a finite number; the sample was not used and \
         the runner is unchanged"
    )]
    NotNormalisable {
        sample: usize,
        var: &'static str,
        raw: f32,
        value: f32,
    },
    #[error("streaming runner: {0}")]
    Model(#[from] ModelError),
}

impl From<candle_core::Error> for StreamError {
    fn from(e: candle_core::Error) -> Self {
        StreamError::Model(ModelError::Candle(e))
    }
}
