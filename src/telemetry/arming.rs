//! The vehicle's arming state, as its autopilot's HEARTBEAT tells it: read
//! the same way live (the daemon goes IDLE while disarmed) and in a log
//! (the import's armed column).

use mavlink::dialects::ardupilotmega::{MavModeFlag, HEARTBEAT_DATA};

/// Whether an autopilot HEARTBEAT says the vehicle is armed.
pub fn heartbeat_armed(hb: &HEARTBEAT_DATA) -> bool {
    hb.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeat_armed_reads_the_safety_flag() {
        let mut hb = HEARTBEAT_DATA {
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            ..HEARTBEAT_DATA::default()
        };
        assert!(!heartbeat_armed(&hb));
        hb.base_mode = MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        assert!(heartbeat_armed(&hb));
    }
}
