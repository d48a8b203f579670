//! Where the body rates (and, with them, the accelerations) are read from:
//! [`ImuSource`], one MAVLink message, and [`GyroSource`], the setting
//! (`telemetry.gyro_source`, `--gyro-source`, `--gyro`): one fixed source, or
//! `auto`, which picks among those that arrive (`imu_choice`).

use std::fmt;
use std::str::FromStr;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;

/// One message the body rates come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImuSource {
    /// RAW_IMU (ArduPilot: first IMU, mrad/s and milli-g).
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

    /// The MAVLink id of [`Self::gyro_message`].
    pub fn gyro_message_id(self) -> u32 {
        id_of(self.gyro_message())
    }

    /// The MAVLink id of [`Self::accel_message`]: the IMU message to stream.
    pub fn accel_message_id(self) -> u32 {
        id_of(self.accel_message())
    }

    /// The source whose accelerations `message_id` carries, if any (ATTITUDE
    /// carries none: it is no IMU message).
    pub fn of_accel_message_id(message_id: u32) -> Option<ImuSource> {
        ImuSource::ALL
            .into_iter()
            .find(|s| *s != ImuSource::Attitude && s.accel_message_id() == message_id)
    }
}

fn id_of(name: &str) -> u32 {
    MavMessage::message_id_from_name(name)
        .unwrap_or_else(|| unreachable!("{name} is a message of the dialect"))
}

impl fmt::Display for ImuSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, thiserror::Error)]
#[error("unknown IMU source '{0}' (expected auto, raw-imu, scaled-imu, scaled-imu2, scaled-imu3, highres-imu or attitude)")]
pub struct UnknownImuSource(String);

/// `raw-imu`, `RAW_IMU`, `raw_imu`: any case, dashes or underscores.
fn normalized(s: &str) -> String {
    s.trim().to_ascii_lowercase().replace('_', "-")
}

impl FromStr for ImuSource {
    type Err = UnknownImuSource;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = normalized(s);
        ImuSource::ALL
            .into_iter()
            .find(|src| src.name() == s)
            .ok_or(UnknownImuSource(s))
    }
}

/// The `gyro_source` setting: one fixed source, or `auto` (the default),
/// which reads RAW_IMU when it arrives, else whichever of SCALED_IMU,
/// SCALED_IMU2, SCALED_IMU3 and HIGHRES_IMU streams (`imu_choice`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GyroSource {
    #[default]
    Auto,
    Fixed(ImuSource),
}

impl GyroSource {
    /// The CLI/config name: `auto` or the fixed source's.
    pub fn name(self) -> &'static str {
        match self {
            GyroSource::Auto => "auto",
            GyroSource::Fixed(s) => s.name(),
        }
    }

    /// The source asked for first: the fixed one; RAW_IMU for `auto`, the
    /// raw gyro that sees a faulty gyro (ARCHITECTURE.md).
    pub fn first_choice(self) -> ImuSource {
        match self {
            GyroSource::Auto => ImuSource::RawImu,
            GyroSource::Fixed(s) => s,
        }
    }
}

impl From<ImuSource> for GyroSource {
    fn from(s: ImuSource) -> Self {
        GyroSource::Fixed(s)
    }
}

impl fmt::Display for GyroSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for GyroSource {
    type Err = UnknownImuSource;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if normalized(s) == "auto" {
            return Ok(GyroSource::Auto);
        }
        s.parse().map(GyroSource::Fixed)
    }
}

/// As its name (`auto`, `raw-imu`, ...), like [`ImuSource`].
impl serde::Serialize for GyroSource {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for GyroSource {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_parse_from_their_names() {
        for s in ImuSource::ALL {
            assert_eq!(s.name().parse::<ImuSource>().unwrap(), s);
            assert_eq!(s.name().parse::<GyroSource>().unwrap(), s.into());
        }
        assert_eq!(
            "SCALED_IMU2".parse::<ImuSource>().unwrap(),
            ImuSource::ScaledImu2
        );
        assert_eq!(" Auto ".parse::<GyroSource>().unwrap(), GyroSource::Auto);
        assert!("auto".parse::<ImuSource>().is_err(), "auto is no message");
        let e = "gyro".parse::<GyroSource>().unwrap_err().to_string();
        assert!(e.contains("'gyro'") && e.contains("auto"), "{e}");
    }

    #[test]
    fn auto_is_the_default_and_asks_for_raw_imu_first() {
        assert_eq!(GyroSource::default(), GyroSource::Auto);
        assert_eq!(GyroSource::Auto.first_choice(), ImuSource::RawImu);
        assert_eq!(
            GyroSource::Fixed(ImuSource::HighresImu).first_choice(),
            ImuSource::HighresImu
        );
    }

    #[test]
    fn message_ids_map_both_ways() {
        assert_eq!(ImuSource::RawImu.accel_message_id(), 27);
        assert_eq!(ImuSource::Attitude.accel_message_id(), 27);
        assert_eq!(ImuSource::Attitude.gyro_message_id(), 30);
        assert_eq!(ImuSource::ScaledImu3.gyro_message_id(), 129);
        assert_eq!(
            ImuSource::of_accel_message_id(26),
            Some(ImuSource::ScaledImu)
        );
        assert_eq!(
            ImuSource::of_accel_message_id(105),
            Some(ImuSource::HighresImu)
        );
        assert_eq!(ImuSource::of_accel_message_id(27), Some(ImuSource::RawImu));
        assert_eq!(ImuSource::of_accel_message_id(30), None, "ATTITUDE");
    }
}
