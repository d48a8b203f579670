//! The daemon's configuration: one TOML file (`config/uavdiag.toml` is the
//! commented reference), validated as a whole, with command-line overrides.
//!
//! Every section refuses unknown keys, so a misspelt key is an error rather
//! than a silently ignored setting. Validation errors name the key and the bad
//! value: `decision.alarm_threshold: 1.7 is outside 0..1`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::link::endpoint::check_url;

// Each section's type lives with the part it configures.
pub use crate::diagnosis::config::DecisionConfig;
pub use crate::link::config::{LinkConfig, SystemId};
pub use crate::model::engine_config::{EngineChoice, EngineConfig};
pub use crate::model::vehicle_profile::VehicleConfig;
pub use crate::telemetry::config::{GyroSource, ImuSource, TelemetryConfig};

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub link: LinkConfig,
    pub telemetry: TelemetryConfig,
    pub model: EngineConfig,
    pub decision: DecisionConfig,
    pub report: ReportConfig,
    pub vehicle: VehicleConfig,
}

/// `[report]`: what uavdiag sends back on the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportConfig {
    /// HEARTBEAT rate, Hz (the MAVLink convention is 1).
    pub heartbeat_hz: f64,
    /// NAMED_VALUE_INT/FLOAT (diag_*) rate, Hz; 0 sends them only on request.
    /// They go out as a diagnosis is made (every k-th at rate_hz / k), on a
    /// timer at this rate while none is (`diagnosis::pacing`).
    pub named_value_hz: f64,
    /// Prefix of every STATUSTEXT, so operators see who speaks.
    pub statustext_prefix: String,
}

impl Default for ReportConfig {
    fn default() -> Self {
        ReportConfig {
            heartbeat_hz: 1.0,
            named_value_hz: 2.0,
            statustext_prefix: "uavdiag".to_string(),
        }
    }
}

/// What can go wrong loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{key}: {message}")]
    Invalid { key: &'static str, message: String },
}

fn invalid(key: &'static str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key,
        message: message.into(),
    }
}

/// Longest wait between reconnection attempts, seconds.
const MAX_RECONNECT_S: f64 = 3600.0;

fn check_positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} must be a positive number")))
    }
}

fn check_unit(key: &'static str, v: f32) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{v} is outside 0..1")))
    }
}

