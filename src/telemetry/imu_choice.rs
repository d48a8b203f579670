//! `gyro_source = "auto"`: which IMU message the body rates and
//! accelerations are read from, chosen from the arrivals themselves (their
//! vehicle-clock stamps, so a log replays the choice made live).
//!
//! Preference: RAW_IMU (the raw gyro, which sees a faulty gyro), then
//! SCALED_IMU, SCALED_IMU2, SCALED_IMU3, HIGHRES_IMU. With the default
//! [`ChoiceTiming`]:
//!
//! - **start**: RAW_IMU is taken at its first message. Any other source
//!   waits `settle_s` (1 s) after the first IMU message, in case a preferred
//!   one streams too; then the most preferred one heard within `drop_after_s`
//!   is taken.
//! - **drop**: the source in use, silent for `drop_after_s` (1 s) while
//!   another IMU message arrives, gives way to the most preferred one heard
//!   within that time.
//! - **back** (the hysteresis): a more preferred source replaces the one in
//!   use only after streaming steadily (no hole over `steady_gap_s`, 0.5 s)
//!   for `confirm_s` (3 s). A preferred source that flickers is not taken back.
//! - **too sparse**: a source in use that has not had two arrivals within
//!   `steady_gap_s` for `confirm_s` (too slow for the resampler to bridge)
//!   gives way to one that has streamed steadily for `confirm_s`.
//!
//! So a source is used as long as it streams, and some IMU is used whenever
//! any arrives. The vehicle clock going back by more than `drop_after_s` (a
//! reboot) forgets what was heard; the source in use is kept and must be
//! heard again within `drop_after_s` of the new clock.

use std::fmt;

use super::imu_source::ImuSource;

/// The candidates of `auto`, most preferred first (ATTITUDE is none: its
/// rates are the EKF's, and it carries no accelerations).
pub const PREFERENCE: [ImuSource; 5] = [
    ImuSource::RawImu,
    ImuSource::ScaledImu,
    ImuSource::ScaledImu2,
    ImuSource::ScaledImu3,
    ImuSource::HighresImu,
];

/// The times of the rules, seconds of vehicle clock (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChoiceTiming {
    pub settle_s: f64,
    pub drop_after_s: f64,
    pub steady_gap_s: f64,
    pub confirm_s: f64,
}

impl Default for ChoiceTiming {
    fn default() -> Self {
        ChoiceTiming {
            settle_s: 1.0,
            drop_after_s: 1.0,
            // The resampler's default max_gap_s: a longer hole is a gap anyway.
            steady_gap_s: 0.5,
            confirm_s: 3.0,
        }
    }
}

/// Why the source in use changed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SwitchReason {
    /// The first choice.
    First,
    /// The one in use was silent this long.
    Silent { silent_s: f64 },
    /// The new one, preferred, streamed steadily this long.
    Preferred { steady_s: f64 },
    /// The one in use was too sparse; the new one streamed steadily this long.
    Sparse { steady_s: f64 },
}

/// A change of the source in use.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ImuSwitch {
    /// Vehicle clock, seconds.
    pub t_s: f64,
    pub from: Option<ImuSource>,
    pub to: ImuSource,
    pub reason: SwitchReason,
}

impl fmt::Display for ImuSwitch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let to = self.to.gyro_message();
        let from = self.from.map_or("-", ImuSource::gyro_message);
        match self.reason {
            SwitchReason::First => write!(f, "IMU source {to} (auto)"),
            SwitchReason::Silent { silent_s } => write!(
                f,
                "IMU source {from} -> {to} (auto: {from} silent for {silent_s:.1} s)"
            ),
            SwitchReason::Preferred { steady_s } => write!(
                f,
                "IMU source {from} -> {to} (auto: {to} steady for {steady_s:.1} s)"
            ),
            SwitchReason::Sparse { steady_s } => write!(
                f,
                "IMU source {from} -> {to} (auto: {from} too sparse, {to} steady for {steady_s:.1} s)"
            ),
        }
    }
}

/// What was heard of one candidate.
#[derive(Debug, Clone, Copy)]
struct Heard {
    last_s: f64,
    /// Start of the current steady run (arrivals at most `steady_gap_s` apart).
    run_start_s: f64,
    /// The latest arrival within `steady_gap_s` of the one before.
    last_steady_s: Option<f64>,
}

/// The `auto` choice; feed it every usable IMU message.
#[derive(Debug, Clone)]
pub struct ImuChoice {
    timing: ChoiceTiming,
    heard: [Option<Heard>; PREFERENCE.len()],
    now_s: Option<f64>,
    /// The first arrival on this clock (the start's settle time counts from it).
    first_s: Option<f64>,
    current: Option<ImuSource>,
    in_use_since_s: f64,
    switches: u64,
    last_switch: Option<ImuSwitch>,
}

