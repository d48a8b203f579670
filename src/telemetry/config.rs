//! `[telemetry]` of the configuration: what is read from the autopilot and
//! how it is resampled.

use serde::{Deserialize, Serialize};

use super::extract::ExtractConfig;
pub use super::imu_source::{GyroSource, ImuSource};
use super::resample::ResampleConfig;

/// `telemetry.gyro_source` in the file: `auto` or the source's name with
/// underscores (`raw_imu`), as the shipped config writes it; dashes
/// (`raw-imu`, the CLI form of `uavdiag inspect`) are accepted too.
mod gyro_source_name {
    use super::GyroSource;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(src: &GyroSource, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&src.name().replace('-', "_"))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<GyroSource, D::Error> {
        GyroSource::deserialize(d)
    }
}

/// `[telemetry]`: what is read from the autopilot and how it is resampled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryConfig {
    /// Source of the body rates (and accelerations): `auto` or one message;
    /// the telemetry's own type, so the extractor and the stream requests
    /// cannot disagree.
    #[serde(with = "gyro_source_name")]
    pub gyro_source: GyroSource,
    /// The model's tick on the vehicle clock, Hz (the weights were trained at one rate).
    pub rate_hz: f64,
    /// Ask the autopilot for the streams (MAV_CMD_SET_MESSAGE_INTERVAL).
    pub request_streams: bool,
    /// Interval to ask for, milliseconds; absent = half a tick (2 × rate_hz).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_interval_ms: Option<u32>,
    /// Longest hole in a stream the resampler bridges, seconds; longer is a gap.
    pub max_gap_s: f64,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        TelemetryConfig {
            gyro_source: GyroSource::Auto,
            rate_hz: 10.0,
            request_streams: true,
            request_interval_ms: None,
            max_gap_s: 0.5,
        }
    }
}

impl TelemetryConfig {
    /// The IMU message to stream (first): the gyro's, which also carries the
    /// accelerations; with `attitude` the rates come from ATTITUDE and the
    /// accelerations still need RAW_IMU; with `auto`, RAW_IMU.
    pub fn imu_message_name(&self) -> &'static str {
        self.gyro_source.first_choice().accel_message()
    }

    /// The MAVLink id of [`Self::imu_message_name`].
    pub fn imu_message_id(&self) -> u32 {
        self.gyro_source.first_choice().accel_message_id()
    }

    /// The extraction and resampling this section asks for, reading the
    /// autopilot `autopilot_component` (`link.autopilot_component`) of any
    /// system: the one mapping from configuration to pipeline, used live by
    /// the daemon and offline by `uavdiag diagnose`, so the two make the same
    /// ticks. (Live the link keeps only the autopilot's system already.)
    pub fn pipeline_settings(&self, autopilot_component: u8) -> (ExtractConfig, ResampleConfig) {
        let extract = ExtractConfig {
            gyro_source: self.gyro_source,
            system_id: None,
            component_id: Some(autopilot_component),
        };
        let resample = ResampleConfig {
            rate_hz: self.rate_hz,
            max_gap_s: self.max_gap_s,
            ..ResampleConfig::default()
        };
        (extract, resample)
    }

    /// The stream interval to request, microseconds.
    pub fn request_interval_us(&self) -> u32 {
        match self.request_interval_ms {
            Some(ms) => ms.saturating_mul(1000),
            None => (1e6 / (2.0 * self.rate_hz)).round() as u32,
        }
    }
}
