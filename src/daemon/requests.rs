//! Asking the autopilot for the streams the diagnosis needs
//! (MAV_CMD_SET_MESSAGE_INTERVAL for ATTITUDE, SERVO_OUTPUT_RAW and the
//! configured IMU message: RAW_IMU with `gyro_source = auto`), the way the
//! command protocol wants it:
//!
//! - one command in flight at a time, because COMMAND_ACK does not say which
//!   message id it answers;
//! - retried (confirmation 0, 1, 2…) when no ACK comes, then given up: the
//!   daemon keeps working on whatever the autopilot streams anyway;
//! - asked again after the autopilot reboots (its HEARTBEAT reappears after a
//!   silence, or its boot time goes back) or the link reconnects;
//! - with `auto`, SCALED_IMU is asked for only if RAW_IMU is refused or
//!   unanswered ([`StreamRequester::for_config`] says why).

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, ATTITUDE_DATA, COMMAND_LONG_DATA, SCALED_IMU_DATA,
    SERVO_OUTPUT_RAW_DATA,
};
use mavlink::{MavHeader, MessageData};

use crate::telemetry::config::{GyroSource, TelemetryConfig};

/// Seconds to wait for a COMMAND_ACK before retrying.
pub const RETRY_AFTER_S: f64 = 1.0;
/// Attempts per message before giving up on it.
pub const MAX_ATTEMPTS: u8 = 3;
/// An autopilot HEARTBEAT after this much silence means it rebooted (or the
/// link was lost): ask again.
pub const HEARTBEAT_SILENCE_S: f64 = 3.0;
/// Boot time going back by more than this is a reboot (not reordering).
const BOOT_BACKWARDS_MS: u32 = 1000;

/// How the request for one message ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    Pending,
    Accepted,
    /// The autopilot answered with another result (e.g. DENIED, UNSUPPORTED).
    Refused(MavResult),
    /// No COMMAND_ACK after every attempt.
    NoAnswer,
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    index: usize,
    attempts: u8,
    sent_s: f64,
}

/// The request schedule.
#[derive(Debug, Clone)]
pub struct StreamRequester {
    messages: Vec<u32>,
    outcomes: Vec<Outcome>,
    /// (asked, instead): `instead` is asked for too once `asked` is refused
    /// or unanswered; until then only the first `asked_first` messages are.
    fallback: Option<(u32, u32)>,
    asked_first: usize,
    interval_us: u32,
    target: Option<(u8, u8)>,
    in_flight: Option<InFlight>,
    last_heartbeat_s: Option<f64>,
    last_boot_ms: Option<u32>,
    rounds: u32,
}

impl StreamRequester {
    /// Requests `messages` at `interval_us`.
    pub fn new(messages: &[u32], interval_us: u32) -> StreamRequester {
        StreamRequester {
            messages: messages.to_vec(),
            outcomes: vec![Outcome::Pending; messages.len()],
            fallback: None,
            asked_first: messages.len(),
            interval_us,
            target: None,
            in_flight: None,
            last_heartbeat_s: None,
            last_boot_ms: None,
            rounds: 0,
        }
    }

    /// ATTITUDE, SERVO_OUTPUT_RAW and the configured IMU message at the
    /// configured interval.
    ///
    /// With `auto`, RAW_IMU, and SCALED_IMU only as a fallback, when RAW_IMU
    /// is refused or unanswered. Not both from the start: on ArduPilot,
    /// which always has RAW_IMU, SCALED_IMU is the same IMU's data again,
    /// and a second 20 Hz IMU stream costs about an eighth of a 57600-baud
    /// radio link. An autopilot that refuses RAW_IMU (one without it, e.g.
    /// PX4) usually streams SCALED_IMU or HIGHRES_IMU, which `auto` reads
    /// anyway; SCALED_IMU is the one both stacks know.
    pub fn for_config(t: &TelemetryConfig) -> StreamRequester {
        let mut ids = vec![ATTITUDE_DATA::ID, SERVO_OUTPUT_RAW_DATA::ID];
        let imu = t.imu_message_id();
        if !ids.contains(&imu) {
            ids.push(imu);
        }
        let mut r = StreamRequester::new(&ids, t.request_interval_us());
        if t.gyro_source == GyroSource::Auto {
            r.fallback = Some((imu, SCALED_IMU_DATA::ID));
        }
        r
    }

