//! How each group's observations arrived, on the vehicle clock: their rate,
//! the spread of the intervals between them (jitter), the messages lost
//! (drops) and those that came again (duplicates, repeats). The import
//! measures it on every log and on the simulator's messages alike, so the
//! simulator's telemetry timing can be set beside real logs'
//! (`tests/sim_domain.rs`, `uavdiag inspect`).
//!
//! Over the armed stretches, as the ticks that train and are diagnosed: an
//! interval counts when neither of its observations is known to be disarmed
//! (a log without arming state counts them all). An interval that goes back
//! in time or ahead by more than `max_jump_s` (a reboot, a clock jump) does
//! not count and separates two runs. Per group, over the intervals that count:
//!
//! - **period**: the median of the intervals longer than zero; the stream's
//!   nominal period;
//! - **rate**: those intervals' number over their total length (Hz);
//! - **jitter**: the standard deviation of the intervals in (0, 2 periods]
//!   (seconds; [`GroupTiming::jitter_share`] relative to the period);
//! - **drops**: the share of intervals longer than 2 periods (a message or
//!   more lost, or a stream stalled);
//! - **duplicates**: the share of intervals of zero length (a time stamp that
//!   came again; the resampler drops such an observation);
//! - **repeats**: the share of intervals longer than zero after which every
//!   value is exactly the previous one; **isolated repeats** those whose
//!   neighbouring intervals are not repeats: a single stale message, where a
//!   run of them is a vehicle at rest (motors at idle, an attitude within
//!   its resolution).

use super::observation::{Observation, Reading};
use super::resample::Group;

/// Fewer intervals than this give no figures.
pub const MIN_INTERVALS: usize = 20;

/// One group's arrivals.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct GroupTiming {
    /// Intervals that counted (module docs).
    pub intervals: u64,
    pub rate_hz: f64,
    pub period_s: f64,
    pub jitter_s: f64,
    pub drops: f64,
    pub duplicates: f64,
    pub repeats: f64,
    pub isolated_repeats: f64,
}

impl GroupTiming {
    /// The jitter as a share of the period.
    pub fn jitter_share(&self) -> f64 {
        self.jitter_s / self.period_s
    }
}

/// Every group's arrivals; `None` for a group with fewer than
/// [`MIN_INTERVALS`] intervals that counted.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StreamTimings {
    /// Indexed by [`Group`] (in JSON: by group name).
    #[serde(serialize_with = "by_group_name")]
    pub groups: [Option<GroupTiming>; 4],
}

fn by_group_name<S: serde::Serializer>(
    groups: &[Option<GroupTiming>; 4],
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_map(Group::ALL.iter().map(|g| (g.name(), &groups[*g as usize])))
}

impl StreamTimings {
    pub fn group(&self, g: Group) -> Option<&GroupTiming> {
        self.groups[g as usize].as_ref()
    }
}

/// Arming state codes, two bits: unknown, disarmed, armed.
const UNKNOWN: u8 = 0;
const DISARMED: u8 = 1;
const ARMED: u8 = 2;

fn state_code(armed: Option<bool>) -> u8 {
    match armed {
        None => UNKNOWN,
        Some(false) => DISARMED,
        Some(true) => ARMED,
    }
}

/// Flag bits of a stored interval.
const REPEAT: u8 = 1;
/// The interval before it in the store is not its neighbour (a run break).
const AFTER_BREAK: u8 = 2;
const START_SHIFT: u8 = 2;
const END_SHIFT: u8 = 4;

#[derive(Debug, Clone, Default)]
struct Track {
    /// The last observation: time, values, arming state code.
    last: Option<(f64, [f32; 4], u8)>,
    /// A break since the last stored interval.
    broken: bool,
    /// Every interval within a run, seconds, and its flags (5 bytes each).
    intervals: Vec<f32>,
    flags: Vec<u8>,
}

fn values(r: &Reading) -> [f32; 4] {
    match *r {
        Reading::Pwm(v) => v,
        Reading::Attitude([a, b, c]) | Reading::Gyro([a, b, c]) | Reading::Accel([a, b, c]) => {
            [a, b, c, 0.0]
        }
    }
}

