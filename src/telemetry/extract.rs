//! MAVLink message → [`Observation`]s: picks the vehicle's messages, converts
//! units to SI and times to seconds since the autopilot booted, and counts
//! everything it ignored and why.
//!
//! Sources (ARCHITECTURE.md, "where the 16 variables come from"): PWM from
//! SERVO_OUTPUT_RAW servo1..4 on port 0; angles from ATTITUDE; body rates from
//! the raw gyro by default (ATTITUDE's rates are the EKF's bias-corrected
//! output and hide a faulty gyro), accelerations from the same IMU.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, Message};

use super::observation::{Observation, Reading};
use super::resample::reading_is_finite;

/// Standard gravity: ArduPilot sends accelerations in milli-g.
const G: f64 = 9.80665;
/// SERVO_OUTPUT_RAW's `time_usec` is a u32 of microseconds: it wraps every
/// 4294.967296 s (71.6 min) of uptime.
const U32_US_PERIOD_S: f64 = 4_294.967_296;
/// A "time since boot" beyond this (about 3 years) is a Unix time, which
/// cannot be put on the boot clock.
const MAX_BOOT_TIME_S: f64 = 1.0e8;

/// Where body rates (and, with them, accelerations) come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImuSource {
    /// RAW_IMU (ArduPilot: first IMU, mrad/s and milli-g).
    #[default]
    RawImu,
    ScaledImu,
    /// ArduPilot's second IMU.
    ScaledImu2,
    ScaledImu3,
    /// HIGHRES_IMU, already SI (ArduPilot 4.7 sends it, 4.5 does not).
    HighresImu,
    /// ATTITUDE rollspeed.. (EKF output); accelerations from RAW_IMU.
    Attitude,
}

impl ImuSource {
    pub const ALL: [ImuSource; 6] = [
        ImuSource::RawImu,
        ImuSource::ScaledImu,
        ImuSource::ScaledImu2,
        ImuSource::ScaledImu3,
        ImuSource::HighresImu,
        ImuSource::Attitude,
    ];

    /// The CLI/config name (`raw-imu`, ...).
    pub fn name(self) -> &'static str {
        match self {
            ImuSource::RawImu => "raw-imu",
            ImuSource::ScaledImu => "scaled-imu",
            ImuSource::ScaledImu2 => "scaled-imu2",
            ImuSource::ScaledImu3 => "scaled-imu3",
            ImuSource::HighresImu => "highres-imu",
            ImuSource::Attitude => "attitude",
        }
    }

    /// The MAVLink message the body rates come from.
    pub fn gyro_message(self) -> &'static str {
        match self {
            ImuSource::RawImu => "RAW_IMU",
            ImuSource::ScaledImu => "SCALED_IMU",
            ImuSource::ScaledImu2 => "SCALED_IMU2",
            ImuSource::ScaledImu3 => "SCALED_IMU3",
            ImuSource::HighresImu => "HIGHRES_IMU",
            ImuSource::Attitude => "ATTITUDE",
        }
    }

    /// The MAVLink message the accelerations come from.
    pub fn accel_message(self) -> &'static str {
        match self {
            ImuSource::Attitude => "RAW_IMU",
            other => other.gyro_message(),
        }
    }
}

impl fmt::Display for ImuSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("unknown IMU source '{0}' (expected raw-imu, scaled-imu, scaled-imu2, scaled-imu3, highres-imu or attitude)")]
pub struct UnknownImuSource(String);

impl FromStr for ImuSource {
    type Err = UnknownImuSource;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim().to_ascii_lowercase().replace('_', "-");
        ImuSource::ALL
            .into_iter()
            .find(|src| src.name() == s)
            .ok_or(UnknownImuSource(s))
    }
}

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractConfig {
    pub gyro_source: ImuSource,
    /// Only this system (the vehicle); `None` takes every system.
    pub system_id: Option<u8>,
    /// Only this component (the autopilot, 1); `None` takes every component.
    pub component_id: Option<u8>,
}

impl Default for ExtractConfig {
    fn default() -> Self {
        Self {
            gyro_source: ImuSource::RawImu,
            system_id: None,
            component_id: Some(1),
        }
    }
}

/// What the extractor did with the messages it was given.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ExtractStats {
    pub messages: u64,
    /// Messages that gave at least one observation.
    pub used: u64,
    pub observations: u64,
    pub other_system: u64,
    pub other_component: u64,
    /// Messages of a type the configured sources do not use.
    pub unwanted_type: u64,
    /// SERVO_OUTPUT_RAW of a port other than 0 (servos 9..16 and up).
    pub other_port: u64,
    /// Readings rejected because a field was NaN or infinite, by message.
    pub non_finite: BTreeMap<&'static str, u64>,
    /// Readings rejected because their "time since boot" was a Unix time.
    pub unix_time: u64,
    /// All rejected readings (non-finite + Unix time).
    pub rejected: u64,
}

/// Turns MAVLink messages into observations; drive it message by message.
#[derive(Debug, Clone)]
pub struct Extractor {
    cfg: ExtractConfig,
    stats: ExtractStats,
    /// Latest time from a message with a wide boot clock, to place
    /// SERVO_OUTPUT_RAW's wrapping u32 microseconds.
    reference_s: Option<f64>,
}

impl Extractor {
    pub fn new(cfg: ExtractConfig) -> Self {
        Self {
            cfg,
            stats: ExtractStats::default(),
            reference_s: None,
        }
    }

