//! Health on request: the MAVLink command protocol, answered for our
//! component.
//!
//! MAV_CMD_REQUEST_MESSAGE (COMMAND_LONG or COMMAND_INT) for HEARTBEAT (id 0)
//! or ONBOARD_COMPUTER_STATUS (id 390), addressed to our system/component or
//! broadcast (target 0), is answered with COMMAND_ACK ACCEPTED, that message,
//! then the current diagnosis (STATUSTEXT, `diag_*`) and the daemon status
//! (`st_*`, `st_uptime` last). Addressed to us exactly, another message id
//! gets MAV_RESULT_DENIED and another command MAV_RESULT_UNSUPPORTED. Those
//! two refusals are not sent for broadcasts: other components (the autopilot)
//! may well support what we do not. Commands for other components are never
//! answered.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, HEARTBEAT_DATA, ONBOARD_COMPUTER_STATUS_DATA,
};
use mavlink::MessageData;

use super::host::{onboard_computer_status, HostMonitor};
use crate::diagnosis::report;
use crate::diagnosis::status::{status_values, DaemonStatus};

/// A message we send on request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requested {
    Heartbeat,
    OnboardComputerStatus,
}

/// What to do with a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Not for us (or a broadcast we have nothing to add to): stay silent.
    NotForUs,
    /// Addressed to us but refused: acknowledge with this result only.
    Refuse(MavCmd, MavResult),
    /// Accepted: acknowledge and send the message with the diagnosis.
    Send(Requested),
}

/// The part of COMMAND_LONG / COMMAND_INT that matters here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandView {
    pub command: MavCmd,
    pub param1: f32,
    pub target_system: u8,
    pub target_component: u8,
}

impl CommandView {
    pub fn of(msg: &MavMessage) -> Option<CommandView> {
        match msg {
            MavMessage::COMMAND_LONG(c) => Some(CommandView {
                command: c.command,
                param1: c.param1,
                target_system: c.target_system,
                target_component: c.target_component,
            }),
            MavMessage::COMMAND_INT(c) => Some(CommandView {
                command: c.command,
                param1: c.param1,
                target_system: c.target_system,
                target_component: c.target_component,
            }),
            _ => None,
        }
    }
}

/// Decides how to answer a command; `us` = (our system, our component).
pub fn judge(cmd: &CommandView, us: (u8, u8)) -> Verdict {
    let sys_ok = cmd.target_system == 0 || cmd.target_system == us.0;
    let comp_ok = cmd.target_component == 0 || cmd.target_component == us.1;
    if !(sys_ok && comp_ok) {
        return Verdict::NotForUs;
    }
    let broadcast = cmd.target_system == 0 || cmd.target_component == 0;
    if cmd.command == MavCmd::MAV_CMD_REQUEST_MESSAGE {
        let id = cmd.param1;
        if id == HEARTBEAT_DATA::ID as f32 {
            return Verdict::Send(Requested::Heartbeat);
        }
        if id == ONBOARD_COMPUTER_STATUS_DATA::ID as f32 {
            return Verdict::Send(Requested::OnboardComputerStatus);
        }
        if broadcast {
            return Verdict::NotForUs;
        }
        return Verdict::Refuse(cmd.command, MavResult::MAV_RESULT_DENIED);
    }
    if broadcast {
        Verdict::NotForUs
    } else {
        Verdict::Refuse(cmd.command, MavResult::MAV_RESULT_UNSUPPORTED)
    }
}

/// COMMAND_ACK (this mavlink build carries only command and result: the
/// MAVLink 2 extension fields target_system/component are not generated).
pub fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}

/// Answers commands; holds the host monitor so CPU load is measured between
/// requests.
#[derive(Debug)]
pub struct Responder {
    prefix: String,
    host: HostMonitor,
}

impl Responder {
    pub fn new(statustext_prefix: &str, host: HostMonitor) -> Responder {
        Responder {
            prefix: statustext_prefix.to_string(),
            host,
        }
    }

