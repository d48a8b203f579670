//! The telemetry an ArduCopter sends: which messages, how often, with
//! ArduPilot's units and field semantics, stamped with the vehicle clock
//! (seconds since boot) at the moment each is sent.

use mavlink::dialects::ardupilotmega::{
    HighresImuUpdatedFlags, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
    ATTITUDE_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA, RAW_IMU_DATA, SCALED_IMU_DATA,
    SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA,
};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::airframe::GRAVITY;
use super::domain::{StreamTiming, TelemetryTiming};
use super::flight_mode::FlightMode;
use super::sensors::ImuSample;
use super::SimError;

/// Message rates (Hz; 0 turns a stream off) and send-time jitter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StreamRates {
    pub attitude_hz: f64,
    pub servo_output_raw_hz: f64,
    pub raw_imu_hz: f64,
    pub scaled_imu_hz: f64,
    pub highres_imu_hz: f64,
    pub heartbeat_hz: f64,
    pub system_time_hz: f64,
    /// Standard deviation of a send time around its schedule (ms); the
    /// scheduler's loop timing, clipped at 3σ.
    pub jitter_ms: f64,
}

impl Default for StreamRates {
    fn default() -> Self {
        StreamRates {
            attitude_hz: 25.0,
            servo_output_raw_hz: 25.0,
            raw_imu_hz: 25.0,
            scaled_imu_hz: 25.0,
            highres_imu_hz: 0.0,
            heartbeat_hz: 1.0,
            system_time_hz: 1.0,
            jitter_ms: 1.5,
        }
    }
}

impl StreamRates {
    fn list(&self) -> [(Stream, f64); 7] {
        [
            (Stream::Heartbeat, self.heartbeat_hz),
            (Stream::SystemTime, self.system_time_hz),
            (Stream::Attitude, self.attitude_hz),
            (Stream::ServoOutputRaw, self.servo_output_raw_hz),
            (Stream::RawImu, self.raw_imu_hz),
            (Stream::ScaledImu, self.scaled_imu_hz),
            (Stream::HighresImu, self.highres_imu_hz),
        ]
    }

