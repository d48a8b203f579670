//! The 16 variables of the paper's Table 2, defined once.
//!
//! Every part of uavdiag (extraction, simulator, fault injection, datasets,
//! the model's node order, the weights file, the messages it sends) indexes
//! samples through [`Var`], so the order below *is* the node order of the
//! association graph and of the network's input.

use std::fmt;
use std::str::FromStr;

/// Number of variables (graph nodes).
pub const N_VARS: usize = 16;

/// One resampled instant of the 16 variables, in SI units (see [`VarInfo::unit`]).
pub type Sample = [f32; N_VARS];

/// A variable (graph node), in the order of the paper's Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(usize)]
pub enum Var {
    C1 = 0,
    C2,
    C3,
    C4,
    Roll,
    Pitch,
    Yaw,
    RollRate,
    PitchRate,
    YawRate,
    RollAcc,
    PitchAcc,
    YawAcc,
    Ax,
    Ay,
    Az,
}

/// Where a variable comes from and what it means.
#[derive(Debug, Clone, Copy)]
pub struct VarInfo {
    pub var: Var,
    /// Short, stable name used in files, CLI flags and MAVLink messages.
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    /// Source in live MAVLink telemetry.
    pub mavlink: &'static str,
    /// Source in ArduPilot DataFlash logs.
    pub dataflash: &'static str,
    /// True when it is computed from other variables rather than measured.
    pub derived: bool,
}

macro_rules! var_info {
    ($v:ident, $n:literal, $u:literal, $d:literal, $m:literal, $f:literal, $der:literal) => {
        VarInfo {
            var: Var::$v,
            name: $n,
            unit: $u,
            description: $d,
            mavlink: $m,
            dataflash: $f,
            derived: $der,
        }
    };
}

/// The table itself, indexed by `Var as usize`.
pub const VARIABLES: [VarInfo; N_VARS] = [
    var_info!(
        C1,
        "c1",
        "us",
        "motor 1 PWM output",
        "SERVO_OUTPUT_RAW.servo1_raw (port 0)",
        "RCOU.C1 (3.3: Ch1; 3.1: Chan1)",
        false
    ),
    var_info!(
        C2,
        "c2",
        "us",
        "motor 2 PWM output",
        "SERVO_OUTPUT_RAW.servo2_raw (port 0)",
        "RCOU.C2 (3.3: Ch2; 3.1: Chan2)",
        false
    ),
    var_info!(
        C3,
        "c3",
        "us",
        "motor 3 PWM output",
        "SERVO_OUTPUT_RAW.servo3_raw (port 0)",
        "RCOU.C3 (3.3: Ch3; 3.1: Chan3)",
        false
    ),
    var_info!(
        C4,
        "c4",
        "us",
        "motor 4 PWM output",
        "SERVO_OUTPUT_RAW.servo4_raw (port 0)",
        "RCOU.C4 (3.3: Ch4; 3.1: Chan4)",
        false
    ),
    var_info!(
        Roll,
        "roll",
        "rad",
        "roll angle (EKF)",
        "ATTITUDE.roll",
        "ATT.Roll (deg)",
        false
    ),
    var_info!(
        Pitch,
        "pitch",
        "rad",
        "pitch angle (EKF)",
        "ATTITUDE.pitch",
        "ATT.Pitch (deg)",
        false
    ),
    var_info!(
        Yaw,
        "yaw",
        "rad",
        "yaw angle (EKF), unwrapped",
        "ATTITUDE.yaw",
        "ATT.Yaw (deg)",
        false
    ),
    var_info!(
        RollRate,
        "roll_rate",
        "rad/s",
        "body roll rate p (raw gyro)",
        "RAW_IMU.xgyro (mrad/s); SCALED_IMU/2, HIGHRES_IMU, ATTITUDE.rollspeed as options",
        "IMU.GyrX (or RATE.R, deg/s)",
        false
    ),
    var_info!(
        PitchRate,
        "pitch_rate",
        "rad/s",
        "body pitch rate q (raw gyro)",
        "RAW_IMU.ygyro (mrad/s); SCALED_IMU/2, HIGHRES_IMU, ATTITUDE.pitchspeed as options",
        "IMU.GyrY (or RATE.P, deg/s)",
        false
    ),
    var_info!(
        YawRate,
        "yaw_rate",
        "rad/s",
        "body yaw rate r (raw gyro)",
        "RAW_IMU.zgyro (mrad/s); SCALED_IMU/2, HIGHRES_IMU, ATTITUDE.yawspeed as options",
        "IMU.GyrZ (or RATE.Y, deg/s)",
        false
    ),
    var_info!(
        RollAcc,
        "roll_acc",
        "rad/s^2",
        "roll angular acceleration",
        "derived: d(roll_rate)/dt",
        "derived: d(GyrX)/dt",
        true
    ),
    var_info!(
        PitchAcc,
        "pitch_acc",
        "rad/s^2",
        "pitch angular acceleration",
        "derived: d(pitch_rate)/dt",
        "derived: d(GyrY)/dt",
        true
    ),
    var_info!(
        YawAcc,
        "yaw_acc",
        "rad/s^2",
        "yaw angular acceleration",
        "derived: d(yaw_rate)/dt",
        "derived: d(GyrZ)/dt",
        true
    ),
    var_info!(
        Ax,
        "ax",
        "m/s^2",
        "body x specific force (accelerometer)",
        "RAW_IMU.xacc (milli-g) of the gyro's IMU",
        "IMU.AccX",
        false
    ),
    var_info!(
        Ay,
        "ay",
        "m/s^2",
        "body y specific force (accelerometer)",
        "RAW_IMU.yacc (milli-g) of the gyro's IMU",
        "IMU.AccY",
        false
    ),
    var_info!(
        Az,
        "az",
        "m/s^2",
        "body z specific force (accelerometer)",
        "RAW_IMU.zacc (milli-g) of the gyro's IMU",
        "IMU.AccZ",
        false
    ),
];

