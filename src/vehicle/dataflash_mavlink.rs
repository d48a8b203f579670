//! A DataFlash log (`.bin`, or text `.log`) turned into the MAVLink an
//! ArduCopter would have sent during that flight, for `replay`: the log's
//! ATT, IMU and RCOU records (through the telemetry's own DataFlash
//! extractor, so in the same SI units and boot clock the import uses)
//! become ATTITUDE, RAW_IMU (ArduPilot's scaling: mrad/s, milli-g) and
//! SERVO_OUTPUT_RAW at the log's own times, with a HEARTBEAT every second of
//! boot time (armed while any motor output is above its minimum).
//!
//! What the log does not hold is not invented: ATTITUDE's rates are the
//! latest gyro reading (ArduPilot sends its EKF's, the bias-corrected gyro),
//! RAW_IMU's magnetometer is 0, and a record with only a gyro (or only an
//! accelerometer) repeats the other's last value. Readings that are not
//! finite were already dropped by the extractor.

use std::collections::VecDeque;
use std::io;

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, ATTITUDE_DATA, HEARTBEAT_DATA,
    RAW_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
};

use crate::logs::dataflash::{DfItem, DfSource, DfStats};
use crate::logs::dataflash_extract::{DfConfig, DfExtractor};
use crate::telemetry::observation::{Observation, Reading};

const GRAVITY: f64 = 9.80665;
/// ArduCopter's PWM output of a stopped motor (MOT_PWM_MIN defaults to 1000).
const PWM_STOPPED: f32 = 1000.0;
/// ArduCopter's custom_mode of STABILIZE: the log's mode is not used here.
const STABILIZE: u32 = 0;

fn to_i16(x: f64) -> i16 {
    x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn to_u16(x: f32) -> u16 {
    f64::from(x).round().clamp(0.0, f64::from(u16::MAX)) as u16
}

/// DataFlash records in, timestamped MAVLink messages out.
pub struct DataflashMavlink<S> {
    source: S,
    extractor: DfExtractor,
    obs: Vec<Observation>,
    queue: VecDeque<(f64, MavMessage)>,
    gyro: [f32; 3],
    accel: [f32; 3],
    armed: bool,
    next_heartbeat_s: Option<f64>,
}

impl<S: DfSource> DataflashMavlink<S> {
    pub fn new(source: S, cfg: DfConfig) -> Self {
        DataflashMavlink {
            source,
            extractor: DfExtractor::new(cfg),
            obs: Vec::new(),
            queue: VecDeque::new(),
            gyro: [0.0; 3],
            accel: [0.0; 3],
            armed: false,
            next_heartbeat_s: None,
        }
    }

    pub fn stats(&self) -> &DfStats {
        self.source.stats()
    }

    /// The next message and its boot time (s); `None` at the end of the log.
    pub fn next_message(&mut self) -> io::Result<Option<(f64, MavMessage)>> {
        while self.queue.is_empty() {
            let Some(item) = self.source.next_item()? else {
                return Ok(None);
            };
            let DfItem::Message(msg) = item else { continue };
            let Some(format) = self.source.format(msg.type_id) else {
                continue;
            };
            self.extractor.push(format, &msg, &mut self.obs);
            let obs: Vec<Observation> = self.obs.drain(..).collect();
            self.convert(&obs);
        }
        Ok(self.queue.pop_front())
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: STABILIZE,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: base,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    /// The observations of one record (an IMU record gives gyro and accel).
    fn convert(&mut self, obs: &[Observation]) {
        let Some(t) = obs.first().map(|o| o.t_s) else {
            return;
        };
        // A heartbeat each second of boot time; a clock that went back
        // (a reboot in the log) restarts the schedule.
        let next = self.next_heartbeat_s.get_or_insert(t);
        if t < *next - 2.0 {
            *next = t;
        }
        if t >= *next {
            *next = t.floor() + 1.0;
            let hb = self.heartbeat();
            self.queue.push_back((t, hb));
        }
        let ms = (t * 1e3).floor().max(0.0) as u32;
        let us = (t * 1e6).round().max(0.0) as u64;
        let mut gyro = None;
        let mut accel = None;
        for o in obs {
            match o.reading {
                Reading::Gyro(g) => gyro = Some(g),
                Reading::Accel(a) => accel = Some(a),
                Reading::Attitude([r, p, y]) => {
                    self.queue.push_back((
                        o.t_s,
                        MavMessage::ATTITUDE(ATTITUDE_DATA {
                            time_boot_ms: ms,
                            roll: r,
                            pitch: p,
                            yaw: y,
                            rollspeed: self.gyro[0],
                            pitchspeed: self.gyro[1],
                            yawspeed: self.gyro[2],
                        }),
                    ));
                }
                Reading::Pwm(c) => {
                    self.armed = c.iter().any(|&p| p > PWM_STOPPED + 0.5);
                    self.queue.push_back((
                        o.t_s,
                        MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                            time_usec: us as u32,
                            servo1_raw: to_u16(c[0]),
                            servo2_raw: to_u16(c[1]),
                            servo3_raw: to_u16(c[2]),
                            servo4_raw: to_u16(c[3]),
                            port: 0,
                            ..Default::default()
                        }),
                    ));
                }
            }
        }
        if gyro.is_some() || accel.is_some() {
            // One of the two missing from a record: the other's last value.
            let g = gyro.unwrap_or(self.gyro);
            let a = accel.unwrap_or(self.accel);
            self.gyro = g;
            self.accel = a;
            let mrad = |w: f32| to_i16(f64::from(w) * 1000.0);
            let mg = |x: f32| to_i16(f64::from(x) * 1000.0 / GRAVITY);
            self.queue.push_back((
                t,
                MavMessage::RAW_IMU(RAW_IMU_DATA {
                    time_usec: us,
                    xacc: mg(a[0]),
                    yacc: mg(a[1]),
                    zacc: mg(a[2]),
                    xgyro: mrad(g[0]),
                    ygyro: mrad(g[1]),
                    zgyro: mrad(g[2]),
                    ..Default::default()
                }),
            ));
        }
    }
}
