//! Observations on their own clocks and rates → one [`Sample`] per fixed tick
//! of the vehicle clock.
//!
//! A tick at time t is emitted once every group (PWM, attitude, gyro, accel)
//! has an observation at or after t; each group is interpolated linearly
//! between the observations that bracket t, so a fast IMU stream and a sparse
//! one land on the same grid. A group silent for longer than `max_gap_s`
//! does not hold the ticks back: they are emitted, but marked invalid — a gap
//! is marked, never papered over. Yaw is unwrapped before interpolation, and
//! angular accelerations are the backward difference of the resampled rates
//! ([`series::derive_angular_acc`], the one definition).
//!
//! A tick is *valid* when every group was bracketed by observations at most
//! `max_gap_s` apart, at this tick and at the one before (its derivative needs
//! both). So the first tick after start, after a gap and after a clock reset
//! is invalid, and a window of consecutive valid ticks holds only measured
//! values and true derivatives.
//!
//! The vehicle clock going back (autopilot reboot) or jumping ahead by more
//! than `max_jump_s` restarts the state; ticks then continue on the new clock.
//! Observations that go back in time within a stream are dropped and counted.

use std::collections::VecDeque;
use std::f64::consts::{PI, TAU};

use super::observation::{Observation, Reading};
use crate::series;
use crate::variables::{Sample, Var, N_VARS};

/// Highest tick rate the pipeline is configured for.
pub const MAX_RATE_HZ: f64 = 50.0;

/// The groups of variables that arrive together in one reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Group {
    Pwm = 0,
    Attitude,
    Gyro,
    Accel,
}

impl Group {
    pub const ALL: [Group; 4] = [Group::Pwm, Group::Attitude, Group::Gyro, Group::Accel];

    pub fn of(reading: &Reading) -> Group {
        match reading {
            Reading::Pwm(_) => Group::Pwm,
            Reading::Attitude(_) => Group::Attitude,
            Reading::Gyro(_) => Group::Gyro,
            Reading::Accel(_) => Group::Accel,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Group::Pwm => "pwm",
            Group::Attitude => "attitude",
            Group::Gyro => "gyro",
            Group::Accel => "accel",
        }
    }

    /// The measured variables this group fills, in reading order.
    pub fn vars(self) -> &'static [Var] {
        match self {
            Group::Pwm => &[Var::C1, Var::C2, Var::C3, Var::C4],
            Group::Attitude => &[Var::Roll, Var::Pitch, Var::Yaw],
            Group::Gyro => &[Var::RollRate, Var::PitchRate, Var::YawRate],
            Group::Accel => &[Var::Ax, Var::Ay, Var::Az],
        }
    }

    /// Every variable that needs this group: its own, and for the gyro the
    /// angular accelerations derived from it.
    pub fn needed_by(self) -> Vec<Var> {
        let mut vars = self.vars().to_vec();
        if self == Group::Gyro {
            vars.extend([Var::RollAcc, Var::PitchAcc, Var::YawAcc]);
        }
        vars
    }
}

/// The values of a reading (up to four).
fn values(reading: &Reading) -> &[f32] {
    match reading {
        Reading::Pwm(v) => v,
        Reading::Attitude(v) | Reading::Gyro(v) | Reading::Accel(v) => v,
    }
}

