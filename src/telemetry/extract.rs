//! MAVLink message → [`Observation`]s: picks the vehicle's messages, converts
//! units to SI and times to seconds since the autopilot booted, and counts
//! everything it ignored and why.
//!
//! Sources (ARCHITECTURE.md, "where the 16 variables come from"): PWM from
//! SERVO_OUTPUT_RAW servo1..4 on port 0; angles from ATTITUDE; body rates from
//! the raw gyro by default (ATTITUDE's rates are the EKF's bias-corrected
//! output and hide a faulty gyro), accelerations from the same IMU. With
//! `gyro_source = auto` (the default) the IMU message is chosen from those
//! that arrive ([`ImuChoice`]): RAW_IMU when it streams.

use std::collections::BTreeMap;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, Message};

use super::imu_choice::ImuChoice;
pub use super::imu_source::{GyroSource, ImuSource, UnknownImuSource};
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

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractConfig {
    pub gyro_source: GyroSource,
    /// Only this system (the vehicle); `None` takes every system.
    pub system_id: Option<u8>,
    /// Only this component (the autopilot, 1); `None` takes every component.
    pub component_id: Option<u8>,
}

impl Default for ExtractConfig {
    fn default() -> Self {
        Self {
            gyro_source: GyroSource::Auto,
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
    /// The IMU message the rates and accelerations are read from now (with
    /// `auto`, None until one was chosen).
    pub imu_source: Option<ImuSource>,
    /// With `auto`: changes of `imu_source`, the first choice included.
    pub imu_switches: u64,
}

/// Turns MAVLink messages into observations; drive it message by message.
#[derive(Debug, Clone)]
pub struct Extractor {
    cfg: ExtractConfig,
    stats: ExtractStats,
    /// With `auto`: the choice of the IMU message.
    choice: Option<ImuChoice>,
    /// Latest time from a message with a wide boot clock, to place
    /// SERVO_OUTPUT_RAW's wrapping u32 microseconds.
    reference_s: Option<f64>,
}

/// RAW_IMU / SCALED_IMU* (accelerations in milli-g, rates in mrad/s) as
/// SI (rates rad/s, accelerations m/s²).
fn scaled_imu_si(imu: [i16; 6]) -> ([f32; 3], [f32; 3]) {
    let si = |k: usize, scale: f64| (imu[k] as f64 * scale) as f32;
    let rates = [si(3, 1e-3), si(4, 1e-3), si(5, 1e-3)];
    let acc = [si(0, G / 1e3), si(1, G / 1e3), si(2, G / 1e3)];
    (rates, acc)
}

impl Extractor {
    pub fn new(cfg: ExtractConfig) -> Self {
        let (choice, imu_source) = match cfg.gyro_source {
            GyroSource::Auto => (Some(ImuChoice::default()), None),
            GyroSource::Fixed(s) => (None, Some(s)),
        };
        Self {
            cfg,
            stats: ExtractStats {
                imu_source,
                ..ExtractStats::default()
            },
            choice,
            reference_s: None,
        }
    }

    /// With `auto`: the choice of the IMU message (its last switch, to tell).
    pub fn imu_choice(&self) -> Option<&ImuChoice> {
        self.choice.as_ref()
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
        let name = msg.message_name();
        // With a fixed source: whether this message is the configured source
        // of rates / accelerations (with `auto`, decided per IMU message).
        let (gyro_here, accel_here) = match self.cfg.gyro_source {
            GyroSource::Fixed(s) => (s.gyro_message() == name, s.accel_message() == name),
            GyroSource::Auto => (false, false),
        };
        let auto = self.choice.is_some();
        match msg {
            MavMessage::ATTITUDE(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                self.emit(out, name, t, Reading::Attitude([m.roll, m.pitch, m.yaw]));
                if gyro_here {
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
                let imu = scaled_imu_si([m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro]);
                self.emit_imu(out, ImuSource::RawImu, t, imu, (gyro_here, accel_here));
            }
            MavMessage::SCALED_IMU(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = scaled_imu_si([m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro]);
                self.emit_imu(out, ImuSource::ScaledImu, t, imu, (gyro_here, accel_here));
            }
            MavMessage::SCALED_IMU2(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = scaled_imu_si([m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro]);
                self.emit_imu(out, ImuSource::ScaledImu2, t, imu, (gyro_here, accel_here));
            }
            MavMessage::SCALED_IMU3(m) => {
                let t = self.boot_ms(m.time_boot_ms);
                let imu = scaled_imu_si([m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro]);
                self.emit_imu(out, ImuSource::ScaledImu3, t, imu, (gyro_here, accel_here));
            }
            // Its clock is read only when it may be used (it sets the
            // reference of SERVO_OUTPUT_RAW's wrapping time).
            MavMessage::HIGHRES_IMU(m) if gyro_here || accel_here || auto => {
                let t = self.boot_us(m.time_usec);
                let imu = ([m.xgyro, m.ygyro, m.zgyro], [m.xacc, m.yacc, m.zacc]);
                self.emit_imu(out, ImuSource::HighresImu, t, imu, (gyro_here, accel_here));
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

    /// One IMU message's rates and accelerations (SI), emitted as far as
    /// they are the source's: with a fixed source as `fixed_here` says,
    /// with `auto` when the choice, told of this usable message, uses it.
    fn emit_imu(
        &mut self,
        out: &mut Vec<Observation>,
        source: ImuSource,
        t: Option<f64>,
        (gyro, acc): ([f32; 3], [f32; 3]),
        fixed_here: (bool, bool),
    ) {
        let (gyro_here, accel_here) = match &mut self.choice {
            None => fixed_here,
            Some(choice) => {
                // A message the extractor would reject (Unix-time stamp, NaN)
                // does not make its source stream.
                let usable = t.is_some() && gyro.iter().chain(&acc).all(|v| v.is_finite());
                let used = match t {
                    Some(t_s) if usable => choice.seen(source, t_s),
                    _ => choice.current() == Some(source),
                };
                self.stats.imu_source = choice.current();
                self.stats.imu_switches = choice.switches();
                (used, used)
            }
        };
        let name = source.gyro_message();
        if gyro_here {
            self.emit(out, name, t, Reading::Gyro(gyro));
        }
        if accel_here {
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

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        ATTITUDE_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA, RAW_IMU_DATA, SCALED_IMU2_DATA,
        SERVO_OUTPUT_RAW_DATA,
    };

    const AUTOPILOT: MavHeader = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };

    fn run(x: &mut Extractor, header: MavHeader, msg: MavMessage) -> Vec<Observation> {
        let mut out = Vec::new();
        x.push(&header, &msg, &mut out);
        out
    }

    fn raw_imu() -> MavMessage {
        MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: 2_000_000,
            xacc: 1000,
            yacc: -500,
            zacc: -1000,
            xgyro: 1000,
            ygyro: -250,
            zgyro: 3,
            ..Default::default()
        })
    }

    fn attitude(ms: u32, roll: f32, rollspeed: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            roll,
            pitch: -0.2,
            yaw: 3.0,
            rollspeed,
            pitchspeed: 0.5,
            yawspeed: -0.5,
        })
    }

    fn close(a: [f32; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(&x, y)| (x as f64 - y).abs() < 1e-6)
    }

    #[test]
    fn raw_imu_milli_g_and_mrad_per_s_become_si_on_the_boot_clock() {
        let mut x = Extractor::new(ExtractConfig::default());
        let out = run(&mut x, AUTOPILOT, raw_imu());
        assert_eq!(out.len(), 2);
        assert!(out.iter().all(|o| o.t_s == 2.0));
        let Reading::Gyro(g) = out[0].reading else {
            panic!("{out:?}")
        };
        let Reading::Accel(a) = out[1].reading else {
            panic!("{out:?}")
        };
        assert!(close(g, [1.0, -0.25, 0.003]));
        assert!(close(a, [9.80665, -4.903325, -9.80665]));
        let out = run(&mut x, AUTOPILOT, attitude(1500, 0.1, 9.0));
        assert_eq!(
            out,
            [Observation {
                t_s: 1.5,
                reading: Reading::Attitude([0.1, -0.2, 3.0])
            }]
        );
        assert_eq!((x.stats().used, x.stats().observations), (2, 3));
    }

    #[test]
    fn the_configured_imu_is_the_only_one_used() {
        let scaled2 = MavMessage::SCALED_IMU2(SCALED_IMU2_DATA {
            time_boot_ms: 3000,
            xgyro: 100,
            zacc: -1000,
            ..Default::default()
        });
        let mut x = Extractor::new(ExtractConfig {
            gyro_source: ImuSource::RawImu.into(),
            ..Default::default()
        });
        assert!(run(&mut x, AUTOPILOT, scaled2.clone()).is_empty());
        assert_eq!(x.stats().unwanted_type, 1);
        let mut x = Extractor::new(ExtractConfig {
            gyro_source: ImuSource::ScaledImu2.into(),
            ..Default::default()
        });
        assert!(run(&mut x, AUTOPILOT, raw_imu()).is_empty());
        let out = run(&mut x, AUTOPILOT, scaled2);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].t_s, 3.0);
        assert!(matches!(out[0].reading, Reading::Gyro(g) if (g[0] - 0.1).abs() < 1e-7));
    }

