//! The daemon's status (kept up to date by the daemon) and how it travels:
//! encoded as NAMED_VALUE_INT/FLOAT `st_*` in reply to a request, decoded by
//! the status client ([`StatusReport`]) back into a readable table. Both
//! directions live here so the names cannot drift apart.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavSeverity, MavState, ATTITUDE_DATA,
    ONBOARD_COMPUTER_STATUS_DATA, SERVO_OUTPUT_RAW_DATA,
};
use mavlink::{Message, MessageData};

use super::decide::State;
use super::report::{named_float, named_int};
use crate::classes::FaultClass;
use crate::link::SigningCounts;
use crate::model::Inference;
use crate::telemetry::imu_source::ImuSource;
use crate::variables::Var;

/// Event counters (monotonic since start).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames the MAVLink parser rejected (valid CRC, undecodable payload).
    pub corrupt_frames: u64,
    /// Frames missing from the autopilot's sequence numbers (CRC failures, drops).
    pub lost_frames: u64,
    /// Messages from systems/components other than the autopilot.
    pub foreign_messages: u64,
    /// Readings refused for NaN/inf values.
    pub nan_rejected: u64,
    /// Telemetry holes longer than max_gap_s.
    pub gaps: u64,
    /// Autopilot clock going backwards (reboot, log replay).
    pub clock_resets: u64,
    /// Link reconnections.
    pub reconnects: u64,
    /// Outgoing messages dropped (no peer yet, no system id yet, link down, queue full).
    pub dropped_outgoing: u64,
    /// Inferences run.
    pub inferences: u64,
    /// Ticks whose inference was skipped because the previous one was still running.
    pub inferences_skipped: u64,
    /// Inferences that failed (the model refused the window or crashed).
    pub inference_errors: u64,
    /// `[link.signing]`: 0 off, 1 incoming checked, 2 and outgoing signed.
    pub signing: u64,
    /// What signing let in and refused.
    pub signing_counts: SigningCounts,
}

/// Everything the daemon can tell about itself.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonStatus {
    pub state: State,
    /// The autopilot's clock (ms since its boot) at the tick `state` is
    /// about (see `Diagnostician::as_of_s`): the `time_boot_ms` of the
    /// `diag_*` values.
    pub state_time_boot_ms: u32,
    pub last_inference: Option<Inference>,
    pub window_fill: usize,
    pub window_len: usize,
    /// Received rates from the autopilot, Hz, by MAVLink message id.
    pub rates: BTreeMap<u32, f32>,
    /// The IMU message the accelerations (and, but for `attitude`, the body
    /// rates) come from: the one in use, else the one asked for (for
    /// `st_hz_imu`).
    pub imu_message_id: u32,
    /// Where the body rates are read from now (`st_imu`); None while
    /// `gyro_source = auto` has chosen none.
    pub imu_source: Option<ImuSource>,
    pub counters: Counters,
    pub inference_last_ms: Option<f32>,
    pub inference_median_ms: Option<f32>,
    pub inference_p99_ms: Option<f32>,
    /// Seconds since the daemon started.
    pub uptime_s: f64,
}

impl DaemonStatus {
    pub fn new(window_len: usize, imu_message_id: u32) -> DaemonStatus {
        DaemonStatus {
            state: State::Warmup {
                fill: 0,
                len: window_len,
            },
            state_time_boot_ms: 0,
            last_inference: None,
            window_fill: 0,
            window_len,
            rates: BTreeMap::new(),
            imu_message_id,
            imu_source: None,
            counters: Counters::default(),
            inference_last_ms: None,
            inference_median_ms: None,
            inference_p99_ms: None,
            uptime_s: 0.0,
        }
    }
}

fn sat(n: u64) -> i32 {
    i32::try_from(n).unwrap_or(i32::MAX)
}

