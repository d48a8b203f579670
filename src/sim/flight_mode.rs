//! The ArduCopter flight modes the simulated vehicle flies in.

/// ArduCopter flight modes used here, with their HEARTBEAT custom_mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FlightMode {
    Stabilize,
    Auto,
    Loiter,
    Land,
}

impl FlightMode {
    pub fn custom_mode(self) -> u32 {
        match self {
            FlightMode::Stabilize => 0,
            FlightMode::Auto => 3,
            FlightMode::Loiter => 5,
            FlightMode::Land => 9,
        }
    }

    /// Whether the position controller flies (HEARTBEAT's GUIDED_ENABLED).
    pub fn position_controlled(self) -> bool {
        !matches!(self, FlightMode::Stabilize)
    }
}
