//! The shallow baseline: gradient-boosted trees (the `forust-ml` crate) on
//! [`super::features`] of each window.
//!
//! forust boosts binary log-loss only, so each classifier is one booster per
//! output (one-vs-rest), and a softmax over their log-odds gives the
//! probabilities. Two classifiers:
//! - the 6-class answer (healthy, damage, bias, drift, lock, scale), fitted on
//!   every training window;
//! - the faulty variable, over the measured variables the onboard protocol
//!   faults, fitted on the faulty training windows only. It names a variable
//!   for every window, as the network's variable head does.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use forust_ml::objective::ObjectiveType;
use forust_ml::{GradientBooster, Matrix};

use super::features::{window_features, N_FEATURES};
use crate::classes::{FaultClass, N_CLASSES};
use crate::training::dataset::{measured_vars, Dataset, Example};
use crate::training::metrics::Confusion;
use crate::variables::{Sample, Var};

/// How the boosters are fitted (each one the same way).
#[derive(Debug, Clone)]
pub struct BaselineConfig {
    /// Boosting rounds (trees per booster).
    pub rounds: usize,
    pub learning_rate: f32,
    pub max_depth: usize,
    /// Share of the features each tree may split on (faster, less overfit).
    pub colsample: f64,
    pub seed: u64,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        BaselineConfig {
            rounds: 150,
            learning_rate: 0.1,
            max_depth: 6,
            colsample: 0.5,
            seed: 0,
        }
    }
}

/// One-vs-rest boosters; a softmax over their log-odds gives probabilities.
struct OneVsRest {
    boosters: Vec<GradientBooster>,
}

impl OneVsRest {
    fn fit(
        x: &FeatureMatrix,
        labels: &[usize],
        n_outputs: usize,
        what: &str,
        cfg: &BaselineConfig,
    ) -> Result<Self> {
        let m = x.matrix();
        let weights = vec![1.0; labels.len()];
        let mut boosters = Vec::with_capacity(n_outputs);
        for k in 0..n_outputs {
            let y: Vec<f64> = labels
                .iter()
                .map(|&l| f64::from(u8::from(l == k)))
                .collect();
            let mut b = GradientBooster::default()
                .set_objective_type(ObjectiveType::LogLoss)
                .set_iterations(cfg.rounds)
                .set_learning_rate(cfg.learning_rate)
                .set_max_depth(cfg.max_depth)
                .set_colsample_bytree(cfg.colsample)
                .set_seed(cfg.seed + k as u64)
                // Rayon's global pool, so RAYON_NUM_THREADS holds.
                .set_num_threads(None);
            b.fit(&m, &y, &weights, None)
                .map_err(|e| anyhow::anyhow!("fitting the {what} booster for output {k}: {e}"))?;
            boosters.push(b);
        }
        Ok(OneVsRest { boosters })
    }

    /// Probabilities, `rows × n_outputs` row-major.
    fn predict_proba(&self, x: &FeatureMatrix) -> Vec<f64> {
        let m = x.matrix();
        let logits: Vec<Vec<f64>> = self.boosters.iter().map(|b| b.predict(&m, false)).collect();
        let k = self.boosters.len();
        let mut out = Vec::with_capacity(x.rows * k);
        for r in 0..x.rows {
            let top = logits.iter().fold(f64::NEG_INFINITY, |a, l| a.max(l[r]));
            let e: Vec<f64> = logits.iter().map(|l| (l[r] - top).exp()).collect();
            let sum: f64 = e.iter().sum();
            out.extend(e.iter().map(|v| v / sum));
        }
        out
    }
}

/// A fitted baseline.
pub struct Baseline {
    classes: OneVsRest,
    variables: OneVsRest,
    /// The variable each output of `variables` stands for.
    variable_ids: Vec<Var>,
    rate_hz: f64,
    /// Wall seconds spent fitting the boosters (features excluded).
    pub fit_seconds: f64,
}

/// The baseline's answer for one window.
#[derive(Debug, Clone)]
pub struct BaselineAnswer {
    pub class_probs: [f32; N_CLASSES],
    pub variable: Var,
}

impl BaselineAnswer {
    pub fn class(&self) -> FaultClass {
        let best = (0..N_CLASSES)
            .max_by(|&a, &b| self.class_probs[a].total_cmp(&self.class_probs[b]))
            .unwrap_or(0);
        FaultClass::ALL[best]
    }

    /// 1 − P(healthy): what the alarm threshold is compared with.
    pub fn fault_prob(&self) -> f32 {
        1.0 - self.class_probs[FaultClass::Healthy.index()]
    }
}

/// Features of many windows, column-major as perpetual reads them.
struct FeatureMatrix {
    data: Vec<f64>,
    rows: usize,
}