impl Config {
    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Config::parse(&text, path)
    }

    /// Parses and validates configuration text; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value; the first bad one is reported with its key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let l = &self.link;
        check_url(&l.url).map_err(|m| invalid("link.url", m))?;
        if l.component_id == 0 {
            return Err(invalid(
                "link.component_id",
                "0 is the broadcast component and cannot be ours",
            ));
        }
        if l.autopilot_component == 0 {
            return Err(invalid(
                "link.autopilot_component",
                "0 is the broadcast component, not an autopilot",
            ));
        }
        if l.component_id == l.autopilot_component {
            return Err(invalid(
                "link.component_id",
                format!(
                    "{} is the autopilot's component (link.autopilot_component); pick another (191 is the convention)",
                    l.component_id
                ),
            ));
        }
        check_positive("link.reconnect_min_s", l.reconnect_min_s)?;
        check_positive("link.reconnect_max_s", l.reconnect_max_s)?;
        // A Duration holds up to ~5.8e11 years; values near that overflowed
        // the backoff (found by fuzzing). An hour is already no retry at all.
        if l.reconnect_max_s > MAX_RECONNECT_S {
            return Err(invalid(
                "link.reconnect_max_s",
                format!(
                    "{} is over {MAX_RECONNECT_S} s (an hour)",
                    l.reconnect_max_s
                ),
            ));
        }
        if l.reconnect_max_s < l.reconnect_min_s {
            return Err(invalid(
                "link.reconnect_max_s",
                format!(
                    "{} is below link.reconnect_min_s {}",
                    l.reconnect_max_s, l.reconnect_min_s
                ),
            ));
        }
        if let Some(sg) = &l.signing {
            if sg.key_file.as_os_str().is_empty() {
                return Err(invalid("link.signing.key_file", "is empty"));
            }
            if sg.timestamp_file.as_os_str().is_empty() {
                return Err(invalid("link.signing.timestamp_file", "is empty"));
            }
            if sg.timestamp_file == sg.key_file {
                return Err(invalid(
                    "link.signing.timestamp_file",
                    format!(
                        "{} is link.signing.key_file: the timestamp would overwrite the key",
                        sg.timestamp_file.display()
                    ),
                ));
            }
        }

        let t = &self.telemetry;
        if !(t.rate_hz.is_finite() && (1.0..=100.0).contains(&t.rate_hz)) {
            return Err(invalid(
                "telemetry.rate_hz",
                format!("{} is outside 1..100", t.rate_hz),
            ));
        }
        if let Some(ms) = t.request_interval_ms {
            let tick_ms = 1000.0 / t.rate_hz;
            if ms == 0 || f64::from(ms) > tick_ms {
                return Err(invalid(
                    "telemetry.request_interval_ms",
                    format!(
                        "{ms} must be 1..{tick_ms:.0} (at least one message per tick of telemetry.rate_hz {})",
                        t.rate_hz
                    ),
                ));
            }
        }
        check_positive("telemetry.max_gap_s", t.max_gap_s)?;

        if self.model.path.as_os_str().is_empty() {
            return Err(invalid("model.path", "is empty"));
        }
        if !(1..=64).contains(&self.model.threads) {
            return Err(invalid(
                "model.threads",
                format!("{} is outside 1..64", self.model.threads),
            ));
        }

        let d = &self.decision;
        check_unit("decision.alarm_threshold", d.alarm_threshold)?;
        check_unit("decision.clear_threshold", d.clear_threshold)?;
        if d.alarm_threshold + d.clear_threshold <= 1.0 {
            return Err(invalid(
                "decision.clear_threshold",
                format!(
                    "{} plus decision.alarm_threshold {} must exceed 1, or one tick could vote both fault and healthy",
                    d.clear_threshold, d.alarm_threshold
                ),
            ));
        }
        if d.raise_ticks == 0 {
            return Err(invalid("decision.raise_ticks", "0 must be at least 1"));
        }
        if d.clear_ticks == 0 {
            return Err(invalid("decision.clear_ticks", "0 must be at least 1"));
        }
        check_positive("decision.stale_timeout_s", d.stale_timeout_s)?;

        let r = &self.report;
        // Its period becomes a Duration: a rate near 0 would overflow it.
        if !(r.heartbeat_hz.is_finite() && (0.1..=10.0).contains(&r.heartbeat_hz)) {
            return Err(invalid(
                "report.heartbeat_hz",
                format!("{} is outside 0.1..10", r.heartbeat_hz),
            ));
        }
        if !(r.named_value_hz.is_finite() && (0.0..=50.0).contains(&r.named_value_hz)) {
            return Err(invalid(
                "report.named_value_hz",
                format!("{} is outside 0..50", r.named_value_hz),
            ));
        }
        let p = &r.statustext_prefix;
        if p.is_empty() || p.len() > 16 || !p.chars().all(|c| c.is_ascii_graphic()) {
            return Err(invalid(
                "report.statustext_prefix",
                format!("'{p}' must be 1..16 printable ASCII characters without spaces"),
            ));
        }
        Ok(())
    }

    /// Applies command-line overrides (validate afterwards).
    pub fn apply_overrides(&mut self, o: &Overrides) {
        if let Some(url) = &o.link {
            self.link.url = url.clone();
        }
        if let Some(id) = o.system_id {
            self.link.system_id = id;
        }
        if let Some(c) = o.component_id {
            self.link.component_id = c;
        }
        if let Some(g) = o.gyro_source {
            self.telemetry.gyro_source = g;
        }
        if let Some(r) = o.rate_hz {
            self.telemetry.rate_hz = r;
        }
        if o.no_request_streams {
            self.telemetry.request_streams = false;
        }
        if let Some(p) = &o.model {
            self.model.path = p.clone();
        }
        if let Some(t) = o.threads {
            self.model.threads = t;
        }
        if let Some(e) = o.engine {
            self.model.engine = e;
        }
        if let Some(a) = o.alarm_threshold {
            self.decision.alarm_threshold = a;
        }
        if let Some(v) = &o.vehicle {
            self.vehicle.profile = Some(v.clone());
        }
    }
}

