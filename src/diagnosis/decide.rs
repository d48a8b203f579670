//! From per-tick inferences to a diagnosis an operator can trust: debounce
//! (a fault must win several consecutive ticks before it is raised),
//! hysteresis (a raised fault clears only after several consecutive healthy
//! ticks), and the two states where there is nothing to decide: the window is
//! still filling (WARMUP) or telemetry stopped (STALE).
//!
//! A tick votes for a fault when the most likely class is a fault with a
//! probability of at least `alarm_threshold`; it votes healthy when
//! P(healthy) is at least `clear_threshold`; anything else (an uncertain
//! network) votes for nothing and breaks every streak. Because the two
//! thresholds sum to more than 1 (checked by the config), no tick votes both.
//!
//! HEALTHY means "no fault found": a full window leaves WARMUP (or STALE,
//! IDLE) for HEALTHY on one healthy vote, or after `clear_ticks` consecutive
//! ticks without a fault vote, so a network that is never confident either
//! way still tells the operator that diagnosis runs and found nothing (its
//! P(healthy) goes with it in the status). A raised fault is different: it
//! clears only on `clear_ticks` consecutive healthy votes.

use super::config::DecisionConfig;
use crate::classes::FaultClass;
use crate::model::Inference;
use crate::variables::Var;

/// The diagnosis.
#[derive(Debug, Clone, PartialEq)]
pub enum State {
    /// The window is filling: `fill` of `len` samples.
    Warmup { fill: usize, len: usize },
    /// No fault found.
    Healthy,
    /// A raised fault: its class, the variable the network blames, and the
    /// latest probability of the class.
    Fault {
        class: FaultClass,
        var: Var,
        confidence: f32,
    },
    /// Telemetry stopped or the link is down; `reason` says which
    /// (e.g. "no RAW_IMU", "link down").
    Stale { reason: String },
    /// The vehicle is disarmed: nothing to diagnose (a parked vehicle's
    /// sensors are not what the model learned). Set by the daemon's wiring
    /// from the autopilot's HEARTBEAT; the Decider itself never enters it.
    Idle,
}

impl State {
    /// Small stable code for NAMED_VALUE_INT `diag_state`.
    pub fn code(&self) -> i32 {
        match self {
            State::Warmup { .. } => 0,
            State::Healthy => 1,
            State::Fault { .. } => 2,
            State::Stale { .. } => 3,
            State::Idle => 4,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            State::Warmup { .. } => "warmup",
            State::Healthy => "healthy",
            State::Fault { .. } => "fault",
            State::Stale { .. } => "stale",
            State::Idle => "idle",
        }
    }

    pub fn is_fault(&self) -> bool {
        matches!(self, State::Fault { .. })
    }
}

/// A change of diagnosis: what the operator is told about (STATUSTEXT).
#[derive(Debug, Clone, PartialEq)]
pub struct StateChange {
    pub from: State,
    pub to: State,
    /// Vehicle time of the tick that caused it (or of the last tick, for
    /// changes that come from outside: warmup, stale).
    pub t_s: f64,
}

/// What one tick votes for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Vote {
    Fault {
        class: FaultClass,
        var: Var,
        confidence: f32,
    },
    Healthy,
    /// Finite probabilities, none confident.
    Nothing,
    /// Non-finite probabilities: no diagnosis at all, not even "nothing found".
    Invalid,
}

fn vote(inf: &Inference, cfg: &DecisionConfig) -> Vote {
    if inf.class_probs.iter().any(|p| !p.is_finite()) {
        return Vote::Invalid;
    }
    let (class, p) = inf.class();
    if class.is_fault() && p >= cfg.alarm_threshold {
        let (var, _) = inf.variable();
        return Vote::Fault {
            class,
            var,
            confidence: p,
        };
    }
    if inf.class_probs[FaultClass::Healthy.index()] >= cfg.clear_threshold {
        Vote::Healthy
    } else {
        Vote::Nothing
    }
}

/// The state machine.
#[derive(Debug, Clone)]
pub struct Decider {
    cfg: DecisionConfig,
    state: State,
    /// Consecutive fault votes for one finding that is not the current state.
    candidate: Option<(FaultClass, Var)>,
    candidate_ticks: u32,
    /// Consecutive healthy votes while in a fault.
    healthy_ticks: u32,
    /// Consecutive ticks without a fault vote while in WARMUP, STALE or IDLE.
    quiet_ticks: u32,
    last_t_s: f64,
}