impl FeatureMatrix {
    fn of(windows: &[&[Sample]], rate_hz: f64) -> Result<Self> {
        let rows = windows.len();
        let mut row_major = Vec::with_capacity(rows * N_FEATURES);
        for (i, w) in windows.iter().enumerate() {
            window_features(w, rate_hz, &mut row_major).with_context(|| format!("window {i}"))?;
        }
        let mut data = vec![0.0; rows * N_FEATURES];
        for r in 0..rows {
            for c in 0..N_FEATURES {
                data[c * rows + r] = row_major[r * N_FEATURES + c];
            }
        }
        Ok(FeatureMatrix { data, rows })
    }

    fn matrix(&self) -> Matrix<'_, f64> {
        Matrix::new(&self.data, self.rows, N_FEATURES)
    }

    /// The rows at `idx`, as a new matrix.
    fn select(&self, idx: &[usize]) -> FeatureMatrix {
        let mut data = Vec::with_capacity(idx.len() * N_FEATURES);
        for c in 0..N_FEATURES {
            let col = &self.data[c * self.rows..(c + 1) * self.rows];
            data.extend(idx.iter().map(|&r| col[r]));
        }
        FeatureMatrix {
            data,
            rows: idx.len(),
        }
    }
}

impl Baseline {
    /// Fit on the windows `ex` of `ds`, sampled at `rate_hz`.
    pub fn fit(ds: &Dataset, ex: &[Example], rate_hz: f64, cfg: &BaselineConfig) -> Result<Self> {
        if ex.is_empty() {
            bail!("baseline: no training windows");
        }
        let windows: Vec<&[Sample]> = ex.iter().map(|e| ds.window_of(e)).collect();
        let x = FeatureMatrix::of(&windows, rate_hz).context("baseline training features")?;
        let class_labels: Vec<usize> = ex.iter().map(|e| e.class.index()).collect();

        let variable_ids = measured_vars();
        let mut faulty_rows = Vec::new();
        let mut var_labels = Vec::new();
        for (i, e) in ex.iter().enumerate() {
            if let Some(v) = e.var {
                let k = variable_ids.iter().position(|&m| m == v).with_context(|| {
                    format!("baseline: faulty variable {v} is not a measured variable")
                })?;
                faulty_rows.push(i);
                var_labels.push(k);
            }
        }
        if faulty_rows.is_empty() {
            bail!(
                "baseline: no faulty training window names its variable (onboard protocol needed)"
            );
        }
        let present = class_labels.iter().fold([false; N_CLASSES], |mut p, &c| {
            p[c] = true;
            p
        });
        if let Some(missing) = present.iter().position(|p| !p) {
            bail!(
                "baseline: no training window of class {}",
                FaultClass::ALL[missing]
            );
        }

        let started = Instant::now();
        let classes = OneVsRest::fit(&x, &class_labels, N_CLASSES, "class", cfg)?;
        let xv = x.select(&faulty_rows);
        let variables = OneVsRest::fit(&xv, &var_labels, variable_ids.len(), "variable", cfg)?;
        Ok(Baseline {
            classes,
            variables,
            variable_ids,
            rate_hz,
            fit_seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Answers for windows sampled at the rate the baseline was fitted at.
    pub fn predict(&self, windows: &[&[Sample]]) -> Result<Vec<BaselineAnswer>> {
        if windows.is_empty() {
            return Ok(Vec::new());
        }
        let x = FeatureMatrix::of(windows, self.rate_hz)?;
        let pc = self.classes.predict_proba(&x);
        let pv = self.variables.predict_proba(&x);
        let nv = self.variable_ids.len();
        Ok((0..windows.len())
            .map(|i| {
                let row = &pc[i * N_CLASSES..(i + 1) * N_CLASSES];
                let vrow = &pv[i * nv..(i + 1) * nv];
                let best_var = (0..nv)
                    .max_by(|&a, &b| vrow[a].total_cmp(&vrow[b]))
                    .unwrap_or(0);
                BaselineAnswer {
                    class_probs: std::array::from_fn(|k| row[k] as f32),
                    variable: self.variable_ids[best_var],
                }
            })
            .collect())
    }

    /// Score on the examples `ex` of `ds`, as `train::evaluate` scores a model.
    pub fn evaluate(
        &self,
        ds: &Dataset,
        ex: &[Example],
        alarm_threshold: f32,
    ) -> Result<Confusion> {
        let mut conf = Confusion::default();
        for chunk in ex.chunks(256) {
            let windows: Vec<&[Sample]> = chunk.iter().map(|e| ds.window_of(e)).collect();
            let answers = self.predict(&windows)?;
            for (e, a) in chunk.iter().zip(answers) {
                let pred = a.class();
                let var = e.var.map(|v| (v, a.variable));
                conf.add(e.class, pred, a.fault_prob(), alarm_threshold, var);
                if let (Some((v, named)), Some(ticks)) = (var, ds.fault_ticks(e)) {
                    conf.faulty
                        .add(v, e.class, ticks, pred == e.class, named == v);
                }
            }
        }
        Ok(conf)
    }
}