    pub fn validate(&self) -> Result<(), SimError> {
        let mut fastest: f64 = 0.0;
        for (s, hz) in self.list() {
            if !(hz.is_finite() && (0.0..=400.0).contains(&hz)) {
                return Err(SimError::Config(format!(
                    "rates: {s:?} = {hz} Hz must be in [0, 400] (0 = off)"
                )));
            }
            fastest = fastest.max(hz);
        }
        let j = self.jitter_ms;
        if !(j.is_finite() && j >= 0.0) || (fastest > 0.0 && 3.0 * j * 1e-3 >= 0.5 / fastest) {
            return Err(SimError::Config(format!(
                "rates: jitter_ms = {j} must be ≥ 0 and 3σ below half the fastest period"
            )));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Heartbeat,
    SystemTime,
    Attitude,
    ServoOutputRaw,
    RawImu,
    ScaledImu,
    HighresImu,
}

impl Stream {
    /// Every stream, in the order of their `as usize` index.
    pub const ALL: [Stream; 7] = [
        Stream::Heartbeat,
        Stream::SystemTime,
        Stream::Attitude,
        Stream::ServoOutputRaw,
        Stream::RawImu,
        Stream::ScaledImu,
        Stream::HighresImu,
    ];

    /// A fitted flight's timing of this stream's group (`None`: HEARTBEAT
    /// and SYSTEM_TIME, which keep their configured rates).
    pub fn timing(self, t: &TelemetryTiming) -> Option<&StreamTiming> {
        match self {
            Stream::Heartbeat | Stream::SystemTime => None,
            Stream::Attitude => Some(&t.attitude),
            Stream::ServoOutputRaw => Some(&t.pwm),
            Stream::RawImu | Stream::ScaledImu | Stream::HighresImu => Some(&t.imu),
        }
    }

    /// Whether building this message samples the IMU (at send time, no
    /// averaging, as ArduPilot's RAW_IMU does).
    pub fn samples_imu(self) -> bool {
        matches!(
            self,
            Stream::RawImu | Stream::ScaledImu | Stream::HighresImu
        )
    }
}

#[derive(Debug, Clone)]
struct Entry {
    stream: Stream,
    period: f64,
    /// σ of a send time around its schedule (s).
    jitter_s: f64,
    next_nominal: f64,
    next_send: f64,
}

/// When each stream sends next.
#[derive(Debug, Clone)]
pub struct Scheduler {
    entries: Vec<Entry>,
    rng: StdRng,
}

impl Scheduler {
    /// Streams start at random phases after `t0` (vehicle clock).
    pub fn new(rates: &StreamRates, t0: f64, rng: StdRng) -> Scheduler {
        Self::with_timing(rates, t0, rng, None)
    }

    /// Like [`Self::new`], with a fitted flight's rates and jitter for the
    /// streams that are on (`timing`; `None` is [`Self::new`], draw for draw).
    pub fn with_timing(
        rates: &StreamRates,
        t0: f64,
        mut rng: StdRng,
        timing: Option<&TelemetryTiming>,
    ) -> Scheduler {
        let mut entries = Vec::new();
        for (stream, hz) in rates.list() {
            if hz <= 0.0 {
                continue;
            }
            let fitted = timing.and_then(|t| stream.timing(t));
            let period = 1.0 / fitted.map_or(hz, |f| f.rate_hz);
            let jitter_s = fitted.map_or(rates.jitter_ms * 1e-3, |f| f.jitter * period);
            let next_nominal = t0 + rng.random_range(0.0..period);
            entries.push(Entry {
                stream,
                period,
                jitter_s,
                next_nominal,
                next_send: next_nominal,
            });
        }
        let mut s = Scheduler { entries, rng };
        for i in 0..s.entries.len() {
            s.entries[i].next_send = s.entries[i].next_nominal + s.jitter(i);
        }
        s
    }

    fn jitter(&mut self, entry: usize) -> f64 {
        let sigma = self.entries[entry].jitter_s;
        if sigma <= 0.0 {
            return 0.0;
        }
        let n: f64 = self.rng.sample(StandardNormal);
        (n * sigma).clamp(-3.0 * sigma, 3.0 * sigma)
    }

    /// Append every send due before `t_end`, in time order.
    pub fn due_before(&mut self, t_end: f64, out: &mut Vec<(f64, Stream)>) {
        let start = out.len();
        for i in 0..self.entries.len() {
            while self.entries[i].next_send < t_end {
                out.push((self.entries[i].next_send, self.entries[i].stream));
                self.entries[i].next_nominal += self.entries[i].period;
                let j = self.jitter(i);
                self.entries[i].next_send = self.entries[i].next_nominal + j;
            }
        }
        out[start..].sort_by(|a, b| a.0.total_cmp(&b.0));
    }
}

/// What the autopilot knows at a send: its estimates and outputs.
#[derive(Debug, Clone, Copy)]
pub struct Telemetry {
    /// EKF roll, pitch, yaw (rad, yaw in ±π) and body rates (rad/s).
    pub euler: Vector3<f64>,
    pub rates: Vector3<f64>,
    pub pwm: [u16; 4],
    pub armed: bool,
    pub mode: FlightMode,
    pub altitude_m: f64,
    /// Unix time (µs) at vehicle-clock zero (boot).
    pub unix_at_boot_us: u64,
}

/// Build one message sent at vehicle time `t` (s since boot). IMU streams
/// need `imu`, the sample taken at `t`.
pub fn message(stream: Stream, t: f64, tm: &Telemetry, imu: Option<&ImuSample>) -> MavMessage {
    let boot_ms = (t * 1e3).floor() as u32;
    let usec = (t * 1e6).round() as u64;
    let imu = imu.copied().unwrap_or(ImuSample {
        gyro: Vector3::zeros(),
        accel: Vector3::zeros(),
        mag: Vector3::zeros(),
    });
    // ArduPilot scales RAW_IMU like SCALED_IMU: milli-g, mrad/s, milli-gauss.
    let mg = |a: f64| to_i16(a * 1000.0 / GRAVITY);
    let mrad = |w: f64| to_i16(w * 1000.0);
    let mgauss = |m: f64| to_i16(m * 1000.0);
    match stream {
        Stream::Heartbeat => {
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
            if tm.mode.position_controlled() {
                base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
            }
            if tm.armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: tm.mode.custom_mode(),
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: base,
                system_status: if tm.armed {
                    MavState::MAV_STATE_ACTIVE
                } else {
                    MavState::MAV_STATE_STANDBY
                },
                mavlink_version: 3,
            })
        }
        Stream::SystemTime => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: tm.unix_at_boot_us + usec,
            time_boot_ms: boot_ms,
        }),
        Stream::Attitude => MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: boot_ms,
            roll: tm.euler.x as f32,
            pitch: tm.euler.y as f32,
            yaw: tm.euler.z as f32,
            rollspeed: tm.rates.x as f32,
            pitchspeed: tm.rates.y as f32,
            yawspeed: tm.rates.z as f32,
        }),
        Stream::ServoOutputRaw => MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            // u32 µs since boot: wraps after 71.6 min, as on the vehicle.
            time_usec: usec as u32,
            servo1_raw: tm.pwm[0],
            servo2_raw: tm.pwm[1],
            servo3_raw: tm.pwm[2],
            servo4_raw: tm.pwm[3],
            servo5_raw: 0,
            servo6_raw: 0,
            servo7_raw: 0,
            servo8_raw: 0,
            port: 0,
        }),
        Stream::RawImu => MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: usec,
            xacc: mg(imu.accel.x),
            yacc: mg(imu.accel.y),
            zacc: mg(imu.accel.z),
            xgyro: mrad(imu.gyro.x),
            ygyro: mrad(imu.gyro.y),
            zgyro: mrad(imu.gyro.z),
            xmag: mgauss(imu.mag.x),
            ymag: mgauss(imu.mag.y),
            zmag: mgauss(imu.mag.z),
        }),
        Stream::ScaledImu => MavMessage::SCALED_IMU(SCALED_IMU_DATA {
            time_boot_ms: boot_ms,
            xacc: mg(imu.accel.x),
            yacc: mg(imu.accel.y),
            zacc: mg(imu.accel.z),
            xgyro: mrad(imu.gyro.x),
            ygyro: mrad(imu.gyro.y),
            zgyro: mrad(imu.gyro.z),
            xmag: mgauss(imu.mag.x),
            ymag: mgauss(imu.mag.y),
            zmag: mgauss(imu.mag.z),
        }),
        Stream::HighresImu => {
            let alt = tm.altitude_m;
            let pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt).powf(5.25588);
            MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                time_usec: usec,
                xacc: imu.accel.x as f32,
                yacc: imu.accel.y as f32,
                zacc: imu.accel.z as f32,
                xgyro: imu.gyro.x as f32,
                ygyro: imu.gyro.y as f32,
                zgyro: imu.gyro.z as f32,
                xmag: imu.mag.x as f32,
                ymag: imu.mag.y as f32,
                zmag: imu.mag.z as f32,
                abs_pressure: pressure_hpa as f32,
                diff_pressure: 0.0,
                pressure_alt: alt as f32,
                temperature: 35.0,
                fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x1fff),
            })
        }
    }
}