fn rank(s: ImuSource) -> Option<usize> {
    PREFERENCE.iter().position(|&p| p == s)
}

impl Default for ImuChoice {
    fn default() -> Self {
        ImuChoice::new(ChoiceTiming::default())
    }
}

impl ImuChoice {
    pub fn new(timing: ChoiceTiming) -> Self {
        ImuChoice {
            timing,
            heard: [None; PREFERENCE.len()],
            now_s: None,
            first_s: None,
            current: None,
            in_use_since_s: 0.0,
            switches: 0,
            last_switch: None,
        }
    }

    /// The source in use (None before the first choice).
    pub fn current(&self) -> Option<ImuSource> {
        self.current
    }

    /// Changes of the source in use, the first choice included.
    pub fn switches(&self) -> u64 {
        self.switches
    }

    pub fn last_switch(&self) -> Option<&ImuSwitch> {
        self.last_switch.as_ref()
    }

    /// A message of `source` stamped `t_s` (vehicle clock, seconds) whose
    /// readings are usable. Returns whether they are to be used: whether
    /// `source` is, after this arrival, the one in use.
    pub fn seen(&mut self, source: ImuSource, t_s: f64) -> bool {
        let Some(i) = rank(source) else {
            return false;
        };
        if !t_s.is_finite() {
            return false;
        }
        if self
            .now_s
            .is_some_and(|now| t_s < now - self.timing.drop_after_s)
        {
            self.new_clock(t_s);
        }
        let now = self.now_s.map_or(t_s, |n| n.max(t_s));
        self.now_s = Some(now);
        self.first_s.get_or_insert(t_s);
        let gap = self.timing.steady_gap_s;
        self.heard[i] = Some(match self.heard[i] {
            Some(h) if t_s - h.last_s <= gap => Heard {
                last_s: h.last_s.max(t_s),
                last_steady_s: if t_s > h.last_s {
                    Some(t_s)
                } else {
                    h.last_steady_s
                },
                ..h
            },
            Some(h) => Heard {
                last_s: t_s,
                run_start_s: t_s,
                ..h
            },
            None => Heard {
                last_s: t_s,
                run_start_s: t_s,
                last_steady_s: None,
            },
        });
        self.decide(now);
        self.current == Some(source)
    }

    /// After a reboot: nothing heard on the new clock but the source in use,
    /// which counts as heard now.
    fn new_clock(&mut self, t_s: f64) {
        self.heard = [None; PREFERENCE.len()];
        self.now_s = None;
        self.first_s = Some(t_s);
        if let Some(c) = self.current.and_then(rank) {
            self.heard[c] = Some(Heard {
                last_s: t_s,
                run_start_s: t_s,
                last_steady_s: None,
            });
            self.in_use_since_s = t_s;
        }
    }

    fn alive(&self, i: usize, now: f64) -> bool {
        self.heard[i].is_some_and(|h| now - h.last_s <= self.timing.drop_after_s)
    }

    /// How long candidate `i` has streamed steadily up to now (0 if its run
    /// has ended).
    fn steady_for(&self, i: usize, now: f64) -> f64 {
        match self.heard[i] {
            Some(h) if now - h.last_s <= self.timing.steady_gap_s => h.last_s - h.run_start_s,
            _ => 0.0,
        }
    }

    fn decide(&mut self, now: f64) {
        let t = self.timing;
        let best_alive = (0..PREFERENCE.len()).find(|&i| self.alive(i, now));
        let Some(c) = self.current.and_then(rank) else {
            let Some(b) = best_alive else { return };
            let settled = self.first_s.is_some_and(|f| now - f >= t.settle_s);
            if b == 0 || settled {
                self.switch(now, b, SwitchReason::First);
            }
            return;
        };
        if !self.alive(c, now) {
            if let Some(b) = best_alive {
                let last = self.heard[c].map_or(self.in_use_since_s, |h| h.last_s);
                let silent_s = now - last;
                self.switch(now, b, SwitchReason::Silent { silent_s });
            }
            return;
        }
        let confirmed = |i: usize| self.steady_for(i, now) >= t.confirm_s;
        if let Some(p) = (0..c).find(|&i| confirmed(i)) {
            let steady_s = self.steady_for(p, now);
            self.switch(now, p, SwitchReason::Preferred { steady_s });
            return;
        }
        let last_steady = self.heard[c]
            .and_then(|h| h.last_steady_s)
            .map_or(self.in_use_since_s, |s| s.max(self.in_use_since_s));
        if now - last_steady > t.confirm_s {
            if let Some(p) = (0..PREFERENCE.len()).find(|&i| i != c && confirmed(i)) {
                let steady_s = self.steady_for(p, now);
                self.switch(now, p, SwitchReason::Sparse { steady_s });
            }
        }
    }

