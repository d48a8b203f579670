//! MAVLink on the test's side, by the mavlink crate (not by uavdiag).

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage, MavType, HEARTBEAT_DATA};
use mavlink::{MavHeader, MavlinkReader};

/// One MAVLink 2 frame.
pub fn encode(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    mavlink::write_v2_msg(&mut buf, h, m).expect("encode");
    buf
}

/// Every frame in `bytes` (one datagram or a stream chunk), MAVLink 1 or 2.
pub fn decode_all(bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut r = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    while let Ok(x) = r.read_any_message::<MavMessage>() {
        out.push(x);
    }
    out
}

/// A ground station's HEARTBEAT.
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        mavlink_version: 3,
        ..Default::default()
    })
}
