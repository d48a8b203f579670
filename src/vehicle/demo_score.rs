//! The demo's fault sequence and its score: what the daemon announced
//! (STATUSTEXT, as a ground station shows it) against what was injected.
//!
//! An announcement of a fault belongs to the injected fault whose span,
//! extended by the daemon's memory (its window still holds faulty samples
//! after the end, and clearing takes a few healthy ticks), contains it. The
//! first announcement is the diagnosis (what the operator acts on); later
//! changes are listed. A fault announced outside every span is a false
//! alarm, and so is a fault still reported when its extended span is over
//! (the daemon never said "healthy again" in the healthy stretch).

use std::fmt::Write as _;

use mavlink::dialects::ardupilotmega::MavSeverity;

use crate::classes::FaultClass;
use crate::faults::FaultSpec;
use crate::variables::Var;

/// The demo flight: long enough for five faults with healthy stretches.
pub const FLIGHT_S: f64 = 450.0;
/// Each fault lasts this long: several windows' worth of ticks.
pub const FAULT_S: f64 = 30.0;
/// Healthy flight between two faults: the window (10 s) flushes, the daemon
/// clears, and it has to stay quiet for a while.
pub const HEALTHY_S: f64 = 40.0;
/// First onset: after take-off (at most ~25 s) and a healthy stretch.
pub const FIRST_ONSET_S: f64 = 60.0;

/// One fault of each kind, each on a different measured variable of a
/// different sensor: a dead gyro axis, an accelerometer offset, a drifting
/// attitude estimate, a frozen gyro axis, a miscalibrated motor output. At
/// the paper's magnitudes (bias +std, drift 0.01·std per tick, lock at std,
/// scale ×1.2).
pub fn schedule() -> Vec<FaultSpec> {
    let plan = [
        (Var::RollRate, FaultClass::Damage),
        (Var::Az, FaultClass::Bias),
        (Var::Pitch, FaultClass::Drift),
        (Var::YawRate, FaultClass::Lock),
        (Var::C2, FaultClass::Scale),
    ];
    plan.iter()
        .enumerate()
        .map(|(i, &(var, class))| {
            let onset = FIRST_ONSET_S + i as f64 * (FAULT_S + HEALTHY_S);
            FaultSpec::new(var, class, onset).with_duration(FAULT_S)
        })
        .collect()
}

/// The faults of [`schedule`] that fit in a flight of `flight_s`: each
/// needs a healthy stretch after it (the daemon clears, the vehicle lands).
pub fn schedule_for(flight_s: f64) -> Vec<FaultSpec> {
    schedule()
        .into_iter()
        .filter(|f| f.end_s() + HEALTHY_S <= flight_s)
        .collect()
}

/// The shortest flight [`schedule_for`] fits a fault in.
pub fn shortest_flight_s() -> f64 {
    FIRST_ONSET_S + FAULT_S + HEALTHY_S
}

/// What one STATUSTEXT of the daemon says.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    Fault {
        class: FaultClass,
        var: Var,
        percent: u32,
    },
    /// "healthy", "healthy again", "telemetry back, healthy".
    Healthy,
    /// "telemetry stale (...)".
    Stale,
    /// Anything else ("warming up", "telemetry back, warming up", ...).
    Other,
}

/// One STATUSTEXT as heard, with the vehicle time it was heard at.
#[derive(Debug, Clone, PartialEq)]
pub struct Announcement {
    /// Seconds since the start of the simulation.
    pub t_s: f64,
    pub severity: MavSeverity,
    pub text: String,
    pub report: Report,
}

