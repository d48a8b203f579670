//! What the diagnosis looks like on the link: pure functions from state to
//! standard MAVLink messages (no custom dialect, so every ground station
//! already shows them).
//!
//! - HEARTBEAT (1 Hz): MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID;
//!   `system_status` STANDBY while warming up, stale or idle (vehicle
//!   disarmed), ACTIVE when healthy,
//!   CRITICAL on a fault.
//! - STATUSTEXT on every change: `uavdiag: DRIFT roll_rate 97%` (CRITICAL),
//!   `uavdiag: healthy again` (NOTICE), `uavdiag: telemetry stale (no RAW_IMU)`
//!   (WARNING); one line, at most 50 bytes.
//! - NAMED_VALUE_INT/FLOAT `diag_state`, `diag_cls`, `diag_var`, `diag_conf`,
//!   `diag_fill` (built from the daemon's status by
//!   [`super::status::named_values`]) at the configured rate (see [`super::pacing`]), stamped
//!   (`time_boot_ms`) with the autopilot's clock at the tick the diagnosis
//!   is about, so a log lines them up with the telemetry they judge.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavSeverity, MavState, MavType, HEARTBEAT_DATA,
    NAMED_VALUE_FLOAT_DATA, NAMED_VALUE_INT_DATA, STATUSTEXT_DATA,
};

use super::decide::{State, StateChange};
use crate::classes::FaultClass;

/// Longest STATUSTEXT (the field is 50 bytes, no terminator needed when full).
pub const STATUSTEXT_LEN: usize = 50;
/// Longest NAMED_VALUE name.
pub const NAME_LEN: usize = 10;

/// HEARTBEAT `system_status` for a state.
pub fn system_status(state: &State) -> MavState {
    match state {
        State::Warmup { .. } | State::Stale { .. } | State::Idle => MavState::MAV_STATE_STANDBY,
        State::Healthy => MavState::MAV_STATE_ACTIVE,
        State::Fault { .. } => MavState::MAV_STATE_CRITICAL,
    }
}

/// Our HEARTBEAT.
pub fn heartbeat(state: &State) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: system_status(state),
        mavlink_version: 3,
    })
}

fn percent(p: f32) -> u32 {
    (p.clamp(0.0, 1.0) * 100.0).round() as u32
}

fn fault_text(class: FaultClass, var: crate::variables::Var, confidence: f32) -> String {
    format!(
        "{} {} {}%",
        class.name().to_ascii_uppercase(),
        var.name(),
        percent(confidence)
    )
}

/// The current state in words (without prefix) and its severity: what a
/// request for the diagnosis is answered with.
pub fn describe(state: &State) -> (MavSeverity, String) {
    match state {
        // A full window still in WARMUP: no tick has been confident either
        // way yet (healthy below the clear threshold, no fault above the
        // alarm threshold). Saying "warming up (100/100)" there hid it.
        State::Warmup { fill, len } if fill >= len && *len > 0 => (
            MavSeverity::MAV_SEVERITY_INFO,
            "undecided: model not confident".to_string(),
        ),
        State::Warmup { fill, len } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("warming up ({fill}/{len})"),
        ),
        State::Healthy => (MavSeverity::MAV_SEVERITY_INFO, "healthy".to_string()),
        State::Fault {
            class,
            var,
            confidence,
        } => (
            MavSeverity::MAV_SEVERITY_CRITICAL,
            fault_text(*class, *var, *confidence),
        ),
        State::Stale { reason } => (
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("telemetry stale ({reason})"),
        ),
        State::Idle => (MavSeverity::MAV_SEVERITY_INFO, "disarmed, idle".to_string()),
    }
}

/// What a change of state is announced with (without prefix).
pub fn change_text(change: &StateChange) -> (MavSeverity, String) {
    use MavSeverity::*;
    match (&change.from, &change.to) {
        (_, State::Fault { .. }) | (_, State::Stale { .. }) => describe(&change.to),
        (State::Fault { .. }, State::Healthy) => (MAV_SEVERITY_NOTICE, "healthy again".into()),
        (State::Stale { .. }, State::Healthy) => {
            (MAV_SEVERITY_NOTICE, "telemetry back, healthy".into())
        }
        (State::Stale { .. }, State::Warmup { .. }) => {
            (MAV_SEVERITY_NOTICE, "telemetry back, warming up".into())
        }
        (State::Idle, State::Warmup { .. }) => (MAV_SEVERITY_INFO, "armed, warming up".into()),
        (_, to) => describe(to),
    }
}

/// Cuts `s` to at most `max` bytes on a character boundary.
pub fn truncate(s: &str, max: usize) -> &str {
    if s.len() <= max {
        return s;
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// A STATUSTEXT `"{prefix}: {body}"`, one line, cut to 50 bytes.
pub fn statustext(prefix: &str, severity: MavSeverity, body: &str) -> MavMessage {
    let line: String = format!("{prefix}: {body}")
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: truncate(&line, STATUSTEXT_LEN).into(),
    })
}

/// The STATUSTEXT announcing a change.
pub fn change_statustext(prefix: &str, change: &StateChange) -> MavMessage {
    let (severity, body) = change_text(change);
    statustext(prefix, severity, &body)
}

/// The STATUSTEXT stating the current state.
pub fn state_statustext(prefix: &str, state: &State) -> MavMessage {
    let (severity, body) = describe(state);
    statustext(prefix, severity, &body)
}

/// NAMED_VALUE_INT; `name` must be at most 10 bytes (it is cut otherwise).
pub fn named_int(name: &str, value: i32, time_boot_ms: u32) -> MavMessage {
    debug_assert!(name.len() <= NAME_LEN, "{name} is longer than {NAME_LEN}");
    MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
        time_boot_ms,
        value,
        name: truncate(name, NAME_LEN).into(),
    })
}

