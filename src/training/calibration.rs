//! Calibrated probabilities: a softmax temperature fitted on validation
//! windows (Guo et al. 2017, "On Calibration of Modern Neural Networks"),
//! and the reliability of a model's confidence (expected calibration error,
//! reliability diagram). The daemon raises a fault at p ≥ 0.9 and calls the
//! vehicle healthy at p ≥ 0.7; those thresholds mean what they say only if
//! the probabilities do.

use serde::Serialize;

/// Mean negative log-likelihood of `labels` under softmax(logits / t).
pub fn nll(logits: &[Vec<f32>], labels: &[usize], t: f64) -> f64 {
    let mut sum = 0.0;
    for (z, &y) in logits.iter().zip(labels) {
        let max = z.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        let lse = z
            .iter()
            .map(|&v| ((v as f64 - max) / t).exp())
            .sum::<f64>()
            .ln();
        sum -= (z[y] as f64 - max) / t - lse;
    }
    sum / logits.len().max(1) as f64
}

/// The temperature in [0.05, 20] that minimises [`nll`] (golden-section
/// search on log t; the NLL is unimodal in t for fixed logits in practice).
/// 1 for an empty set.
pub fn fit_temperature(logits: &[Vec<f32>], labels: &[usize]) -> f64 {
    if logits.is_empty() {
        return 1.0;
    }
    let f = |lt: f64| nll(logits, labels, lt.exp());
    let (mut a, mut b) = (0.05f64.ln(), 20f64.ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..60 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    ((a + b) / 2.0).exp()
}

/// Confidence bins of equal width over [0, 1].
pub const BINS: usize = 10;

/// How often a model is right at each confidence: per bin, the windows whose
/// top probability falls in it, their mean confidence and how many were
/// right.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Reliability {
    pub count: [usize; BINS],
    pub confidence_sum: [f64; BINS],
    pub correct: [usize; BINS],
}

impl Reliability {
    pub fn add(&mut self, confidence: f32, correct: bool) {
        let c = f64::from(confidence).clamp(0.0, 1.0);
        let bin = ((c * BINS as f64) as usize).min(BINS - 1);
        self.count[bin] += 1;
        self.confidence_sum[bin] += c;
        self.correct[bin] += usize::from(correct);
    }

    pub fn total(&self) -> usize {
        self.count.iter().sum()
    }

    /// Expected calibration error: Σ_bins (n_b / n)·|accuracy_b − confidence_b|.
    pub fn ece(&self) -> f64 {
        let n = self.total();
        if n == 0 {
            return 0.0;
        }
        (0..BINS)
            .filter(|&b| self.count[b] > 0)
            .map(|b| {
                let k = self.count[b] as f64;
                let acc = self.correct[b] as f64 / k;
                let conf = self.confidence_sum[b] / k;
                k / n as f64 * (acc - conf).abs()
            })
            .sum()
    }

    /// Per non-empty bin: (mean confidence, accuracy, windows).
    pub fn points(&self) -> Vec<(f64, f64, usize)> {
        (0..BINS)
            .filter(|&b| self.count[b] > 0)
            .map(|b| {
                let k = self.count[b] as f64;
                (
                    self.confidence_sum[b] / k,
                    self.correct[b] as f64 / k,
                    self.count[b],
                )
            })
            .collect()
    }

    /// One line per non-empty bin, for the text report.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "calibration: expected calibration error {:.4} over {} windows\n  confidence  accuracy  windows\n",
            self.ece(),
            self.total()
        );
        for (conf, acc, n) in self.points() {
            s.push_str(&format!("  {conf:>10.3}  {acc:>8.3}  {n:>7}\n"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Logits drawn so that softmax(z / 2) is calibrated: the fit finds ≈ 2.
    #[test]
    fn temperature_of_overconfident_logits_is_recovered() {
        let mut rng = StdRng::seed_from_u64(1);
        let (mut logits, mut labels) = (Vec::new(), Vec::new());
        for _ in 0..4000 {
            let z: Vec<f32> = (0..6).map(|_| rng.random_range(-3.0..3.0) * 2.0).collect();
            // Sample the label from softmax(z / 2).
            let p: Vec<f64> = z.iter().map(|&v| (v as f64 / 2.0).exp()).collect();
            let s: f64 = p.iter().sum();
            let mut u = rng.random::<f64>() * s;
            let mut y = 0;
            for (i, pi) in p.iter().enumerate() {
                if u < *pi {
                    y = i;
                    break;
                }
                u -= pi;
            }
            logits.push(z);
            labels.push(y);
        }
        let t = fit_temperature(&logits, &labels);
        assert!((t - 2.0).abs() < 0.2, "fitted {t}");
        assert!(nll(&logits, &labels, t) < nll(&logits, &labels, 1.0));
    }

    #[test]
    fn ece_is_zero_when_confidence_matches_accuracy_and_counts_the_gap() {
        let mut r = Reliability::default();
        for i in 0..100 {
            r.add(0.75, i % 4 != 0); // 75 % right at 0.75
        }
        assert!(r.ece() < 1e-9, "{}", r.ece());
        let mut over = Reliability::default();
        for i in 0..100 {
            over.add(0.95, i % 2 == 0); // 50 % right at 0.95
        }
        assert!((over.ece() - 0.45).abs() < 1e-6);
        let pts = over.points();
        assert_eq!(pts.len(), 1);
        assert!((pts[0].0 - 0.95).abs() < 1e-6 && pts[0].1 == 0.5 && pts[0].2 == 100);
        assert!(over.to_text().contains("0.4500"));
        // 1.0 lands in the last bin, not past it.
        over.add(1.0, true);
        assert_eq!(over.count[BINS - 1], 101);
    }
}