/// The `st_*` values, in this order (`st_uptime` last):
/// `st_state` INT (0 warmup, 1 healthy, 2 fault, 3 stale), `st_fill` and
/// `st_len` INT (window samples), `st_inf_ms`, `st_inf_med` and `st_inf_p99`
/// FLOAT (last, median and p99 inference ms, -1 before the first), `st_hz_att`, `st_hz_imu`, `st_hz_pwm`
/// FLOAT (ATTITUDE, the IMU message, SERVO_OUTPUT_RAW), `st_imu` INT (the
/// MAVLink id of the message the body rates are read from: 27 RAW_IMU, 26
/// SCALED_IMU, 116/129 SCALED_IMU2/3, 105 HIGHRES_IMU, 30 ATTITUDE; -1 none
/// yet), counters INT `st_corrupt`, `st_lost`, `st_foreign`, `st_nan`, `st_gaps`, `st_clkrst`,
/// `st_reconn`, `st_dropped`, `st_infer`, `st_skipped`, `st_inf_err`,
/// signing INT `st_signing` (0 off, 1 incoming checked, 2 and outgoing
/// signed), `st_sig_ok` (valid signatures), `st_uns_ok` (unsigned let in),
/// `st_rf_uns`, `st_rf_bad`, `st_rf_rep` (refused: unsigned, bad signature,
/// replayed), `st_rf_cmd` (refused commands), and
/// `st_uptime` INT (s). `st_state` 4 is idle (vehicle disarmed).
pub fn status_values(s: &DaemonStatus, time_boot_ms: u32) -> Vec<MavMessage> {
    let t = time_boot_ms;
    let rate = |id: u32| s.rates.get(&id).copied().unwrap_or(0.0);
    let c = &s.counters;
    vec![
        named_int("st_state", s.state.code(), t),
        named_int("st_fill", sat(s.window_fill as u64), t),
        named_int("st_len", sat(s.window_len as u64), t),
        named_float("st_inf_ms", s.inference_last_ms.unwrap_or(-1.0), t),
        named_float("st_inf_med", s.inference_median_ms.unwrap_or(-1.0), t),
        named_float("st_inf_p99", s.inference_p99_ms.unwrap_or(-1.0), t),
        named_float("st_hz_att", rate(ATTITUDE_DATA::ID), t),
        named_float("st_hz_imu", rate(s.imu_message_id), t),
        named_float("st_hz_pwm", rate(SERVO_OUTPUT_RAW_DATA::ID), t),
        named_int(
            "st_imu",
            s.imu_source
                .map_or(-1, |i| sat(u64::from(i.gyro_message_id()))),
            t,
        ),
        named_int("st_corrupt", sat(c.corrupt_frames), t),
        named_int("st_lost", sat(c.lost_frames), t),
        named_int("st_foreign", sat(c.foreign_messages), t),
        named_int("st_nan", sat(c.nan_rejected), t),
        named_int("st_gaps", sat(c.gaps), t),
        named_int("st_clkrst", sat(c.clock_resets), t),
        named_int("st_reconn", sat(c.reconnects), t),
        named_int("st_dropped", sat(c.dropped_outgoing), t),
        named_int("st_infer", sat(c.inferences), t),
        named_int("st_skipped", sat(c.inferences_skipped), t),
        named_int("st_inf_err", sat(c.inference_errors), t),
        named_int("st_signing", sat(c.signing), t),
        named_int("st_sig_ok", sat(c.signing_counts.signed_valid), t),
        named_int("st_uns_ok", sat(c.signing_counts.unsigned_accepted), t),
        named_int("st_rf_uns", sat(c.signing_counts.refused_unsigned), t),
        named_int("st_rf_bad", sat(c.signing_counts.refused_bad_signature), t),
        named_int("st_rf_rep", sat(c.signing_counts.refused_replay), t),
        named_int("st_rf_cmd", sat(c.signing_counts.refused_commands), t),
        named_int(
            "st_uptime",
            s.uptime_s.max(0.0).min(i32::MAX as f64) as i32,
            t,
        ),
    ]
}

/// What a status client gathered from one component's replies.
#[derive(Debug, Clone, Default)]
pub struct StatusReport {
    /// The replying (system, component).
    pub from: Option<(u8, u8)>,
    pub ack: Option<MavResult>,
    pub heartbeat: Option<MavState>,
    pub text: Option<(MavSeverity, String)>,
    pub ints: BTreeMap<String, i32>,
    pub floats: BTreeMap<String, f32>,
    pub computer: Option<ONBOARD_COMPUTER_STATUS_DATA>,
}

