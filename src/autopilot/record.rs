//! Recording a flight of a real autopilot: ArduPilot SITL started in a
//! directory of its own, flown through a seeded [`FlightPlan`] in GUIDED
//! mode as a ground station flies it, SIM_ faults set at their times, and
//! everything the autopilot sent written as a `.tlog` — the daemon's three
//! streams at the rate the daemon asks for, HEARTBEAT (armed), and the rest
//! of what ArduPilot streams. Beside it, `<name>.json` says what was flown:
//! seed, wind, take-off and landing times, each fault's parameter, value,
//! vehicle times and label.
//!
//! A `.tlog` of a healthy flight is training or validation data like any
//! log (`train --train-log`, `eval --log`); a faulty one is scored against
//! its `.json`.

use std::fs::File;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;

use super::fault_schedule::{FaultFlown, FaultSchedule};
use super::flight_plan::FlightPlan;
use super::ground_station::GroundStation;
use super::scripted_flight::{self, FlightHooks};
use super::sidecar::{self, FaultRecord, Note, Sidecar};
use super::sim_fault::SimFault;
use super::sitl::Sitl;

/// One recording to make.
#[derive(Debug, Clone)]
pub struct RecordPlan {
    pub autopilot: PathBuf,
    pub speedup: f64,
    pub seed: u64,
    /// Vehicle seconds of legs after the take-off.
    pub airborne_s: f64,
    pub faults: Vec<SimFault>,
    pub out: PathBuf,
}

/// What was recorded.
#[derive(Debug, Clone)]
pub struct RecordSummary {
    pub frames: u64,
    pub armed_ms: u32,
    pub takeoff_ms: u32,
    pub landed_ms: u32,
    pub faults: Vec<FaultFlown>,
    pub statustexts: Vec<(u32, String)>,
}

/// Flies and records `plan`; `say` hears each step.
pub async fn record(plan: &RecordPlan, say: &mut dyn FnMut(&str)) -> anyhow::Result<RecordSummary> {
    let flight = FlightPlan::random(plan.seed, plan.airborne_s);
    let sitl = Sitl::start(&plan.autopilot, plan.speedup, &[])?;
    say(&format!(
        "SITL started (pid {}, instance {}, speed-up {})",
        sitl.pid(),
        sitl.instance(),
        plan.speedup
    ));
    let out =
        File::create(&plan.out).with_context(|| format!("creating {}", plan.out.display()))?;
    let url = format!("tcpout:127.0.0.1:{}", sitl.serial0_port());
    let mut gs = GroundStation::connect(&url, Box::new(out), Duration::from_secs(30)).await?;
    let mut faults = FaultSchedule::new(plan.faults.clone());
    let result = scripted_flight::fly(&mut gs, &flight, plan.speedup, &mut faults, say).await;
    let statustexts = gs.state().statustexts;
    let recorded = gs.close().await?;
    drop(sitl);
    let flown = result.with_context(|| {
        let last: Vec<_> = statustexts.iter().rev().take(5).map(|(_, t)| t).collect();
        format!(
            "the flight of seed {} failed (the autopilot last said {last:?})",
            plan.seed
        )
    })?;
    let summary = RecordSummary {
        frames: recorded.frames,
        armed_ms: flown.armed_ms,
        takeoff_ms: flown.takeoff_ms,
        landed_ms: flown.landed_ms,
        faults: faults.flown,
        statustexts,
    };
    write_sidecar(plan, &flight, &summary)?;
    Ok(summary)
}

/// A recording's SIM_ faults, on the take-off clock.
impl FlightHooks for FaultSchedule {
    async fn armed(
        &mut self,
        _: &mut GroundStation,
        _: u32,
        _: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        Ok(())
    }

    async fn step(
        &mut self,
        gs: &mut GroundStation,
        takeoff_ms: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        self.set_due(gs, takeoff_ms, say).await
    }
}

fn write_sidecar(plan: &RecordPlan, flight: &FlightPlan, s: &RecordSummary) -> anyhow::Result<()> {
    Sidecar {
        autopilot: plan.autopilot.display().to_string(),
        speedup: plan.speedup,
        seed: plan.seed,
        takeoff_m: flight.takeoff_m,
        wind: flight.wind.clone(),
        legs: flight.legs.len(),
        armed_ms: s.armed_ms,
        takeoff_ms: s.takeoff_ms,
        landed_ms: s.landed_ms,
        frames: s.frames,
        faults: s
            .faults
            .iter()
            .map(|f| FaultRecord::new(&f.fault, f.set_ms, f.cleared_ms))
            .collect(),
        statustexts: s
            .statustexts
            .iter()
            .map(|(ms, text)| Note {
                ms: *ms,
                text: text.clone(),
            })
            .collect(),
    }
    .write(&sidecar::path_of(&plan.out))
}
