//! The per-tick decision logic, one piece of code for the live daemon and
//! for `uavdiag diagnose`, so offline and live cannot drift apart.
//!
//! It owns the window and the [`Decider`], and lays two conditions over
//! them that stop the diagnosis: STALE (telemetry or link lost, told by the
//! caller's watchdog) and IDLE (the vehicle disarmed, from its HEARTBEAT).
//! Either clears the window, so a diagnosis resumes only on a fresh full
//! window and a fault must be earned again (never a false fault from data
//! across a hole). Inference itself is the caller's: [`Diagnostician::tick`]
//! says when a full window wants one, [`Diagnostician::inference`] takes the
//! result — at once offline, later live (the result of a window that was
//! cleared meanwhile is discarded).
//!
//! Every call returns the change of the published state, if any: what the
//! operator is told (a STATUSTEXT live, a timeline line offline). A change is
//! a new kind of state, a new fault class or variable, or a new stale reason;
//! the window filling or a confidence moving is not.

use super::config::DecisionConfig;
use crate::diagnosis::decide::{Decider, State, StateChange};
use crate::model::{EngineInput, Inference};
use crate::telemetry::resample::Tick;
use crate::telemetry::window::Window;
use crate::variables::Sample;

/// A full window wants an inference: which one it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InferRequest {
    /// The window's run (changes whenever the window is cleared).
    pub run: u64,
    /// Ticks pushed in this run; the window ends with tick `index`.
    pub index: u64,
    /// Vehicle time of the window's newest tick.
    pub t_s: f64,
}

/// What one tick did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickStep {
    pub change: Option<StateChange>,
    /// Set when the window is full: run the model on [`Diagnostician::window`].
    pub infer: Option<InferRequest>,
}

/// Counts of what the diagnostician saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DiagnosticianStats {
    pub ticks: u64,
    /// Ticks the resampler marked invalid (gap, restart): the window cleared.
    pub invalid_ticks: u64,
    /// Ticks ignored while idle or stale.
    pub ignored_ticks: u64,
    /// Times a window with samples in it was cleared (invalid tick, disarm, stale).
    pub window_restarts: u64,
    /// Inference results for a window cleared meanwhile, or that came while
    /// idle or stale: not used.
    pub discarded_results: u64,
}

/// The diagnosis of one vehicle, tick by tick.
#[derive(Debug, Clone)]
pub struct Diagnostician {
    window: Window,
    decider: Decider,
    /// None until the first HEARTBEAT (logs without one are diagnosed throughout).
    armed: Option<bool>,
    stale: Option<String>,
    published: State,
    run: u64,
    index: u64,
    last_t_s: f64,
    /// Vehicle time of the tick of the last inference result taken in since
    /// the window (re)started.
    diagnosed_t_s: Option<f64>,
    stats: DiagnosticianStats,
}

/// Whether two states tell the operator the same thing.
fn same_news(a: &State, b: &State) -> bool {
    match (a, b) {
        (State::Warmup { .. }, State::Warmup { .. }) => true,
        (State::Healthy, State::Healthy) | (State::Idle, State::Idle) => true,
        (
            State::Fault {
                class: c1, var: v1, ..
            },
            State::Fault {
                class: c2, var: v2, ..
            },
        ) => c1 == c2 && v1 == v2,
        (State::Stale { reason: r1 }, State::Stale { reason: r2 }) => r1 == r2,
        _ => false,
    }
}

impl Diagnostician {
    /// A window of `window_len` samples; starts in WARMUP.
    pub fn new(window_len: usize, cfg: DecisionConfig) -> Diagnostician {
        let window = Window::new(window_len);
        let len = window.capacity();
        let mut decider = Decider::new(cfg);
        decider.set_warmup(0, len);
        Diagnostician {
            published: decider.state().clone(),
            window,
            decider,
            armed: None,
            stale: None,
            run: 0,
            index: 0,
            last_t_s: 0.0,
            diagnosed_t_s: None,
            stats: DiagnosticianStats::default(),
        }
    }

