//! `[link]` of the configuration: the connection and who uavdiag is on it.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// `[link]`: how uavdiag reaches the autopilot and who it is on the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Connection string: `udpin:ADDR:PORT`, `udpout:ADDR:PORT`,
    /// `tcpin:ADDR:PORT`, `tcpout:ADDR:PORT` or `serial:PATH:BAUD`.
    pub url: String,
    /// Our MAVLink system id: the autopilot's (learnt from its HEARTBEAT) or fixed.
    pub system_id: SystemId,
    /// Our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// The autopilot's component id (1 = MAV_COMP_ID_AUTOPILOT1).
    pub autopilot_component: u8,
    /// First delay before reconnecting a lost link, seconds.
    pub reconnect_min_s: f64,
    /// Longest delay between reconnection attempts, seconds (doubling from the minimum).
    pub reconnect_max_s: f64,
    /// `[link.signing]`: MAVLink 2 message signing; None (no section): off.
    pub signing: Option<SigningOptions>,
}

/// `[link.signing]`: MAVLink 2 message signing (the `mavlink` crate's).
/// The key itself never is in the configuration, only the file holding it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningOptions {
    /// File holding the 32-byte secret key as 64 hexadecimal digits.
    pub key_file: PathBuf,
    /// Where our signing timestamp is kept across restarts.
    pub timestamp_file: PathBuf,
    /// Sign everything we send.
    #[serde(default = "yes")]
    pub sign_outgoing: bool,
    /// Accept unsigned frames of every kind (commands included): only for a
    /// transition while ground stations get the key.
    #[serde(default)]
    pub accept_unsigned: bool,
    /// Accept the autopilot's unsigned telemetry (the messages the diagnosis
    /// reads): a stock ArduPilot without a key does not sign.
    #[serde(default = "yes")]
    pub accept_unsigned_telemetry: bool,
    /// Our link id in the signature (0..255).
    #[serde(default)]
    pub link_id: u8,
}

fn yes() -> bool {
    true
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            // ArduPilot SITL with MAVProxy (or mavlink-router) forwards to UDP 14550.
            url: "udpin:0.0.0.0:14550".to_string(),
            system_id: SystemId::Auto,
            component_id: 191,
            autopilot_component: 1,
            reconnect_min_s: 0.5,
            reconnect_max_s: 10.0,
            signing: None,
        }
    }
}

/// Our system id: learnt from the autopilot, or fixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SystemId {
    /// The system id of the first autopilot HEARTBEAT seen on the link.
    Auto,
    /// A fixed system id, 1..=255; the autopilot is expected on the same system.
    Fixed(u8),
}

impl SystemId {
    fn parse_number(n: i64) -> Result<SystemId, String> {
        match u8::try_from(n) {
            Ok(id) if id >= 1 => Ok(SystemId::Fixed(id)),
            _ => Err(format!("{n} is not \"auto\" or a system id in 1..255")),
        }
    }
}

impl FromStr for SystemId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("auto") {
            return Ok(SystemId::Auto);
        }
        match t.parse::<i64>() {
            Ok(n) => SystemId::parse_number(n),
            Err(_) => Err(format!("'{s}' is not \"auto\" or a system id in 1..255")),
        }
    }
}

impl fmt::Display for SystemId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SystemId::Auto => f.write_str("auto"),
            SystemId::Fixed(id) => write!(f, "{id}"),
        }
    }
}

impl Serialize for SystemId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SystemId::Auto => s.serialize_str("auto"),
            SystemId::Fixed(id) => s.serialize_u8(*id),
        }
    }
}

impl<'de> Deserialize<'de> for SystemId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(i64),
            Text(String),
        }
        let parsed = match Raw::deserialize(d)? {
            Raw::Number(n) => SystemId::parse_number(n),
            Raw::Text(s) => s.parse(),
        };
        parsed.map_err(serde::de::Error::custom)
    }
}
