//! The daemon: the wiring of the pipeline, one direction only.
//!
//! ```text
//!  link ──► (autopilot only) ──► Pipeline (extract + resample) ──► Diagnostician
//!   │                              ticks on the vehicle clock        window, Decider,
//!   │                                                                disarmed / stale
//!   │                                                  full window ─►   │
//!   │                               inference thread (Engine) ◄─────────┘
//!   │                                        └─ result ─► Diagnostician ─► state change
//!   │                                                                         │
//!   ├─ every non-own message ─► health responder ─► replies ─┐                ▼
//!   └─ autopilot HEARTBEAT ─► armed? stream requests    link ◄── STATUSTEXT, HEARTBEAT 1 Hz,
//!                                                              NAMED_VALUE as diagnosed
//! ```
//!
//! The async task only moves values between the parts ([`service`]); every
//! decision is in a plain type a unit test drives ([`Diagnostician`],
//! `diagnosis::*`), and the model runs on its own thread ([`worker`]) so a
//! slow step never stalls the link. The same [`Diagnostician`] runs offline
//! in `uavdiag diagnose`.

pub mod config;
pub mod health;
pub mod host;
pub mod latency;
pub mod rates;
pub mod refusals;
pub mod requests;
mod service;
mod service_manager;
pub mod stale;
pub mod status_client;
pub mod worker;

use anyhow::Context;
use tracing::info;

use crate::link::Link;
use crate::model::Engine;

pub use service::telemetry_pipeline;

/// Run the daemon until `shutdown` resolves (SIGTERM/SIGINT in `uavdiag run`).
pub async fn run(
    cfg: crate::daemon::config::Config,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    cfg.validate()?;
    let threads = crate::model::engine::set_inference_threads(cfg.model.threads);
    let engine = Engine::for_config(
        &cfg.model,
        cfg.telemetry.rate_hz,
        cfg.vehicle.profile.as_deref(),
    )?;
    if let Some(p) = &cfg.vehicle.profile {
        info!("vehicle profile {}", p.display());
    }
    info!(
        "model {} ({}, {} samples at {} Hz), {threads} inference thread(s)",
        cfg.model.path.display(),
        engine.name(),
        engine.window(),
        engine.rate_hz()
    );
    let worker = worker::InferenceWorker::start(engine).context("starting the inference thread")?;
    let link = Link::open(&cfg.link)?;
    info!(
        "uavdiag on {} as component {}, system id {}",
        cfg.link.url, cfg.link.component_id, cfg.link.system_id
    );
    let daemon = service::Daemon::new(cfg, link.sender(), worker)?;
    daemon.serve(link, shutdown).await
}
