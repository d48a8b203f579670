//! The daemon's decisions on a recorded flight, scored against the SIM_
//! faults that were set in it (its [`Sidecar`]).
//!
//! - A fault report (a change into FAULT, or to another class or variable
//!   while in FAULT) belongs to a fault when it comes between the fault's
//!   set time and `memory_s` after it was cleared (or the end); any other
//!   report is a false alarm.
//! - A report names the right variable when it names one the fault hits,
//!   or an angular acceleration derived from one (roll_acc from a faulty
//!   roll_rate). The class is right when it is the fault's paper class.
//! - A fault with no label (not an IMU1 fault) is listed, not scored.

use crate::classes::FaultClass;
use crate::diagnosis::decide::{State, StateChange};
use crate::variables::Var;

use super::sidecar::Sidecar;
use super::sim_fault::FaultLabel;

/// How long after a fault is cleared a report still belongs to it: a
/// 100-sample window at 10 Hz, and a few seconds to clear (the demo's rule).
pub const MEMORY_S: f64 = 15.0;

/// One fault report of the daemon.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub t_s: f64,
    pub class: FaultClass,
    pub var: Var,
    pub confidence: f32,
}

/// How the daemon did on one fault.
#[derive(Debug, Clone)]
pub struct FaultOutcome {
    pub param: String,
    pub value: f32,
    pub set_s: f64,
    pub label: Option<FaultLabel>,
    /// Its reports, in order.
    pub reports: Vec<Report>,
    /// Seconds from the set to the first report of the right variable.
    pub right_var_s: Option<f64>,
    /// … of the right variable and class.
    pub right_s: Option<f64>,
    /// ArduPilot's first STATUSTEXT after the set that names an EKF lane
    /// switch or an unhealthy sensor, and its delay (s).
    pub autopilot: Option<(f64, String)>,
}

#[derive(Debug, Clone, Default)]
pub struct FlightScore {
    pub false_alarms: Vec<Report>,
    pub faults: Vec<FaultOutcome>,
}

/// The reports among `changes`.
pub fn reports(changes: &[StateChange]) -> Vec<Report> {
    changes
        .iter()
        .filter_map(|c| match (&c.from, &c.to) {
            (
                State::Fault {
                    class: c0, var: v0, ..
                },
                State::Fault { class, var, .. },
            ) if c0 == class && v0 == var => None,
            (
                _,
                State::Fault {
                    class,
                    var,
                    confidence,
                },
            ) => Some(Report {
                t_s: c.t_s,
                class: *class,
                var: *var,
                confidence: *confidence,
            }),
            _ => None,
        })
        .collect()
}

/// Scores `changes` (vehicle-time seconds) against `flight`'s faults.
pub fn score(
    changes: &[StateChange],
    flight: &Sidecar,
    memory_s: f64,
) -> anyhow::Result<FlightScore> {
    let all = reports(changes);
    let mut owned = vec![false; all.len()];
    let mut faults = Vec::new();
    for f in &flight.faults {
        let set_s = f64::from(f.set_ms) / 1000.0;
        let until_s = f
            .cleared_ms
            .map_or(f64::INFINITY, |c| f64::from(c) / 1000.0)
            + memory_s;
        let label = f.label()?;
        let mut mine = Vec::new();
        for (i, r) in all.iter().enumerate() {
            if (set_s..=until_s).contains(&r.t_s) {
                owned[i] = true;
                mine.push(r.clone());
            }
        }
        let hits = |r: &&Report| {
            label.as_ref().is_some_and(|l| {
                l.vars.contains(&r.var) || r.var.derived_from().is_some_and(|v| l.vars.contains(&v))
            })
        };
        let right_var_s = mine.iter().find(hits).map(|r| r.t_s - set_s);
        let right_s = mine
            .iter()
            .filter(hits)
            .find(|r| label.as_ref().is_some_and(|l| l.class == r.class))
            .map(|r| r.t_s - set_s);
        let autopilot = flight
            .statustexts
            .iter()
            .filter(|n| n.ms >= f.set_ms)
            .find(|n| n.text.contains("lane switch") || n.text.contains("not healthy"))
            .map(|n| {
                (
                    (f64::from(n.ms) - f64::from(f.set_ms)) / 1000.0,
                    n.text.clone(),
                )
            });
        faults.push(FaultOutcome {
            param: f.param.clone(),
            value: f.value,
            set_s,
            label,
            reports: mine,
            right_var_s,
            right_s,
            autopilot,
        });
    }
    let false_alarms = all
        .into_iter()
        .zip(owned)
        .filter(|(_, o)| !o)
        .map(|(r, _)| r)
        .collect();
    Ok(FlightScore {
        false_alarms,
        faults,
    })
}