    #[test]
    fn attitude_as_gyro_source_takes_accelerations_from_raw_imu() {
        let mut x = Extractor::new(ExtractConfig {
            gyro_source: ImuSource::Attitude.into(),
            ..Default::default()
        });
        let out = run(&mut x, AUTOPILOT, attitude(1000, 0.1, 0.7));
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].reading, Reading::Gyro([0.7, 0.5, -0.5]));
        let out = run(&mut x, AUTOPILOT, raw_imu());
        assert_eq!(out.len(), 1);
        assert!(matches!(out[0].reading, Reading::Accel(_)));
    }

    #[test]
    fn highres_imu_is_already_si_and_unix_stamps_are_refused() {
        let mut x = Extractor::new(ExtractConfig {
            gyro_source: ImuSource::HighresImu.into(),
            ..Default::default()
        });
        let hr = |t| {
            MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                time_usec: t,
                xacc: 0.5,
                zacc: -9.81,
                xgyro: 0.25,
                ..Default::default()
            })
        };
        let out = run(&mut x, AUTOPILOT, hr(7_250_000));
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].t_s, 7.25);
        assert_eq!(out[0].reading, Reading::Gyro([0.25, 0.0, 0.0]));
        assert_eq!(out[1].reading, Reading::Accel([0.5, 0.0, -9.81]));
        assert!(run(&mut x, AUTOPILOT, hr(1_700_000_000_000_000)).is_empty());
        assert_eq!(x.stats().unix_time, 2);
        assert_eq!(x.stats().unwanted_type, 0);
    }

    #[test]
    fn other_senders_ports_and_types_are_counted_not_used() {
        let mut x = Extractor::new(ExtractConfig {
            system_id: Some(1),
            ..Default::default()
        });
        let gcs = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let camera = MavHeader {
            component_id: 100,
            ..AUTOPILOT
        };
        let servo = |port| {
            MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: 1_000_000,
                servo1_raw: 1100,
                servo2_raw: 1200,
                servo3_raw: 1300,
                servo4_raw: 1400,
                servo5_raw: 1500,
                port,
                ..Default::default()
            })
        };
        assert!(run(&mut x, gcs, raw_imu()).is_empty());
        assert!(run(&mut x, camera, raw_imu()).is_empty());
        assert!(run(&mut x, AUTOPILOT, servo(1)).is_empty());
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(run(&mut x, AUTOPILOT, hb).is_empty());
        let out = run(&mut x, AUTOPILOT, servo(0));
        assert_eq!(
            out[0].reading,
            Reading::Pwm([1100.0, 1200.0, 1300.0, 1400.0])
        );
        let s = x.stats();
        assert_eq!(
            (
                s.messages,
                s.other_system,
                s.other_component,
                s.other_port,
                s.unwanted_type,
                s.used
            ),
            (5, 1, 1, 1, 1, 1)
        );
    }

    #[test]
    fn a_nan_field_rejects_its_reading_only() {
        let mut x = Extractor::new(ExtractConfig {
            gyro_source: ImuSource::Attitude.into(),
            ..Default::default()
        });
        let out = run(&mut x, AUTOPILOT, attitude(1000, f32::NAN, 0.1));
        assert_eq!(out.len(), 1, "the rates are fine");
        assert!(matches!(out[0].reading, Reading::Gyro(_)));
        let out = run(&mut x, AUTOPILOT, attitude(1100, 0.1, f32::INFINITY));
        assert_eq!(out.len(), 1, "the angles are fine");
        assert!(run(&mut x, AUTOPILOT, attitude(1200, f32::NAN, f32::NAN)).is_empty());
        assert_eq!(x.stats().non_finite.get("ATTITUDE"), Some(&4));
        assert_eq!(x.stats().unwanted_type, 0);
    }

    #[test]
    fn servo_time_is_unwrapped_past_its_u32_microseconds() {
        let mut x = Extractor::new(ExtractConfig::default());
        // 4300 s of uptime: the u32 of microseconds wrapped once.
        run(&mut x, AUTOPILOT, attitude(4_300_000, 0.0, 0.0));
        let wrapped = (4_300_000_000u64 - (1u64 << 32)) as u32;
        let msg = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: wrapped,
            ..Default::default()
        });
        let out = run(&mut x, AUTOPILOT, msg);
        assert!((out[0].t_s - 4300.0).abs() < 1e-6, "{}", out[0].t_s);
        // Just before the wrap, against a reference just after it.
        run(&mut x, AUTOPILOT, attitude(4_295_100, 0.0, 0.0));
        let msg = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: 4_294_900_000,
            ..Default::default()
        });
        let out = run(&mut x, AUTOPILOT, msg);
        assert!((out[0].t_s - 4294.9).abs() < 1e-6, "{}", out[0].t_s);
    }

    #[test]
    fn auto_reads_whichever_imu_streams_and_not_one_with_unix_stamps() {
        use mavlink::dialects::ardupilotmega::SCALED_IMU_DATA;
        let mut x = Extractor::new(ExtractConfig::default());
        assert_eq!(x.config().gyro_source, GyroSource::Auto);
        assert_eq!(x.stats().imu_source, None);
        let scaled = |ms| {
            MavMessage::SCALED_IMU(SCALED_IMU_DATA {
                time_boot_ms: ms,
                xgyro: 100,
                zacc: -1000,
                ..Default::default()
            })
        };
        // RAW_IMU stamped with Unix time: the extractor could not use it.
        let unix_raw = |ms: u64| {
            MavMessage::RAW_IMU(RAW_IMU_DATA {
                time_usec: 1_700_000_000_000_000 + ms * 1000,
                ..Default::default()
            })
        };
        let mut used = Vec::new();
        for ms in (5000..7000).step_by(100) {
            assert!(run(&mut x, AUTOPILOT, unix_raw(ms as u64)).is_empty());
            let out = run(&mut x, AUTOPILOT, scaled(ms));
            if !out.is_empty() {
                assert_eq!(out.len(), 2);
                assert!(matches!(out[0].reading, Reading::Gyro(g) if (g[0] - 0.1).abs() < 1e-7));
                assert!(
                    matches!(out[1].reading, Reading::Accel(a) if (a[2] + 9.80665).abs() < 1e-5)
                );
                used.push(out[0].t_s);
            }
        }
        // SCALED_IMU from 1 s after the first (RAW_IMU might have come).
        assert_eq!(used.first(), Some(&6.0));
        assert_eq!(used.len(), 10);
        assert_eq!(x.stats().imu_source, Some(ImuSource::ScaledImu));
        assert_eq!(x.stats().imu_switches, 1);
        assert_eq!(x.stats().unix_time, 0, "an unused message is not rejected");

        // HIGHRES_IMU alone is read too, already SI.
        let mut x = Extractor::new(ExtractConfig::default());
        let hr = |us| {
            MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                time_usec: us,
                xgyro: 0.25,
                zacc: -9.81,
                ..Default::default()
            })
        };
        let n: usize = (0..30u64)
            .map(|k| run(&mut x, AUTOPILOT, hr(3_000_000 + k * 50_000)).len())
            .sum();
        assert_eq!(n, 2 * 10, "1.0 to 1.45 s after the first");
        assert_eq!(x.stats().imu_source, Some(ImuSource::HighresImu));
    }
}
