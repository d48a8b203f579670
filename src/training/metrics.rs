//! Classification metrics: confusion matrix, per-class precision, recall and
//! F1, and the faulty-variable accuracy. Plain numbers, serialisable to the
//! JSON report.

use serde::Serialize;

use crate::classes::{FaultClass, N_CLASSES};
use crate::training::breakdown::{ratio, FaultBreakdown};
use crate::training::calibration::Reliability;
use crate::variables::Var;

#[derive(Debug, Clone, Default, Serialize)]
pub struct ClassMetrics {
    pub class: String,
    pub support: u64,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
}

/// Running tally of predictions against labels.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Confusion {
    /// `matrix[true][predicted]`.
    pub matrix: [[u64; N_CLASSES]; N_CLASSES],
    /// Faulty windows whose faulty variable is known, and how many of them
    /// the variable head named right.
    pub var_total: u64,
    pub var_correct: u64,
    /// Healthy windows called a fault with probability above the alarm
    /// threshold given to [`Confusion::add`].
    pub healthy_alarms: u64,
    /// Highest fault probability seen on a healthy window.
    pub healthy_max_fault_prob: f64,
    /// Faulty windows by variable, class and coverage (filled by the caller
    /// that knows the coverage, e.g. `train::evaluate`).
    pub faulty: FaultBreakdown,
    /// Accuracy by confidence of the class head (filled by the caller that
    /// has the probabilities, e.g. `train::evaluate`).
    pub reliability: Reliability,
    /// Faulty windows in a blind spot (see [`crate::training::blind_spots`]), and how
    /// many of them were classed right anyway.
    pub blind_windows: u64,
    pub blind_correct: u64,
}

impl Confusion {
    /// Record one window. `fault_prob` is 1 − P(healthy).
    pub fn add(
        &mut self,
        truth: FaultClass,
        predicted: FaultClass,
        fault_prob: f32,
        alarm_threshold: f32,
        var: Option<(Var, Var)>,
    ) {
        self.matrix[truth.index()][predicted.index()] += 1;
        if let Some((t, p)) = var {
            self.var_total += 1;
            self.var_correct += u64::from(t == p);
        }
        if truth == FaultClass::Healthy {
            self.healthy_max_fault_prob = self.healthy_max_fault_prob.max(fault_prob as f64);
            if predicted.is_fault() && fault_prob > alarm_threshold {
                self.healthy_alarms += 1;
            }
        }
    }

    pub fn total(&self) -> u64 {
        self.matrix.iter().flatten().sum()
    }

    pub fn accuracy(&self) -> f64 {
        let correct: u64 = (0..N_CLASSES).map(|i| self.matrix[i][i]).sum();
        ratio(correct, self.total())
    }

    /// Accuracy over the windows a model can see (blind spots left out).
    pub fn visible_accuracy(&self) -> f64 {
        let correct: u64 = (0..N_CLASSES).map(|i| self.matrix[i][i]).sum();
        ratio(
            correct - self.blind_correct,
            self.total() - self.blind_windows,
        )
    }

    pub fn var_accuracy(&self) -> f64 {
        ratio(self.var_correct, self.var_total)
    }

    pub fn per_class(&self) -> Vec<ClassMetrics> {
        FaultClass::ALL
            .iter()
            .map(|c| {
                let i = c.index();
                let tp = self.matrix[i][i];
                let support: u64 = self.matrix[i].iter().sum();
                let predicted: u64 = (0..N_CLASSES).map(|t| self.matrix[t][i]).sum();
                let precision = ratio(tp, predicted);
                let recall = ratio(tp, support);
                let f1 = if precision + recall > 0.0 {
                    2.0 * precision * recall / (precision + recall)
                } else {
                    0.0
                };
                ClassMetrics {
                    class: c.name().to_string(),
                    support,
                    precision,
                    recall,
                    f1,
                }
            })
            .collect()
    }

    pub fn macro_f1(&self) -> f64 {
        self.macro_mean(|m| m.f1)
    }

    pub fn macro_precision(&self) -> f64 {
        self.macro_mean(|m| m.precision)
    }