/// Reads `"{prefix}: {body}"`; None for another sender's text.
pub fn parse(prefix: &str, t_s: f64, severity: MavSeverity, text: &str) -> Option<Announcement> {
    let body = text.strip_prefix(prefix)?.strip_prefix(':')?.trim();
    let words: Vec<&str> = body.split_whitespace().collect();
    let fault = match words.as_slice() {
        [class, var, pct] => {
            let class = class.to_ascii_lowercase().parse::<FaultClass>().ok();
            let var = var.parse::<Var>().ok();
            let pct = pct.strip_suffix('%').and_then(|p| p.parse::<u32>().ok());
            match (class, var, pct) {
                (Some(class), Some(var), Some(percent)) if class.is_fault() => {
                    Some(Report::Fault {
                        class,
                        var,
                        percent,
                    })
                }
                _ => None,
            }
        }
        _ => None,
    };
    let report = fault.unwrap_or(if body.ends_with("healthy") || body == "healthy again" {
        Report::Healthy
    } else if body.starts_with("telemetry stale") {
        Report::Stale
    } else {
        Report::Other
    });
    Some(Announcement {
        t_s,
        severity,
        text: text.to_string(),
        report,
    })
}

/// How one injected fault was diagnosed.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub spec: FaultSpec,
    /// The first fault announced in its span: class, variable, vehicle time.
    pub first: Option<(FaultClass, Var, f64)>,
    /// Later changes of finding within the span.
    pub then: Vec<(FaultClass, Var)>,
    /// When the daemon said healthy again.
    pub cleared_s: Option<f64>,
}

impl Outcome {
    pub fn class_ok(&self) -> bool {
        matches!(self.first, Some((c, _, _)) if c == self.spec.class)
    }

    pub fn var_ok(&self) -> bool {
        matches!(self.first, Some((_, v, _)) if v == self.spec.var)
    }

    /// Onset → detection.
    pub fn latency_s(&self) -> Option<f64> {
        self.first.map(|(_, _, t)| t - self.spec.onset_s)
    }
}

/// A fault reported when none was active.
#[derive(Debug, Clone, PartialEq)]
pub struct FalseAlarm {
    pub t_s: f64,
    pub what: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    pub outcomes: Vec<Outcome>,
    pub false_alarms: Vec<FalseAlarm>,
    /// Stale reports (telemetry stopped): shown, not scored.
    pub stale: Vec<Announcement>,
    /// Healthy flight the daemon was diagnosing ([`healthy_watched_s`]):
    /// what "no false alarm" is worth.
    pub healthy_watched_s: Option<f64>,
}

impl Score {
    /// Every fault diagnosed with the right class first, and no false alarm.
    pub fn passed(&self) -> bool {
        self.outcomes.iter().all(Outcome::class_ok) && self.false_alarms.is_empty()
    }
}

/// Scores `announcements` (any order) against `faults`; `memory_s` extends
/// each fault's span (see the module docs).
pub fn score(faults: &[FaultSpec], announcements: &[Announcement], memory_s: f64) -> Score {
    let mut ann: Vec<&Announcement> = announcements.iter().collect();
    ann.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let span_end = |f: &FaultSpec| f.end_s() + memory_s;
    let span_of = |t: f64| {
        faults
            .iter()
            .position(|f| t >= f.onset_s && t < span_end(f))
    };
    let mut outcomes: Vec<Outcome> = faults
        .iter()
        .map(|f| Outcome {
            spec: f.clone(),
            first: None,
            then: Vec::new(),
            cleared_s: None,
        })
        .collect();
    let mut false_alarms = Vec::new();
    let mut stale = Vec::new();
    // The daemon's fault state: what it reports and the span it belongs to.
    let mut current: Option<(String, Option<usize>)> = None;
    // Span ends still to check for a stuck alarm, in time order.
    let mut checks: Vec<(f64, usize)> = faults
        .iter()
        .enumerate()
        .map(|(i, f)| (span_end(f), i))
        .collect();
    checks.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut checks = checks.into_iter().peekable();
    let mut check_until =
        |t: f64, current: &Option<(String, Option<usize>)>, fa: &mut Vec<FalseAlarm>| {
            while let Some(&(te, i)) = checks.peek() {
                if te > t {
                    break;
                }
                checks.next();
                if let Some((what, Some(j))) = current {
                    if *j == i {
                        fa.push(FalseAlarm {
                            t_s: te,
                            what: format!(
                                "still reporting {what} {memory_s:.0} s after the fault ended"
                            ),
                        });
                    }
                }
            }
        };
    for a in ann {
        check_until(a.t_s, &current, &mut false_alarms);
        match &a.report {
            Report::Fault { class, var, .. } => {
                let what = format!("{} {}", class.name().to_ascii_uppercase(), var);
                match span_of(a.t_s) {
                    Some(i) => {
                        let o = &mut outcomes[i];
                        if o.first.is_none() {
                            o.first = Some((*class, *var, a.t_s));
                        } else {
                            o.then.push((*class, *var));
                        }
                        current = Some((what, Some(i)));
                    }
                    None => {
                        false_alarms.push(FalseAlarm {
                            t_s: a.t_s,
                            what: a.text.clone(),
                        });
                        current = Some((what, None));
                    }
                }
            }
            Report::Healthy => {
                if let Some((_, Some(i))) = current {
                    outcomes[i].cleared_s.get_or_insert(a.t_s);
                }
                current = None;
            }
            Report::Stale => stale.push(a.clone()),
            Report::Other => {}
        }
    }
    check_until(f64::INFINITY, &current, &mut false_alarms);
    Score {
        outcomes,
        false_alarms,
        stale,
        healthy_watched_s: None,
    }
}