/// The score as the lines `diagnose` prints.
pub fn render(s: &FlightScore) -> String {
    let mut o = String::new();
    let show = |r: &Report| {
        format!(
            "{} {} {:.0}% at {:.1} s",
            r.class,
            r.var,
            r.confidence * 100.0,
            r.t_s
        )
    };
    o += &format!("false alarms: {}", s.false_alarms.len());
    if !s.false_alarms.is_empty() {
        let list: Vec<_> = s.false_alarms.iter().map(show).collect();
        o += &format!(" ({})", list.join("; "));
    }
    o += "\n";
    for f in &s.faults {
        let label = f.label.as_ref().map_or("no label".to_string(), |l| {
            let vars: Vec<_> = l.vars.iter().map(|v| v.name()).collect();
            format!("{} {}", l.class, vars.join("/"))
        });
        let when = |x: Option<f64>| x.map_or("never".to_string(), |t| format!("after {t:.1} s"));
        o +=
            &format!(
            "fault {}={} at {:.1} s ({label}): right variable {}, right class and variable {}; \
             ArduPilot: {}\n",
            f.param,
            f.value,
            f.set_s,
            when(f.right_var_s),
            when(f.right_s),
            f.autopilot
                .as_ref()
                .map_or("nothing".to_string(), |(t, text)| format!("'{text}' after {t:.1} s")),
        );
        for r in &f.reports {
            o += &format!("  reported {}\n", show(r));
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::flight_plan::Wind;
    use crate::autopilot::sidecar::{FaultRecord, Note};
    use crate::autopilot::sim_fault::SimFault;

    fn fault(class: FaultClass, var: Var) -> State {
        State::Fault {
            class,
            var,
            confidence: 0.95,
        }
    }

    fn change(from: State, to: State, t_s: f64) -> StateChange {
        StateChange { from, to, t_s }
    }

    fn flight(spec: &str, set_ms: u32, cleared_ms: Option<u32>) -> Sidecar {
        let f: SimFault = spec.parse().unwrap();
        Sidecar {
            autopilot: "x".into(),
            speedup: 5.0,
            seed: 1,
            takeoff_m: 10.0,
            wind: Wind {
                speed: 0.0,
                dir_deg: 0.0,
                turbulence: 0.0,
            },
            legs: 1,
            armed_ms: 0,
            takeoff_ms: 0,
            landed_ms: 200_000,
            frames: 0,
            faults: vec![FaultRecord::new(&f, set_ms, cleared_ms)],
            statustexts: vec![Note {
                ms: set_ms + 2500,
                text: "EKF3 lane switch 1".into(),
            }],
        }
    }

    #[test]
    fn reports_before_and_long_after_a_fault_are_false_alarms() {
        use FaultClass::*;
        let f = flight("SIM_GYR1_BIAS_X=0.2@60+20", 80_000, Some(100_000));
        let changes = [
            change(State::Healthy, fault(Damage, Var::Ay), 50.0),
            change(fault(Damage, Var::Ay), State::Healthy, 55.0),
            // Same class and variable again: not a new report.
            change(State::Healthy, fault(Lock, Var::Yaw), 82.0),
            change(fault(Lock, Var::Yaw), fault(Bias, Var::RollAcc), 84.0),
            change(fault(Bias, Var::RollAcc), fault(Bias, Var::RollAcc), 85.0),
            change(State::Healthy, fault(Scale, Var::Az), 130.0),
        ];
        let s = score(&changes, &f, 15.0).unwrap();
        let fa: Vec<_> = s.false_alarms.iter().map(|r| r.t_s).collect();
        assert_eq!(fa, vec![50.0, 130.0]);
        let o = &s.faults[0];
        assert_eq!(o.reports.len(), 2);
        // Lock yaw first (wrong variable), then bias roll_acc: derived from
        // the faulty roll_rate, the right class.
        assert_eq!(o.right_var_s, Some(4.0));
        assert_eq!(o.right_s, Some(4.0));
        assert_eq!(o.autopilot.as_ref().unwrap().0, 2.5);
        let text = render(&s);
        assert!(
            text.starts_with("false alarms: 2 (damage ay 95% at 50.0 s"),
            "{text}"
        );
        assert!(text.contains("right variable after 4.0 s"), "{text}");
    }

    #[test]
    fn a_fault_found_with_the_wrong_class_is_not_right() {
        let f = flight("SIM_ACC1_BIAS_Z=1@60", 80_000, None);
        let changes = [change(
            State::Healthy,
            fault(FaultClass::Damage, Var::Az),
            81.0,
        )];
        let s = score(&changes, &f, 15.0).unwrap();
        assert!(s.false_alarms.is_empty());
        assert_eq!(s.faults[0].right_var_s, Some(1.0));
        assert_eq!(s.faults[0].right_s, None);
        assert!(render(&s).contains("right class and variable never"));
    }
}