/// Collects the arrivals of a whole log; [`Self::finish`] gives the figures.
#[derive(Debug, Clone)]
pub struct TimingMeter {
    max_jump_s: f64,
    tracks: [Track; 4],
}

impl TimingMeter {
    /// `max_jump_s`: an interval longer than this separates two runs (the
    /// resampler's clock-jump limit).
    pub fn new(max_jump_s: f64) -> Self {
        Self {
            max_jump_s,
            tracks: Default::default(),
        }
    }

    /// One observation, with the vehicle's arming state when it arrived
    /// (`None`: not known yet).
    pub fn push(&mut self, obs: &Observation, armed: Option<bool>) {
        let track = &mut self.tracks[Group::of(&obs.reading) as usize];
        let now = (obs.t_s, values(&obs.reading), state_code(armed));
        if let Some((t, v, state)) = track.last {
            let dt = obs.t_s - t;
            if (0.0..=self.max_jump_s).contains(&dt) {
                let mut flags = (state << START_SHIFT) | (now.2 << END_SHIFT);
                if dt > 0.0 && v == now.1 {
                    flags |= REPEAT;
                }
                if track.broken {
                    flags |= AFTER_BREAK;
                    track.broken = false;
                }
                track.intervals.push(dt as f32);
                track.flags.push(flags);
            } else {
                track.broken = true;
            }
        }
        track.last = Some(now);
    }

    /// The figures. `before_first`: the arming state to take where it was
    /// unknown (a DataFlash log's state before its first arming event);
    /// `None` leaves those intervals counted.
    pub fn finish(&self, before_first: Option<bool>) -> StreamTimings {
        let fill = state_code(before_first);
        let resolve = |code: u8| if code == UNKNOWN { fill } else { code };
        let mut out = StreamTimings::default();
        for (g, track) in self.tracks.iter().enumerate() {
            let n = track.intervals.len();
            let counts = |i: usize| {
                let f = track.flags[i];
                resolve((f >> START_SHIFT) & 3) != DISARMED
                    && resolve((f >> END_SHIFT) & 3) != DISARMED
            };
            // A repeat whose stored neighbours (within the run) are not.
            let repeat = |i: usize| track.flags[i] & REPEAT != 0;
            let isolated = |i: usize| {
                let before = i > 0 && track.flags[i] & AFTER_BREAK == 0 && repeat(i - 1);
                let after = i + 1 < n && track.flags[i + 1] & AFTER_BREAK == 0 && repeat(i + 1);
                repeat(i) && !before && !after
            };
            let kept: Vec<usize> = (0..n).filter(|&i| counts(i)).collect();
            let mut positive: Vec<f64> = kept
                .iter()
                .map(|&i| f64::from(track.intervals[i]))
                .filter(|&dt| dt > 0.0)
                .collect();
            if kept.len() < MIN_INTERVALS || positive.is_empty() {
                continue;
            }
            positive.sort_by(f64::total_cmp);
            let period = median(&positive);
            let within: Vec<f64> = positive
                .iter()
                .copied()
                .filter(|&dt| dt <= 2.0 * period)
                .collect();
            let share = |k: usize| k as f64 / kept.len() as f64;
            out.groups[g] = Some(GroupTiming {
                intervals: kept.len() as u64,
                rate_hz: positive.len() as f64 / positive.iter().sum::<f64>(),
                period_s: period,
                jitter_s: std_dev(&within),
                drops: share(positive.len() - within.len()),
                duplicates: share(kept.len() - positive.len()),
                repeats: share(kept.iter().filter(|&&i| repeat(i)).count()),
                isolated_repeats: share(kept.iter().filter(|&&i| isolated(i)).count()),
            });
        }
        out
    }
}

