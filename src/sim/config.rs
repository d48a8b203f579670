//! What to simulate: seed, length, who flies (pilot or autopilot), which
//! airframe, wind, telemetry rates.

use serde::{Deserialize, Serialize};

use super::airframe::Airframe;
use super::domain::SimDomain;
use super::mavlink_out::StreamRates;
use super::wind::WindConfig;
use super::SimError;

/// Who flies the body of the flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// A pilot in STABILIZE with smooth random sticks, the occasional sharp
    /// input, and the paper's movements (the paper's "manually operated").
    Manual,
    /// AUTO: waypoint maneuvers (translation, rotation, circle, ascent,
    /// descent, hover).
    Mission,
    /// Alternating manual and mission segments of 30–90 s.
    Mixed,
    /// LOITER at the take-off point: station keeping only (calibration and
    /// physics checks).
    Hover,
}

impl std::str::FromStr for Profile {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "manual" => Ok(Profile::Manual),
            "mission" => Ok(Profile::Mission),
            "mixed" => Ok(Profile::Mixed),
            "hover" => Ok(Profile::Hover),
            other => Err(SimError::Config(format!(
                "unknown profile '{other}' (expected manual, mission, mixed or hover)"
            ))),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AirframeSpec {
    /// Drawn from the seed: a real 250–650 mm quad.
    Random,
    Given(Box<Airframe>),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    pub seed: u64,
    /// Length of the flight (s), ground time included.
    pub duration_s: f64,
    pub profile: Profile,
    pub airframe: AirframeSpec,
    pub wind: WindConfig,
    pub rates: StreamRates,
    /// Start on the ground disarmed, arm, take off. Otherwise start hovering.
    pub takeoff: bool,
    /// Land and disarm before the end. Otherwise fly to the end.
    pub landing: bool,
    /// Physics and control rate (Hz); ArduCopter's main loop is 400 Hz.
    pub physics_hz: f64,
    /// Keep the truth every this many physics steps (0: keep none).
    pub truth_every: usize,
    /// Vehicle clock (s since boot) at the start; `None`: 5–60 s from the seed
    /// (logs rarely start at boot).
    pub boot_offset_s: Option<f64>,
    /// The sensors' range: the simulator's own, or fitted to real logs.
    pub domain: SimDomain,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 0,
            duration_s: 300.0,
            profile: Profile::Mixed,
            airframe: AirframeSpec::Random,
            wind: WindConfig::default(),
            rates: StreamRates::default(),
            takeoff: true,
            landing: true,
            physics_hz: 400.0,
            truth_every: 4,
            boot_offset_s: None,
            domain: SimDomain::Nominal,
        }
    }
}

impl SimConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return Err(SimError::Config(format!(
                "duration_s = {} must be in (0, 86400]",
                self.duration_s
            )));
        }
        if !(self.physics_hz.is_finite() && (400.0..=10_000.0).contains(&self.physics_hz)) {
            return Err(SimError::Config(format!(
                "physics_hz = {} must be in [400, 10000]",
                self.physics_hz
            )));
        }
        if let Some(b) = self.boot_offset_s {
            // SERVO_OUTPUT_RAW's u32 µs wraps at 71.6 min; time_boot_ms at 49 days.
            if !(b.is_finite() && (0.0..=1.0e6).contains(&b)) {
                return Err(SimError::Config(format!(
                    "boot_offset_s = {b} must be in [0, 1e6]"
                )));
            }
        }
        if let AirframeSpec::Given(a) = &self.airframe {
            a.validate()?;
        }
        self.wind.validate()?;
        self.rates.validate()?;
        Ok(())
    }
}
