//! What each ArduCopter generation calls the DataFlash messages and columns
//! the import reads: one table, so a new generation is a new row here and
//! nothing else. Each entry was read from the FMT records of real logs
//! (shared/data/real) or from ArduPilot's log structure of that release.
//!
//! | what | 3.1 | 3.3-dev | 3.3 | 3.4 – 4.0 | 4.1 and later |
//! |---|---|---|---|---|---|
//! | time | `TimeMS` | `TimeMS` | `TimeUS` | `TimeUS` | `TimeUS` |
//! | ATT | `Roll,Pitch,Yaw` | same | same | same | same |
//! | IMU | `IMU`, `IMU2` | `IMU`..`IMU3` | `IMU`..`IMU3` | `IMU`..`IMU3` | `IMU` with instance `I` |
//! | gyro, accel | `GyrX..`, `AccX..` | same | same | same | same |
//! | RCOU | `Chan1..Chan8` | `Ch1..Ch12` | `Ch1..Ch12` | `C1..C14` | `C1..C14` |
//! | RATE | none | `R,P,Y` | `R,P,Y` | `R,P,Y` | `R,P,Y` |
//!
//! (3.2 is not in the real logs; its names are one of its neighbours'.)
//!
//! Copter 3.0 and older logged ATT and IMU without a time column and motor
//! outputs as MOT: such a log has nothing to put on a clock and is refused
//! by name (the format's columns are in the report).

use super::dataflash::DfFormat;

/// Time columns, newest first (TimeUS from 3.3), and their factor to seconds.
pub const TIME: [(&str, f64); 2] = [("TimeUS", 1e-6), ("TimeMS", 1e-3)];

/// The attitude estimate (degrees); the same names in every generation.
pub const ATT: &str = "ATT";
pub const ATT_ANGLES: &[[&str; 3]] = &[["Roll", "Pitch", "Yaw"]];

/// Motor outputs 1..4 (µs): one name set per generation, newest first.
pub const RCOU: &str = "RCOU";
pub const RCOU_MOTORS: &[[&str; 4]] = &[
    // Copter 3.4 and later: C1..C14.
    ["C1", "C2", "C3", "C4"],
    // Copter 3.3-dev and 3.3: Ch1..Ch12 (log171: Ch1..Ch4 only).
    ["Ch1", "Ch2", "Ch3", "Ch4"],
    // Copter 3.1: Chan1..Chan8.
    ["Chan1", "Chan2", "Chan3", "Chan4"],
];

/// IMU messages and the instance each one is when its format has no
/// instance column (before 4.1 every instance had its own message).
pub const IMU_MESSAGES: [(&str, u8); 3] = [("IMU", 0), ("IMU2", 1), ("IMU3", 2)];
/// The instance column of 4.1 and later (one IMU message for all).
pub const IMU_INSTANCE: &str = "I";
/// Gyro (rad/s) and accelerometer (m/s²) of an IMU message, 3.1 and later.
pub const IMU_GYRO: &[[&str; 3]] = &[["GyrX", "GyrY", "GyrZ"]];
pub const IMU_ACCEL: &[[&str; 3]] = &[["AccX", "AccY", "AccZ"]];

/// The attitude controller's body rates (deg/s), 3.3-dev and later.
pub const RATE: &str = "RATE";
pub const RATE_RATES: &[[&str; 3]] = &[["R", "P", "Y"]];

/// Arming: EV records (every generation; `Id` 10 armed, 11 disarmed) and,
/// from 4.0, ARM records (`ArmState` 1 or 0).
pub const EV: &str = "EV";
pub const EV_ID: &str = "Id";
pub const EV_ARMED: f64 = 10.0;
pub const EV_DISARMED: f64 = 11.0;
pub const ARM: &str = "ARM";
pub const ARM_STATE: &str = "ArmState";

/// The time column of a format: its index and the factor to seconds.
pub fn time_column(format: &DfFormat) -> Option<(usize, f64)> {
    TIME.iter()
        .find_map(|&(name, to_s)| format.column(name).map(|c| (c, to_s)))
}

/// The columns of the first name set of `table` that `format` has.
pub fn find<const N: usize>(format: &DfFormat, table: &[[&str; N]]) -> Option<[usize; N]> {
    table.iter().find_map(|set| {
        let found: Option<Vec<usize>> = set.iter().map(|n| format.column(n)).collect();
        found.and_then(|v| v.try_into().ok())
    })
}