    pub fn macro_recall(&self) -> f64 {
        self.macro_mean(|m| m.recall)
    }

    /// Mean of a per-class figure over the classes present in the labels.
    fn macro_mean(&self, f: impl Fn(&ClassMetrics) -> f64) -> f64 {
        let pc = self.per_class();
        let present: Vec<_> = pc.iter().filter(|m| m.support > 0).collect();
        if present.is_empty() {
            return 0.0;
        }
        present.iter().map(|m| f(m)).sum::<f64>() / present.len() as f64
    }

    /// The matrix and per-class table as text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str("confusion (rows: truth, columns: predicted)\n");
        s.push_str(&format!("{:>9}", ""));
        for c in FaultClass::ALL {
            s.push_str(&format!("{:>9}", c.name()));
        }
        s.push('\n');
        for t in FaultClass::ALL {
            s.push_str(&format!("{:>9}", t.name()));
            for p in FaultClass::ALL {
                s.push_str(&format!("{:>9}", self.matrix[t.index()][p.index()]));
            }
            s.push('\n');
        }
        s.push_str(&format!(
            "\n{:>9} {:>9} {:>9} {:>9} {:>9}\n",
            "class", "support", "precision", "recall", "f1"
        ));
        for m in self.per_class() {
            s.push_str(&format!(
                "{:>9} {:>9} {:>9.4} {:>9.4} {:>9.4}\n",
                m.class, m.support, m.precision, m.recall, m.f1
            ));
        }
        s.push_str(&format!(
            "\naccuracy {:.4} over {} windows, macro F1 {:.4}\n",
            self.accuracy(),
            self.total(),
            self.macro_f1()
        ));
        if self.blind_windows > 0 {
            s.push_str(&format!(
                "accuracy {:.4} over the {} windows a model can see ({} in blind spots, {} of them right)\n",
                self.visible_accuracy(),
                self.total() - self.blind_windows,
                self.blind_windows,
                self.blind_correct
            ));
        }
        if self.var_total > 0 {
            s.push_str(&format!(
                "faulty-variable accuracy {:.4} over {} faulty windows\n",
                self.var_accuracy(),
                self.var_total
            ));
        }
        s.push_str(&format!(
            "healthy windows alarmed above threshold: {} (max fault probability on a healthy window {:.4})\n",
            self.healthy_alarms, self.healthy_max_fault_prob
        ));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use FaultClass::*;

    #[test]
    fn precision_recall_f1_by_hand() {
        let mut c = Confusion::default();
        // 3 healthy: 2 right, 1 called bias (prob 0.95 > 0.9: an alarm).
        c.add(Healthy, Healthy, 0.1, 0.9, None);
        c.add(Healthy, Healthy, 0.2, 0.9, None);
        c.add(Healthy, Bias, 0.95, 0.9, None);
        // 2 bias: both right, one variable right.
        c.add(Bias, Bias, 0.99, 0.9, Some((Var::Ax, Var::Ax)));
        c.add(Bias, Bias, 0.99, 0.9, Some((Var::Ax, Var::Ay)));
        assert_eq!(c.total(), 5);
        assert!((c.accuracy() - 0.8).abs() < 1e-12);
        let pc = c.per_class();
        assert!((pc[Bias.index()].precision - 2.0 / 3.0).abs() < 1e-12);
        assert!((pc[Bias.index()].recall - 1.0).abs() < 1e-12);
        assert!((pc[Healthy.index()].recall - 2.0 / 3.0).abs() < 1e-12);
        assert!((pc[Healthy.index()].f1 - 0.8).abs() < 1e-12);
        assert_eq!(c.var_accuracy(), 0.5);
        assert_eq!(c.healthy_alarms, 1);
        // Precision: healthy 1, bias 2/3; recall: healthy 2/3, bias 1.
        assert!((c.macro_precision() - 5.0 / 6.0).abs() < 1e-12);
        assert!((c.macro_recall() - 5.0 / 6.0).abs() < 1e-12);
        assert!((c.healthy_max_fault_prob - 0.95).abs() < 1e-6);
        assert!(c.to_text().contains("accuracy 0.8000 over 5 windows"));
    }
}
