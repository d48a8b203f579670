//! Which telemetry the vehicle sends and how often, as ArduCopter decides it:
//! per-message intervals that start from the stream-group defaults (the
//! `SRn_*` parameters) and that MAV_CMD_SET_MESSAGE_INTERVAL and the legacy
//! REQUEST_DATA_STREAM change.
//!
//! The simulator produces every message at a fixed base rate; the table
//! decides which of them go out (a decimation on the vehicle clock), so a
//! requested rate is met on average and a rate above the base is met at the
//! base rate (ArduPilot too sends as fast as its scheduler can, no faster).
//!
//! ArduCopter's `SRn_*` defaults are all 0 (ArduPilot's GCS_Param.cpp): out
//! of the box a copter sends only HEARTBEAT until a ground station or a
//! companion asks. SCALED_IMU and HIGHRES_IMU belong to no stream group: only
//! a message interval turns them on.

// REQUEST_DATA_STREAM, its stream groups and GET_MESSAGE_INTERVAL are
// deprecated in MAVLink but ArduPilot honours them, and MAVProxy and Mission
// Planner still send REQUEST_DATA_STREAM.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavDataStream, MavResult, ATTITUDE_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA, RAW_IMU_DATA,
    SCALED_IMU_DATA, SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA,
};
use mavlink::MessageData;

/// A message the simulated vehicle can send.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamInfo {
    pub id: u32,
    pub name: &'static str,
    /// The stream group whose `SRn_*` rate is its default (None: no group).
    pub group: Option<MavDataStream>,
    /// Rate at which the simulator produces it (Hz): the most it can be sent at.
    pub base_hz: f64,
}

/// The fastest any stream goes (Hz): the daemon asks for twice its 50 Hz tick.
pub const BASE_HZ: f64 = 100.0;
/// HEARTBEAT is always on at 1 Hz unless asked otherwise.
const HEARTBEAT_HZ: f64 = 1.0;

/// Every stream, in a fixed order.
pub const STREAMS: [StreamInfo; 7] = [
    StreamInfo {
        id: HEARTBEAT_DATA::ID,
        name: "HEARTBEAT",
        group: None,
        base_hz: 10.0,
    },
    StreamInfo {
        id: SYSTEM_TIME_DATA::ID,
        name: "SYSTEM_TIME",
        group: Some(MavDataStream::MAV_DATA_STREAM_EXTRA3),
        base_hz: 10.0,
    },
    StreamInfo {
        id: ATTITUDE_DATA::ID,
        name: "ATTITUDE",
        group: Some(MavDataStream::MAV_DATA_STREAM_EXTRA1),
        base_hz: BASE_HZ,
    },
    StreamInfo {
        id: SERVO_OUTPUT_RAW_DATA::ID,
        name: "SERVO_OUTPUT_RAW",
        group: Some(MavDataStream::MAV_DATA_STREAM_RC_CHANNELS),
        base_hz: BASE_HZ,
    },
    StreamInfo {
        id: RAW_IMU_DATA::ID,
        name: "RAW_IMU",
        group: Some(MavDataStream::MAV_DATA_STREAM_RAW_SENSORS),
        base_hz: BASE_HZ,
    },
    StreamInfo {
        id: SCALED_IMU_DATA::ID,
        name: "SCALED_IMU",
        group: None,
        base_hz: BASE_HZ,
    },
    StreamInfo {
        id: HIGHRES_IMU_DATA::ID,
        name: "HIGHRES_IMU",
        group: None,
        base_hz: BASE_HZ,
    },
];

fn index_of(id: u32) -> Option<usize> {
    STREAMS.iter().position(|s| s.id == id)
}

/// The stream info of a message id, if the vehicle sends it.
pub fn stream(id: u32) -> Option<&'static StreamInfo> {
    index_of(id).map(|i| &STREAMS[i])
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    /// Seconds between sends; None: off.
    interval_s: Option<f64>,
    /// Vehicle time of the next send.
    next_s: f64,
    /// One instance asked for (MAV_CMD_REQUEST_MESSAGE).
    once: bool,
}

/// Per-message send intervals and the decimation that applies them.
#[derive(Debug, Clone)]
pub struct StreamTable {
    group_hz: f64,
    slots: [Slot; STREAMS.len()],
}

impl StreamTable {
    /// Every stream group at `group_hz` (ArduCopter's `SRn_*`; 0 = off, the
    /// ArduCopter default), HEARTBEAT at 1 Hz.
    pub fn new(group_hz: f64) -> StreamTable {
        let group_hz = if group_hz.is_finite() {
            group_hz.max(0.0)
        } else {
            0.0
        };
        let mut t = StreamTable {
            group_hz,
            slots: [Slot {
                interval_s: None,
                next_s: 0.0,
                once: false,
            }; STREAMS.len()],
        };
        t.reset();
        t
    }

