//! std(x) of a healthy flight, the scale of the paper's bias, drift and lock:
//! taken as the dataset builder takes it (`faults::inject`), over the valid
//! ticks of the flight's resampled series, so a fault injected live has the
//! size the same fault has in training data.

use std::path::Path;

use anyhow::Context;
use mavlink::MavHeader;

use crate::logs::import::{import_file, series_from_messages, ImportConfig};
use crate::sim::{fly, SimConfig, StreamRates};
use crate::variables::N_VARS;

fn import_config(tick_hz: f64) -> ImportConfig {
    let mut cfg = ImportConfig::default();
    cfg.resample.rate_hz = tick_hz;
    cfg
}

/// Flies `cfg` once offline, healthy (the flight is deterministic from its
/// seed, so it is the flight the live vehicle is about to fly).
pub fn of_simulated_flight(cfg: &SimConfig, tick_hz: f64) -> anyhow::Result<[f32; N_VARS]> {
    let mut c = cfg.clone();
    c.truth_every = 0;
    c.rates = StreamRates::default();
    let flight = fly(c).context("flying the healthy reference flight")?;
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let (series, _) = series_from_messages(
        flight.messages.into_iter().map(|(_, m)| (header, m)),
        &import_config(tick_hz),
    )
    .context("resampling the healthy reference flight")?;
    Ok(series.mean_std().1)
}

/// Imports the log itself (its faults are what the replay adds).
pub fn of_log(path: &Path, tick_hz: f64) -> anyhow::Result<[f32; N_VARS]> {
    let (series, _) = import_file(path, &import_config(tick_hz))
        .with_context(|| format!("taking std(x) of {} for the faults", path.display()))?;
    Ok(series.mean_std().1)
}
