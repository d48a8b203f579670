//! One received MAVLink frame ([`MAVLinkMessageRaw`]) read the same way
//! everywhere: its bytes as they came, its header, its message.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::ParserError;
use mavlink::{MAVLinkMessageRaw, MavHeader, Message};

/// The frame's bytes as received (signature included).
pub fn bytes(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
        MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
    }
}

/// Its sender and sequence number.
pub fn header(raw: &MAVLinkMessageRaw) -> MavHeader {
    MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    }
}

/// Its message, decoded.
pub fn message(raw: &MAVLinkMessageRaw) -> Result<MavMessage, ParserError> {
    MavMessage::parse(raw.version(), raw.message_id(), raw.payload())
}
