//! One scripted flight of an ArduCopter in GUIDED mode, as a ground station
//! flies it: ask for the streams, set the wind, wait for the EKF and a 3D
//! GPS fix, GUIDED, arm, take off, fly the [`FlightPlan`]'s legs, land and
//! wait for the disarm. What a caller adds to the flight (faults, a clock)
//! comes in through [`FlightHooks`], called at arming and at every step.
//!
//! Every wait is bounded in wall time: a few times the vehicle time at the
//! speed-up, plus a margin for a loaded machine.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavCmd, EKF_STATUS_REPORT_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, SYSTEM_TIME_DATA,
};
use mavlink::MessageData;

use super::flight_plan::{FlightPlan, Leg};
use super::ground_station::{GroundStation, VehicleState};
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

/// What a caller does during the flight.
#[allow(async_fn_in_trait)]
pub trait FlightHooks {
    /// The vehicle armed at vehicle time `armed_ms`.
    async fn armed(
        &mut self,
        gs: &mut GroundStation,
        armed_ms: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()>;
    /// Every step of the legs, `takeoff_ms` being when the take-off height
    /// was reached.
    async fn step(
        &mut self,
        gs: &mut GroundStation,
        takeoff_ms: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()>;
}

/// The vehicle times of the flight's milestones (ms).
#[derive(Debug, Clone, Copy, Default)]
pub struct Flown {
    pub armed_ms: u32,
    pub takeoff_ms: u32,
    pub landed_ms: u32,
}

/// Flies `flight` at `speedup`; `say` hears each milestone.
pub async fn fly(
    gs: &mut GroundStation,
    flight: &FlightPlan,
    speedup: f64,
    hooks: &mut impl FlightHooks,
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<Flown> {
    let wall = |vehicle_s: f64| Duration::from_secs_f64(vehicle_s / speedup * 3.0 + 30.0);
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
    say(&format!(
        "EKF and GPS ready at vehicle time {:.1} s",
        secs(gs.now_ms())
    ));
    gs.set_mode(GUIDED, wall(10.0)).await?;
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    gs.command("arm", MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm, wall(60.0))
        .await?;
    gs.wait_for("armed", wall(10.0), |s| s.armed).await?;
    let armed_ms = gs.now_ms();
    hooks.armed(gs, armed_ms, say).await?;
    let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, flight.takeoff_m];
    gs.command("take-off", MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, wall(10.0))
        .await?;
    let alt = 0.9 * flight.takeoff_m;
    gs.wait_for("the take-off height", wall(60.0), |s| s.rel_alt_m >= alt)
        .await?;
    let takeoff_ms = gs.now_ms();
    say(&format!(
        "airborne at vehicle time {:.1} s ({:.1} m, wind {:.1} m/s); {} legs, {:.0} s",
        secs(takeoff_ms),
        flight.takeoff_m,
        w.speed,
        flight.legs.len(),
        flight.airborne_s()
    ));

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
            hooks.step(gs, takeoff_ms, say).await?;
            gs.fly_for(STEP_S, wall(STEP_S)).await?;
        }
    }
    gs.set_mode(LAND, wall(10.0)).await?;
    say(&format!(
        "landing at vehicle time {:.1} s",
        secs(gs.now_ms())
    ));
    gs.wait_for("landed and disarmed", wall(120.0), |s| !s.armed)
        .await?;
    let landed_ms = gs.now_ms();
    gs.fly_for(1.0, wall(1.0)).await?;
    say(&format!(
        "disarmed at vehicle time {:.1} s",
        secs(landed_ms)
    ));
    Ok(Flown {
        armed_ms,
        takeoff_ms,
        landed_ms,
    })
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

pub fn secs(ms: u32) -> f64 {
    f64::from(ms) / 1000.0
}

fn ms(s: f64) -> u32 {
    (s * 1000.0) as u32
}
