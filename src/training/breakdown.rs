//! Faulty windows broken down by which variable is faulted and by how much of
//! the window the fault covers: where a model's errors are, not just how many.

use serde::Serialize;

use crate::classes::{FaultClass, N_CLASSES};
use crate::variables::{Var, N_VARS};

/// Lower edges (ticks of the window the fault covers) of the coverage bins;
/// the last bin is the whole window.
pub const COVERAGE_EDGES: [usize; 4] = [0, 50, 80, 100];

#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Tally {
    pub windows: u64,
    /// Windows whose class was right.
    pub class_correct: u64,
    /// Windows whose faulty variable was right.
    pub var_correct: u64,
}

impl Tally {
    fn count(&mut self, class_ok: bool, var_ok: bool) {
        self.windows += 1;
        self.class_correct += u64::from(class_ok);
        self.var_correct += u64::from(var_ok);
    }

    fn plus(self, o: Tally) -> Tally {
        Tally {
            windows: self.windows + o.windows,
            class_correct: self.class_correct + o.class_correct,
            var_correct: self.var_correct + o.var_correct,
        }
    }

    pub fn class_accuracy(&self) -> f64 {
        ratio(self.class_correct, self.windows)
    }
    pub fn var_accuracy(&self) -> f64 {
        ratio(self.var_correct, self.windows)
    }
}

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct FaultBreakdown {
    /// By faulty variable (`Var::ALL` order) and true class (`FaultClass`
    /// index; healthy stays empty).
    pub by_var_class: [[Tally; N_CLASSES]; N_VARS],
    /// By coverage bin, see [`COVERAGE_EDGES`].
    pub by_coverage: [Tally; COVERAGE_EDGES.len()],
}

impl FaultBreakdown {
    /// One faulty window: its faulted variable and true class, how many of
    /// its ticks the fault covers, and whether class and variable were named
    /// right.
    pub fn add(
        &mut self,
        var: Var,
        class: FaultClass,
        covered_ticks: usize,
        class_ok: bool,
        var_ok: bool,
    ) {
        let bin = COVERAGE_EDGES
            .iter()
            .rposition(|&lo| covered_ticks >= lo)
            .unwrap_or(0);
        self.by_var_class[var.index()][class.index()].count(class_ok, var_ok);
        self.by_coverage[bin].count(class_ok, var_ok);
    }

    /// All faulty windows of one variable.
    pub fn by_var(&self, var: Var) -> Tally {
        self.by_var_class[var.index()]
            .iter()
            .fold(Tally::default(), |a, &t| a.plus(t))
    }

    pub fn is_empty(&self) -> bool {
        self.by_coverage.iter().all(|t| t.windows == 0)
    }

    /// Label of coverage bin `i` for a window of `window` ticks.
    pub fn coverage_label(i: usize, window: usize) -> String {
        match COVERAGE_EDGES.get(i + 1) {
            Some(&hi) => format!("{}–{} ticks", COVERAGE_EDGES[i].max(1), hi - 1),
            None if COVERAGE_EDGES[i] >= window => "whole window".to_string(),
            None => format!("≥{} ticks", COVERAGE_EDGES[i]),
        }
    }

    /// Per variable: windows, class and variable accuracy, then the class
    /// accuracy for each fault; then the same by coverage.
    pub fn to_text(&self, window: usize) -> String {
        let mut s = format!(
            "faulty windows by variable and by fault coverage (accuracy of class, of variable, then of class per fault)\n{:>14} {:>8} {:>9} {:>9}",
            "", "windows", "class", "variable"
        );
        for c in FaultClass::FAULTS {
            s.push_str(&format!(" {:>7}", c.name()));
        }
        s.push('\n');
        let row = |s: &mut String, name: &str, t: &Tally| {
            s.push_str(&format!(
                "{name:>14} {:>8} {:>9.4} {:>9.4}",
                t.windows,
                t.class_accuracy(),
                t.var_accuracy()
            ));
        };
        for v in Var::ALL {
            let t = self.by_var(v);
            if t.windows == 0 {
                continue;
            }
            row(&mut s, v.name(), &t);
            for c in FaultClass::FAULTS {
                let cell = &self.by_var_class[v.index()][c.index()];
                if cell.windows > 0 {
                    s.push_str(&format!(" {:>7.2}", cell.class_accuracy()));
                } else {
                    s.push_str(&format!(" {:>7}", "-"));
                }
            }
            s.push('\n');
        }
        for (i, t) in self.by_coverage.iter().enumerate() {
            if t.windows > 0 {
                row(&mut s, &Self::coverage_label(i, window), t);
                s.push('\n');
            }
        }
        s
    }