    pub fn config(&self) -> &ExtractConfig {
        &self.cfg
    }

    pub fn stats(&self) -> &ExtractStats {
        &self.stats
    }

    /// Append what `msg` says about the vehicle to `out`.
    pub fn push(&mut self, header: &MavHeader, msg: &MavMessage, out: &mut Vec<Observation>) {
        self.stats.messages += 1;
        if self
            .cfg
            .system_id
            .is_some_and(|id| header.system_id != id as u32)
        {
            self.stats.other_system += 1;
            return;
        }
        if self
            .cfg
            .component_id
            .is_some_and(|id| header.component_id != id)
        {
            self.stats.other_component += 1;
            return;
        }
        let before = out.len();
        let rejected_before = self.stats.rejected;
        let src = self.cfg.gyro_source;
        let name = msg.message_name();
        match msg {
            MavMessage::ATTITUDE(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                self.emit(out, name, t, Reading::Attitude([m.roll, m.pitch, m.yaw]));
                if src == ImuSource::Attitude {
                    let rates = [m.rollspeed, m.pitchspeed, m.yawspeed];
                    self.emit(out, name, t, Reading::Gyro(rates));
                }
            }
            MavMessage::SERVO_OUTPUT_RAW(m) => {
                if m.port != 0 {
                    self.stats.other_port += 1;
                    return;
                }
                let pwm = [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw].map(f32::from);
                let t = self.wrapped_u32_us(m.time_usec);
                self.emit(out, name, t, Reading::Pwm(pwm));
            }
            MavMessage::RAW_IMU(m) => {
                let t = self.boot_us(m.time_usec);
                let imu = [m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro];
                self.emit_scaled_imu(out, name, t, imu, src == ImuSource::RawImu, true);
            }
            MavMessage::SCALED_IMU(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = [m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro];
                let wanted = src == ImuSource::ScaledImu;
                self.emit_scaled_imu(out, name, t, imu, wanted, false);
            }
            MavMessage::SCALED_IMU2(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = [m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro];
                let wanted = src == ImuSource::ScaledImu2;
                self.emit_scaled_imu(out, name, t, imu, wanted, false);
            }
            MavMessage::SCALED_IMU3(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = [m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro];
                let wanted = src == ImuSource::ScaledImu3;
                self.emit_scaled_imu(out, name, t, imu, wanted, false);
            }
            MavMessage::HIGHRES_IMU(m) if src == ImuSource::HighresImu => {
                let t = self.boot_us(m.time_usec);
                self.emit(out, name, t, Reading::Gyro([m.xgyro, m.ygyro, m.zgyro]));
                self.emit(out, name, t, Reading::Accel([m.xacc, m.yacc, m.zacc]));
            }
            _ => {}
        }
        match out.len() - before {
            // A message whose readings were all rejected was counted there.
            0 if self.stats.rejected == rejected_before => self.stats.unwanted_type += 1,
            0 => {}
            n => {
                self.stats.used += 1;
                self.stats.observations += n as u64;
            }
        }
    }

    /// RAW_IMU / SCALED_IMU*: accelerations in milli-g, rates in mrad/s.
    /// `wanted` says the configured source is this message; RAW_IMU also
    /// gives the accelerations when the rates come from ATTITUDE.
    fn emit_scaled_imu(
        &mut self,
        out: &mut Vec<Observation>,
        name: &'static str,
        t: Option<f64>,
        imu: [i16; 6],
        wanted: bool,
        is_raw_imu: bool,
    ) {
        let accel_wanted = wanted || (is_raw_imu && self.cfg.gyro_source == ImuSource::Attitude);
        let si = |k: usize, scale: f64| (imu[k] as f64 * scale) as f32;
        if wanted {
            let rates = [si(3, 1e-3), si(4, 1e-3), si(5, 1e-3)];
            self.emit(out, name, t, Reading::Gyro(rates));
        }
        if accel_wanted {
            let acc = [si(0, G / 1e3), si(1, G / 1e3), si(2, G / 1e3)];
            self.emit(out, name, t, Reading::Accel(acc));
        }
    }

    fn emit(&mut self, out: &mut Vec<Observation>, name: &'static str, t: Option<f64>, r: Reading) {
        let Some(t_s) = t else {
            self.stats.unix_time += 1;
            self.stats.rejected += 1;
            return;
        };
        if !reading_is_finite(&r) {
            *self.stats.non_finite.entry(name).or_default() += 1;
            self.stats.rejected += 1;
            return;
        }
        out.push(Observation { t_s, reading: r });
    }

    fn boot_ms(&mut self, ms: u32) -> Option<f64> {
        let t = ms as f64 / 1e3;
        self.reference_s = Some(t);
        Some(t)
    }

    fn boot_us(&mut self, us: u64) -> Option<f64> {
        let t = us as f64 / 1e6;
        if t > MAX_BOOT_TIME_S {
            return None;
        }
        self.reference_s = Some(t);
        Some(t)
    }

    /// Place a wrapping u32 of microseconds on the boot clock: the wrap count
    /// that puts it closest to the latest time seen from a wider clock.
    fn wrapped_u32_us(&self, us: u32) -> Option<f64> {
        let t = us as f64 / 1e6;
        Some(match self.reference_s {
            Some(r) => t + ((r - t) / U32_US_PERIOD_S).round().max(0.0) * U32_US_PERIOD_S,
            None => t,
        })
    }
}