    /// The diagnosis as published.
    pub fn state(&self) -> &State {
        &self.published
    }

    pub fn window(&self) -> &Window {
        &self.window
    }

    /// The engine's input for `request`: the window copied into `buf`
    /// (reused across ticks, so a step allocates nothing).
    pub fn engine_input<'a>(
        &self,
        request: &InferRequest,
        buf: &'a mut Vec<Sample>,
    ) -> EngineInput<'a> {
        self.window.copy_into(buf);
        EngineInput {
            window: buf,
            run: request.run,
            index: request.index,
        }
    }

    pub fn armed(&self) -> Option<bool> {
        self.armed
    }

    /// Why the diagnosis is stale, if it is.
    pub fn stale_reason(&self) -> Option<&str> {
        self.stale.as_deref()
    }

    pub fn stats(&self) -> &DiagnosticianStats {
        &self.stats
    }

    /// Vehicle time (s) of the tick the published state is about: once an
    /// inference of the current window run has been taken in, the tick that
    /// inference was for (the state comes from it, even while a newer tick's
    /// inference runs); before that, and while stale or idle, the newest tick.
    /// 0 before the first tick.
    pub fn as_of_s(&self) -> f64 {
        match self.diagnosed_t_s {
            Some(t) if !self.halted() => t,
            _ => self.last_t_s,
        }
    }

    fn halted(&self) -> bool {
        self.stale.is_some() || self.armed == Some(false)
    }

    fn clear_window(&mut self) {
        if self.window.fill() > 0 {
            self.stats.window_restarts += 1;
        }
        self.window.clear();
        self.diagnosed_t_s = None;
        self.run += 1;
        self.index = 0;
        self.decider.set_warmup(0, self.window.capacity());
    }

    /// The published state from the conditions and the Decider; the change
    /// if it tells something new.
    fn publish(&mut self, t_s: f64) -> Option<StateChange> {
        let now = if let Some(reason) = &self.stale {
            State::Stale {
                reason: reason.clone(),
            }
        } else if self.armed == Some(false) {
            State::Idle
        } else {
            self.decider.state().clone()
        };
        let from = std::mem::replace(&mut self.published, now.clone());
        (!same_news(&from, &now)).then_some(StateChange { from, to: now, t_s })
    }

    /// One tick from the resampler.
    pub fn tick(&mut self, tick: &Tick) -> TickStep {
        self.stats.ticks += 1;
        self.last_t_s = tick.t_s;
        if self.halted() {
            self.stats.ignored_ticks += 1;
            return TickStep::default();
        }
        let mut infer = None;
        if tick.valid {
            self.window.push(tick.sample);
            self.index += 1;
            let (fill, len) = (self.window.fill(), self.window.capacity());
            self.decider.set_warmup(fill, len);
            if self.window.is_full() {
                infer = Some(InferRequest {
                    run: self.run,
                    index: self.index,
                    t_s: tick.t_s,
                });
            }
        } else {
            self.stats.invalid_ticks += 1;
            self.clear_window();
        }
        TickStep {
            change: self.publish(tick.t_s),
            infer,
        }
    }

    /// The result of the inference `request` asked for.
    pub fn inference(&mut self, request: &InferRequest, inf: &Inference) -> Option<StateChange> {
        if request.run != self.run || self.halted() {
            self.stats.discarded_results += 1;
            return None;
        }
        self.decider.update(inf, request.t_s);
        self.diagnosed_t_s = Some(request.t_s);
        self.publish(request.t_s)
    }

    /// The vehicle's arming state (from its HEARTBEAT). Disarming clears the
    /// window: the diagnosis starts afresh once armed.
    pub fn set_armed(&mut self, armed: bool) -> Option<StateChange> {
        let was = self.armed.replace(armed);
        if !armed && was != Some(false) {
            self.clear_window();
        }
        self.publish(self.last_t_s)
    }

    /// Telemetry lost (`Some(reason)`, from the watchdog or the link) or
    /// back (`None`). Going stale clears the window.
    pub fn set_stale(&mut self, reason: Option<String>) -> Option<StateChange> {
        if reason.is_some() && self.stale.is_none() {
            self.clear_window();
        }
        self.stale = reason;
        self.publish(self.last_t_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::{FaultClass, N_CLASSES};
    use crate::variables::{Var, N_VARS};

    const LEN: usize = 5;

    fn cfg() -> DecisionConfig {
        DecisionConfig {
            raise_ticks: 2,
            clear_ticks: 2,
            ..DecisionConfig::default()
        }
    }

    fn tick(t_s: f64, valid: bool) -> Tick {
        Tick {
            t_s,
            sample: [t_s as f32; N_VARS],
            valid,
        }
    }

    fn inf(class: FaultClass, var: Var) -> Inference {
        let mut class_probs = [0.0; N_CLASSES];
        class_probs[class.index()] = 0.99;
        let mut var_probs = [0.0; N_VARS];
        var_probs[var.index()] = 1.0;
        Inference {
            class_probs,
            var_probs,
        }
    }

    /// Feeds `n` valid ticks from `t0`, answering each request with `answer`;
    /// returns the published changes.
    fn run(d: &mut Diagnostician, t0: f64, n: usize, answer: Inference) -> Vec<StateChange> {
        let mut out = Vec::new();
        for i in 0..n {
            let step = d.tick(&tick(t0 + i as f64 * 0.1, true));
            out.extend(step.change);
            if let Some(req) = step.infer {
                assert_eq!(d.window().fill(), LEN);
                out.extend(d.inference(&req, &answer));
            }
        }
        out
    }

    fn healthy() -> Inference {
        inf(FaultClass::Healthy, Var::C1)
    }

    #[test]
    fn warmup_until_the_window_is_full_then_the_decider_speaks() {
        let mut d = Diagnostician::new(LEN, cfg());
        assert_eq!(d.state(), &State::Warmup { fill: 0, len: LEN });
        let mut requests = 0;
        for i in 0..LEN {
            let step = d.tick(&tick(i as f64, true));
            assert_eq!(step.change, None, "filling is no news");
            requests += step.infer.is_some() as usize;
        }
        assert_eq!(requests, 1, "only the full window asks");
        let changes = run(&mut d, 10.0, 1, healthy());
        assert_eq!(changes.len(), 1);
        assert_eq!(changes[0].to, State::Healthy);
        let changes = run(&mut d, 11.0, 2, inf(FaultClass::Drift, Var::RollRate));
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert!(matches!(
            changes[0].to,
            State::Fault {
                class: FaultClass::Drift,
                var: Var::RollRate,
                ..
            }
        ));
        assert!((changes[0].t_s - 11.1).abs() < 1e-9);
        // The same fault again is no news.
        assert!(run(&mut d, 12.0, 3, inf(FaultClass::Drift, Var::RollRate)).is_empty());
    }

    #[test]
    fn an_invalid_tick_clears_the_window_and_stale_results_are_dropped() {
        let mut d = Diagnostician::new(LEN, cfg());
        run(&mut d, 0.0, LEN, healthy());
        assert_eq!(d.state(), &State::Healthy);
        let late = d.tick(&tick(1.0, true)).infer.unwrap();
        let step = d.tick(&tick(1.1, false));
        assert_eq!(step.change.unwrap().to, State::Warmup { fill: 0, len: LEN });
        assert_eq!(d.window().fill(), 0);
        assert_eq!(d.inference(&late, &healthy()), None);
        assert_eq!(d.stats().discarded_results, 1);
        assert_eq!(d.stats().window_restarts, 1);
        // An old full-window fault result cannot raise anything either.
        for _ in 0..3 {
            assert_eq!(d.inference(&late, &inf(FaultClass::Bias, Var::Az)), None);
        }
        assert!(matches!(d.state(), State::Warmup { .. }));
    }

    #[test]
    fn disarmed_is_idle_once_and_arming_starts_a_fresh_window() {
        let mut d = Diagnostician::new(LEN, cfg());
        run(&mut d, 0.0, LEN + 1, inf(FaultClass::Lock, Var::PitchRate));
        assert!(d.state().is_fault());
        let ch = d.set_armed(false).unwrap();
        assert_eq!(ch.to, State::Idle);
        assert_eq!(d.set_armed(false), None, "announced once");
        // Ticks while disarmed are ignored: nothing to diagnose.
        assert!(run(&mut d, 5.0, 2 * LEN, inf(FaultClass::Lock, Var::PitchRate)).is_empty());
        assert_eq!(d.window().fill(), 0);
        let ch = d.set_armed(true).unwrap();
        assert_eq!(
            (ch.from, ch.to),
            (State::Idle, State::Warmup { fill: 0, len: LEN })
        );
        assert_eq!(d.set_armed(true), None);
        // The fault must be earned again on a full window.
        let changes = run(&mut d, 20.0, LEN + 1, inf(FaultClass::Lock, Var::PitchRate));
        assert_eq!(changes.len(), 1);
        assert!((changes[0].t_s - 20.5).abs() < 1e-9, "{changes:?}");
    }

    #[test]
    fn stale_overrides_everything_and_recovery_goes_through_warmup() {
        let mut d = Diagnostician::new(LEN, cfg());
        run(&mut d, 0.0, LEN + 1, inf(FaultClass::Scale, Var::Az));
        assert!(d.state().is_fault());
        let ch = d.set_stale(Some("link down".into())).unwrap();
        assert!(ch.from.is_fault());
        assert_eq!(
            ch.to,
            State::Stale {
                reason: "link down".into()
            }
        );
        assert_eq!(d.set_stale(Some("link down".into())), None);
        let ch = d.set_stale(Some("no RAW_IMU".into())).unwrap();
        assert!(matches!(ch.from, State::Stale { .. }));
        // Disarming while stale: stale wins (telemetry matters more).
        assert_eq!(d.set_armed(false), None);
        assert_eq!(d.set_armed(true), None);
        assert!(run(&mut d, 3.0, LEN + 2, inf(FaultClass::Scale, Var::Az)).is_empty());
        let ch = d.set_stale(None).unwrap();
        assert_eq!(ch.to, State::Warmup { fill: 0, len: LEN });
        assert_eq!(d.window().fill(), 0);
    }

    #[test]
    fn as_of_is_the_diagnosed_tick_once_there_is_one_else_the_newest_tick() {
        let mut d = Diagnostician::new(LEN, cfg());
        assert_eq!(d.as_of_s(), 0.0);
        d.tick(&tick(3.0, true));
        assert_eq!(d.as_of_s(), 3.0, "warming up: the newest tick");
        run(&mut d, 3.1, LEN - 1, healthy());
        assert_eq!(d.state(), &State::Healthy);
        let diagnosed = 3.1 + (LEN - 2) as f64 * 0.1;
        assert_eq!(d.as_of_s(), diagnosed);
        // A new tick whose inference is still running: the state is still
        // the previous tick's diagnosis.
        let req = d.tick(&tick(5.0, true)).infer.unwrap();
        assert_eq!(d.as_of_s(), diagnosed);
        d.inference(&req, &healthy());
        assert_eq!(d.as_of_s(), 5.0);
        // Undecided (no vote): still the diagnosed tick.
        let req = d.tick(&tick(5.1, true)).infer.unwrap();
        let mut undecided = healthy();
        undecided.class_probs = [0.5, 0.5, 0.0, 0.0, 0.0, 0.0];
        d.inference(&req, &undecided);
        assert_eq!(d.as_of_s(), 5.1);
        d.set_stale(Some("no RAW_IMU".into()));
        d.tick(&tick(6.0, true));
        assert_eq!(d.as_of_s(), 6.0, "stale: the newest tick");
        d.set_stale(None);
        d.tick(&tick(6.1, true));
        assert_eq!(d.as_of_s(), 6.1, "a new window: the newest tick");
    }
}
