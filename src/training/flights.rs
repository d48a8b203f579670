//! Healthy flights for datasets: simulated ones, through the very extraction
//! and resampling the daemon runs live, and users' logs.

use std::path::Path;

use anyhow::{Context, Result};
use mavlink::MavHeader;

use crate::logs::import::{self, ImportConfig, ImportReport};
use crate::series::FlightSeries;
use crate::sim::{self, Profile, SimConfig, SimDomain};

/// How a batch of simulated flights is drawn.
#[derive(Debug, Clone)]
pub struct SimBatch {
    /// Seeds of the flights (one flight, and one random airframe, per seed).
    pub seeds: std::ops::Range<u64>,
    pub duration_s: f64,
    /// Profiles, used in turn.
    pub profiles: Vec<Profile>,
    pub rate_hz: f64,
    /// The sensors' range (nominal, or fitted to real logs).
    pub domain: SimDomain,
}

impl SimBatch {
    /// The flights' configurations, in seed order.
    pub fn configs(&self) -> impl Iterator<Item = SimConfig> + '_ {
        self.seeds.clone().enumerate().map(|(i, seed)| SimConfig {
            seed,
            duration_s: self.duration_s,
            profile: self.profiles[i % self.profiles.len()],
            // Half the flights start on the ground: the daemon sees take-offs too.
            takeoff: seed % 2 == 0,
            landing: false,
            domain: self.domain,
            ..SimConfig::default()
        })
    }

    /// The import configuration of its series (the batch's tick rate).
    pub fn import_config(&self) -> ImportConfig {
        let mut import_cfg = ImportConfig::default();
        import_cfg.resample.rate_hz = self.rate_hz;
        import_cfg
    }
}

/// Fly one simulated flight and turn its MAVLink into the 16-variable series.
/// Ticks while the vehicle is disarmed are marked invalid: the daemon does not
/// diagnose a parked vehicle, so no window should be made of them.
pub fn simulate(cfg: SimConfig, import_cfg: &ImportConfig) -> Result<FlightSeries> {
    Ok(simulate_with_report(cfg, import_cfg)?.0)
}

/// [`simulate`], with the import's report of the flight's telemetry (its
/// streams' timing, among the rest).
pub fn simulate_with_report(
    cfg: SimConfig,
    import_cfg: &ImportConfig,
) -> Result<(FlightSeries, ImportReport)> {
    let seed = cfg.seed;
    let flight = sim::fly(cfg).with_context(|| format!("simulating flight seed {seed}"))?;
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let messages = flight.messages.iter().map(|(_, m)| (header, m.clone()));
    let (mut series, report) = import::series_from_messages(messages, import_cfg)
        .with_context(|| format!("extracting the telemetry of simulated flight seed {seed}"))?;
    series.source = flight.source.clone();
    // Truth is time-ordered; walk it beside the ticks.
    let mut k = 0;
    for i in 0..series.len() {
        let t = series.time_of(i);
        while k + 1 < flight.truth.len() && flight.truth[k + 1].t_s <= t {
            k += 1;
        }
        if flight.truth.get(k).is_some_and(|s| !s.armed) {
            series.valid[i] = false;
        }
    }
    Ok((series, report))
}

/// A batch of simulated flights, in seed order.
pub fn simulate_batch(batch: &SimBatch, progress: bool) -> Result<Vec<FlightSeries>> {
    let import_cfg = batch.import_config();
    let bar = progress
        .then(|| crate::training::progress::bar(batch.seeds.clone().count() as u64, "simulating"));
    let mut out = Vec::new();
    for cfg in batch.configs() {
        out.push(simulate(cfg, &import_cfg)?);
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(out)
}

/// A user's log (.tlog, DataFlash .bin or text .log) as a series. Ticks the
/// log says were disarmed are marked invalid, as for simulated flights: the
/// daemon does not diagnose a parked vehicle, so no window is made of them.
pub fn from_log(path: &Path, import_cfg: &ImportConfig) -> Result<FlightSeries> {
    let (mut series, report) = import::import_file(path, import_cfg)
        .with_context(|| format!("importing {}", path.display()))?;
    for p in report.problems() {
        tracing::warn!("{}: {p}", path.display());
    }
    let disarmed = mark_disarmed_invalid(&mut series, report.armed.as_deref());
    if disarmed > 0 {
        tracing::info!(
            "{}: {disarmed} of {} ticks disarmed, left out",
            path.display(),
            series.len()
        );
    }
    Ok(series)
}

/// Marks the ticks whose arming state is known to be disarmed invalid;
/// returns how many were valid before.
pub(crate) fn mark_disarmed_invalid(
    series: &mut FlightSeries,
    armed: Option<&[Option<bool>]>,
) -> usize {
    let mut n = 0;
    for (valid, armed) in series.valid.iter_mut().zip(armed.unwrap_or_default()) {
        if *armed == Some(false) && *valid {
            *valid = false;
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disarmed_ticks_are_left_out_and_unknown_ones_kept() {
        let mut s = FlightSeries {
            rate_hz: 10.0,
            samples: vec![[0.0; crate::variables::N_VARS]; 5],
            valid: vec![true, true, false, true, true],
            ..FlightSeries::default()
        };
        let armed = [None, Some(false), Some(false), Some(true), Some(false)];
        assert_eq!(mark_disarmed_invalid(&mut s, Some(&armed)), 2);
        assert_eq!(s.valid, [true, false, false, true, false]);
        // A log without arming state keeps every tick.
        let mut t = FlightSeries {
            valid: vec![true; 3],
            ..FlightSeries::default()
        };
        assert_eq!(mark_disarmed_invalid(&mut t, None), 0);
        assert_eq!(t.valid, [true; 3]);
    }
}
