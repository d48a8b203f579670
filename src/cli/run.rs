//! `uavdiag run`: the diagnosis daemon on a MAVLink link until SIGTERM or
//! SIGINT, configured by a file and command-line overrides.

use std::future::Future;
use std::path::PathBuf;

use anyhow::Context;
use tracing::info;

use crate::daemon::config::{Config, ConfigError, Overrides};
use crate::daemon::run;

/// Arguments of `uavdiag run`: a config file and overrides.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RunArgs {
    /// Configuration file (TOML); without it the built-in defaults apply.
    #[arg(long, short, value_name = "PATH")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: Overrides,
}

impl RunArgs {
    /// The configuration to run with: file (or defaults), then overrides, validated.
    pub fn resolve(&self) -> Result<Config, ConfigError> {
        let mut config = match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        };
        config.apply_overrides(&self.overrides);
        config.validate()?;
        Ok(config)
    }
}

/// `uavdiag run`: the configuration, a runtime, and [`run`] until SIGTERM or
/// SIGINT.
pub fn run_cli(args: RunArgs) -> anyhow::Result<()> {
    let cfg: Config = args.resolve()?;
    // Before any thread exists: candle reads it when its pool starts.
    crate::model::engine::set_inference_threads(cfg.model.threads);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        let shutdown = shutdown_signal()?;
        run(cfg, shutdown).await
    })
}

/// Resolves on the first SIGTERM or SIGINT.
fn shutdown_signal() -> anyhow::Result<impl Future<Output = ()> + Send> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    Ok(async move {
        tokio::select! {
            _ = term.recv() => info!("SIGTERM: stopping"),
            _ = int.recv() => info!("SIGINT: stopping"),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::config::{EngineChoice, ImuSource, SystemId};

    #[test]
    fn overrides_win_and_are_validated() {
        let args = RunArgs {
            config: None,
            overrides: Overrides {
                link: Some("tcpout:127.0.0.1:5760".into()),
                system_id: Some(SystemId::Fixed(3)),
                gyro_source: Some(ImuSource::ScaledImu2.into()),
                no_request_streams: true,
                alarm_threshold: Some(0.95),
                ..Overrides::default()
            },
        };
        let c = args.resolve().unwrap();
        assert_eq!(c.link.url, "tcpout:127.0.0.1:5760");
        assert_eq!(c.link.system_id, SystemId::Fixed(3));
        assert_eq!(c.telemetry.gyro_source, ImuSource::ScaledImu2.into());
        assert!(!c.telemetry.request_streams);
        assert_eq!(c.decision.alarm_threshold, 0.95);

        let bad = RunArgs {
            config: None,
            overrides: Overrides {
                alarm_threshold: Some(1.7),
                ..Overrides::default()
            },
        };
        assert_eq!(
            bad.resolve().unwrap_err().to_string(),
            "decision.alarm_threshold: 1.7 is outside 0..1"
        );
    }

    #[test]
    fn the_engine_override_wins() {
        let args = RunArgs {
            config: None,
            overrides: Overrides {
                engine: Some(EngineChoice::Full),
                ..Overrides::default()
            },
        };
        assert_eq!(args.resolve().unwrap().model.engine, EngineChoice::Full);
    }
}