impl StatusReport {
    /// Takes in one reply; returns whether it was one of ours to keep.
    pub fn absorb(&mut self, msg: &MavMessage) -> bool {
        match msg {
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                self.ack = Some(a.result);
            }
            MavMessage::HEARTBEAT(h) => self.heartbeat = Some(h.system_status),
            MavMessage::STATUSTEXT(t) => {
                let text =
                    String::from_utf8_lossy(t.text.split(|&b| b == 0).next().unwrap_or_default())
                        .into_owned();
                self.text = Some((t.severity, text));
            }
            MavMessage::NAMED_VALUE_INT(v) => {
                self.ints.insert(name_of(&v.name), v.value);
            }
            MavMessage::NAMED_VALUE_FLOAT(v) => {
                self.floats.insert(name_of(&v.name), v.value);
            }
            MavMessage::ONBOARD_COMPUTER_STATUS(c) => self.computer = Some(c.clone()),
            _ => return false,
        }
        true
    }

    /// The whole reply burst has arrived (its last value is `st_uptime`).
    pub fn is_complete(&self) -> bool {
        self.ack.is_some()
            && self.computer.is_some()
            && self.text.is_some()
            && self.ints.contains_key("st_uptime")
    }

    /// A table for people.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let row = |out: &mut String, k: &str, v: String| {
            let _ = writeln!(out, "  {k:<12} {v}");
        };
        match self.from {
            Some((s, c)) => {
                let _ = writeln!(out, "uavdiag on system {s}, component {c}");
            }
            None => out.push_str("uavdiag\n"),
        }
        let int = |k: &str| self.ints.get(k).copied();
        let float = |k: &str| self.floats.get(k).copied();
        let state = match int("st_state").or(int("diag_state")) {
            Some(0) => "warming up",
            Some(1) => "healthy",
            Some(2) => "FAULT",
            Some(3) => "stale",
            Some(4) => "idle (vehicle disarmed)",
            Some(_) => "unknown",
            None => "-",
        };
        let hb = self
            .heartbeat
            .map(|h| format!(" (HEARTBEAT {})", state_word(h)))
            .unwrap_or_default();
        row(&mut out, "state", format!("{state}{hb}"));
        if let Some((sev, text)) = &self.text {
            row(
                &mut out,
                "message",
                format!("{text} [{}]", severity_word(*sev)),
            );
        }
        if let Some(c) = int("diag_cls").and_then(|c| usize::try_from(c).ok()) {
            let class = FaultClass::from_index(c).map_or("?", |c| c.name());
            let var = int("diag_var")
                .and_then(|v| usize::try_from(v).ok())
                .and_then(Var::from_index)
                .map(|v| format!(" on {v}"))
                .unwrap_or_default();
            let conf = float("diag_conf")
                .map(|p| format!(", p = {p:.2}"))
                .unwrap_or_default();
            row(&mut out, "diagnosis", format!("{class}{var}{conf}"));
        }
        if let (Some(f), Some(l)) = (int("st_fill"), int("st_len")) {
            row(&mut out, "window", format!("{f}/{l} samples"));
        }
        let ms = |v: Option<f32>| match v {
            Some(x) if x >= 0.0 => format!("{x:.2} ms"),
            _ => "-".to_string(),
        };
        row(
            &mut out,
            "inference",
            format!(
                "last {}, median {}, p99 {}, {} runs, {} skipped (busy), {} failed",
                ms(float("st_inf_ms")),
                ms(float("st_inf_med")),
                ms(float("st_inf_p99")),
                int("st_infer").map_or("-".into(), |n| n.to_string()),
                int("st_skipped").map_or("-".into(), |n| n.to_string()),
                int("st_inf_err").map_or("-".into(), |n| n.to_string())
            ),
        );
        let hz = |k: &str| float(k).map_or("-".into(), |v| format!("{v:.1}"));
        row(
            &mut out,
            "rates (Hz)",
            format!(
                "ATTITUDE {}, IMU {}, SERVO_OUTPUT_RAW {}",
                hz("st_hz_att"),
                hz("st_hz_imu"),
                hz("st_hz_pwm")
            ),
        );
        if let Some(id) = int("st_imu") {
            let name = u32::try_from(id)
                .ok()
                .and_then(MavMessage::default_message_from_id)
                .map_or("none yet".into(), |m| m.message_name().to_string());
            row(&mut out, "body rates", format!("from {name}"));
        }
        let n = |k: &str| int(k).map_or("-".into(), |v| v.to_string());
        row(
            &mut out,
            "link",
            format!(
                "corrupt {}, lost {}, foreign {}, reconnects {}, dropped out {}",
                n("st_corrupt"),
                n("st_lost"),
                n("st_foreign"),
                n("st_reconn"),
                n("st_dropped")
            ),
        );
        row(
            &mut out,
            "telemetry",
            format!(
                "NaN rejected {}, gaps {}, clock resets {}",
                n("st_nan"),
                n("st_gaps"),
                n("st_clkrst")
            ),
        );
        match int("st_signing") {
            Some(mode @ 1..) => row(
                &mut out,
                "signing",
                format!(
                    "{}; signed in {}, unsigned accepted {}; refused: unsigned {}, bad signature {}, replayed {} ({} commands)",
                    if mode >= 2 { "on, outgoing signed" } else { "on, outgoing NOT signed" },
                    n("st_sig_ok"),
                    n("st_uns_ok"),
                    n("st_rf_uns"),
                    n("st_rf_bad"),
                    n("st_rf_rep"),
                    n("st_rf_cmd")
                ),
            ),
            Some(_) => row(&mut out, "signing", "off".into()),
            None => {}
        }
        if let Some(u) = int("st_uptime") {
            row(&mut out, "uptime", duration(u64::try_from(u).unwrap_or(0)));
        }
        if let Some(c) = &self.computer {
            row(&mut out, "host", host_line(c));
        }
        out
    }
}

