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
use mavlink::dialects::ardupilotmega::{
    MavCmd, EKF_STATUS_REPORT_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, SYSTEM_TIME_DATA,
};
use mavlink::MessageData;

use super::flight_plan::{FlightPlan, Leg};
use super::ground_station::{GroundStation, VehicleState};
use super::sidecar::{self, FaultRecord, Note, Sidecar};
use super::sim_fault::SimFault;
use super::sitl::Sitl;
use crate::telemetry::config::TelemetryConfig;

/// ArduCopter's flight modes used here.
const GUIDED: u32 = 4;
const LAND: u32 = 9;
/// EKF_STATUS_REPORT flags needed before arming: attitude, horizontal and
/// vertical velocity, absolute horizontal position, absolute altitude.
const EKF_NEEDED: u16 = 0x01 | 0x02 | 0x04 | 0x08 | 0x10;
/// How often a flight step looks at the vehicle (vehicle seconds).
const STEP_S: f64 = 0.2;
/// A velocity leg is sent again this often: ArduCopter drops a velocity
/// target after 3 s.
const RESEND_S: f64 = 1.0;
/// Velocity legs never take it below this height, nor above the ceiling (m).
const FLOOR_M: f32 = 4.0;
const CEILING_M: f32 = 40.0;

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
    let wall = |vehicle_s: f64| Duration::from_secs_f64(vehicle_s / plan.speedup * 3.0 + 30.0);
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
    let result = fly(&mut gs, plan, &flight, &wall, say).await;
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

async fn fly(
    gs: &mut GroundStation,
    plan: &RecordPlan,
    flight: &FlightPlan,
    wall: &dyn Fn(f64) -> Duration,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<RecordSummary> {
    let telemetry = TelemetryConfig::default();
    let interval = telemetry.request_interval_us();
    for id in [30, 36, telemetry.imu_message_id()] {
        gs.request_stream(id, interval).await?;
    }
    for (id, us) in [
        (GLOBAL_POSITION_INT_DATA::ID, 200_000),
        (GPS_RAW_INT_DATA::ID, 500_000),
        (EKF_STATUS_REPORT_DATA::ID, 500_000),
        (SYSTEM_TIME_DATA::ID, 1_000_000),
    ] {
        gs.request_stream(id, us).await?;
    }
    let w = &flight.wind;
    for (name, value) in [
        ("SIM_WIND_SPD", w.speed),
        ("SIM_WIND_DIR", w.dir_deg),
        ("SIM_WIND_TURB", w.turbulence),
    ] {
        gs.set_param(name, value).await?;
    }
    gs.wait_for("EKF and a 3D GPS fix", wall(90.0), |s| {
        s.gps_fix >= 3 && s.ekf_flags & EKF_NEEDED == EKF_NEEDED
    })
    .await?;
    say(&format!("EKF and GPS ready at {:.1} s", secs(gs.now_ms())));
    gs.set_mode(GUIDED, wall(10.0)).await?;
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    gs.command("arm", MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm, wall(60.0))
        .await?;
    gs.wait_for("armed", wall(10.0), |s| s.armed).await?;
    let armed_ms = gs.now_ms();
    let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, flight.takeoff_m];
    gs.command("take-off", MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, wall(10.0))
        .await?;
    let alt = 0.9 * flight.takeoff_m;
    gs.wait_for("the take-off height", wall(60.0), |s| s.rel_alt_m >= alt)
        .await?;
    let takeoff_ms = gs.now_ms();
    say(&format!(
        "airborne at {:.1} s ({:.1} m, wind {:.1} m/s); {} legs, {:.0} s",
        secs(takeoff_ms),
        flight.takeoff_m,
        w.speed,
        flight.legs.len(),
        flight.airborne_s()
    ));

    let mut faults: Vec<FaultFlown> = Vec::new();
    for leg in &flight.legs {
        let end_ms = gs.now_ms() + ms(leg.seconds());
        let mut sent_ms = None;
        while gs.now_ms() < end_ms {
            let now = gs.now_ms();
            match leg {
                Leg::Hover { .. } if sent_ms.is_none() => {
                    gs.velocity([0.0; 3], 0.0).await?;
                    sent_ms = Some(now);
                }
                Leg::Goto {
                    north,
                    east,
                    up,
                    yaw,
                    ..
                } if sent_ms.is_none() => {
                    gs.goto(*north, *east, *up, *yaw).await?;
                    sent_ms = Some(now);
                }
                Leg::Velocity { v, yaw_rate, .. }
                    if sent_ms.is_none_or(|t| now >= t + ms(RESEND_S)) =>
                {
                    gs.velocity(within_heights(*v, &gs.state()), *yaw_rate)
                        .await?;
                    sent_ms = Some(now);
                }
                _ => {}
            }
            step_faults(gs, plan, takeoff_ms, &mut faults, say).await?;
            gs.fly_for(STEP_S, wall(STEP_S)).await?;
        }
    }
    gs.set_mode(LAND, wall(10.0)).await?;
    say(&format!("landing at {:.1} s", secs(gs.now_ms())));
    gs.wait_for("landed and disarmed", wall(120.0), |s| !s.armed)
        .await?;
    let landed_ms = gs.now_ms();
    gs.fly_for(1.0, wall(1.0)).await?;
    say(&format!("disarmed at {:.1} s", secs(landed_ms)));
    Ok(RecordSummary {
        frames: 0,
        armed_ms,
        takeoff_ms,
        landed_ms,
        faults,
        statustexts: Vec::new(),
    })
}

/// Sets the faults that are due and clears the ones that are over.
async fn step_faults(
    gs: &mut GroundStation,
    plan: &RecordPlan,
    takeoff_ms: u32,
    flown: &mut Vec<FaultFlown>,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<()> {
    let since_s = secs(gs.now_ms().saturating_sub(takeoff_ms));
    for fault in &plan.faults {
        match flown.iter_mut().find(|f| f.fault == *fault) {
            None if since_s >= fault.at_s => {
                let set_ms = gs.set_param(&fault.param, fault.value).await?;
                say(&format!("{fault} set at {:.1} s", secs(set_ms)));
                flown.push(FaultFlown {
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

/// A velocity target that keeps the vehicle between floor and ceiling.
fn within_heights(mut v: [f32; 3], s: &VehicleState) -> [f32; 3] {
    if s.rel_alt_m < FLOOR_M {
        v[2] = v[2].max(0.5);
    } else if s.rel_alt_m > CEILING_M {
        v[2] = v[2].min(-0.5);
    }
    v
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

fn secs(ms: u32) -> f64 {
    f64::from(ms) / 1000.0
}

fn ms(s: f64) -> u32 {
    (s * 1000.0) as u32
}
