//! When the `diag_*` NAMED_VALUEs go out: the moment a diagnosis is made
//! (an inference result taken into the decision), at most about
//! `report.named_value_hz`; and on a timer at that rate while none is made
//! (warming up, stale, idle, every inference skipped), so a ground station
//! keeps hearing them.
//!
//! With ticks at `rate_hz` and `named_value_hz = rate_hz / k`, every k-th
//! diagnosis is reported as it is made, not up to a period later. A
//! diagnosis is due a little before the period is up (the slack: half a
//! tick, or half the period if shorter), so the jitter of inference times
//! does not push it to the next one; after a diagnosis report the timer
//! waits the slack longer than the period, so it does not race the next
//! diagnosis either. A diagnosis after a timer report is always reported at
//! once: the diagnoses take the rhythm over from the timer (one extra
//! report when they start or resume) instead of waiting behind it.

/// What sent the last report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cause {
    Diagnosis,
    Timer,
}

/// The schedule of the `diag_*` reports, on the caller's monotonic clock
/// (seconds).
#[derive(Debug, Clone)]
pub struct NamedValuePacer {
    period_s: f64,
    slack_s: f64,
    last: Option<(f64, Cause)>,
}

impl NamedValuePacer {
    /// Reports at `named_value_hz` with ticks at `tick_hz`; None when
    /// `named_value_hz` is 0 (values only on request).
    pub fn new(named_value_hz: f64, tick_hz: f64) -> Option<NamedValuePacer> {
        (named_value_hz > 0.0).then(|| {
            let period_s = 1.0 / named_value_hz;
            NamedValuePacer {
                period_s,
                slack_s: 0.5 * period_s.min(1.0 / tick_hz),
                last: None,
            }
        })
    }

    /// Whether a diagnosis made at `now_s` is reported at once.
    pub fn diagnosis_due(&self, now_s: f64) -> bool {
        match self.last {
            None | Some((_, Cause::Timer)) => true,
            Some((t, Cause::Diagnosis)) => now_s >= t + self.period_s - self.slack_s,
        }
    }

    /// When the timer reports next, if no diagnosis does first (at once
    /// before the first report).
    pub fn timer_at(&self) -> f64 {
        match self.last {
            None => f64::NEG_INFINITY,
            Some((t, Cause::Timer)) => t + self.period_s,
            Some((t, Cause::Diagnosis)) => t + self.period_s + self.slack_s,
        }
    }

    /// A report went out at `now_s`, for a diagnosis or on the timer.
    pub fn sent(&mut self, now_s: f64, for_diagnosis: bool) {
        let cause = if for_diagnosis {
            Cause::Diagnosis
        } else {
            Cause::Timer
        };
        self.last = Some((now_s, cause));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Diagnoses at `tick_hz` (each `jitter_s` late on odd ticks) for
    /// `seconds`, the timer firing when due; returns (time, for_diagnosis)
    /// of each report.
    fn simulate(
        named_hz: f64,
        tick_hz: f64,
        seconds: f64,
        jitter_s: f64,
        diagnoses: bool,
    ) -> Vec<(f64, bool)> {
        let mut p = NamedValuePacer::new(named_hz, tick_hz).unwrap();
        let mut out = Vec::new();
        let n = (seconds * tick_hz).round() as usize;
        for k in 0..n {
            let t = k as f64 / tick_hz + if k % 2 == 1 { jitter_s } else { 0.0 };
            while p.timer_at() <= t {
                let at = p.timer_at().max(0.0);
                p.sent(at, false);
                out.push((at, false));
            }
            if diagnoses && p.diagnosis_due(t) {
                p.sent(t, true);
                out.push((t, true));
            }
        }
        out
    }

    #[test]
    fn zero_hz_means_no_reports() {
        assert!(NamedValuePacer::new(0.0, 10.0).is_none());
    }

    #[test]
    fn every_kth_diagnosis_is_reported_as_it_is_made() {
        for (named, tick, jitter) in [(2.0, 10.0, 0.03), (10.0, 10.0, 0.04), (50.0, 50.0, 0.008)] {
            let out = simulate(named, tick, 10.0, jitter, true);
            // The first report is the timer's, at start; every other one is
            // a diagnosis, one in tick / named.
            assert_eq!(out[0], (0.0, false), "{named} {tick}");
            assert!(out[1..].iter().all(|r| r.1), "{named} {tick}: {out:?}");
            let k = (tick / named).round() as usize;
            assert_eq!(out.len() - 1, (10.0 * tick) as usize / k, "{named} {tick}");
        }
    }

    #[test]
    fn the_timer_keeps_the_rate_without_diagnoses() {
        let out = simulate(2.0, 10.0, 10.0, 0.0, false);
        assert_eq!(out.len(), 20);
        assert!(out.iter().all(|r| !r.1));
        for w in out.windows(2) {
            assert!((w[1].0 - w[0].0 - 0.5).abs() < 1e-9, "{out:?}");
        }
    }

    #[test]
    fn after_the_diagnoses_stop_the_timer_resumes_a_slack_later() {
        let mut p = NamedValuePacer::new(10.0, 10.0).unwrap();
        p.sent(1.0, true);
        assert!(!p.diagnosis_due(1.04));
        assert!(p.diagnosis_due(1.06));
        assert!((p.timer_at() - 1.15).abs() < 1e-12);
        p.sent(1.15, false);
        assert!((p.timer_at() - 1.25).abs() < 1e-12);
    }

    #[test]
    fn a_timer_report_does_not_hold_the_next_diagnosis_back() {
        let mut p = NamedValuePacer::new(2.0, 10.0).unwrap();
        p.sent(0.0, false);
        assert!(p.diagnosis_due(0.01));
        p.sent(0.01, true);
        assert!(!p.diagnosis_due(0.11));
        assert!(p.diagnosis_due(0.51));
    }

    #[test]
    fn faster_reports_than_ticks_fill_in_between_diagnoses() {
        let out = simulate(50.0, 10.0, 10.0, 0.0, true);
        // 100 diagnoses, each reported; the timer fills the 100 ms between
        // them at 50 Hz after a 10 ms slack: at +30, +50, +70, +90 ms.
        assert_eq!(out.iter().filter(|r| r.1).count(), 100);
        let timer = out.iter().filter(|r| !r.1).count();
        assert!((395..=401).contains(&timer), "{timer}");
    }
}