    /// The autopilot the requests go to, once its HEARTBEAT was seen.
    pub fn target(&self) -> Option<(u8, u8)> {
        self.target
    }

    /// How many times the whole set was (re)started.
    pub fn rounds(&self) -> u32 {
        self.rounds
    }

    pub fn outcomes(&self) -> Vec<(u32, Outcome)> {
        self.messages
            .iter()
            .copied()
            .zip(self.outcomes.iter().copied())
            .collect()
    }

    /// Asks for everything again (autopilot reboot, link reconnection);
    /// a fallback only if its message is refused again.
    pub fn restart(&mut self) {
        self.messages.truncate(self.asked_first);
        self.outcomes.truncate(self.asked_first);
        self.outcomes.fill(Outcome::Pending);
        self.in_flight = None;
        self.rounds += 1;
    }

    /// The request of message `index` ended with `outcome`.
    fn settle(&mut self, index: usize, outcome: Outcome) {
        self.outcomes[index] = outcome;
        if let Some((asked, instead)) = self.fallback {
            let failed = !matches!(outcome, Outcome::Accepted | Outcome::Pending);
            if failed && self.messages[index] == asked && !self.messages.contains(&instead) {
                self.messages.push(instead);
                self.outcomes.push(Outcome::Pending);
            }
        }
    }

    /// A message from the autopilot (only the autopilot's: the caller filters).
    /// Returns true when it shows the autopilot rebooted (requests restart).
    pub fn observe(&mut self, header: &MavHeader, msg: &MavMessage, now_s: f64) -> bool {
        let mut rebooted = false;
        match msg {
            MavMessage::HEARTBEAT(_) => {
                // (MavHeader carries 32-bit system ids; a MAVLink autopilot's fits u8.)
                if let (None, Ok(sys)) = (self.target, u8::try_from(header.system_id)) {
                    self.target = Some((sys, header.component_id));
                    self.rounds += 1;
                }
                if let Some(last) = self.last_heartbeat_s {
                    rebooted |= now_s - last > HEARTBEAT_SILENCE_S;
                }
                self.last_heartbeat_s = Some(now_s);
            }
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                if let Some(f) = self.in_flight {
                    match a.result {
                        MavResult::MAV_RESULT_IN_PROGRESS => {}
                        MavResult::MAV_RESULT_ACCEPTED => {
                            self.settle(f.index, Outcome::Accepted);
                            self.in_flight = None;
                        }
                        other => {
                            self.settle(f.index, Outcome::Refused(other));
                            self.in_flight = None;
                        }
                    }
                }
            }
            _ => {}
        }
        if let Some(boot_ms) = boot_time_ms(msg) {
            if let Some(last) = self.last_boot_ms {
                rebooted |= boot_ms.saturating_add(BOOT_BACKWARDS_MS) < last;
            }
            self.last_boot_ms = Some(boot_ms);
        }
        if rebooted {
            self.restart();
        }
        rebooted
    }

    /// The command to send now, if any.
    pub fn poll(&mut self, now_s: f64) -> Option<MavMessage> {
        let target = self.target?;
        if let Some(f) = &mut self.in_flight {
            if now_s - f.sent_s < RETRY_AFTER_S {
                return None;
            }
            if f.attempts < MAX_ATTEMPTS {
                f.attempts += 1;
                f.sent_s = now_s;
                let f = *f;
                return Some(self.command(target, f.index, f.attempts - 1));
            }
            let index = f.index;
            self.settle(index, Outcome::NoAnswer);
            self.in_flight = None;
        }
        let index = self.outcomes.iter().position(|o| *o == Outcome::Pending)?;
        self.in_flight = Some(InFlight {
            index,
            attempts: 1,
            sent_s: now_s,
        });
        Some(self.command(target, index, 0))
    }

    fn command(&self, target: (u8, u8), index: usize, confirmation: u8) -> MavMessage {
        set_message_interval(target, self.messages[index], self.interval_us, confirmation)
    }
}

/// COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL for one message.
pub fn set_message_interval(
    target: (u8, u8),
    message_id: u32,
    interval_us: u32,
    confirmation: u8,
) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target.0,
        target_component: target.1,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        confirmation,
        param1: message_id as f32,
        param2: interval_us as f32,
        // param7 = 0: the flight stack's default destination (this link).
        ..Default::default()
    })
}

/// The autopilot's boot time carried by a message, if it has one in ms.
pub fn boot_time_ms(msg: &MavMessage) -> Option<u32> {
    match msg {
        MavMessage::ATTITUDE(m) => Some(m.time_boot_ms),
        MavMessage::SCALED_IMU(m) => Some(m.time_boot_ms),
        MavMessage::SCALED_IMU2(m) => Some(m.time_boot_ms),
        MavMessage::SCALED_IMU3(m) => Some(m.time_boot_ms),
        MavMessage::SYSTEM_TIME(m) => Some(m.time_boot_ms),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{COMMAND_ACK_DATA, HEARTBEAT_DATA};

    const AP: MavHeader = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn ack(result: MavResult) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            result,
        })
    }

    fn attitude(ms: u32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            ..Default::default()
        })
    }

    fn requested(m: &MavMessage) -> (u32, f32, u8, (u8, u8)) {
        match m {
            MavMessage::COMMAND_LONG(c) => {
                assert_eq!(c.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
                (
                    c.param1 as u32,
                    c.param2,
                    c.confirmation,
                    (c.target_system, c.target_component),
                )
            }
            _ => panic!("{m:?}"),
        }
    }

    fn default_requester() -> StreamRequester {
        StreamRequester::for_config(&TelemetryConfig::default())
    }

    #[test]
    fn nothing_before_the_autopilot_is_known_then_one_at_a_time() {
        let mut r = default_requester();
        assert_eq!(r.poll(0.0), None);
        r.observe(&AP, &hb(), 0.0);
        let first = r.poll(0.0).unwrap();
        assert_eq!(requested(&first), (30, 50_000.0, 0, (1, 1)));
        assert_eq!(r.poll(0.5), None, "waiting for the ACK");
        r.observe(&AP, &ack(MavResult::MAV_RESULT_ACCEPTED), 0.6);
        assert_eq!(requested(&r.poll(0.6).unwrap()).0, 36);
        r.observe(&AP, &ack(MavResult::MAV_RESULT_DENIED), 0.7);
        assert_eq!(requested(&r.poll(0.7).unwrap()).0, 27);
        r.observe(&AP, &ack(MavResult::MAV_RESULT_ACCEPTED), 0.8);
        assert_eq!(r.poll(0.8), None);
        assert_eq!(
            r.outcomes(),
            vec![
                (30, Outcome::Accepted),
                (36, Outcome::Refused(MavResult::MAV_RESULT_DENIED)),
                (27, Outcome::Accepted)
            ]
        );
    }

    #[test]
    fn retries_without_ack_then_gives_up_and_keeps_quiet() {
        let mut r = StreamRequester::new(&[30, 27], 25_000);
        r.observe(&AP, &hb(), 0.0);
        let mut sent = Vec::new();
        let mut t = 0.0;
        while t < 20.0 {
            if let Some(m) = r.poll(t) {
                sent.push(requested(&m));
            }
            t += 0.1;
        }
        let summary: Vec<(u32, u8)> = sent.iter().map(|s| (s.0, s.2)).collect();
        assert_eq!(
            summary,
            vec![(30, 0), (30, 1), (30, 2), (27, 0), (27, 1), (27, 2)]
        );
        assert_eq!(
            r.outcomes(),
            vec![(30, Outcome::NoAnswer), (27, Outcome::NoAnswer)]
        );
    }

    #[test]
    fn asks_again_after_heartbeat_silence() {
        let mut r = StreamRequester::new(&[30], 50_000);
        r.observe(&AP, &hb(), 0.0);
        r.poll(0.0).unwrap();
        r.observe(&AP, &ack(MavResult::MAV_RESULT_ACCEPTED), 0.1);
        assert!(!r.observe(&AP, &hb(), 1.0));
        assert_eq!(r.poll(1.0), None);
        // Five silent seconds, then the autopilot is back.
        assert!(r.observe(&AP, &hb(), 6.0));
        assert_eq!(requested(&r.poll(6.0).unwrap()).0, 30);
        assert_eq!(r.rounds(), 2);
    }

    #[test]
    fn asks_again_when_boot_time_goes_back() {
        let mut r = StreamRequester::new(&[30], 50_000);
        r.observe(&AP, &hb(), 0.0);
        r.poll(0.0).unwrap();
        r.observe(&AP, &ack(MavResult::MAV_RESULT_ACCEPTED), 0.1);
        assert!(!r.observe(&AP, &attitude(100_000), 0.2));
        assert!(
            !r.observe(&AP, &attitude(99_950), 0.3),
            "small reordering is no reboot"
        );
        assert!(r.observe(&AP, &attitude(2_000), 0.4));
        assert!(r.poll(0.4).is_some());
    }

    #[test]
    fn attitude_as_gyro_source_still_requests_the_imu_for_accelerations() {
        let t = TelemetryConfig {
            gyro_source: crate::telemetry::extract::ImuSource::Attitude.into(),
            rate_hz: 50.0,
            ..TelemetryConfig::default()
        };
        let r = StreamRequester::for_config(&t);
        let ids: Vec<u32> = r.outcomes().iter().map(|o| o.0).collect();
        assert_eq!(ids, vec![30, 36, 27]);
        assert_eq!(r.interval_us, 10_000);
    }

    #[test]
    fn auto_asks_for_scaled_imu_only_when_raw_imu_is_refused() {
        let mut r = default_requester();
        r.observe(&AP, &hb(), 0.0);
        let mut t = 0.0;
        let mut answer = |r: &mut StreamRequester, result| {
            t += 0.1;
            let id = requested(&r.poll(t).unwrap()).0;
            r.observe(&AP, &ack(result), t);
            id
        };
        assert_eq!(answer(&mut r, MavResult::MAV_RESULT_ACCEPTED), 30);
        assert_eq!(answer(&mut r, MavResult::MAV_RESULT_ACCEPTED), 36);
        assert_eq!(answer(&mut r, MavResult::MAV_RESULT_UNSUPPORTED), 27);
        assert_eq!(answer(&mut r, MavResult::MAV_RESULT_ACCEPTED), 26);
        assert_eq!(r.poll(10.0), None);
        // After a reboot RAW_IMU first again; accepted, no SCALED_IMU.
        r.restart();
        for want in [30, 36, 27] {
            assert_eq!(answer(&mut r, MavResult::MAV_RESULT_ACCEPTED), want);
        }
        assert_eq!(r.poll(20.0), None);
        assert_eq!(r.outcomes().len(), 3);

        // Unanswered is the same as refused; a fixed source has no fallback.
        let mut r = default_requester();
        r.observe(&AP, &hb(), 0.0);
        let sent: Vec<u32> = (0..200)
            .filter_map(|k| r.poll(k as f64 * 0.1).map(|m| requested(&m).0))
            .collect();
        assert_eq!(sent, [30, 30, 30, 36, 36, 36, 27, 27, 27, 26, 26, 26]);
        let mut r = StreamRequester::for_config(&TelemetryConfig {
            gyro_source: crate::telemetry::extract::ImuSource::RawImu.into(),
            ..TelemetryConfig::default()
        });
        r.observe(&AP, &hb(), 0.0);
        let sent: Vec<u32> = (0..200)
            .filter_map(|k| r.poll(k as f64 * 0.1).map(|m| requested(&m).0))
            .collect();
        assert_eq!(sent, [30, 30, 30, 36, 36, 36, 27, 27, 27]);
    }
}
