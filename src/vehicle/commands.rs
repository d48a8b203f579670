//! The commands a simulated autopilot answers: the ones that set what it
//! streams. Everything else addressed to it gets COMMAND_ACK UNSUPPORTED, as
//! ArduPilot answers a command it does not implement; messages for another
//! system or component are ignored. A refusal (DENIED, UNSUPPORTED) is not
//! sent for a broadcast command (target 0): another component on the link
//! (uavdiag itself answers MAV_CMD_REQUEST_MESSAGE) may well support it, and
//! its ACK must not be drowned by ours.

// REQUEST_DATA_STREAM, its stream groups and GET_MESSAGE_INTERVAL are
// deprecated in MAVLink but ArduPilot honours them, and MAVProxy and Mission
// Planner still send REQUEST_DATA_STREAM.
#![allow(deprecated)]

use super::streams::StreamTable;
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, MESSAGE_INTERVAL_DATA,
};

/// One command, from COMMAND_LONG or COMMAND_INT (same first params).
struct Command {
    command: MavCmd,
    target_system: u8,
    target_component: u8,
    param1: f32,
    param2: f32,
}

fn command_of(msg: &MavMessage) -> Option<Command> {
    match msg {
        MavMessage::COMMAND_LONG(c) => Some(Command {
            command: c.command,
            target_system: c.target_system,
            target_component: c.target_component,
            param1: c.param1,
            param2: c.param2,
        }),
        MavMessage::COMMAND_INT(c) => Some(Command {
            command: c.command,
            target_system: c.target_system,
            target_component: c.target_component,
            param1: c.param1,
            param2: c.param2,
        }),
        _ => None,
    }
}

/// What one handled message did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Handled {
    /// Messages to send back.
    pub replies: Vec<MavMessage>,
    /// The command answered, if it was one, and the result.
    pub command: Option<(MavCmd, MavResult)>,
}

/// The vehicle's ids: who commands must be addressed to.
#[derive(Debug, Clone, Copy)]
pub struct CommandTarget {
    pub system_id: u8,
    pub component_id: u8,
}

impl CommandTarget {
    fn addressed(&self, sys: u8, comp: u8) -> bool {
        (sys == 0 || sys == self.system_id) && (comp == 0 || comp == self.component_id)
    }

    /// Handle one received message (from `from`) against the stream table.
    pub fn handle(&self, msg: &MavMessage, streams: &mut StreamTable) -> Handled {
        if let MavMessage::REQUEST_DATA_STREAM(r) = msg {
            if self.addressed(r.target_system, r.target_component) {
                streams.set_data_stream(
                    r.req_stream_id as u8,
                    r.req_message_rate,
                    r.start_stop == 1,
                );
            }
            return Handled::default();
        }
        let Some(c) = command_of(msg) else {
            return Handled::default();
        };
        if !self.addressed(c.target_system, c.target_component) {
            return Handled::default();
        }
        let mut replies = Vec::new();
        let message_id = param_to_id(c.param1);
        let result = match (c.command, message_id) {
            (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, Some(id)) => streams.set_interval(id, c.param2),
            (MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, Some(id)) => {
                replies.push(MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                    interval_us: streams.interval_us(id),
                    message_id: u16::try_from(id).unwrap_or(u16::MAX),
                }));
                MavResult::MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_REQUEST_MESSAGE, Some(id)) => streams.request_once(id),
            (
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                | MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL
                | MavCmd::MAV_CMD_REQUEST_MESSAGE,
                None,
            ) => MavResult::MAV_RESULT_DENIED,
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        let broadcast = c.target_system == 0 || c.target_component == 0;
        if broadcast && result != MavResult::MAV_RESULT_ACCEPTED {
            return Handled {
                replies,
                command: Some((c.command, result)),
            };
        }
        // The crate's COMMAND_ACK has no target fields: it goes to the link.
        replies.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
        }));
        Handled {
            replies,
            command: Some((c.command, result)),
        }
    }
}

/// A message id carried in a float parameter: a whole number in 0..2^24.
fn param_to_id(p: f32) -> Option<u32> {
    ((0.0..16_777_216.0).contains(&p) && p.fract() == 0.0).then_some(p as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MavDataStream, COMMAND_LONG_DATA, REQUEST_DATA_STREAM_DATA,
    };
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, RAW_IMU_DATA};
    use mavlink::MessageData;

    const ME: CommandTarget = CommandTarget {
        system_id: 1,
        component_id: 1,
    };

    fn long(command: MavCmd, target: (u8, u8), p1: f32, p2: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            target_system: target.0,
            target_component: target.1,
            param1: p1,
            param2: p2,
            ..Default::default()
        })
    }

    fn ack(h: &Handled) -> MavResult {
        match h.replies.last() {
            Some(MavMessage::COMMAND_ACK(a)) => a.result,
            other => panic!("no ACK: {other:?}"),
        }
    }

    #[test]
    fn set_and_get_message_interval() {
        let mut t = StreamTable::new(0.0);
        let id = RAW_IMU_DATA::ID as f32;
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, (1, 1), id, 50_000.0),
            &mut t,
        );
        assert_eq!(ack(&h), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(t.interval_us(RAW_IMU_DATA::ID), 50_000);
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, (1, 0), id, 0.0),
            &mut t,
        );
        assert_eq!(h.replies.len(), 2);
        match &h.replies[0] {
            MavMessage::MESSAGE_INTERVAL(m) => {
                assert_eq!(
                    (m.message_id, m.interval_us),
                    (RAW_IMU_DATA::ID as u16, 50_000)
                )
            }
            other => panic!("{other:?}"),
        }
        // A message it does not stream: refused when addressed to it; a
        // broadcast is not refused (another component may serve it).
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, (1, 1), 33.0, 1e5),
            &mut t,
        );
        assert_eq!(ack(&h), MavResult::MAV_RESULT_DENIED);
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, (0, 0), 33.0, 1e5),
            &mut t,
        );
        assert!(h.replies.is_empty(), "{:?}", h.replies);
        assert_eq!(
            h.command,
            Some((
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                MavResult::MAV_RESULT_DENIED
            ))
        );
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, (1, 1), 30.5, 1e5),
            &mut t,
        );
        assert_eq!(
            ack(&h),
            MavResult::MAV_RESULT_DENIED,
            "a fractional id is no id"
        );
    }

    #[test]
    fn other_targets_are_ignored_and_other_commands_unsupported() {
        let mut t = StreamTable::new(0.0);
        let set = long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            (2, 1),
            ATTITUDE_DATA::ID as f32,
            1e5,
        );
        assert_eq!(ME.handle(&set, &mut t), Handled::default());
        let set = long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            (1, 154),
            ATTITUDE_DATA::ID as f32,
            1e5,
        );
        assert_eq!(ME.handle(&set, &mut t), Handled::default());
        assert_eq!(t.interval_us(ATTITUDE_DATA::ID), -1);
        let h = ME.handle(
            &long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, (1, 1), 1.0, 0.0),
            &mut t,
        );
        assert_eq!(ack(&h), MavResult::MAV_RESULT_UNSUPPORTED);
    }

    #[test]
    fn request_data_stream_sets_the_group_without_an_answer() {
        let mut t = StreamTable::new(0.0);
        let m = MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 4,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
            start_stop: 1,
        });
        assert!(ME.handle(&m, &mut t).replies.is_empty());
        assert_eq!(t.interval_us(ATTITUDE_DATA::ID), 250_000);
    }
}