impl Decider {
    /// Starts in WARMUP with an empty window of unknown length.
    pub fn new(cfg: DecisionConfig) -> Decider {
        Decider {
            cfg,
            state: State::Warmup { fill: 0, len: 0 },
            candidate: None,
            candidate_ticks: 0,
            healthy_ticks: 0,
            quiet_ticks: 0,
            last_t_s: 0.0,
        }
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    pub fn config(&self) -> &DecisionConfig {
        &self.cfg
    }

    fn reset_streaks(&mut self) {
        self.candidate = None;
        self.candidate_ticks = 0;
        self.healthy_ticks = 0;
        self.quiet_ticks = 0;
    }

    /// WARMUP, STALE or IDLE: not a diagnosis yet.
    fn undecided(&self) -> bool {
        matches!(
            self.state,
            State::Warmup { .. } | State::Stale { .. } | State::Idle
        )
    }

    fn change(&mut self, to: State, t_s: f64) -> Option<StateChange> {
        let from = std::mem::replace(&mut self.state, to.clone());
        Some(StateChange { from, to, t_s })
    }

    /// The window holds `fill` of `len` samples. While it is not full the
    /// diagnosis is WARMUP (entering it is a change; filling is not). A full
    /// window changes nothing: the next [`Self::update`] decides.
    pub fn set_warmup(&mut self, fill: usize, len: usize) -> Option<StateChange> {
        if fill >= len {
            if let State::Warmup { fill: f, len: l } = &mut self.state {
                *f = fill;
                *l = len;
            }
            return None;
        }
        if let State::Warmup { fill: f, len: l } = &mut self.state {
            *f = fill;
            *l = len;
            return None;
        }
        self.reset_streaks();
        let t = self.last_t_s;
        self.change(State::Warmup { fill, len }, t)
    }

    /// Telemetry stopped (or the link went down): STALE with a reason. A new
    /// reason while already stale is a change too (the operator sees why).
    pub fn set_stale(&mut self, reason: impl Into<String>) -> Option<StateChange> {
        let reason = reason.into();
        if matches!(&self.state, State::Stale { reason: r } if *r == reason) {
            return None;
        }
        self.reset_streaks();
        let t = self.last_t_s;
        self.change(State::Stale { reason }, t)
    }

    /// One tick's inference at vehicle time `t_s`.
    pub fn update(&mut self, inf: &Inference, t_s: f64) -> Option<StateChange> {
        self.last_t_s = t_s;
        let v = vote(inf, &self.cfg);
        match v {
            Vote::Invalid => {
                self.reset_streaks();
                None
            }
            Vote::Nothing => {
                let quiet = self.quiet_ticks + 1;
                self.reset_streaks();
                if !self.undecided() {
                    return None;
                }
                if quiet >= self.cfg.clear_ticks {
                    self.change(State::Healthy, t_s)
                } else {
                    self.quiet_ticks = quiet;
                    None
                }
            }
            Vote::Healthy => {
                self.candidate = None;
                self.candidate_ticks = 0;
                match self.state {
                    State::Fault { .. } => {
                        self.healthy_ticks += 1;
                        if self.healthy_ticks >= self.cfg.clear_ticks {
                            self.healthy_ticks = 0;
                            self.change(State::Healthy, t_s)
                        } else {
                            None
                        }
                    }
                    // Not a fault: a healthy vote is enough to say so.
                    State::Warmup { .. } | State::Stale { .. } | State::Idle => {
                        self.change(State::Healthy, t_s)
                    }
                    State::Healthy => None,
                }
            }
            Vote::Fault {
                class,
                var,
                confidence,
            } => {
                self.healthy_ticks = 0;
                self.quiet_ticks = 0;
                if let State::Fault {
                    class: c,
                    var: w,
                    confidence: conf,
                } = &mut self.state
                {
                    if *c == class && *w == var {
                        // The same finding again: refresh its confidence, no change.
                        *conf = confidence;
                        self.candidate = None;
                        self.candidate_ticks = 0;
                        return None;
                    }
                }
                if self.candidate == Some((class, var)) {
                    self.candidate_ticks += 1;
                } else if matches!(self.candidate, Some((c, _)) if c == class)
                    && !self.state.is_fault()
                {
                    // Raising: the class must persist; the blamed variable may
                    // move (roll_rate vs its derived roll_acc), the latest wins.
                    self.candidate = Some((class, var));
                    self.candidate_ticks += 1;
                } else {
                    self.candidate = Some((class, var));
                    self.candidate_ticks = 1;
                }
                if self.candidate_ticks >= self.cfg.raise_ticks {
                    self.candidate = None;
                    self.candidate_ticks = 0;
                    self.change(
                        State::Fault {
                            class,
                            var,
                            confidence,
                        },
                        t_s,
                    )
                } else {
                    None
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::N_CLASSES;
    use crate::variables::N_VARS;

    fn cfg() -> DecisionConfig {
        DecisionConfig {
            alarm_threshold: 0.9,
            raise_ticks: 3,
            clear_threshold: 0.7,
            clear_ticks: 4,
            stale_timeout_s: 1.0,
        }
    }

    fn inf(class: FaultClass, p: f32, var: Var) -> Inference {
        let mut class_probs = [(1.0 - p) / (N_CLASSES as f32 - 1.0); N_CLASSES];
        class_probs[class.index()] = p;
        let mut var_probs = [0.1 / (N_VARS as f32 - 1.0); N_VARS];
        var_probs[var.index()] = 0.9;
        Inference {
            class_probs,
            var_probs,
        }
    }

    fn healthy() -> Inference {
        inf(FaultClass::Healthy, 0.95, Var::C1)
    }

    fn drift() -> Inference {
        inf(FaultClass::Drift, 0.97, Var::RollRate)
    }

    /// A decider past warmup, in HEALTHY.
    fn running() -> Decider {
        let mut d = Decider::new(cfg());
        d.set_warmup(100, 100);
        assert!(d.update(&healthy(), 0.0).is_some());
        assert_eq!(d.state(), &State::Healthy);
        d
    }

    /// Feeds a sequence; returns the states after each tick and the changes.
    fn feed(d: &mut Decider, seq: &[Inference]) -> Vec<StateChange> {
        seq.iter()
            .enumerate()
            .filter_map(|(i, x)| d.update(x, i as f64 * 0.1))
            .collect()
    }

    #[test]
    fn flicker_does_not_raise() {
        let mut d = running();
        let seq = [
            drift(),
            drift(),
            healthy(),
            drift(),
            drift(),
            healthy(),
            drift(),
        ];
        assert!(feed(&mut d, &seq).is_empty());
        assert_eq!(d.state(), &State::Healthy);
        // An uncertain tick breaks the streak too.
        let unsure = inf(FaultClass::Drift, 0.6, Var::RollRate);
        assert!(feed(
            &mut d,
            &[healthy(), drift(), drift(), unsure, drift(), drift()]
        )
        .is_empty());
    }

    #[test]
    fn sustained_fault_raises_after_exactly_n_ticks() {
        let mut d = running();
        assert_eq!(d.update(&drift(), 1.0), None);
        assert_eq!(d.update(&drift(), 1.1), None);
        let ch = d.update(&drift(), 1.2).expect("third tick raises");
        assert_eq!(ch.from, State::Healthy);
        assert_eq!(
            ch.to,
            State::Fault {
                class: FaultClass::Drift,
                var: Var::RollRate,
                confidence: 0.97
            }
        );
        assert_eq!(ch.t_s, 1.2);
        // More of the same: no new change, confidence follows.
        assert_eq!(
            d.update(&inf(FaultClass::Drift, 0.99, Var::RollRate), 1.3),
            None
        );
        assert!(matches!(d.state(), State::Fault { confidence, .. } if *confidence == 0.99));
    }

    #[test]
    fn recovery_needs_m_consecutive_healthy_ticks() {
        let mut d = running();
        feed(&mut d, &[drift(), drift(), drift()]);
        assert!(d.state().is_fault());
        // Three healthy, one fault tick: the streak restarts.
        assert!(feed(&mut d, &[healthy(), healthy(), healthy(), drift()]).is_empty());
        assert!(d.state().is_fault());
        // Uncertain ticks break it too.
        let unsure = inf(FaultClass::Healthy, 0.5, Var::C1);
        assert!(feed(&mut d, &[healthy(), healthy(), healthy(), unsure]).is_empty());
        assert!(d.state().is_fault());
        let changes = feed(&mut d, &[healthy(), healthy(), healthy(), healthy()]);
        assert_eq!(changes.len(), 1);
        assert!(changes[0].from.is_fault());
        assert_eq!(changes[0].to, State::Healthy);
    }

    #[test]
    fn class_change_while_in_fault_needs_the_debounce_too() {
        let mut d = running();
        feed(&mut d, &[drift(), drift(), drift()]);
        let bias = inf(FaultClass::Bias, 0.95, Var::PitchRate);
        // Two ticks of bias between drifts: no change.
        assert!(feed(&mut d, &[bias, bias, drift(), bias, bias]).is_empty());
        assert!(matches!(
            d.state(),
            State::Fault {
                class: FaultClass::Drift,
                ..
            }
        ));
        let ch = d
            .update(&bias, 9.0)
            .expect("third consecutive bias changes the fault");
        assert!(matches!(
            ch.from,
            State::Fault {
                class: FaultClass::Drift,
                ..
            }
        ));
        assert_eq!(
            ch.to,
            State::Fault {
                class: FaultClass::Bias,
                var: Var::PitchRate,
                confidence: 0.95
            }
        );
    }

    #[test]
    fn raising_tolerates_the_blamed_variable_moving_within_one_class() {
        let mut d = running();
        let a = inf(FaultClass::Lock, 0.95, Var::RollRate);
        let b = inf(FaultClass::Lock, 0.95, Var::RollAcc);
        let changes = feed(&mut d, &[a, b, a]);
        assert_eq!(changes.len(), 1);
        assert!(matches!(
            changes[0].to,
            State::Fault {
                class: FaultClass::Lock,
                var: Var::RollRate,
                ..
            }
        ));
    }

    #[test]
    fn never_a_fault_straight_from_warmup_or_stale() {
        let mut d = Decider::new(cfg());
        assert_eq!(d.set_warmup(40, 100), None, "already warming up");
        assert_eq!(d.state(), &State::Warmup { fill: 40, len: 100 });
        d.set_warmup(100, 100);
        assert_eq!(d.update(&drift(), 0.0), None);
        assert_eq!(d.update(&drift(), 0.1), None);
        assert!(matches!(d.state(), State::Warmup { .. }));
        assert!(d.update(&drift(), 0.2).unwrap().to.is_fault());

        let ch = d.set_stale("no RAW_IMU").unwrap();
        assert!(ch.from.is_fault());
        assert_eq!(
            ch.to,
            State::Stale {
                reason: "no RAW_IMU".into()
            }
        );
        assert_eq!(d.set_stale("no RAW_IMU"), None, "same reason: no change");
        assert!(d.set_stale("link down").is_some(), "new reason: a change");
        // Back from stale, the old fault must be earned again.
        assert_eq!(d.update(&drift(), 5.0), None);
        assert_eq!(d.update(&drift(), 5.1), None);
        assert!(d.update(&drift(), 5.2).unwrap().to.is_fault());
    }

    #[test]
    fn warmup_is_entered_once_and_left_by_a_healthy_vote() {
        let mut d = running();
        let ch = d.set_warmup(0, 100).unwrap();
        assert_eq!(ch.from, State::Healthy);
        assert_eq!(d.set_warmup(50, 100), None);
        assert_eq!(d.state(), &State::Warmup { fill: 50, len: 100 });
        d.set_warmup(100, 100);
        assert_eq!(
            d.state(),
            &State::Warmup {
                fill: 100,
                len: 100
            }
        );
        assert_eq!(d.update(&healthy(), 1.0).unwrap().to, State::Healthy);
        // Stale to healthy likewise needs no debounce.
        d.set_stale("link down");
        assert_eq!(d.update(&healthy(), 2.0).unwrap().to, State::Healthy);
    }

    /// A network never confident either way (P(healthy) 0.5, no class near
    /// the alarm threshold): after `clear_ticks` such ticks the full window
    /// says HEALTHY. A fault vote restarts that count, and a raised fault
    /// does not clear on such ticks.
    #[test]
    fn warmup_ends_in_healthy_after_clear_ticks_without_a_fault_vote() {
        let unsure = inf(FaultClass::Healthy, 0.5, Var::C1);
        let mut d = Decider::new(cfg());
        d.set_warmup(100, 100);
        assert!(feed(&mut d, &[unsure, unsure, unsure, drift()]).is_empty());
        assert!(feed(&mut d, &[unsure, unsure, unsure]).is_empty());
        assert!(matches!(d.state(), State::Warmup { .. }));
        let ch = d.update(&unsure, 9.0).expect("the fourth quiet tick");
        assert_eq!((ch.to, ch.t_s), (State::Healthy, 9.0));

        feed(&mut d, &[drift(), drift(), drift()]);
        assert!(feed(&mut d, &[unsure; 10]).is_empty());
        assert!(d.state().is_fault(), "uncertain ticks do not clear a fault");
        // Back from stale by the same rule; a NaN tick is no diagnosis at
        // all and restarts the count.
        d.set_stale("link down");
        let nan = Inference {
            class_probs: [f32::NAN; N_CLASSES],
            var_probs: [f32::NAN; N_VARS],
        };
        assert!(feed(&mut d, &[unsure, unsure, unsure, nan, unsure]).is_empty());
        assert!(matches!(d.state(), State::Stale { .. }));
        let changes = feed(&mut d, &[unsure, unsure, unsure]);
        assert_eq!(changes.len(), 1);
        assert_eq!(changes[0].to, State::Healthy);
    }

    #[test]
    fn nan_inference_votes_for_nothing() {
        let mut d = running();
        feed(&mut d, &[drift(), drift(), drift()]);
        let nan = Inference {
            class_probs: [f32::NAN; N_CLASSES],
            var_probs: [f32::NAN; N_VARS],
        };
        assert!(feed(&mut d, &[nan; 10]).is_empty());
        assert!(d.state().is_fault());
    }
}