/// True when no value of the reading is NaN or infinite.
pub fn reading_is_finite(reading: &Reading) -> bool {
    values(reading).iter().all(|v| v.is_finite())
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResampleConfig {
    /// Tick rate on the vehicle clock, Hz (0 < rate ≤ [`MAX_RATE_HZ`]).
    pub rate_hz: f64,
    /// Longest silence of a group that interpolation may bridge, seconds.
    pub max_gap_s: f64,
    /// A clock step forward larger than this restarts the state, seconds.
    pub max_jump_s: f64,
}

impl Default for ResampleConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            max_gap_s: 0.5,
            max_jump_s: 10.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ResampleConfigError {
    #[error("resample rate_hz = {0}: must be above 0 and at most {MAX_RATE_HZ}")]
    Rate(f64),
    #[error("resample max_gap_s = {0}: must be a positive number of seconds")]
    Gap(f64),
    #[error("resample max_jump_s = {jump}: must be larger than max_gap_s = {gap}")]
    Jump { jump: f64, gap: f64 },
}

impl ResampleConfig {
    pub fn validate(&self) -> Result<(), ResampleConfigError> {
        if !(self.rate_hz > 0.0 && self.rate_hz <= MAX_RATE_HZ) {
            return Err(ResampleConfigError::Rate(self.rate_hz));
        }
        if !(self.max_gap_s > 0.0 && self.max_gap_s.is_finite()) {
            return Err(ResampleConfigError::Gap(self.max_gap_s));
        }
        if !(self.max_jump_s > self.max_gap_s && self.max_jump_s.is_finite()) {
            return Err(ResampleConfigError::Jump {
                jump: self.max_jump_s,
                gap: self.max_gap_s,
            });
        }
        Ok(())
    }
}

/// One tick of the fixed grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Vehicle clock, seconds since boot.
    pub t_s: f64,
    /// All 16 variables, SI; finite even when invalid (interpolated across a
    /// gap, or held from a silent group), but not to be trusted then.
    pub sample: Sample,
    /// False in a gap, and on the first tick of a run (see the module docs):
    /// the consumer clears its window.
    pub valid: bool,
}

/// What one stream (group) delivered.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StreamStats {
    pub accepted: u64,
    /// Dropped: earlier than the stream's previous observation.
    pub out_of_order: u64,
    /// Dropped: same time as the stream's previous observation.
    pub duplicates: u64,
    /// Intervals between consecutive accepted observations (within a clock run).
    pub intervals: u64,
    /// Their total length, seconds.
    pub span_s: f64,
    /// The longest of them, seconds.
    pub max_interval_s: f64,
}

impl StreamStats {
    /// Observed rate, Hz.
    pub fn rate_hz(&self) -> Option<f64> {
        (self.span_s > 0.0).then(|| self.intervals as f64 / self.span_s)
    }
}

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ResampleStats {
    /// Indexed by [`Group`] (in JSON: by group name).
    #[serde(serialize_with = "by_group_name")]
    pub streams: [StreamStats; 4],
    /// Observations dropped for a NaN or infinite value or time.
    pub non_finite: u64,
    /// The vehicle clock went back by more than `max_gap_s` (a reboot): restarted.
    pub clock_back: u64,
    /// The vehicle clock jumped ahead by more than `max_jump_s`: restarted.
    pub clock_jumps: u64,
    pub ticks: u64,
    pub invalid_ticks: u64,
    /// Runs of ticks in which some group was silent longer than `max_gap_s`.
    pub gaps: u64,
    /// Ticks whose finite readings overflowed to infinity once interpolated
    /// or differentiated (a rate of 1e38 rad/s): marked invalid, zeroed.
    pub overflow_ticks: u64,
}

fn by_group_name<S: serde::Serializer>(
    streams: &[StreamStats; 4],
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_map(Group::ALL.iter().map(|g| (g.name(), &streams[*g as usize])))
}

impl ResampleStats {
    pub fn stream(&self, g: Group) -> &StreamStats {
        &self.streams[g as usize]
    }

    pub fn clock_resets(&self) -> u64 {
        self.clock_back + self.clock_jumps
    }
}

/// An accepted observation: time and up to four values (yaw unwrapped).
type Point = (f64, [f64; 4]);

/// Resamples observations onto the fixed tick; `push` what arrives, then
/// `poll` until it returns `None`.
#[derive(Debug, Clone)]
pub struct Resampler {
    cfg: ResampleConfig,
    stats: ResampleStats,
    /// Per group, accepted observations in time order, trimmed to what the
    /// next tick can still need.
    streams: [VecDeque<Point>; 4],
    /// Latest accepted observation time of the current clock run.
    now: Option<f64>,
    /// Index of the next tick (time = index / rate); `None` before the first.
    next_tick: Option<i64>,
    /// Unwrapped yaw of the latest attitude observation.
    last_yaw: Option<f64>,
    /// The previous tick's sample and whether it was bracketed, for the
    /// derivative and the validity of the next one.
    prev: Option<(Sample, bool)>,
    /// A group's sensor changed since the last tick ([`Self::sensor_changed`]).
    sensor_changed: bool,
}