fn name_of<const N: usize>(name: &mavlink::types::CharArray<N>) -> String {
    String::from_utf8_lossy(name.split(|&b| b == 0).next().unwrap_or_default()).into_owned()
}

fn state_word(s: MavState) -> &'static str {
    match s {
        MavState::MAV_STATE_STANDBY => "STANDBY",
        MavState::MAV_STATE_ACTIVE => "ACTIVE",
        MavState::MAV_STATE_CRITICAL => "CRITICAL",
        MavState::MAV_STATE_EMERGENCY => "EMERGENCY",
        MavState::MAV_STATE_BOOT => "BOOT",
        _ => "other",
    }
}

fn severity_word(s: MavSeverity) -> &'static str {
    use MavSeverity::*;
    match s {
        MAV_SEVERITY_EMERGENCY => "EMERGENCY",
        MAV_SEVERITY_ALERT => "ALERT",
        MAV_SEVERITY_CRITICAL => "CRITICAL",
        MAV_SEVERITY_ERROR => "ERROR",
        MAV_SEVERITY_WARNING => "WARNING",
        MAV_SEVERITY_NOTICE => "NOTICE",
        MAV_SEVERITY_INFO => "INFO",
        MAV_SEVERITY_DEBUG => "DEBUG",
    }
}

fn duration(s: u64) -> String {
    let (d, h, m, s) = (s / 86400, s / 3600 % 24, s / 60 % 60, s % 60);
    if d > 0 {
        format!("{d}d {h:02}h {m:02}m {s:02}s")
    } else {
        format!("{h:02}h {m:02}m {s:02}s")
    }
}

fn host_line(c: &ONBOARD_COMPUTER_STATUS_DATA) -> String {
    let mut parts = vec![format!("up {}", duration(u64::from(c.uptime) / 1000))];
    let cores: Vec<String> = c
        .cpu_cores
        .iter()
        .filter(|&&p| p != u8::MAX)
        .map(|p| format!("{p}%"))
        .collect();
    if !cores.is_empty() {
        parts.push(format!("CPU {}", cores.join(" ")));
    }
    if c.ram_total != u32::MAX && c.ram_usage != u32::MAX {
        parts.push(format!("RAM {}/{} MiB", c.ram_usage, c.ram_total));
    }
    let temps: Vec<String> = std::iter::once(c.temperature_board)
        .chain(c.temperature_core.iter().copied())
        .filter(|&t| t != i8::MAX)
        .map(|t| format!("{t} C"))
        .collect();
    if !temps.is_empty() {
        parts.push(format!("temp {}", temps.join(" ")));
    }
    parts.join(", ")
}