/// The instance an IMU message without an instance column is, by its name;
/// `None` for a message that is no IMU.
pub fn imu_instance_of(name: &str) -> Option<u8> {
    IMU_MESSAGES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, i)| i)
}

/// The name sets of `table` for a message: "C1..C4, Ch1..Ch4 or Chan1..Chan4".
pub fn describe<const N: usize>(table: &[[&str; N]]) -> String {
    let sets: Vec<String> = table
        .iter()
        .map(|s| match s.as_slice() {
            [] => String::new(),
            [one] => one.to_string(),
            [first, .., last] => format!("{first}..{last}"),
        })
        .collect();
    match sets.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        _ => sets.join(""),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rcou(columns: &str) -> DfFormat {
        let n = columns.split(',').count();
        let format = format!("I{}", "h".repeat(n - 1));
        DfFormat::new(134, 3 + 4 + 2 * (n - 1), "RCOU", &format, columns)
    }

    #[test]
    fn every_generation_of_rcou_names_finds_motors_1_to_4() {
        // The FMT rows of real logs: 3.4 (forum_log_0038), 3.3-dev (Erle PXF
        // 218, and log171 with four channels only), 3.1 (joeydouglas).
        let c14: Vec<String> = (1..=14).map(|i| format!("C{i}")).collect();
        let new = rcou(&format!("TimeUS,{}", c14.join(",")));
        assert_eq!(find(&new, RCOU_MOTORS), Some([1, 2, 3, 4]));
        let ch12: Vec<String> = (1..=12).map(|i| format!("Ch{i}")).collect();
        let dev = rcou(&format!("TimeMS,{}", ch12.join(",")));
        assert!(dev.decodable);
        assert_eq!(find(&dev, RCOU_MOTORS), Some([1, 2, 3, 4]));
        assert_eq!(
            find(&rcou("TimeMS,Ch1,Ch2,Ch3,Ch4"), RCOU_MOTORS),
            Some([1, 2, 3, 4])
        );
        let old = rcou("TimeMS,Chan1,Chan2,Chan3,Chan4,Chan5,Chan6,Chan7,Chan8");
        assert_eq!(find(&old, RCOU_MOTORS), Some([1, 2, 3, 4]));
        // Columns out of order are found where they are.
        let shuffled = rcou("TimeUS,C4,C3,C2,C1");
        assert_eq!(find(&shuffled, RCOU_MOTORS), Some([4, 3, 2, 1]));
    }

    #[test]
    fn a_name_set_is_taken_whole_or_not_at_all() {
        // C1..C3 with Ch4 is no generation's layout.
        assert_eq!(find(&rcou("TimeUS,C1,C2,C3,Ch4"), RCOU_MOTORS), None);
        assert_eq!(find(&rcou("TimeUS,C1,C2,C3"), RCOU_MOTORS), None);
        assert_eq!(find(&rcou("TimeUS,Mot1,Mot2,Mot3,Mot4"), RCOU_MOTORS), None);
    }

    #[test]
    fn time_columns_of_either_generation() {
        let us = DfFormat::new(1, 19, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw");
        let ms = DfFormat::new(1, 15, "ATT", "IccC", "TimeMS,Roll,Pitch,Yaw");
        // Copter 3.0: no time column at all.
        let none = DfFormat::new(
            1,
            17,
            "ATT",
            "cccccCC",
            "RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw",
        );
        assert_eq!(time_column(&us), Some((0, 1e-6)));
        assert_eq!(time_column(&ms), Some((0, 1e-3)));
        assert_eq!(time_column(&none), None);
        assert_eq!(find(&none, ATT_ANGLES), Some([1, 3, 5]));
    }

    #[test]
    fn imu_instances_by_message_name() {
        assert_eq!(imu_instance_of("IMU"), Some(0));
        assert_eq!(imu_instance_of("IMU2"), Some(1));
        assert_eq!(imu_instance_of("IMU3"), Some(2));
        assert_eq!(imu_instance_of("IMT"), None);
    }

    #[test]
    fn descriptions_list_every_name_set() {
        assert_eq!(describe(RCOU_MOTORS), "C1..C4, Ch1..Ch4 or Chan1..Chan4");
        assert_eq!(describe(IMU_GYRO), "GyrX..GyrZ");
    }
}