/// NAMED_VALUE_FLOAT; `name` must be at most 10 bytes (it is cut otherwise).
pub fn named_float(name: &str, value: f32, time_boot_ms: u32) -> MavMessage {
    debug_assert!(name.len() <= NAME_LEN, "{name} is longer than {NAME_LEN}");
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value,
        name: truncate(name, NAME_LEN).into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::Var;

    fn text(m: &MavMessage) -> (MavSeverity, String) {
        match m {
            MavMessage::STATUSTEXT(d) => (d.severity, d.text.to_str().unwrap().to_string()),
            other => panic!("not a STATUSTEXT: {other:?}"),
        }
    }

    fn drift() -> State {
        State::Fault {
            class: FaultClass::Drift,
            var: Var::RollRate,
            confidence: 0.968,
        }
    }

    fn change(from: State, to: State) -> StateChange {
        StateChange { from, to, t_s: 0.0 }
    }

    #[test]
    fn heartbeat_tells_the_state() {
        let status = |s: &State| match heartbeat(s) {
            MavMessage::HEARTBEAT(h) => {
                assert_eq!(h.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
                h.system_status
            }
            _ => unreachable!(),
        };
        assert_eq!(
            status(&State::Warmup { fill: 3, len: 100 }),
            MavState::MAV_STATE_STANDBY
        );
        assert_eq!(
            status(&State::Stale { reason: "x".into() }),
            MavState::MAV_STATE_STANDBY
        );
        assert_eq!(status(&State::Idle), MavState::MAV_STATE_STANDBY);
        assert_eq!(status(&State::Healthy), MavState::MAV_STATE_ACTIVE);
        assert_eq!(status(&drift()), MavState::MAV_STATE_CRITICAL);
    }

    #[test]
    fn statustexts_are_short_prefixed_and_graded() {
        use MavSeverity::*;
        let t = |from, to| text(&change_statustext("uavdiag", &change(from, to)));
        assert_eq!(
            t(State::Healthy, drift()),
            (MAV_SEVERITY_CRITICAL, "uavdiag: DRIFT roll_rate 97%".into())
        );
        assert_eq!(
            t(drift(), State::Healthy),
            (MAV_SEVERITY_NOTICE, "uavdiag: healthy again".into())
        );
        assert_eq!(
            t(
                State::Healthy,
                State::Stale {
                    reason: "no RAW_IMU".into()
                }
            ),
            (
                MAV_SEVERITY_WARNING,
                "uavdiag: telemetry stale (no RAW_IMU)".into()
            )
        );
        assert_eq!(
            t(
                State::Warmup {
                    fill: 100,
                    len: 100
                },
                State::Healthy
            ),
            (MAV_SEVERITY_INFO, "uavdiag: healthy".into())
        );
        assert_eq!(
            t(
                State::Stale {
                    reason: "link down".into()
                },
                State::Warmup { fill: 0, len: 100 }
            ),
            (
                MAV_SEVERITY_NOTICE,
                "uavdiag: telemetry back, warming up".into()
            )
        );
        assert_eq!(
            t(State::Healthy, State::Idle),
            (MAV_SEVERITY_INFO, "uavdiag: disarmed, idle".into())
        );
        assert_eq!(
            t(State::Idle, State::Warmup { fill: 0, len: 100 }),
            (MAV_SEVERITY_INFO, "uavdiag: armed, warming up".into())
        );
        assert_eq!(
            text(&state_statustext(
                "uavdiag",
                &State::Warmup { fill: 37, len: 100 }
            )),
            (MAV_SEVERITY_INFO, "uavdiag: warming up (37/100)".into())
        );
    }

    #[test]
    fn every_possible_text_fits_in_one_statustext() {
        let mut states = vec![
            State::Healthy,
            State::Warmup { fill: 99, len: 100 },
            State::Idle,
        ];
        for c in FaultClass::FAULTS {
            for v in Var::ALL {
                states.push(State::Fault {
                    class: c,
                    var: v,
                    confidence: 1.0,
                });
            }
        }
        for name in ["ATTITUDE", "SERVO_OUTPUT_RAW", "SCALED_IMU2", "HIGHRES_IMU"] {
            states.push(State::Stale {
                reason: format!("no {name}"),
            });
        }
        for s in &states {
            let (_, body) = describe(s);
            let full = format!("uavdiag: {body}");
            assert!(
                full.len() <= STATUSTEXT_LEN,
                "{full:?} is {} bytes",
                full.len()
            );
            assert_eq!(text(&state_statustext("uavdiag", s)).1, full);
        }
    }

    #[test]
    fn a_full_window_without_a_confident_tick_is_undecided_not_warming_up() {
        let (_, filling) = describe(&State::Warmup { fill: 99, len: 100 });
        assert_eq!(filling, "warming up (99/100)");
        let (_, full) = describe(&State::Warmup {
            fill: 100,
            len: 100,
        });
        assert_eq!(full, "undecided: model not confident");
        // Before the window length is known: still warming up.
        let (_, unknown) = describe(&State::Warmup { fill: 0, len: 0 });
        assert_eq!(unknown, "warming up (0/0)");
    }

    #[test]
    fn long_or_multiline_text_is_cut_on_a_char_boundary() {
        let m = statustext("uavdiag", MavSeverity::MAV_SEVERITY_INFO, &"é".repeat(40));
        let (_, t) = text(&m);
        assert!(t.len() <= 50 && t.starts_with("uavdiag: é"), "{t}");
        let (_, t) = text(&statustext("p", MavSeverity::MAV_SEVERITY_INFO, "a\nb"));
        assert_eq!(t, "p: a b");
    }
}