fn to_i16(x: f64) -> i16 {
    x.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn sends(s: &mut Scheduler, until: f64) -> Vec<(f64, Stream)> {
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < until {
            t += 0.0025;
            s.due_before(t, &mut out);
        }
        out
    }

    #[test]
    fn fitted_timing_sets_the_rate_and_jitter_of_its_groups_only() {
        let fast = StreamTiming {
            rate_hz: 40.0,
            jitter: 0.1,
            drop: 0.0,
            repeat: 0.0,
        };
        let timing = TelemetryTiming {
            link: false,
            pwm: StreamTiming {
                rate_hz: 3.0,
                ..fast
            },
            attitude: fast,
            imu: fast,
        };
        let rates = StreamRates::default();
        let rng = || StdRng::seed_from_u64(9);
        let out = sends(
            &mut Scheduler::with_timing(&rates, 0.0, rng(), Some(&timing)),
            200.0,
        );
        let of = |stream: Stream| -> Vec<f64> {
            out.iter()
                .filter(|(_, s)| *s == stream)
                .map(|(t, _)| *t)
                .collect()
        };
        for (stream, hz, jitter) in [
            (Stream::ServoOutputRaw, 3.0, 0.1 / 3.0),
            (Stream::Attitude, 40.0, 0.1 / 40.0),
            (Stream::RawImu, 40.0, 0.1 / 40.0),
            (Stream::ScaledImu, 40.0, 0.1 / 40.0),
            (Stream::Heartbeat, 1.0, rates.jitter_ms * 1e-3),
        ] {
            let t = of(stream);
            assert!(
                (t.len() as f64 - 200.0 * hz).abs() <= 1.0,
                "{stream:?}: {}",
                t.len()
            );
            // Intervals spread √2 σ (a little less: clipped at 3σ).
            let dt: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            let mean = dt.iter().sum::<f64>() / dt.len() as f64;
            let sd = (dt.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / dt.len() as f64).sqrt();
            let want = 2f64.sqrt() * jitter;
            assert!(
                (sd / want - 1.0).abs() < 0.15,
                "{stream:?}: σ {sd} for {want}"
            );
        }
        // No timing: the configured rates.
        let nominal = sends(&mut Scheduler::with_timing(&rates, 0.0, rng(), None), 10.0);
        let plain = sends(&mut Scheduler::new(&rates, 0.0, rng()), 10.0);
        assert_eq!(nominal, plain);
        assert_eq!(
            nominal
                .iter()
                .filter(|(_, s)| *s == Stream::Attitude)
                .count(),
            250
        );
    }
}