impl Var {
    /// All variables in node order.
    pub const ALL: [Var; N_VARS] = [
        Var::C1,
        Var::C2,
        Var::C3,
        Var::C4,
        Var::Roll,
        Var::Pitch,
        Var::Yaw,
        Var::RollRate,
        Var::PitchRate,
        Var::YawRate,
        Var::RollAcc,
        Var::PitchAcc,
        Var::YawAcc,
        Var::Ax,
        Var::Ay,
        Var::Az,
    ];

    pub const fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> Option<Var> {
        Var::ALL.get(i).copied()
    }

    pub const fn info(self) -> &'static VarInfo {
        &VARIABLES[self as usize]
    }

    pub const fn name(self) -> &'static str {
        self.info().name
    }

    /// c1..c4.
    pub const fn is_motor(self) -> bool {
        matches!(self, Var::C1 | Var::C2 | Var::C3 | Var::C4)
    }

    /// The measured rate a derived angular acceleration comes from.
    pub fn derived_from(self) -> Option<Var> {
        match self {
            Var::RollAcc => Some(Var::RollRate),
            Var::PitchAcc => Some(Var::PitchRate),
            Var::YawAcc => Some(Var::YawRate),
            _ => None,
        }
    }
}

/// The variable names in node order (what weights files record).
pub fn names() -> Vec<&'static str> {
    VARIABLES.iter().map(|v| v.name).collect()
}

impl fmt::Display for Var {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("unknown variable '{0}' (expected one of: c1..c4, roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate, roll_acc, pitch_acc, yaw_acc, ax, ay, az)")]
pub struct UnknownVar(pub String);

impl FromStr for Var {
    type Err = UnknownVar;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim().to_ascii_lowercase();
        VARIABLES
            .iter()
            .find(|v| v.name == s)
            .map(|v| v.var)
            .ok_or(UnknownVar(s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_in_node_order_and_names_round_trip() {
        for (i, info) in VARIABLES.iter().enumerate() {
            assert_eq!(info.var.index(), i, "VARIABLES[{i}] is {:?}", info.var);
            assert_eq!(Var::ALL[i], info.var);
            assert_eq!(info.name.parse::<Var>().unwrap(), info.var);
        }
        assert!("gyro".parse::<Var>().is_err());
    }

    #[test]
    fn only_angular_accelerations_are_derived() {
        let derived: Vec<_> = Var::ALL.iter().filter(|v| v.info().derived).collect();
        assert_eq!(derived, [&Var::RollAcc, &Var::PitchAcc, &Var::YawAcc]);
        for v in derived {
            assert!(v.derived_from().is_some());
        }
    }
}