    fn switch(&mut self, now: f64, to: usize, reason: SwitchReason) {
        let to = PREFERENCE[to];
        self.last_switch = Some(ImuSwitch {
            t_s: now,
            from: self.current,
            to,
            reason,
        });
        self.current = Some(to);
        self.in_use_since_s = now;
        self.switches += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ImuSource::*;

    /// Arrivals of several sources, merged in time order.
    struct Arrivals(Vec<(f64, ImuSource)>);

    impl Arrivals {
        fn new() -> Self {
            Arrivals(Vec::new())
        }

        /// `source` at `hz` from `from_s` (inclusive) to `until_s` (exclusive).
        fn stream(mut self, source: ImuSource, hz: f64, from_s: f64, until_s: f64) -> Self {
            let n = ((until_s - from_s) * hz - 1e-9).ceil().max(0.0) as usize;
            self.0
                .extend((0..n).map(|k| (from_s + k as f64 / hz, source)));
            self
        }

        /// Feeds them all; returns (time, source) of every message used.
        fn feed(mut self, c: &mut ImuChoice) -> Vec<(f64, ImuSource)> {
            self.0.sort_by(|a, b| a.0.total_cmp(&b.0));
            self.0.into_iter().filter(|&(t, s)| c.seen(s, t)).collect()
        }
    }

    /// The source in use at each switch: (time, to).
    fn switch_times(used: &[(f64, ImuSource)]) -> Vec<(f64, ImuSource)> {
        let mut out: Vec<(f64, ImuSource)> = Vec::new();
        for &(t, s) in used {
            if out.last().is_none_or(|l| l.1 != s) {
                out.push((t, s));
            }
        }
        out
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn raw_imu_is_taken_at_its_first_message_and_the_others_go_unused() {
        let mut c = ImuChoice::default();
        // SCALED_IMU2 first, RAW_IMU 20 ms later: RAW_IMU from its first message.
        let used = Arrivals::new()
            .stream(ScaledImu2, 25.0, 10.00, 20.0)
            .stream(RawImu, 25.0, 10.02, 20.0)
            .feed(&mut c);
        assert_eq!(used.len(), 250, "every RAW_IMU");
        assert!(used.iter().all(|u| u.1 == RawImu));
        assert!(close(used[0].0, 10.02));
        assert_eq!(c.switches(), 1);
        assert_eq!(
            c.last_switch().unwrap().to_string(),
            "IMU source RAW_IMU (auto)"
        );
    }

    #[test]
    fn another_source_waits_the_settle_time_then_is_used_steadily() {
        for only in [ScaledImu, ScaledImu3, HighresImu] {
            let mut c = ImuChoice::default();
            let used = Arrivals::new().stream(only, 10.0, 5.0, 30.0).feed(&mut c);
            assert!(close(used[0].0, 6.0), "{only}: from {}", used[0].0);
            assert_eq!(used.len(), 240, "{only}: every message after 1 s");
            assert_eq!(c.current(), Some(only));
            assert_eq!(c.switches(), 1);
        }
        // Two non-preferred ones: the more preferred of them.
        let mut c = ImuChoice::default();
        let used = Arrivals::new()
            .stream(HighresImu, 50.0, 0.0, 5.0)
            .stream(ScaledImu2, 10.0, 0.5, 5.0)
            .feed(&mut c);
        assert_eq!(switch_times(&used), [(1.0, ScaledImu2)]);
    }

    #[test]
    fn the_source_in_use_is_dropped_after_a_second_of_silence_not_before() {
        let mut c = ImuChoice::default();
        // RAW_IMU stops at 10 s; SCALED_IMU2 streams throughout.
        let used = Arrivals::new()
            .stream(RawImu, 10.0, 0.0, 10.0)
            .stream(ScaledImu2, 10.0, 0.03, 20.0)
            .feed(&mut c);
        let sw = switch_times(&used);
        assert_eq!(sw.len(), 2, "{sw:?}");
        assert_eq!(sw[0], (0.0, RawImu));
        // Last RAW_IMU at 9.9 s: silent for more than 1 s at 10.93 s.
        assert!(close(sw[1].0, 10.93), "{sw:?}");
        assert_eq!(sw[1].1, ScaledImu2);
        let s = c.last_switch().unwrap();
        assert!(matches!(s.reason, SwitchReason::Silent { silent_s } if silent_s > 1.0));
        assert_eq!(
            s.to_string(),
            "IMU source RAW_IMU -> SCALED_IMU2 (auto: RAW_IMU silent for 1.0 s)"
        );
        // A hole shorter than the drop time changes nothing.
        let mut c = ImuChoice::default();
        let used = Arrivals::new()
            .stream(RawImu, 10.0, 0.0, 10.0)
            .stream(RawImu, 10.0, 10.8, 20.0)
            .stream(ScaledImu2, 10.0, 0.05, 20.0)
            .feed(&mut c);
        assert_eq!(switch_times(&used), [(0.0, RawImu)]);
        assert_eq!(c.switches(), 1);
    }

    #[test]
    fn the_preferred_source_comes_back_only_after_three_steady_seconds() {
        let mut c = ImuChoice::default();
        // RAW_IMU absent 10..15 s, back from 15 s.
        let used = Arrivals::new()
            .stream(RawImu, 10.0, 0.0, 10.0)
            .stream(RawImu, 10.0, 15.0, 30.0)
            .stream(ScaledImu, 10.0, 0.05, 30.0)
            .feed(&mut c);
        let sw = switch_times(&used);
        assert_eq!(sw.len(), 3, "{sw:?}");
        assert_eq!(sw[1].1, ScaledImu);
        assert_eq!(sw[2].1, RawImu);
        assert!(close(sw[2].0, 18.0), "back at {}", sw[2].0);
        assert_eq!(
            c.last_switch().unwrap().to_string(),
            "IMU source SCALED_IMU -> RAW_IMU (auto: RAW_IMU steady for 3.0 s)"
        );
    }

    #[test]
    fn a_flickering_preferred_source_is_not_taken_back() {
        let mut c = ImuChoice::default();
        let mut a = Arrivals::new().stream(ScaledImu2, 10.0, 0.0, 40.0);
        // RAW_IMU on for 2 s, off for 0.7 s: never 3 s steady.
        let mut t = 0.5;
        while t < 40.0 {
            a = a.stream(RawImu, 10.0, t, t + 2.0);
            t += 2.7;
        }
        let used = a.feed(&mut c);
        let sw = switch_times(&used);
        // RAW_IMU at first sight (0.5 s); its holes (0.8 s between
        // arrivals) are no drop: it stays in use, streaming in bursts.
        assert_eq!(sw, [(0.5, RawImu)]);
        assert_eq!(c.switches(), 1);

        // The same bursts after RAW_IMU was dropped: it is not taken back.
        let mut c = ImuChoice::default();
        let mut a = Arrivals::new()
            .stream(RawImu, 10.0, 0.0, 5.0)
            .stream(ScaledImu2, 10.0, 0.05, 40.0);
        let mut t = 8.0;
        while t < 40.0 {
            a = a.stream(RawImu, 10.0, t, t + 2.0);
            t += 2.7;
        }
        let sw = switch_times(&a.feed(&mut c));
        assert_eq!(sw.len(), 2, "{sw:?}");
        assert_eq!(sw[1].1, ScaledImu2);
        assert_eq!(c.switches(), 2);
    }

    #[test]
    fn a_source_too_sparse_to_resample_gives_way_to_a_steady_one() {
        let mut c = ImuChoice::default();
        // RAW_IMU at 1.25 Hz (0.8 s apart: alive, but never two within
        // 0.5 s), SCALED_IMU at 10 Hz.
        let used = Arrivals::new()
            .stream(RawImu, 1.25, 0.0, 30.0)
            .stream(ScaledImu, 10.0, 0.05, 30.0)
            .feed(&mut c);
        let sw = switch_times(&used);
        assert_eq!(sw.len(), 2, "{sw:?}");
        assert_eq!(sw[0], (0.0, RawImu));
        assert_eq!(sw[1].1, ScaledImu);
        assert!(sw[1].0 > 3.0 && sw[1].0 < 3.2, "{sw:?}");
        assert!(matches!(
            c.last_switch().unwrap().reason,
            SwitchReason::Sparse { .. }
        ));
    }

    #[test]
    fn a_reboot_keeps_the_source_if_it_streams_again() {
        let mut c = ImuChoice::default();
        // Boot clock 100..110 s, then a reboot: 2..20 s.
        let used = Arrivals::new()
            .stream(RawImu, 10.0, 100.0, 110.0)
            .feed(&mut c);
        assert_eq!(used.len(), 100);
        let used = Arrivals::new().stream(RawImu, 10.0, 2.0, 20.0).feed(&mut c);
        assert_eq!(
            used.len(),
            180,
            "used from the first message after the reboot"
        );
        assert_eq!(c.switches(), 1);
        // After another reboot only SCALED_IMU comes: RAW_IMU is dropped a
        // second later.
        let used = Arrivals::new()
            .stream(ScaledImu, 10.0, 1.0, 10.0)
            .feed(&mut c);
        assert_eq!(switch_times(&used)[0].1, ScaledImu);
        assert!(close(used[0].0, 2.1), "{}", used[0].0);
    }

    #[test]
    fn attitude_and_non_finite_times_are_no_candidates() {
        let mut c = ImuChoice::default();
        assert!(!c.seen(Attitude, 1.0));
        assert!(!c.seen(RawImu, f64::NAN));
        assert_eq!(c.current(), None);
        assert!(c.seen(RawImu, 1.0));
    }
}
