//! Sensor faults on the live MAVLink fields that carry a variable: the value
//! is read in SI units, faulted by [`FaultState`] (the one definition of the
//! paper's faults), and written back in the message's own units, rounded and
//! saturated as the sensor's integer field would be.
//!
//! Which fields carry what (see `variables.rs`):
//! - c1..c4: SERVO_OUTPUT_RAW servo1..4_raw (µs, port 0);
//! - roll, pitch, yaw: ATTITUDE roll/pitch/yaw (rad; yaw is unwrapped before
//!   the fault and wrapped to ±π after, so a scale or drift acts on the
//!   heading as on the series, where yaw is unwrapped);
//! - roll/pitch/yaw_rate: the first IMU's gyro, RAW_IMU and SCALED_IMU
//!   xgyro.. (mrad/s) and HIGHRES_IMU xgyro.. (rad/s). ATTITUDE rollspeed..
//!   is the EKF's output and stays healthy, as in ArduPilot SITL where a
//!   faulty IMU1 gyro (SIM_GYR1_BIAS_X) shows in RAW_IMU and not in ATTITUDE;
//! - ax, ay, az: the same IMU's accelerometer, RAW_IMU and SCALED_IMU xacc..
//!   (milli-g) and HIGHRES_IMU xacc.. (m/s²).
//!
//! The angular accelerations are derived by the receiver from the rates: a
//! fault on one has no sensor to live in and is refused (fault the rate).

use std::f64::consts::PI;

use mavlink::dialects::ardupilotmega::MavMessage;

use crate::faults::{FaultError, FaultSpec, FaultState};
use crate::variables::{Var, N_VARS};

const MG_TO_MS2: f64 = 9.80665 / 1000.0;
const MRAD_TO_RAD: f64 = 1e-3;

#[derive(Debug, thiserror::Error)]
pub enum FieldFaultError {
    #[error("fault {spec}: {var} is derived from {from} by the receiver, no sensor reads it; fault {from} instead")]
    Derived { spec: String, var: Var, from: Var },
    #[error("fault {spec}: needs std({var}) of a healthy flight: {why}")]
    NoStd { spec: String, var: Var, why: String },
    #[error(transparent)]
    Fault(#[from] FaultError),
}

/// Refuse what cannot be injected into telemetry, before any work is done.
pub fn check_specs(specs: &[FaultSpec]) -> Result<(), FieldFaultError> {
    for spec in specs {
        spec.validate()?;
        if let Some(from) = spec.var.derived_from() {
            return Err(FieldFaultError::Derived {
                spec: spec.to_string(),
                var: spec.var,
                from,
            });
        }
    }
    Ok(())
}

/// Whether any of the faults needs the variables' std (bias, drift, lock).
pub fn needs_std(specs: &[FaultSpec]) -> bool {
    specs.iter().any(|s| s.uses_std())
}

/// Keeps a wrapped angle continuous.
#[derive(Debug, Clone, Default)]
struct Unwrapper {
    last_raw: Option<f64>,
    unwrapped: f64,
}

impl Unwrapper {
    fn unwrap(&mut self, raw: f64) -> f64 {
        self.unwrapped = match self.last_raw {
            None => raw,
            Some(last) => self.unwrapped + wrap(raw - last),
        };
        self.last_raw = Some(raw);
        self.unwrapped
    }
}

/// An angle in (-π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

#[derive(Debug, Clone)]
struct LiveFault {
    state: FaultState,
    yaw: Unwrapper,
}

/// The faults of one run, applied message by message in time order.
#[derive(Debug, Clone, Default)]
pub struct FieldFaults {
    faults: Vec<LiveFault>,
}

impl FieldFaults {
    /// `std`: each variable's std over a healthy flight (needed by bias,
    /// drift and lock; see [`needs_std`]); `tick_hz`: the receiver's tick,
    /// which the drift's "0.01 per tick" refers to.
    pub fn new(
        specs: &[FaultSpec],
        std: Option<&[f32; N_VARS]>,
        tick_hz: f64,
    ) -> Result<FieldFaults, FieldFaultError> {
        check_specs(specs)?;
        let mut faults = Vec::with_capacity(specs.len());
        for spec in specs {
            let s = match (spec.uses_std(), std) {
                (false, _) => 0.0,
                (true, Some(std)) => std[spec.var.index()],
                (true, None) => {
                    return Err(FieldFaultError::NoStd {
                        spec: spec.to_string(),
                        var: spec.var,
                        why: "none was given".into(),
                    })
                }
            };
            if spec.uses_std() && !(s.is_finite() && s > 0.0) {
                return Err(FieldFaultError::NoStd {
                    spec: spec.to_string(),
                    var: spec.var,
                    why: format!("it is {s}, the variable never changed"),
                });
            }
            faults.push(LiveFault {
                state: FaultState::new(spec.clone(), s, tick_hz)?,
                yaw: Unwrapper::default(),
            });
        }
        Ok(FieldFaults { faults })
    }

    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    pub fn specs(&self) -> impl Iterator<Item = &FaultSpec> {
        self.faults.iter().map(|f| f.state.spec())
    }