    /// Back to the defaults, as after an autopilot reboot.
    pub fn reset(&mut self) {
        for i in 0..STREAMS.len() {
            self.slots[i] = Slot {
                interval_s: self.default_interval(i),
                next_s: 0.0,
                once: false,
            };
        }
    }

    fn default_interval(&self, i: usize) -> Option<f64> {
        let s = &STREAMS[i];
        let hz = if s.id == HEARTBEAT_DATA::ID {
            HEARTBEAT_HZ
        } else if s.group.is_some() {
            self.group_hz
        } else {
            0.0
        };
        (hz > 0.0).then(|| 1.0 / hz)
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` -1 turns the message off,
    /// 0 restores its default, above 0 is the interval. A message the vehicle
    /// does not send is DENIED (as ArduPilot answers for a message it has no
    /// sender for).
    pub fn set_interval(&mut self, message_id: u32, interval_us: f32) -> MavResult {
        let Some(i) = index_of(message_id) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        if !interval_us.is_finite() {
            return MavResult::MAV_RESULT_DENIED;
        }
        let interval = if interval_us < -0.5 {
            None
        } else if interval_us < 0.5 {
            self.default_interval(i)
        } else {
            Some(f64::from(interval_us) * 1e-6)
        };
        self.slots[i].interval_s = interval;
        // Start the new schedule at the next instance.
        self.slots[i].next_s = 0.0;
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// MAV_CMD_GET_MESSAGE_INTERVAL / MESSAGE_INTERVAL: the interval in µs, -1
    /// when off, 0 when the vehicle does not send that message.
    pub fn interval_us(&self, message_id: u32) -> i32 {
        match index_of(message_id) {
            None => 0,
            Some(i) => match self.slots[i].interval_s {
                None => -1,
                Some(s) => (s * 1e6).round().min(i32::MAX as f64) as i32,
            },
        }
    }

    /// The rate the stream actually goes at (Hz): the requested one, capped
    /// by the base rate; 0 when off.
    pub fn effective_hz(&self, message_id: u32) -> f64 {
        match index_of(message_id) {
            None => 0.0,
            Some(i) => self.slots[i]
                .interval_s
                .map_or(0.0, |s| (1.0 / s).min(STREAMS[i].base_hz)),
        }
    }

    /// MAV_CMD_REQUEST_MESSAGE: send the next instance whatever the interval.
    pub fn request_once(&mut self, message_id: u32) -> MavResult {
        match index_of(message_id) {
            Some(i) => {
                self.slots[i].once = true;
                MavResult::MAV_RESULT_ACCEPTED
            }
            None => MavResult::MAV_RESULT_DENIED,
        }
    }

    /// REQUEST_DATA_STREAM (what MAVProxy and Mission Planner send): every
    /// message of the group at `rate_hz`, or off. ArduPilot does not answer it.
    pub fn set_data_stream(&mut self, stream_id: u8, rate_hz: u16, start: bool) {
        let all = stream_id == MavDataStream::MAV_DATA_STREAM_ALL as u8;
        let interval = (start && rate_hz > 0).then(|| 1.0 / f64::from(rate_hz));
        for (slot, s) in self.slots.iter_mut().zip(&STREAMS) {
            let Some(g) = s.group else { continue };
            if all || g as u8 == stream_id {
                slot.interval_s = interval;
                slot.next_s = 0.0;
            }
        }
    }

    /// Whether the instance of `message_id` produced at vehicle time `t_s`
    /// goes out. Instances come at the stream's base rate (with jitter); a
    /// send is due from half a base period before its time, so a rate equal
    /// to the base loses nothing to jitter.
    pub fn due(&mut self, message_id: u32, t_s: f64) -> bool {
        let Some(i) = index_of(message_id) else {
            return false;
        };
        let half_base = 0.5 / STREAMS[i].base_hz;
        let slot = &mut self.slots[i];
        if std::mem::take(&mut slot.once) {
            return true;
        }
        let Some(interval) = slot.interval_s else {
            return false;
        };
        if t_s + half_base < slot.next_s {
            return false;
        }
        // Keep the schedule (the average rate) unless it fell behind by more
        // than one interval (a new interval, a pause, a clock reset).
        slot.next_s = if slot.next_s + interval < t_s || slot.next_s > t_s + interval {
            t_s + interval
        } else {
            slot.next_s + interval
        };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Instances at the base rate over `secs`, returns how many went out.
    fn sent(t: &mut StreamTable, id: u32, secs: f64) -> usize {
        let base = stream(id).unwrap().base_hz;
        let n = (secs * base) as usize;
        // A deterministic ±1 ms jitter.
        (0..n)
            .filter(|&k| {
                let j = if k % 3 == 0 { 1e-3 } else { -0.7e-3 };
                t.due(id, 100.0 + k as f64 / base + j)
            })
            .count()
    }

    #[test]
    fn arducopter_defaults_send_only_the_heartbeat() {
        let mut t = StreamTable::new(0.0);
        assert_eq!(sent(&mut t, HEARTBEAT_DATA::ID, 10.0), 10);
        for s in &STREAMS[1..] {
            assert_eq!(sent(&mut t, s.id, 10.0), 0, "{}", s.name);
            assert_eq!(t.interval_us(s.id), -1);
        }
    }

    #[test]
    fn group_rates_apply_to_their_messages_only() {
        let mut t = StreamTable::new(4.0);
        assert_eq!(sent(&mut t, ATTITUDE_DATA::ID, 10.0), 40);
        assert_eq!(sent(&mut t, RAW_IMU_DATA::ID, 10.0), 40);
        assert_eq!(sent(&mut t, SCALED_IMU_DATA::ID, 10.0), 0);
        assert_eq!(sent(&mut t, HIGHRES_IMU_DATA::ID, 10.0), 0);
    }

    #[test]
    fn message_intervals_are_met_on_average() {
        let mut t = StreamTable::new(0.0);
        for (us, expect) in [
            (50_000.0, 200),
            (33_333.0, 300),
            (10_000.0, 1000),
            (1_000.0, 1000),
        ] {
            assert_eq!(
                t.set_interval(RAW_IMU_DATA::ID, us),
                MavResult::MAV_RESULT_ACCEPTED
            );
            let n = sent(&mut t, RAW_IMU_DATA::ID, 10.0) as i64;
            assert!(
                (n - expect).abs() <= 1,
                "{us} µs: {n} sent, {expect} expected"
            );
        }
        assert!((t.effective_hz(RAW_IMU_DATA::ID) - 100.0).abs() < 1e-9);
        t.set_interval(RAW_IMU_DATA::ID, -1.0);
        assert_eq!(sent(&mut t, RAW_IMU_DATA::ID, 1.0), 0);
        assert_eq!(t.interval_us(RAW_IMU_DATA::ID), -1);
        // 0 is the default: off for RAW_IMU on a copter.
        t.set_interval(RAW_IMU_DATA::ID, 20_000.0);
        assert_eq!(t.interval_us(RAW_IMU_DATA::ID), 20_000);
        t.set_interval(RAW_IMU_DATA::ID, 0.0);
        assert_eq!(t.interval_us(RAW_IMU_DATA::ID), -1);
        assert_eq!(
            t.set_interval(33, 100_000.0),
            MavResult::MAV_RESULT_DENIED,
            "GLOBAL_POSITION_INT is not simulated"
        );
        assert_eq!(t.interval_us(33), 0);
    }

    #[test]
    fn legacy_data_streams_and_reset() {
        let mut t = StreamTable::new(0.0);
        t.set_data_stream(MavDataStream::MAV_DATA_STREAM_ALL as u8, 5, true);
        assert_eq!(sent(&mut t, SERVO_OUTPUT_RAW_DATA::ID, 10.0), 50);
        assert_eq!(sent(&mut t, SYSTEM_TIME_DATA::ID, 10.0), 50);
        assert_eq!(sent(&mut t, SCALED_IMU_DATA::ID, 10.0), 0);
        t.set_data_stream(MavDataStream::MAV_DATA_STREAM_EXTRA1 as u8, 0, false);
        assert_eq!(sent(&mut t, ATTITUDE_DATA::ID, 10.0), 0);
        assert_eq!(sent(&mut t, RAW_IMU_DATA::ID, 10.0), 50);
        t.reset();
        assert_eq!(sent(&mut t, RAW_IMU_DATA::ID, 10.0), 0);
        assert_eq!(sent(&mut t, HEARTBEAT_DATA::ID, 10.0), 10);
    }

    #[test]
    fn a_requested_instance_goes_out_once() {
        let mut t = StreamTable::new(0.0);
        assert_eq!(
            t.request_once(HIGHRES_IMU_DATA::ID),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(sent(&mut t, HIGHRES_IMU_DATA::ID, 1.0), 1);
        assert_eq!(sent(&mut t, HIGHRES_IMU_DATA::ID, 1.0), 0);
    }
}