/// The periodic diagnosis values:
/// - `diag_state` INT: 0 warmup, 1 healthy, 2 fault, 3 stale, 4 idle (disarmed)
/// - `diag_cls` INT: class index (0 healthy .. 5 scale), -1 while warming up, stale or idle
/// - `diag_var` INT: index of the blamed variable in a fault, else -1
/// - `diag_conf` FLOAT: probability of the reported class (0 when none)
/// - `diag_fill` FLOAT: window fill, 0..1
///
/// All stamped with [`DaemonStatus::state_time_boot_ms`].
pub fn named_values(status: &DaemonStatus) -> Vec<MavMessage> {
    let time_boot_ms = status.state_time_boot_ms;
    let (cls, var, conf) = match &status.state {
        State::Fault {
            class,
            var,
            confidence,
        } => (class.index() as i32, var.index() as i32, *confidence),
        State::Healthy => {
            let p = status
                .last_inference
                .map_or(0.0, |i| i.class_probs[FaultClass::Healthy.index()]);
            (FaultClass::Healthy.index() as i32, -1, p)
        }
        State::Warmup { .. } | State::Stale { .. } | State::Idle => (-1, -1, 0.0),
    };
    let fill = if status.window_len == 0 {
        0.0
    } else {
        status.window_fill as f32 / status.window_len as f32
    };
    vec![
        named_int("diag_state", status.state.code(), time_boot_ms),
        named_int("diag_cls", cls, time_boot_ms),
        named_int("diag_var", var, time_boot_ms),
        named_float("diag_conf", conf, time_boot_ms),
        named_float("diag_fill", fill, time_boot_ms),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnosis::report;

    #[test]
    fn status_values_round_trip_through_a_report() {
        let mut s = DaemonStatus::new(100, 26);
        s.imu_source = Some(ImuSource::ScaledImu);
        s.state = State::Fault {
            class: FaultClass::Lock,
            var: Var::PitchRate,
            confidence: 0.93,
        };
        s.window_fill = 100;
        s.rates.insert(30, 20.0);
        s.rates.insert(26, 19.5);
        s.rates.insert(36, 10.0);
        s.counters.corrupt_frames = 3;
        s.counters.lost_frames = 7;
        s.counters.reconnects = 1;
        s.counters.inferences = 420;
        s.counters.inferences_skipped = 2;
        s.inference_last_ms = Some(2.5);
        s.inference_median_ms = Some(2.0);
        s.inference_p99_ms = Some(4.25);
        s.uptime_s = 3723.4;

        let mut r = StatusReport::default();
        for m in status_values(&s, 1)
            .iter()
            .chain(&named_values(&s))
            .chain([&report::state_statustext("uavdiag", &s.state)])
        {
            assert!(r.absorb(m));
            if let MavMessage::NAMED_VALUE_INT(v) = m {
                assert!(name_of(&v.name).len() <= 10);
            }
        }
        assert_eq!(r.ints["st_state"], 2);
        assert_eq!(r.ints["st_corrupt"], 3);
        assert_eq!(r.ints["st_lost"], 7);
        assert_eq!(r.ints["st_uptime"], 3723);
        assert_eq!(r.floats["st_hz_imu"], 19.5);
        assert_eq!(r.ints["st_imu"], 26);
        assert_eq!(r.floats["st_inf_p99"], 4.25);
        assert!(!r.is_complete(), "no ack or computer status yet");
        let table = r.render();
        for needle in [
            "FAULT",
            "uavdiag: LOCK pitch_rate 93% [CRITICAL]",
            "lock on pitch_rate, p = 0.93",
            "100/100 samples",
            "last 2.50 ms, median 2.00 ms, p99 4.25 ms, 420 runs, 2 skipped (busy), 0 failed",
            "ATTITUDE 20.0, IMU 19.5, SERVO_OUTPUT_RAW 10.0",
            "body rates   from SCALED_IMU",
            "corrupt 3, lost 7",
            "01h 02m 03s",
        ] {
            assert!(table.contains(needle), "{needle:?} not in\n{table}");
        }
    }

    #[test]
    fn unrelated_messages_are_not_absorbed() {
        let mut r = StatusReport::default();
        let m = MavMessage::ATTITUDE(Default::default());
        assert!(!r.absorb(&m));
    }

    #[test]
    fn named_values_carry_the_diagnosis() {
        let mut st = DaemonStatus::new(100, 27);
        st.state = State::Fault {
            class: FaultClass::Drift,
            var: Var::RollRate,
            confidence: 0.968,
        };
        st.window_fill = 100;
        st.state_time_boot_ms = 1234;
        let msgs = named_values(&st);
        let mut ints = std::collections::BTreeMap::new();
        let mut floats = std::collections::BTreeMap::new();
        for m in &msgs {
            match m {
                MavMessage::NAMED_VALUE_INT(d) => {
                    assert_eq!(d.time_boot_ms, 1234);
                    ints.insert(d.name.to_str().unwrap().to_string(), d.value);
                }
                MavMessage::NAMED_VALUE_FLOAT(d) => {
                    assert_eq!(d.time_boot_ms, 1234);
                    floats.insert(d.name.to_str().unwrap().to_string(), d.value);
                }
                _ => panic!("{m:?}"),
            }
        }
        assert_eq!(ints["diag_state"], 2);
        assert_eq!(ints["diag_cls"], FaultClass::Drift.index() as i32);
        assert_eq!(ints["diag_var"], Var::RollRate.index() as i32);
        assert_eq!(floats["diag_conf"], 0.968);
        assert_eq!(floats["diag_fill"], 1.0);

        st.state = State::Warmup { fill: 25, len: 100 };
        st.window_fill = 25;
        let msgs = named_values(&st);
        assert!(matches!(&msgs[1], MavMessage::NAMED_VALUE_INT(d) if d.value == -1));
        assert!(matches!(&msgs[4], MavMessage::NAMED_VALUE_FLOAT(d) if d.value == 0.25));
    }
}