/// Seconds of flight, up to `end_s`, in which the daemon was diagnosing (it
/// had said healthy or a fault, and not since gone back to warming up, idle
/// or stale) outside every fault's span extended by `memory_s`.
pub fn healthy_watched_s(
    faults: &[FaultSpec],
    announcements: &[Announcement],
    memory_s: f64,
    end_s: f64,
) -> f64 {
    let mut ann: Vec<&Announcement> = announcements.iter().collect();
    ann.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let mut watched = Vec::new();
    let mut since: Option<f64> = None;
    for a in ann {
        match a.report {
            Report::Healthy | Report::Fault { .. } => {
                since.get_or_insert(a.t_s);
            }
            Report::Stale | Report::Other => {
                if let Some(s) = since.take() {
                    watched.push((s, a.t_s));
                }
            }
        }
    }
    if let Some(s) = since {
        watched.push((s, end_s));
    }
    let mut spans: Vec<(f64, f64)> = faults
        .iter()
        .map(|f| (f.onset_s, f.end_s() + memory_s))
        .collect();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let overlap = |(a0, a1): (f64, f64), (b0, b1): (f64, f64)| (a1.min(b1) - a0.max(b0)).max(0.0);
    // Merged, so that overlapping spans are not subtracted twice.
    let mut merged: Vec<(f64, f64)> = Vec::new();
    for sp in spans {
        match merged.last_mut() {
            Some(last) if sp.0 <= last.1 => last.1 = last.1.max(sp.1),
            _ => merged.push(sp),
        }
    }
    watched
        .iter()
        .map(|&w| (w.1 - w.0).max(0.0) - merged.iter().map(|&m| overlap(w, m)).sum::<f64>())
        .sum()
}