/// Command-line settings that win over the file.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct Overrides {
    /// Connection string (link.url), e.g. udpin:0.0.0.0:14550, tcpout:127.0.0.1:5760,
    /// serial:/dev/ttyAMA0:921600.
    #[arg(long, value_name = "CONN")]
    pub link: Option<String>,
    /// Our system id (link.system_id): "auto" or 1..255.
    #[arg(long, value_name = "auto|1..255")]
    pub system_id: Option<SystemId>,
    /// Our component id (link.component_id).
    #[arg(long, value_name = "ID")]
    pub component_id: Option<u8>,
    /// Body-rate source (telemetry.gyro_source): auto (RAW_IMU when it
    /// streams, else SCALED_IMU, SCALED_IMU2, SCALED_IMU3 or HIGHRES_IMU),
    /// raw_imu, scaled_imu, scaled_imu2, scaled_imu3, highres_imu or attitude.
    #[arg(long, value_name = "SOURCE")]
    pub gyro_source: Option<GyroSource>,
    /// Model tick rate on the vehicle clock (telemetry.rate_hz).
    #[arg(long, value_name = "HZ")]
    pub rate_hz: Option<f64>,
    /// Do not ask the autopilot for streams (telemetry.request_streams = false).
    #[arg(long)]
    pub no_request_streams: bool,
    /// Weights file (model.path).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Inference threads (model.threads).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// How the model runs (model.engine): auto, full or streaming.
    #[arg(long, value_name = "ENGINE")]
    pub engine: Option<EngineChoice>,
    /// Fault probability that counts as an alarm tick (decision.alarm_threshold).
    #[arg(long, value_name = "P")]
    pub alarm_threshold: Option<f32>,
    /// Vehicle profile from `uavdiag calibrate` (vehicle.profile).
    #[arg(long, value_name = "PROFILE.toml")]
    pub vehicle: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("test.toml"))
    }

    fn err(text: &str) -> String {
        match parse(text) {
            Ok(c) => panic!("accepted {text:?} as {c:?}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn defaults_are_valid_and_an_empty_file_means_defaults() {
        Config::default().validate().unwrap();
        assert_eq!(parse("").unwrap(), Config::default());
        assert_eq!(Config::default().telemetry.request_interval_us(), 50_000);
    }

    #[test]
    fn system_id_is_auto_or_a_number() {
        let c = parse("[link]\nsystem_id = 7\n").unwrap();
        assert_eq!(c.link.system_id, SystemId::Fixed(7));
        let c = parse("[link]\nsystem_id = \"auto\"\n").unwrap();
        assert_eq!(c.link.system_id, SystemId::Auto);
        assert!(err("[link]\nsystem_id = 0\n").contains("0 is not \"auto\""));
        assert!(err("[link]\nsystem_id = 256\n").contains("256 is not"));
        assert!(err("[link]\nsystem_id = \"vehicle\"\n").contains("'vehicle' is not"));
        assert_eq!("12".parse::<SystemId>().unwrap(), SystemId::Fixed(12));
        assert_eq!("AUTO".parse::<SystemId>().unwrap(), SystemId::Auto);
    }

    #[test]
    fn url_errors_name_the_key_and_value() {
        assert_eq!(
            err("[link]\nurl = \"udp:127.0.0.1:14550\"\n"),
            "link.url: unknown scheme 'udp' (expected udpin:, udpout:, tcpin:, tcpout:, serial:)"
        );
        assert!(err("[link]\nurl = \"tcpout:127.0.0.1\"\n").contains("is not tcpout:ADDR:PORT"));
        assert!(err("[link]\nurl = \"tcpout:127.0.0.1:99999\"\n").contains("port '99999'"));
        assert!(err("[link]\nurl = \"serial:/dev/ttyAMA0:fast\"\n").contains("baud rate 'fast'"));
        assert!(err("[link]\nurl = \"udpout:127.0.0.1:0\"\n").contains("port 0"));
        for ok in [
            "udpin:0.0.0.0:14550",
            "udpout:127.0.0.1:14550",
            "tcpin:0.0.0.0:5760",
            "tcpout:127.0.0.1:5760",
            "serial:/dev/ttyAMA0:921600",
            "udpout:[::1]:14550",
        ] {
            check_url(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
    }

    #[test]
    fn range_errors_name_the_key_and_value() {
        assert_eq!(
            err("[decision]\nalarm_threshold = 1.7\n"),
            "decision.alarm_threshold: 1.7 is outside 0..1"
        );
        assert!(err("[decision]\nclear_threshold = 0.05\n").starts_with(
            "decision.clear_threshold: 0.05 plus decision.alarm_threshold 0.9 must exceed 1"
        ));
        assert!(err("[decision]\nraise_ticks = 0\n").starts_with("decision.raise_ticks"));
        assert!(err("[link]\ncomponent_id = 0\n").starts_with("link.component_id: 0"));
        assert!(
            err("[link]\ncomponent_id = 1\n").starts_with("link.component_id: 1 is the autopilot")
        );
        assert!(
            err("[link]\nreconnect_min_s = 5.0\nreconnect_max_s = 1.0\n")
                .starts_with("link.reconnect_max_s: 1 is below")
        );
        // Found by fuzzing (fuzz/regressions/config/): the backoff overflowed.
        assert!(err("[link]\nreconnect_max_s = 1e19\n")
            .starts_with("link.reconnect_max_s: 10000000000000000000 is over 3600 s"));
        assert!(err("[report]\nheartbeat_hz = 1e-300\n").starts_with("report.heartbeat_hz: 0.000"));
        assert!(err("[telemetry]\nrate_hz = 0.0\n").starts_with("telemetry.rate_hz: 0 is outside"));
        assert!(err("[telemetry]\nrequest_interval_ms = 200\n")
            .starts_with("telemetry.request_interval_ms: 200 must be 1..100"));
        assert!(err("[model]\nthreads = 0\n").starts_with("model.threads: 0"));
        assert!(err("[report]\nstatustext_prefix = \"a b\"\n")
            .starts_with("report.statustext_prefix: 'a b'"));
    }

    #[test]
    fn signing_is_off_without_its_section_and_strict_with_it() {
        assert_eq!(parse("").unwrap().link.signing, None);
        let c = parse(
            "[link.signing]\nkey_file = \"/etc/uavdiag/key\"\ntimestamp_file = \"/var/lib/uavdiag/ts\"\n",
        )
        .unwrap();
        let s = c.link.signing.unwrap();
        assert_eq!(s.key_file, Path::new("/etc/uavdiag/key"));
        assert_eq!(s.timestamp_file, Path::new("/var/lib/uavdiag/ts"));
        assert!(s.sign_outgoing);
        assert!(!s.accept_unsigned, "commands must be signed");
        assert!(s.accept_unsigned_telemetry);
        assert_eq!(s.link_id, 0);
        let c = parse(
            "[link.signing]\nkey_file = \"k\"\ntimestamp_file = \"t\"\nsign_outgoing = false\n\
             accept_unsigned = true\naccept_unsigned_telemetry = false\nlink_id = 7\n",
        )
        .unwrap();
        let s = c.link.signing.unwrap();
        assert!(!s.sign_outgoing && s.accept_unsigned && !s.accept_unsigned_telemetry);
        assert_eq!(s.link_id, 7);
    }

    #[test]
    fn signing_errors_name_the_key() {
        let e = err("[link.signing]\ntimestamp_file = \"t\"\n");
        assert!(e.contains("missing field `key_file`"), "{e}");
        let e = err("[link.signing]\nkey_file = \"k\"\n");
        assert!(e.contains("missing field `timestamp_file`"), "{e}");
        let e = err("[link.signing]\nkey_file = \"k\"\ntimestamp_file = \"t\"\nkey = \"00\"\n");
        assert!(e.contains("unknown field `key`"), "{e}");
        let e = err("[link.signing]\nkey_file = \"k\"\ntimestamp_file = \"t\"\nlink_id = 256\n");
        assert!(e.contains("link_id"), "{e}");
        assert_eq!(
            err("[link.signing]\nkey_file = \"\"\ntimestamp_file = \"t\"\n"),
            "link.signing.key_file: is empty"
        );
        assert!(
            err("[link.signing]\nkey_file = \"k\"\ntimestamp_file = \"k\"\n")
                .starts_with("link.signing.timestamp_file: k is link.signing.key_file")
        );
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_refused_with_their_names() {
        let e = err("[decision]\nalarm_treshold = 0.8\n");
        assert!(e.contains("alarm_treshold"), "{e}");
        assert!(e.contains("test.toml"), "{e}");
        let e = err("[linc]\nurl = \"udpin:0.0.0.0:14550\"\n");
        assert!(e.contains("linc"), "{e}");
        let e = err("[telemetry]\ngyro_source = \"imu9\"\n");
        assert!(e.contains("imu9"), "{e}");
        let e = err("[telemetry]\nrate_hz = \"fast\"\n");
        assert!(e.contains("rate_hz"), "{e}");
    }

    #[test]
    fn the_engine_is_auto_by_default_and_named_when_wrong() {
        assert_eq!(Config::default().model.engine, EngineChoice::Auto);
        let c = parse("[model]\nengine = \"streaming\"\n").unwrap();
        assert_eq!(c.model.engine, EngineChoice::Streaming);
        let e = err("[model]\nengine = \"fast\"\n");
        assert!(e.contains("fast") && e.contains("engine"), "{e}");
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = Config::load(Path::new("/nonexistent/uavdiag.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/uavdiag.toml"), "{e}");
    }

    #[test]
    fn gyro_sources_map_to_their_messages() {
        let id = |g: ImuSource| {
            TelemetryConfig {
                gyro_source: g.into(),
                ..TelemetryConfig::default()
            }
            .imu_message_id()
        };
        assert_eq!(TelemetryConfig::default().imu_message_id(), 27, "auto");
        assert_eq!(id(ImuSource::RawImu), 27);
        assert_eq!(id(ImuSource::ScaledImu), 26);
        assert_eq!(id(ImuSource::ScaledImu2), 116);
        assert_eq!(id(ImuSource::ScaledImu3), 129);
        assert_eq!(id(ImuSource::HighresImu), 105);
        assert_eq!(id(ImuSource::Attitude), 27);
    }

    #[test]
    fn gyro_source_is_written_with_underscores_and_read_in_either_form() {
        let c = parse("[telemetry]\ngyro_source = \"scaled_imu2\"\n").unwrap();
        assert_eq!(c.telemetry.gyro_source, ImuSource::ScaledImu2.into());
        let c = parse("[telemetry]\ngyro_source = \"highres-imu\"\n").unwrap();
        assert_eq!(c.telemetry.gyro_source, ImuSource::HighresImu.into());
        let text = toml::to_string(&Config::default()).unwrap();
        assert!(text.contains("gyro_source = \"auto\""), "{text}");
        assert_eq!(parse(&text).unwrap(), Config::default());
        let mut c = Config::default();
        c.telemetry.gyro_source = ImuSource::ScaledImu3.into();
        let text = toml::to_string(&c).unwrap();
        assert!(text.contains("gyro_source = \"scaled_imu3\""), "{text}");
        assert_eq!(parse(&text).unwrap(), c);
    }
}