    /// The reply to one incoming message (empty when it is not a command for
    /// us). `us` = (our system, our component); `time_boot_ms` is our uptime,
    /// the stamp of the `st_*` values (the `diag_*` ones carry the vehicle
    /// time of the diagnosis).
    pub fn handle(
        &mut self,
        msg: &MavMessage,
        us: (u8, u8),
        status: &DaemonStatus,
        time_boot_ms: u32,
    ) -> Vec<MavMessage> {
        let Some(cmd) = CommandView::of(msg) else {
            return Vec::new();
        };
        match judge(&cmd, us) {
            Verdict::NotForUs => Vec::new(),
            Verdict::Refuse(c, r) => vec![ack(c, r)],
            Verdict::Send(what) => {
                let mut out = vec![ack(cmd.command, MavResult::MAV_RESULT_ACCEPTED)];
                out.push(match what {
                    Requested::Heartbeat => report::heartbeat(&status.state),
                    Requested::OnboardComputerStatus => {
                        let unix_us = std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map_or(0, |d| d.as_micros() as u64);
                        onboard_computer_status(&self.host.sample(), unix_us)
                    }
                });
                out.push(report::state_statustext(&self.prefix, &status.state));
                out.extend(crate::diagnosis::status::named_values(status));
                out.extend(status_values(status, time_boot_ms));
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA;

    const US: (u8, u8) = (1, 191);

    fn cmd(command: MavCmd, param1: f32, ts: u8, tc: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            param1,
            target_system: ts,
            target_component: tc,
            ..Default::default()
        })
    }

    fn request(id: u32, ts: u8, tc: u8) -> MavMessage {
        cmd(MavCmd::MAV_CMD_REQUEST_MESSAGE, id as f32, ts, tc)
    }

    fn verdict(m: &MavMessage) -> Verdict {
        judge(&CommandView::of(m).unwrap(), US)
    }

    #[test]
    fn addressing_rules() {
        use Verdict::*;
        assert_eq!(
            verdict(&request(390, 1, 191)),
            Send(Requested::OnboardComputerStatus)
        );
        assert_eq!(verdict(&request(0, 0, 0)), Send(Requested::Heartbeat));
        assert_eq!(
            verdict(&request(390, 0, 191)),
            Send(Requested::OnboardComputerStatus)
        );
        assert_eq!(verdict(&request(390, 1, 1)), NotForUs, "the autopilot's");
        assert_eq!(verdict(&request(390, 2, 191)), NotForUs, "another vehicle");
        assert_eq!(
            verdict(&request(33, 1, 191)),
            Refuse(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                MavResult::MAV_RESULT_DENIED
            )
        );
        assert_eq!(
            verdict(&request(33, 1, 0)),
            NotForUs,
            "broadcast: not ours to refuse"
        );
        let arm = cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 1, 191);
        assert_eq!(
            verdict(&arm),
            Refuse(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavResult::MAV_RESULT_UNSUPPORTED
            )
        );
        assert_eq!(
            verdict(&cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0, 0)),
            NotForUs
        );
    }

    #[test]
    fn an_accepted_request_gets_ack_message_diagnosis_and_status() {
        let mut r = Responder::new("uavdiag", HostMonitor::new());
        let status = DaemonStatus::new(100, 27);
        let out = r.handle(&request(390, 1, 191), US, &status, 5);
        assert!(matches!(
            &out[0],
            MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_ACCEPTED
                && a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE
        ));
        assert!(matches!(&out[1], MavMessage::ONBOARD_COMPUTER_STATUS(_)));
        assert!(matches!(&out[2], MavMessage::STATUSTEXT(t)
            if t.text.to_str().unwrap() == "uavdiag: warming up (0/100)"));
        assert!(matches!(out.last(), Some(MavMessage::NAMED_VALUE_INT(v))
            if v.name.to_str().unwrap() == "st_uptime"));

        let out = r.handle(&request(0, 0, 0), US, &status, 5);
        assert!(matches!(&out[1], MavMessage::HEARTBEAT(_)));

        let refused = r.handle(&request(33, 1, 191), US, &status, 5);
        assert_eq!(refused.len(), 1);
        assert!(r.handle(&request(390, 1, 1), US, &status, 5).is_empty());
        assert!(r
            .handle(&MavMessage::HEARTBEAT(Default::default()), US, &status, 5)
            .is_empty());
    }
}