/// The median of sorted, non-empty `xs`.
fn median(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

fn std_dev(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pwm(t_s: f64, v: f32) -> Observation {
        Observation {
            t_s,
            reading: Reading::Pwm([v; 4]),
        }
    }

    #[test]
    fn a_regular_stream_gives_its_rate_and_no_jitter_drops_or_repeats() {
        let mut m = TimingMeter::new(10.0);
        for k in 0..200 {
            m.push(&pwm(5.0 + 0.04 * k as f64, 1500.0 + k as f32), Some(true));
        }
        let t = m.finish(None).group(Group::Pwm).copied().unwrap();
        assert_eq!(t.intervals, 199);
        // Intervals are kept as f32: exact to 1e-7 of themselves.
        assert!((t.rate_hz - 25.0).abs() < 1e-5, "{t:?}");
        assert!((t.period_s - 0.04).abs() < 1e-8, "{t:?}");
        assert!(t.jitter_s < 1e-8, "{t:?}");
        assert_eq!((t.drops, t.duplicates, t.repeats), (0.0, 0.0, 0.0));
        // The other groups had nothing.
        assert!(m.finish(None).group(Group::Gyro).is_none());
    }

    #[test]
    fn drops_duplicates_and_repeats_are_counted_and_told_apart() {
        let mut m = TimingMeter::new(10.0);
        let mut t = 0.0;
        let mut v = 1000.0;
        for k in 0..100 {
            // One lost message at k = 10 (an interval of 2.5 periods), the
            // same stamp again at k = 20, a stale value at k = 30, and a
            // vehicle at rest for k in 60..70.
            t += if k == 10 { 0.25 } else { 0.1 };
            if k != 30 && !(60..70).contains(&k) {
                v += 1.0;
            }
            m.push(&pwm(t, v), Some(true));
            if k == 20 {
                m.push(&pwm(t, v), Some(true));
            }
        }
        let g = m.finish(None).group(Group::Pwm).copied().unwrap();
        assert_eq!(g.intervals, 100);
        assert!((g.period_s - 0.1).abs() < 1e-6, "{g:?}");
        assert!((g.drops - 0.01).abs() < 1e-12, "{g:?}");
        assert!((g.duplicates - 0.01).abs() < 1e-12, "{g:?}");
        // 1 stale + 10 at rest; only the stale one is isolated.
        assert!((g.repeats - 0.11).abs() < 1e-12, "{g:?}");
        assert!((g.isolated_repeats - 0.01).abs() < 1e-12, "{g:?}");
        // The lost message is no jitter: the other intervals are all 0.1 s
        // (to f32 precision).
        assert!(g.jitter_s < 1e-5, "{g:?}");
    }

    #[test]
    fn disarmed_stretches_and_clock_breaks_do_not_count() {
        let mut m = TimingMeter::new(10.0);
        // 50 armed at 10 Hz; 50 disarmed at 1 Hz; a reboot (clock back);
        // 50 before the first arming event at 2 Hz.
        for k in 0..50 {
            m.push(&pwm(100.0 + 0.1 * k as f64, k as f32), Some(true));
        }
        for k in 0..50 {
            m.push(&pwm(110.0 + k as f64, k as f32), Some(false));
        }
        for k in 0..50 {
            m.push(&pwm(3.0 + 0.5 * k as f64, k as f32), None);
        }
        // Unknown taken as armed: the 2 Hz run counts too (the 1 Hz one and
        // the step into it never).
        let all = m.finish(None).group(Group::Pwm).copied().unwrap();
        assert_eq!(all.intervals, 49 + 49);
        // Unknown taken as disarmed (the log's first event was an arming):
        // the 10 Hz run alone.
        let armed = m.finish(Some(false)).group(Group::Pwm).copied().unwrap();
        assert_eq!(armed.intervals, 49);
        assert!((armed.rate_hz - 10.0).abs() < 1e-6, "{armed:?}");
    }

    #[test]
    fn jitter_is_the_spread_of_the_intervals() {
        let mut m = TimingMeter::new(10.0);
        // Intervals alternate 0.09 and 0.11 s: σ 0.01 s.
        let mut t = 0.0;
        for k in 0..1001 {
            t += if k % 2 == 0 { 0.09 } else { 0.11 };
            let o = Observation {
                t_s: t,
                reading: Reading::Gyro([k as f32, 0.0, 0.0]),
            };
            m.push(&o, None);
        }
        let g = m.finish(None).group(Group::Gyro).copied().unwrap();
        assert!((g.jitter_s - 0.01).abs() < 1e-6, "{g:?}");
        assert!((g.jitter_share() - 0.1).abs() < 0.01, "{g:?}");
        assert!((g.rate_hz - 10.0).abs() < 0.01, "{g:?}");
    }
}