impl Resampler {
    pub fn new(cfg: ResampleConfig) -> Result<Self, ResampleConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            stats: ResampleStats::default(),
            streams: Default::default(),
            now: None,
            next_tick: None,
            last_yaw: None,
            prev: None,
            sensor_changed: false,
        })
    }

    pub fn config(&self) -> &ResampleConfig {
        &self.cfg
    }

    pub fn stats(&self) -> &ResampleStats {
        &self.stats
    }

    /// Groups that have no observation in the current clock run (no tick
    /// can be made before each has one).
    pub fn missing_groups(&self) -> Vec<Group> {
        Group::ALL
            .into_iter()
            .filter(|&g| self.streams[g as usize].is_empty())
            .collect()
    }

    /// The next observations of `group` come from another sensor (another
    /// IMU): forget the group's earlier ones, so that no tick interpolates
    /// across the change, and mark the next tick invalid, so that no window
    /// holds a step between two sensors' biases. Counted as a gap.
    pub fn sensor_changed(&mut self, group: Group) {
        self.streams[group as usize].clear();
        self.sensor_changed = true;
    }

    pub fn push(&mut self, obs: Observation) {
        let t = obs.t_s;
        if !t.is_finite() || !reading_is_finite(&obs.reading) {
            self.stats.non_finite += 1;
            return;
        }
        if let Some(now) = self.now {
            if t < now - self.cfg.max_gap_s {
                self.stats.clock_back += 1;
                self.restart();
            } else if t > now + self.cfg.max_jump_s {
                self.stats.clock_jumps += 1;
                self.restart();
            }
        }
        let g = Group::of(&obs.reading);
        let stream = &mut self.streams[g as usize];
        let stats = &mut self.stats.streams[g as usize];
        if let Some(&(last, _)) = stream.back() {
            if t == last {
                stats.duplicates += 1;
                return;
            }
            if t < last {
                stats.out_of_order += 1;
                return;
            }
            stats.intervals += 1;
            stats.span_s += t - last;
            stats.max_interval_s = stats.max_interval_s.max(t - last);
        }
        stats.accepted += 1;
        let mut v = [0f64; 4];
        for (dst, &src) in v.iter_mut().zip(values(&obs.reading)) {
            *dst = src as f64;
        }
        if g == Group::Attitude {
            v[2] = unwrap(self.last_yaw, v[2]);
            self.last_yaw = Some(v[2]);
        }
        stream.push_back((t, v));
        self.now = Some(self.now.map_or(t, |now| now.max(t)));
        if self.next_tick.is_none() {
            self.trim_before_start();
        }
    }

    /// The next tick, if the observations so far decide it.
    pub fn poll(&mut self) -> Option<Tick> {
        let now = self.now?;
        let k = match self.next_tick {
            Some(k) => k,
            None => {
                // Start on the first grid point that every group has reached.
                let start = self
                    .streams
                    .iter()
                    .map(|s| s.front().map(|p| p.0))
                    .collect::<Option<Vec<f64>>>()?
                    .into_iter()
                    .fold(f64::MIN, f64::max);
                (start * self.cfg.rate_hz - 1e-6).ceil() as i64
            }
        };
        let t = k as f64 / self.cfg.rate_hz;
        let mut at_t = [[0f64; 4]; 4];
        let mut bracketed = true;
        for (g, stream) in self.streams.iter().enumerate() {
            let (v, ok) = match stream.iter().position(|p| p.0 >= t) {
                Some(j) if stream[j].0 == t => (stream[j].1, true),
                // Only after a restart trimmed nothing before t: hold.
                Some(0) => (stream[0].1, false),
                Some(j) => {
                    let (a, b) = (stream[j - 1], stream[j]);
                    (lerp(a, b, t), b.0 - a.0 <= self.cfg.max_gap_s)
                }
                None => {
                    let last = *stream.back()?;
                    if now - last.0 <= self.cfg.max_gap_s {
                        // Not silent long enough to give up on: wait.
                        self.next_tick = Some(k);
                        return None;
                    }
                    (last.1, false)
                }
            };
            at_t[g] = v;
            bracketed &= ok;
        }
        self.next_tick = Some(k + 1);
        bracketed &= !std::mem::take(&mut self.sensor_changed);

        let mut sample = [0f32; N_VARS];
        for g in Group::ALL {
            for (var, v) in g.vars().iter().zip(at_t[g as usize]) {
                sample[var.index()] = v as f32;
            }
        }
        let prev_bracketed = match self.prev {
            Some((prev, was)) => {
                let mut pair = [prev, sample];
                series::derive_angular_acc(&mut pair, self.cfg.rate_hz);
                sample = pair[1];
                was
            }
            None => false,
        };
        if !bracketed && self.prev.is_none_or(|(_, was)| was) {
            self.stats.gaps += 1;
        }
        // Finite readings near f32's limit can still overflow here (the rate
        // difference): such a tick measures nothing. It is made finite (zeros)
        // and invalid, and so is the next (its derivative would use this one):
        // no infinity reaches a window.
        let overflow = sample.iter().any(|v| !v.is_finite());
        if overflow {
            self.stats.overflow_ticks += 1;
            for v in sample.iter_mut().filter(|v| !v.is_finite()) {
                *v = 0.0;
            }
        }
        self.prev = Some((sample, bracketed && !overflow));
        let valid = bracketed && prev_bracketed && !overflow;
        self.stats.ticks += 1;
        if !valid {
            self.stats.invalid_ticks += 1;
        }
        // Keep, per group, the last observation at or before t: the left
        // bracket of the next tick.
        for stream in &mut self.streams {
            while stream.len() >= 2 && stream[1].0 <= t {
                stream.pop_front();
            }
        }
        Some(Tick {
            t_s: t,
            sample,
            valid,
        })
    }

    /// Forget the current clock run (the counters stay).
    fn restart(&mut self) {
        for s in &mut self.streams {
            s.clear();
        }
        self.now = None;
        self.next_tick = None;
        self.last_yaw = None;
        self.prev = None;
        self.sensor_changed = false;
    }

    /// Before the first tick, keep of each group only what the first tick can
    /// still use: it starts no earlier than the newest observation minus a gap.
    fn trim_before_start(&mut self) {
        let Some(now) = self.now else { return };
        let horizon = now - self.cfg.max_gap_s;
        for s in &mut self.streams {
            while s.len() >= 2 && s[1].0 <= horizon {
                s.pop_front();
            }
        }
    }
}