    /// The JSON report's form: named rows, accuracies included.
    pub fn to_json(&self, window: usize) -> serde_json::Value {
        let row = |name: String, t: &Tally| {
            serde_json::json!({
                "name": name,
                "windows": t.windows,
                "class_accuracy": t.class_accuracy(),
                "variable_accuracy": t.var_accuracy(),
            })
        };
        let by_variable: Vec<serde_json::Value> = Var::ALL
            .iter()
            .filter(|&&v| self.by_var(v).windows > 0)
            .map(|&v| {
                let mut r = row(v.name().to_string(), &self.by_var(v));
                let by_class: serde_json::Map<String, serde_json::Value> = FaultClass::FAULTS
                    .iter()
                    .map(|c| {
                        let cell = &self.by_var_class[v.index()][c.index()];
                        (c.name().to_string(), row(c.name().to_string(), cell))
                    })
                    .collect();
                r["by_class"] = by_class.into();
                r
            })
            .collect();
        let by_coverage: Vec<serde_json::Value> = self
            .by_coverage
            .iter()
            .enumerate()
            .filter(|(_, t)| t.windows > 0)
            .map(|(i, t)| row(Self::coverage_label(i, window), t))
            .collect();
        serde_json::json!({
            "by_variable": by_variable,
            "by_coverage_ticks": by_coverage,
        })
    }
}

/// `a / b`, 0 for an empty denominator (a class with no windows).
pub(crate) fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_land_in_their_variable_and_coverage_bins() {
        let mut b = FaultBreakdown::default();
        b.add(Var::Ax, FaultClass::Bias, 30, true, false);
        b.add(Var::Ax, FaultClass::Lock, 100, false, true);
        b.add(Var::C1, FaultClass::Bias, 79, true, true);
        assert_eq!(
            b.by_var(Var::Ax),
            Tally {
                windows: 2,
                class_correct: 1,
                var_correct: 1
            }
        );
        let lock = b.by_var_class[Var::Ax.index()][FaultClass::Lock.index()];
        assert_eq!(
            lock,
            Tally {
                windows: 1,
                class_correct: 0,
                var_correct: 1
            }
        );
        assert_eq!(b.by_var(Var::C1).windows, 1);
        let bins: Vec<u64> = b.by_coverage.iter().map(|t| t.windows).collect();
        assert_eq!(bins, [1, 1, 0, 1]);
        assert_eq!(FaultBreakdown::coverage_label(0, 100), "1–49 ticks");
        assert_eq!(FaultBreakdown::coverage_label(3, 100), "whole window");
        let text = b.to_text(100);
        assert!(
            text.contains("ax") && text.contains("whole window"),
            "{text}"
        );
        assert!(
            !text.contains("80–99 ticks"),
            "empty bins are left out: {text}"
        );
        let json = b.to_json(100);
        let vars = json["by_variable"].as_array().unwrap();
        assert_eq!(vars.len(), 2, "{json}");
        assert_eq!(vars[1]["name"], "ax");
        assert_eq!(vars[1]["class_accuracy"], 0.5);
        assert_eq!(vars[1]["by_class"]["lock"]["variable_accuracy"], 1.0);
        assert_eq!(json["by_coverage_ticks"].as_array().unwrap().len(), 3);
    }
}