/// The summary table the demo ends with.
pub fn table(s: &Score) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        " #  injected               span (s)     diagnosed first        latency  class  variable  healthy again"
    );
    for (i, o) in s.outcomes.iter().enumerate() {
        let injected = format!("{} {}", o.spec.class, o.spec.var);
        let span = format!("{:.0}–{:.0}", o.spec.onset_s, o.spec.end_s());
        let (diag, lat) = match o.first {
            Some((c, v, _)) => {
                let mut d = format!("{} {}", c, v);
                for (c, v) in &o.then {
                    let _ = write!(d, " → {c} {v}");
                }
                (d, format!("{:.1} s", o.latency_s().unwrap_or(0.0)))
            }
            None => ("nothing".to_string(), "—".to_string()),
        };
        let yes_no = |b: bool| if b { "right" } else { "WRONG" };
        let (cls, var) = if o.first.is_some() {
            (yes_no(o.class_ok()), yes_no(o.var_ok()))
        } else {
            ("MISSED", "—")
        };
        let cleared = o
            .cleared_s
            .map_or("no".to_string(), |t| format!("at {t:.1} s"));
        let _ = writeln!(
            out,
            "{:>2}  {injected:<22} {span:<12} {diag:<22} {lat:>7}  {cls:<6} {var:<9} {cleared}",
            i + 1
        );
    }
    let watched = s.healthy_watched_s.map_or(String::new(), |w| {
        format!(" in {:.0} s of healthy flight under diagnosis", w.max(0.0))
    });
    if s.false_alarms.is_empty() {
        let _ = writeln!(out, "false alarms: none{watched}");
    } else {
        let _ = writeln!(out, "false alarms: {}{watched}", s.false_alarms.len());
        for f in &s.false_alarms {
            let _ = writeln!(out, "  at {:.1} s: {}", f.t_s, f.what);
        }
    }
    for a in &s.stale {
        let _ = writeln!(
            out,
            "note: at {:.1} s the daemon said \"{}\"",
            a.t_s, a.text
        );
    }
    let n = s.outcomes.len();
    let classes = s.outcomes.iter().filter(|o| o.class_ok()).count();
    let vars = s.outcomes.iter().filter(|o| o.var_ok()).count();
    let _ = writeln!(
        out,
        "result: {classes}/{n} faults diagnosed with the right class ({vars}/{n} with the right variable), {} false alarm(s): {}",
        s.false_alarms.len(),
        if s.passed() { "PASS" } else { "FAIL" }
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use MavSeverity::*;

    fn ann(t: f64, text: &str) -> Announcement {
        parse("uavdiag", t, MAV_SEVERITY_CRITICAL, text).unwrap()
    }

    #[test]
    fn the_schedule_has_every_kind_once_on_different_measured_variables() {
        let s = schedule();
        let mut classes: Vec<_> = s.iter().map(|f| f.class).collect();
        classes.sort();
        assert_eq!(classes, FaultClass::FAULTS.to_vec());
        let mut vars: Vec<_> = s.iter().map(|f| f.var).collect();
        vars.dedup();
        assert_eq!(vars.len(), 5);
        assert!(s.iter().all(|f| !f.var.info().derived));
        for w in s.windows(2) {
            assert!(w[1].onset_s - w[0].end_s() >= HEALTHY_S - 1e-9);
        }
        assert!(s.last().unwrap().end_s() + HEALTHY_S < FLIGHT_S);
    }

    #[test]
    fn a_shorter_flight_keeps_the_faults_that_fit() {
        assert_eq!(schedule_for(FLIGHT_S), schedule());
        assert!(schedule_for(shortest_flight_s() - 1.0).is_empty());
        let one = schedule_for(shortest_flight_s());
        assert_eq!(one, schedule()[..1].to_vec());
        let three = schedule_for(300.0);
        assert_eq!(three.len(), 3);
        assert!(three.iter().all(|f| f.end_s() + HEALTHY_S <= 300.0));
    }

    #[test]
    fn statustexts_are_read_as_the_daemon_writes_them() {
        assert_eq!(
            ann(1.0, "uavdiag: DRIFT roll_rate 97%").report,
            Report::Fault {
                class: FaultClass::Drift,
                var: Var::RollRate,
                percent: 97
            }
        );
        for t in [
            "uavdiag: healthy",
            "uavdiag: healthy again",
            "uavdiag: telemetry back, healthy",
        ] {
            assert_eq!(ann(0.0, t).report, Report::Healthy, "{t}");
        }
        assert_eq!(
            ann(0.0, "uavdiag: telemetry stale (no RAW_IMU)").report,
            Report::Stale
        );
        assert_eq!(
            ann(0.0, "uavdiag: warming up (37/100)").report,
            Report::Other
        );
        assert_eq!(ann(0.0, "uavdiag: HEALTHY roll 50%").report, Report::Other);
        assert!(parse("uavdiag", 0.0, MAV_SEVERITY_INFO, "PreArm: GPS not healthy").is_none());
    }

    fn two() -> Vec<FaultSpec> {
        vec![
            FaultSpec::new(Var::RollRate, FaultClass::Damage, 60.0).with_duration(30.0),
            FaultSpec::new(Var::Az, FaultClass::Bias, 130.0).with_duration(30.0),
        ]
    }

    #[test]
    fn a_clean_run_passes_with_latencies() {
        let a = [
            ann(20.0, "uavdiag: healthy"),
            ann(62.5, "uavdiag: DAMAGE roll_rate 99%"),
            ann(97.0, "uavdiag: healthy again"),
            ann(131.0, "uavdiag: BIAS ay 92%"),
            ann(133.0, "uavdiag: BIAS az 95%"),
            ann(165.0, "uavdiag: healthy again"),
        ];
        let s = score(&two(), &a, 15.0);
        assert!(s.passed(), "{}", table(&s));
        assert_eq!(s.outcomes[0].latency_s(), Some(2.5));
        assert!(s.outcomes[0].var_ok());
        assert!(s.outcomes[1].class_ok() && !s.outcomes[1].var_ok());
        assert_eq!(s.outcomes[1].then, vec![(FaultClass::Bias, Var::Az)]);
        assert_eq!(s.outcomes[1].cleared_s, Some(165.0));
        assert!(table(&s).contains("PASS"));
    }

    #[test]
    fn healthy_time_counts_only_while_diagnosing_outside_the_faults() {
        let a = [
            ann(10.0, "uavdiag: armed, warming up"),
            ann(20.0, "uavdiag: healthy"),
            ann(62.0, "uavdiag: DAMAGE roll_rate 99%"),
            ann(97.0, "uavdiag: healthy again"),
            ann(120.0, "uavdiag: telemetry stale (no RAW_IMU)"),
            ann(125.0, "uavdiag: telemetry back, warming up"),
            ann(140.0, "uavdiag: healthy"),
        ];
        // Diagnosing 20–120 and 140–200; spans 60–105 and 130–175.
        let w = healthy_watched_s(&two(), &a, 15.0, 200.0);
        assert!((w - ((100.0 - 45.0) + (60.0 - 35.0))).abs() < 1e-9, "{w}");
        assert_eq!(healthy_watched_s(&two(), &a[..1], 15.0, 200.0), 0.0);
        let mut s = score(&two(), &a, 15.0);
        s.healthy_watched_s = Some(w);
        assert!(table(&s).contains("false alarms: none in 80 s of healthy flight under diagnosis"));
    }

    #[test]
    fn misses_wrong_classes_alarms_and_stuck_alarms_fail() {
        // Wrong class first (right one later), and the second fault missed.
        let a = [
            ann(61.0, "uavdiag: SCALE roll_rate 91%"),
            ann(64.0, "uavdiag: DAMAGE roll_rate 99%"),
            ann(95.0, "uavdiag: healthy again"),
        ];
        let s = score(&two(), &a, 15.0);
        assert!(!s.outcomes[0].class_ok() && s.outcomes[1].first.is_none());
        assert!(!s.passed());
        assert!(table(&s).contains("MISSED"));
        // An alarm in a healthy stretch.
        let a = [
            ann(30.0, "uavdiag: LOCK yaw 93%"),
            ann(35.0, "uavdiag: healthy again"),
        ];
        let s = score(&two(), &a, 15.0);
        assert_eq!(s.false_alarms.len(), 1);
        assert_eq!(s.false_alarms[0].t_s, 30.0);
        // A fault that is never cleared stays an alarm into the healthy stretch.
        let a = [
            ann(62.0, "uavdiag: DAMAGE roll_rate 99%"),
            ann(131.0, "uavdiag: BIAS az 99%"),
            ann(170.0, "uavdiag: healthy again"),
        ];
        let s = score(&two(), &a, 15.0);
        assert_eq!(s.false_alarms.len(), 1, "{:?}", s.false_alarms);
        assert_eq!(s.false_alarms[0].t_s, 105.0);
        assert!(s.false_alarms[0].what.contains("DAMAGE roll_rate"));
        assert!(s.outcomes.iter().all(Outcome::class_ok));
        assert!(!s.passed());
    }
}