/// The representative of `yaw` nearest to `prev` (no ±π jump).
fn unwrap(prev: Option<f64>, yaw: f64) -> f64 {
    match prev {
        Some(p) => {
            let d = yaw - p;
            p + (d - TAU * ((d + PI) / TAU).floor())
        }
        None => yaw,
    }
}

fn lerp(a: Point, b: Point, t: f64) -> [f64; 4] {
    let w = (t - a.0) / (b.0 - a.0);
    std::array::from_fn(|k| a.1[k] + w * (b.1[k] - a.1[k]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(t: f64, reading: Reading) -> Observation {
        Observation { t_s: t, reading }
    }

    /// All four groups at time t, every value `x`.
    fn all(t: f64, x: f32) -> [Observation; 4] {
        [
            obs(t, Reading::Pwm([x; 4])),
            obs(t, Reading::Attitude([x; 3])),
            obs(t, Reading::Gyro([x; 3])),
            obs(t, Reading::Accel([x; 3])),
        ]
    }

    fn run(r: &mut Resampler, input: impl IntoIterator<Item = Observation>) -> Vec<Tick> {
        let mut ticks = Vec::new();
        for o in input {
            r.push(o);
            while let Some(t) = r.poll() {
                ticks.push(t);
            }
        }
        ticks
    }

    fn resampler() -> Resampler {
        Resampler::new(ResampleConfig::default()).unwrap()
    }

    #[test]
    fn interpolates_fast_and_sparse_streams_onto_the_tick() {
        // Gyro at 100 Hz, attitude at 4 Hz, PWM at 3 Hz, accel at 7 Hz, each
        // a different straight line of time: interpolation must be exact.
        let mut input = Vec::new();
        let line = |a: f64, b: f64, t: f64| (a + b * t) as f32;
        for i in 0..=300 {
            let t = 10.0 + i as f64 / 100.0;
            input.push(obs(t, Reading::Gyro([line(0.0, 1.0, t), 0.0, 0.0])));
        }
        for i in 0..=12 {
            let t = 10.0 + i as f64 / 4.0;
            input.push(obs(t, Reading::Attitude([line(1.0, -0.5, t), 0.0, 0.0])));
        }
        for i in 0..=9 {
            let t = 10.0 + i as f64 / 3.0;
            input.push(obs(t, Reading::Pwm([line(1000.0, 10.0, t), 0.0, 0.0, 0.0])));
        }
        for i in 0..=21 {
            let t = 10.0 + i as f64 / 7.0;
            input.push(obs(t, Reading::Accel([line(0.0, 0.1, t), 0.0, 0.0])));
        }
        input.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let mut r = resampler();
        let ticks = run(&mut r, input);
        assert_eq!(ticks.len(), 31, "10.0 to 13.0 s at 10 Hz");
        for (i, tick) in ticks.iter().enumerate() {
            let t = 10.0 + i as f64 / 10.0;
            assert!((tick.t_s - t).abs() < 1e-9);
            let s = &tick.sample;
            assert!((s[Var::RollRate.index()] - line(0.0, 1.0, t)).abs() < 1e-4);
            assert!((s[Var::Roll.index()] - line(1.0, -0.5, t)).abs() < 1e-4);
            assert!((s[Var::C1.index()] - line(1000.0, 10.0, t)).abs() < 1e-2);
            assert!((s[Var::Ax.index()] - line(0.0, 0.1, t)).abs() < 1e-4);
            // The first tick has no predecessor for its derivative.
            assert_eq!(tick.valid, i > 0);
            if i > 0 {
                assert!((s[Var::RollAcc.index()] - 1.0).abs() < 1e-3);
            }
        }
        assert_eq!(r.stats().invalid_ticks, 1);
        assert_eq!(r.stats().gaps, 0);
        let gyro = r.stats().stream(Group::Gyro);
        assert!((gyro.rate_hz().unwrap() - 100.0).abs() < 1e-6);
    }

    #[test]
    fn accelerations_are_the_series_backward_difference_of_the_ticks() {
        let mut input = Vec::new();
        for i in 0..100 {
            let t = i as f64 * 0.02;
            let x = (t * 3.0).sin() as f32;
            input.extend(all(t, x));
        }
        let mut r = resampler();
        let ticks = run(&mut r, input);
        let mut samples: Vec<Sample> = ticks.iter().map(|t| t.sample).collect();
        let emitted: Vec<f32> = samples.iter().map(|s| s[Var::PitchAcc.index()]).collect();
        series::derive_angular_acc(&mut samples, 10.0);
        let derived: Vec<f32> = samples.iter().map(|s| s[Var::PitchAcc.index()]).collect();
        assert_eq!(emitted, derived);
        assert!(emitted.iter().any(|&a| a.abs() > 1.0));
    }

    #[test]
    fn a_silent_group_marks_a_gap_and_does_not_hold_the_ticks_back() {
        let mut r = resampler();
        let mut ticks = Vec::new();
        for i in 0..60 {
            let t = i as f64 / 20.0;
            for o in all(t, 1.0) {
                // The gyro is silent from 1.0 s to 2.0 s.
                if matches!(o.reading, Reading::Gyro(_)) && (1.0..2.0).contains(&t) {
                    continue;
                }
                r.push(o);
            }
            while let Some(tick) = r.poll() {
                ticks.push(tick);
            }
            if (t - 1.8).abs() < 1e-9 {
                // Gyro silent for 0.85 s: ticks have gone on regardless.
                assert!(
                    ticks.last().unwrap().t_s >= 1.7 - 1e-9,
                    "{:?}",
                    ticks.last()
                );
            }
        }
        let invalid: Vec<f64> = ticks
            .iter()
            .filter(|t| !t.valid)
            .map(|t| (t.t_s * 10.0).round() / 10.0)
            .collect();
        // The first tick, every tick bracketed by 0.95 and 2.0 s, and 2.0
        // itself (bracketed, but its predecessor was in the gap).
        let expect: Vec<f64> = std::iter::once(0.0)
            .chain((10..=20).map(|k| k as f64 / 10.0))
            .collect();
        assert_eq!(invalid, expect);
        assert_eq!(r.stats().gaps, 1);
        assert!(ticks.iter().all(|t| t.sample.iter().all(|v| v.is_finite())));
        let gyro = r.stats().stream(Group::Gyro);
        assert!((gyro.max_interval_s - 1.05).abs() < 1e-9);
    }

    #[test]
    fn a_reboot_restarts_on_the_new_clock_and_marks_the_seam() {
        let mut r = resampler();
        let before: Vec<Observation> = (0..=20)
            .flat_map(|i| all(100.0 + i as f64 * 0.1, 1.0))
            .collect();
        let after: Vec<Observation> = (0..=20)
            .flat_map(|i| all(3.0 + i as f64 * 0.1, 2.0))
            .collect();
        let ticks = run(&mut r, before.into_iter().chain(after));
        assert_eq!(r.stats().clock_back, 1);
        assert_eq!(r.stats().clock_resets(), 1);
        let seam = ticks.iter().position(|t| t.t_s < 50.0).unwrap();
        assert!((ticks[seam].t_s - 3.0).abs() < 1e-9);
        assert!(
            !ticks[seam].valid,
            "the first tick on the new clock is not trusted"
        );
        assert!(ticks[seam + 1].valid);
        // No tick mixes the two runs: values are 1 before and 2 after.
        assert!(ticks[..seam]
            .iter()
            .all(|t| t.sample[Var::Roll.index()] == 1.0));
        assert!(ticks[seam..]
            .iter()
            .all(|t| t.sample[Var::Roll.index()] == 2.0));
        assert!(ticks[seam..]
            .iter()
            .all(|t| t.sample[Var::RollAcc.index()] == 0.0));
        // Each run's ticks are strictly increasing.
        for w in ticks[..seam].windows(2).chain(ticks[seam..].windows(2)) {
            assert!(w[1].t_s > w[0].t_s);
        }
    }

    #[test]
    fn a_far_jump_ahead_restarts_too() {
        let mut r = resampler();
        let input = (0..=10)
            .flat_map(|i| all(5.0 + i as f64 * 0.1, 1.0))
            .chain((0..=10).flat_map(|i| all(500.0 + i as f64 * 0.1, 1.0)));
        let ticks = run(&mut r, input);
        assert_eq!(r.stats().clock_jumps, 1);
        assert!(ticks
            .iter()
            .all(|t| t.t_s <= 6.0 + 1e-9 || t.t_s >= 500.0 - 1e-9));
        assert_eq!(ticks.iter().filter(|t| !t.valid).count(), 2);
    }

    #[test]
    fn yaw_is_continuous_across_plus_minus_pi() {
        let mut r = resampler();
        // Yaw turning at +1 rad/s through +π, as the autopilot sends it (wrapped).
        let input = (0..40).flat_map(|i| {
            let t = i as f64 * 0.05;
            let true_yaw = 2.5 + t;
            let sent = (true_yaw + PI).rem_euclid(TAU) - PI;
            let mut o = all(t, 0.0);
            o[1] = obs(t, Reading::Attitude([0.0, 0.0, sent as f32]));
            o
        });
        let ticks = run(&mut r, input);
        assert!(ticks.len() > 15);
        for tick in &ticks {
            let yaw = tick.sample[Var::Yaw.index()] as f64;
            assert!(
                (yaw - (2.5 + tick.t_s)).abs() < 1e-5,
                "t {} yaw {yaw}",
                tick.t_s
            );
        }
        assert!(ticks.iter().any(|t| t.sample[Var::Yaw.index()] as f64 > PI));
    }

    #[test]
    fn out_of_order_duplicate_and_non_finite_observations_are_dropped_and_counted() {
        let mut r = resampler();
        let mut ticks = run(&mut r, (0..=5).flat_map(|i| all(i as f64 / 10.0, 1.0)));
        let odd = [
            obs(0.5, Reading::Gyro([9.0; 3])),  // duplicate time
            obs(0.25, Reading::Gyro([9.0; 3])), // out of order
            obs(0.55, Reading::Gyro([f32::NAN, 0.0, 0.0])),
            obs(f64::NAN, Reading::Accel([0.0; 3])),
            obs(0.56, Reading::Accel([0.0, f32::INFINITY, 0.0])),
        ];
        ticks.extend(run(&mut r, odd));
        ticks.extend(run(
            &mut r,
            (6..=10).flat_map(|i| all(i as f64 / 10.0, 1.0)),
        ));
        let gyro = r.stats().stream(Group::Gyro);
        assert_eq!((gyro.duplicates, gyro.out_of_order), (1, 1));
        assert_eq!(r.stats().non_finite, 3);
        assert_eq!(r.stats().clock_resets(), 0);
        assert_eq!(ticks.len(), 11);
        assert!(ticks.iter().all(|t| t.sample[Var::RollRate.index()] == 1.0));
        assert!(ticks[1..].iter().all(|t| t.valid));
    }

    #[test]
    fn nothing_is_emitted_until_every_group_has_spoken() {
        let mut r = resampler();
        let no_pwm = (0..50)
            .flat_map(|i| all(i as f64 * 0.1, 1.0))
            .filter(|o| Group::of(&o.reading) != Group::Pwm);
        assert!(run(&mut r, no_pwm).is_empty());
        assert_eq!(r.missing_groups(), [Group::Pwm]);
        // What was kept waiting is bounded by the gap horizon.
        assert!(r.streams.iter().all(|s| s.len() <= 7));
    }

    #[test]
    fn bad_configs_are_refused_with_the_reason() {
        let bad = |c: ResampleConfig| Resampler::new(c).err();
        let d = ResampleConfig::default();
        assert_eq!(
            bad(ResampleConfig { rate_hz: 0.0, ..d }),
            Some(ResampleConfigError::Rate(0.0))
        );
        assert_eq!(
            bad(ResampleConfig { rate_hz: 60.0, ..d }),
            Some(ResampleConfigError::Rate(60.0))
        );
        assert!(bad(ResampleConfig {
            max_gap_s: f64::NAN,
            ..d
        })
        .is_some());
        assert!(bad(ResampleConfig {
            max_jump_s: 0.1,
            ..d
        })
        .is_some());
        assert!(bad(ResampleConfig { rate_hz: 50.0, ..d }).is_none());
    }

    #[test]
    fn a_changed_sensor_is_never_interpolated_across_and_breaks_the_run() {
        let mut r = resampler();
        // 20 Hz; the gyro reads 1 from one IMU, then 2 from another from 5.025 s.
        let mut ticks = run(&mut r, (0..100).flat_map(|i| all(i as f64 * 0.05, 1.0)));
        r.sensor_changed(Group::Gyro);
        let after = (100..200).flat_map(|i| {
            let t = i as f64 * 0.05 + 0.025;
            let mut o = all(t, 1.0);
            o[2] = obs(t, Reading::Gyro([2.0; 3]));
            o
        });
        ticks.extend(run(&mut r, after));
        let roll_rate = |t: &Tick| t.sample[Var::RollRate.index()];
        assert!(ticks
            .iter()
            .all(|t| roll_rate(t) == 1.0 || roll_rate(t) == 2.0));
        let first_new = ticks.iter().position(|t| roll_rate(t) == 2.0).unwrap();
        assert!(ticks[first_new - 1].valid, "the old sensor's last tick");
        assert!(!ticks[first_new].valid && !ticks[first_new + 1].valid);
        assert!(ticks[first_new + 2..].iter().all(|t| t.valid));
        assert_eq!(r.stats().gaps, 1);
        // Time goes on without a hole.
        let dt: Vec<f64> = ticks.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
        assert!(dt.iter().all(|d| (d - 0.1).abs() < 1e-9), "{dt:?}");
    }

    #[test]
    fn a_rate_whose_derivative_overflows_f32_makes_invalid_finite_ticks() {
        // Found by fuzzing (fuzz/regressions/dataflash_binary/): finite gyro
        // readings of ±3e38 rad/s, whose backward difference is infinite.
        let mut r = resampler();
        let mut ticks = run(&mut r, (0..=5).flat_map(|i| all(i as f64 / 10.0, 1.0)));
        for (i, x) in [(6, 3e38f32), (7, -3e38), (8, 1.0), (9, 1.0), (10, 1.0)] {
            let t = f64::from(i) / 10.0;
            let mut o = all(t, 1.0);
            o[2] = obs(t, Reading::Gyro([x, 0.0, 0.0]));
            ticks.extend(run(&mut r, o));
        }
        assert!(ticks.iter().all(|t| t.sample.iter().all(|v| v.is_finite())));
        let valid: Vec<bool> = ticks.iter().map(|t| t.valid).collect();
        // 0.6 overflows (1 → 3e38 at 10 Hz), 0.7 too, 0.8 from -3e38 to 1
        // too; 0.9 follows an overflowing tick; 1.0 is measured again.
        assert_eq!(valid[5..], [true, false, false, false, false, true]);
        assert_eq!(r.stats().overflow_ticks, 3);
        assert_eq!(r.stats().gaps, 0);
    }
}
