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

use super::flight_plan::FlightPlan;
use super::ground_station::GroundStation;
use super::scripted_flight::{self, secs, FlightHooks};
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

/// A fault as it was flown.
#[derive(Debug, Clone)]
pub struct FaultFlown {
    pub fault: SimFault,
    /// Vehicle time just before the PARAM_SET (ms).
    pub set_ms: u32,
    pub cleared_ms: Option<u32>,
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
    let mut faults = SimFaults {
        planned: &plan.faults,
        flown: Vec::new(),
    };
    let result = scripted_flight::fly(&mut gs, &flight, plan.speedup, &mut faults, say)
        .await
        .map(|f| RecordSummary {
            frames: 0,
            armed_ms: f.armed_ms,
            takeoff_ms: f.takeoff_ms,
            landed_ms: f.landed_ms,
            faults: faults.flown,
            statustexts: Vec::new(),
        });
    let texts = gs.state().statustexts;
    let recorded = gs.close().await?;
    drop(sitl);
    let mut summary = result.with_context(|| {
        let last: Vec<_> = texts.iter().rev().take(5).map(|(_, t)| t).collect();
        format!(
            "the flight of seed {} failed (the autopilot last said {last:?})",
            plan.seed
        )
    })?;
    summary.frames = recorded.frames;
    summary.statustexts = texts;
    write_sidecar(plan, &flight, &summary)?;
    Ok(summary)
}

/// The SIM_ faults of a recording, set and cleared on the take-off clock.
struct SimFaults<'a> {
    planned: &'a [SimFault],
    flown: Vec<FaultFlown>,
}

impl FlightHooks for SimFaults<'_> {
    async fn armed(
        &mut self,
        _: &mut GroundStation,
        _: u32,
        _: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        Ok(())
    }

    /// Sets the faults that are due and clears the ones that are over.
    async fn step(
        &mut self,
        gs: &mut GroundStation,
        takeoff_ms: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        let since_s = secs(gs.now_ms().saturating_sub(takeoff_ms));
        for fault in self.planned {
            match self.flown.iter_mut().find(|f| f.fault == *fault) {
                None if since_s >= fault.at_s => {
                    let set_ms = gs.set_param(&fault.param, fault.value).await?;
                    say(&format!("{fault} set at {:.1} s", secs(set_ms)));
                    self.flown.push(FaultFlown {
                        fault: fault.clone(),
                        set_ms,
                        cleared_ms: None,
                    });
                }
                Some(f) if f.cleared_ms.is_none() => {
                    if let Some(d) = fault.for_s {
                        if since_s >= fault.at_s + d {
                            let t = gs.set_param(&fault.param, 0.0).await?;
                            say(&format!("{} cleared at {:.1} s", fault.param, secs(t)));
                            f.cleared_ms = Some(t);
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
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