    /// Pass one message at fault-clock time `t_s` (the clock of the specs'
    /// onsets). Every fault sees every message that carries its variable,
    /// active or not (a lock at the last value needs the healthy ones).
    /// Returns true when an active fault rewrote a field.
    pub fn apply(&mut self, t_s: f64, msg: &mut MavMessage) -> bool {
        let mut changed = false;
        for f in &mut self.faults {
            let active = f.state.spec().is_active(t_s);
            changed |= apply_one(f, t_s, msg) && active;
        }
        changed
    }
}

/// Whether `msg` carries `var` (the fields above).
pub fn carries(var: Var, msg: &MavMessage) -> bool {
    use MavMessage::*;
    match var {
        Var::C1 | Var::C2 | Var::C3 | Var::C4 => {
            matches!(msg, SERVO_OUTPUT_RAW(m) if m.port == 0)
        }
        Var::Roll | Var::Pitch | Var::Yaw => matches!(msg, ATTITUDE(_)),
        Var::RollRate | Var::PitchRate | Var::YawRate | Var::Ax | Var::Ay | Var::Az => {
            matches!(msg, RAW_IMU(_) | SCALED_IMU(_) | HIGHRES_IMU(_))
        }
        Var::RollAcc | Var::PitchAcc | Var::YawAcc => false,
    }
}

fn on_f32(s: &mut FaultState, t: f64, v: &mut f32) {
    *v = s.apply(t, *v);
}

fn on_i16(s: &mut FaultState, t: f64, v: &mut i16, unit: f64) {
    let y = s.apply(t, (f64::from(*v) * unit) as f32);
    *v = (f64::from(y) / unit)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
}

/// RAW_IMU's and SCALED_IMU's fields (mrad/s, milli-g) of the IMU variable `v`.
fn on_imu_i16(s: &mut FaultState, t: f64, v: Var, gyro: [&mut i16; 3], acc: [&mut i16; 3]) {
    let [gx, gy, gz] = gyro;
    let [ax, ay, az] = acc;
    match v {
        Var::RollRate => on_i16(s, t, gx, MRAD_TO_RAD),
        Var::PitchRate => on_i16(s, t, gy, MRAD_TO_RAD),
        Var::YawRate => on_i16(s, t, gz, MRAD_TO_RAD),
        Var::Ax => on_i16(s, t, ax, MG_TO_MS2),
        Var::Ay => on_i16(s, t, ay, MG_TO_MS2),
        _ => on_i16(s, t, az, MG_TO_MS2),
    }
}

fn on_u16(s: &mut FaultState, t: f64, v: &mut u16) {
    let y = s.apply(t, f32::from(*v));
    *v = f64::from(y).round().clamp(0.0, f64::from(u16::MAX)) as u16;
}

/// Returns whether the message carried the fault's variable.
fn apply_one(f: &mut LiveFault, t: f64, msg: &mut MavMessage) -> bool {
    use MavMessage::*;
    let var = f.state.spec().var;
    if !carries(var, msg) {
        return false;
    }
    let s = &mut f.state;
    match (var, msg) {
        (Var::C1, SERVO_OUTPUT_RAW(m)) => on_u16(s, t, &mut m.servo1_raw),
        (Var::C2, SERVO_OUTPUT_RAW(m)) => on_u16(s, t, &mut m.servo2_raw),
        (Var::C3, SERVO_OUTPUT_RAW(m)) => on_u16(s, t, &mut m.servo3_raw),
        (Var::C4, SERVO_OUTPUT_RAW(m)) => on_u16(s, t, &mut m.servo4_raw),
        (Var::Roll, ATTITUDE(m)) => on_f32(s, t, &mut m.roll),
        (Var::Pitch, ATTITUDE(m)) => on_f32(s, t, &mut m.pitch),
        (Var::Yaw, ATTITUDE(m)) => {
            let x = f.yaw.unwrap(f64::from(m.yaw));
            let y = s.apply(t, x as f32);
            m.yaw = wrap(f64::from(y)) as f32;
        }
        (v, RAW_IMU(m)) => {
            let gyro = [&mut m.xgyro, &mut m.ygyro, &mut m.zgyro];
            on_imu_i16(s, t, v, gyro, [&mut m.xacc, &mut m.yacc, &mut m.zacc]);
        }
        (v, SCALED_IMU(m)) => {
            let gyro = [&mut m.xgyro, &mut m.ygyro, &mut m.zgyro];
            on_imu_i16(s, t, v, gyro, [&mut m.xacc, &mut m.yacc, &mut m.zacc]);
        }
        (v, HIGHRES_IMU(m)) => match v {
            Var::RollRate => on_f32(s, t, &mut m.xgyro),
            Var::PitchRate => on_f32(s, t, &mut m.ygyro),
            Var::YawRate => on_f32(s, t, &mut m.zgyro),
            Var::Ax => on_f32(s, t, &mut m.xacc),
            Var::Ay => on_f32(s, t, &mut m.yacc),
            _ => on_f32(s, t, &mut m.zacc),
        },
        // `carries` admitted nothing else.
        _ => return false,
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::FaultClass;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, RAW_IMU_DATA, SERVO_OUTPUT_RAW_DATA};

    fn spec(s: &str) -> FaultSpec {
        s.parse().unwrap()
    }

    fn std_all(v: f32) -> [f32; N_VARS] {
        [v; N_VARS]
    }

    fn raw_imu(xgyro: i16, zacc: i16) -> MavMessage {
        MavMessage::RAW_IMU(RAW_IMU_DATA {
            xgyro,
            zacc,
            ..Default::default()
        })
    }

    #[test]
    fn derived_variables_are_refused_with_the_rate_named() {
        let e = FieldFaults::new(&[spec("roll_acc:bias@5")], Some(&std_all(1.0)), 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("roll_acc is derived from roll_rate"), "{e}");
        assert!(e.contains("fault roll_rate instead"), "{e}");
    }

    #[test]
    fn faults_needing_std_want_one() {
        let e = FieldFaults::new(&[spec("ax:bias@5")], None, 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs std(ax)"), "{e}");
        let e = FieldFaults::new(&[spec("ax:bias@5")], Some(&std_all(0.0)), 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("never changed"), "{e}");
        // Damage and scale need none.
        FieldFaults::new(&[spec("ax:damage@5"), spec("c1:scale@1")], None, 10.0).unwrap();
    }

    #[test]
    fn a_gyro_bias_is_added_in_rad_per_s_and_written_in_mrad_per_s() {
        let mut std = std_all(0.0);
        std[Var::RollRate.index()] = 0.25;
        let mut f = FieldFaults::new(&[spec("roll_rate:bias@10+5")], Some(&std), 10.0).unwrap();
        let mut before = raw_imu(100, -1000);
        assert!(!f.apply(9.9, &mut before));
        assert_eq!(before, raw_imu(100, -1000));
        let mut during = raw_imu(100, -1000);
        assert!(f.apply(12.0, &mut during));
        // 0.1 rad/s + 0.25 rad/s = 350 mrad/s; the accelerometer untouched.
        assert_eq!(during, raw_imu(350, -1000));
        let mut after = raw_imu(100, -1000);
        assert!(!f.apply(15.0, &mut after));
        assert_eq!(after, raw_imu(100, -1000));
    }

    #[test]
    fn accelerometer_faults_work_in_m_per_s2_and_saturate_like_the_field() {
        let mut f = FieldFaults::new(&[spec("az:scale@0")], None, 10.0).unwrap();
        let mut m = raw_imu(0, -1000);
        assert!(f.apply(1.0, &mut m));
        // -1 g × 1.2 = -1200 milli-g.
        assert_eq!(m, raw_imu(0, -1200));
        let mut std = std_all(0.0);
        std[Var::Az.index()] = 400.0;
        let mut f = FieldFaults::new(&[spec("az:bias@0")], Some(&std), 10.0).unwrap();
        let mut m = raw_imu(0, 30_000);
        f.apply(1.0, &mut m);
        assert_eq!(m, raw_imu(0, i16::MAX));
        let _ = FaultClass::Bias;
    }

    #[test]
    fn pwm_damage_writes_zero_on_port_0_only() {
        let mut f = FieldFaults::new(&[spec("c3:damage@0")], None, 10.0).unwrap();
        let servo = |port: u8| {
            MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                servo1_raw: 1500,
                servo3_raw: 1600,
                port,
                ..Default::default()
            })
        };
        let mut m = servo(0);
        assert!(f.apply(1.0, &mut m));
        match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => assert_eq!((s.servo1_raw, s.servo3_raw), (1500, 0)),
            _ => unreachable!(),
        }
        let mut aux = servo(1);
        assert!(!f.apply(1.0, &mut aux));
        assert_eq!(aux, servo(1));
    }

    #[test]
    fn yaw_is_faulted_unwrapped_and_sent_wrapped() {
        // Heading crossing ±π while scaled: on the unwrapped heading, 3.2 rad
        // × 1.2 = 3.84 rad, sent as 3.84 - 2π.
        let mut f = FieldFaults::new(&[spec("yaw:scale@10")], None, 10.0).unwrap();
        let att = |yaw: f32| {
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                yaw,
                ..Default::default()
            })
        };
        for (t, y) in [(0.0, 3.0), (5.0, 3.1)] {
            let mut m = att(y);
            f.apply(t, &mut m);
        }
        let mut m = att((3.2 - 2.0 * PI) as f32);
        assert!(f.apply(10.0, &mut m));
        match m {
            MavMessage::ATTITUDE(a) => {
                let expect = wrap(3.2 * 1.2) as f32;
                assert!((a.yaw - expect).abs() < 1e-5, "{} vs {expect}", a.yaw);
            }
            _ => unreachable!(),
        }
    }

    #[test]
    fn a_frozen_gyro_repeats_its_last_healthy_value_on_every_imu_message() {
        let mut f = FieldFaults::new(&[spec("roll_rate:lock_last@2")], None, 10.0).unwrap();
        let mut m = raw_imu(42, 0);
        f.apply(1.9, &mut m);
        for (t, x) in [(2.0, 100), (3.0, -77)] {
            let mut m = raw_imu(x, 0);
            assert!(f.apply(t, &mut m));
            assert_eq!(m, raw_imu(42, 0));
        }
    }

    #[test]
    fn wrap_keeps_angles_in_the_half_open_interval() {
        for a in [-7.0, -PI, -1.0, 0.0, PI, 4.0, 10.0] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
