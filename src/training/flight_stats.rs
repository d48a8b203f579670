//! What a flight's telemetry looks like, per variable, on its valid ticks
//! (armed, no gap): its level, its spread and its tick-to-tick noise. Set
//! beside the same figures over simulated flights (`inspect --stats`), they
//! show where a vehicle falls outside what the model was trained on: the
//! sim-to-real gap, measured rather than guessed.
//!
//! Robust figures throughout (percentiles, 1.4826 × the median absolute
//! deviation), so that a short spike or a fault in the log does not move them.

use serde::Serialize;

use crate::series::FlightSeries;
use crate::variables::{Var, N_VARS};

/// One variable's figures on the valid ticks of a flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VarStats {
    /// 1st percentile of the values.
    pub p01: f64,
    pub median: f64,
    /// 99th percentile of the values.
    pub p99: f64,
    /// Robust standard deviation of the values around their median.
    pub spread: f64,
    /// Robust standard deviation of the change from one valid tick to the
    /// next (both valid): the noise and vibration the model sees at its rate.
    pub step: f64,
    /// Share of those consecutive valid pairs where the value equals the
    /// one before exactly ([`stuck_shares`]): what the model's stuck
    /// channel fires on.
    pub stuck: f64,
}

/// The figures of one flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightStats {
    pub ticks: usize,
    pub valid_ticks: usize,
    pub rate_hz: f64,
    /// In [`Var`] order; `None` with fewer than [`MIN_TICKS`] valid ticks.
    pub vars: Vec<Option<VarStats>>,
}

/// Fewer valid ticks than this (10 s at 10 Hz) give no figures.
pub const MIN_TICKS: usize = 100;

/// The six figures, in [`VarStats`] order, with their names for reports.
pub const FIGURES: [&str; 6] = ["p01", "median", "p99", "spread", "step", "stuck"];

impl VarStats {
    pub fn figures(&self) -> [f64; 6] {
        [
            self.p01,
            self.median,
            self.p99,
            self.spread,
            self.step,
            self.stuck,
        ]
    }
}

/// The figures of `series` on its valid ticks.
pub fn flight_stats(series: &FlightSeries) -> FlightStats {
    let valid_ticks = series.valid.iter().filter(|v| **v).count();
    let stuck = stuck_shares(series);
    let vars = Var::ALL
        .iter()
        .map(|&v| {
            let k = v as usize;
            let mut values: Vec<f64> = series
                .samples
                .iter()
                .zip(&series.valid)
                .filter(|(_, ok)| **ok)
                .map(|(s, _)| f64::from(s[k]))
                .collect();
            let mut steps: Vec<f64> = (1..series.len())
                .filter(|&i| series.valid[i] && series.valid[i - 1])
                .map(|i| f64::from(series.samples[i][k]) - f64::from(series.samples[i - 1][k]))
                .collect();
            if values.len() < MIN_TICKS || steps.len() < MIN_TICKS / 2 {
                return None;
            }
            values.sort_by(f64::total_cmp);
            steps.sort_by(f64::total_cmp);
            Some(VarStats {
                p01: percentile(&values, 0.01),
                median: percentile(&values, 0.5),
                p99: percentile(&values, 0.99),
                spread: robust_sigma(&values),
                step: robust_sigma(&steps),
                stuck: stuck[k]?,
            })
        })
        .collect();
    FlightStats {
        ticks: series.len(),
        valid_ticks,
        rate_hz: series.rate_hz,
        vars,
    }
}

/// Per variable (in [`Var`] order), the share of consecutive valid ticks
/// where it equals its value at the tick before exactly: "stuck". A stream
/// slower than the tick rate makes it (ticks interpolated on one straight
/// line have one derivative), and so do a repeated message, a value's
/// resolution and motors at idle. `None` with fewer than [`MIN_TICKS`] / 2
/// such pairs.
pub fn stuck_shares(series: &FlightSeries) -> Vec<Option<f64>> {
    let pairs: Vec<usize> = (1..series.len())
        .filter(|&i| series.valid[i] && series.valid[i - 1])
        .collect();
    Var::ALL
        .iter()
        .map(|&v| {
            let k = v as usize;
            let stuck = pairs
                .iter()
                .filter(|&&i| series.samples[i][k] == series.samples[i - 1][k])
                .count();
            (pairs.len() >= MIN_TICKS / 2).then(|| stuck as f64 / pairs.len() as f64)
        })
        .collect()
}

/// The smallest and largest of each figure over many flights (the
/// simulator's range), per variable.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatsRange {
    pub flights: usize,
    /// In [`Var`] order: per figure (in [`FIGURES`] order), `[lo, hi]`.
    pub vars: Vec<Option<[[f64; 2]; 6]>>,
}

/// The range of every figure over `flights` (flights without figures for a
/// variable do not count for it).
pub fn stats_range(flights: &[FlightStats]) -> StatsRange {
    let vars = (0..N_VARS)
        .map(|k| {
            let mut range: Option<[[f64; 2]; 6]> = None;
            for s in flights.iter().filter_map(|f| f.vars[k]) {
                let r = range.get_or_insert([[f64::INFINITY, f64::NEG_INFINITY]; 6]);
                for (lohi, x) in r.iter_mut().zip(s.figures()) {
                    lohi[0] = lohi[0].min(x);
                    lohi[1] = lohi[1].max(x);
                }
            }
            range
        })
        .collect();
    StatsRange {
        flights: flights.len(),
        vars,
    }
}

/// Where `x` stands against `[lo, hi]`: `None` inside, else the bound it
/// passed.
pub fn outside(x: f64, [lo, hi]: [f64; 2]) -> Option<Outside> {
    if x > hi {
        Some(Outside::Above(x, hi))
    } else if x < lo {
        Some(Outside::Below(x, lo))
    } else {
        None
    }
}

/// A figure outside the simulator's range: (the figure, the bound it passed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outside {
    Above(f64, f64),
    Below(f64, f64),
}

impl std::fmt::Display for Outside {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (x, bound, word) = match *self {
            Outside::Above(x, b) => (x, b, "above"),
            Outside::Below(x, b) => (x, b, "below"),
        };
        // A ratio reads best for spreads (positive); a distance for levels
        // that may sit near zero or change sign.
        if x > 0.0 && bound > 0.0 {
            // Near the bound, a third decimal keeps "×1.00" from saying "inside".
            let r = x / bound;
            let decimals = if (r - 1.0).abs() < 0.01 { 3 } else { 2 };
            write!(f, "{word} (×{r:.decimals$})")
        } else {
            write!(f, "{word} (by {:.3})", (x - bound).abs())
        }
    }
}

/// Linear interpolation between the order statistics of sorted `xs`.
fn percentile(xs: &[f64], q: f64) -> f64 {
    let pos = q * (xs.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    match xs.get(i + 1) {
        Some(next) => xs[i] + frac * (next - xs[i]),
        None => xs[i],
    }
}

/// 1.4826 × the median absolute deviation of sorted `xs`: the standard
/// deviation for normal data, unmoved by a few outliers.
fn robust_sigma(xs: &[f64]) -> f64 {
    let m = percentile(xs, 0.5);
    let mut dev: Vec<f64> = xs.iter().map(|x| (x - m).abs()).collect();
    dev.sort_by(f64::total_cmp);
    1.4826 * percentile(&dev, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::Sample;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn series(samples: Vec<Sample>, valid: Vec<bool>) -> FlightSeries {
        FlightSeries {
            rate_hz: 10.0,
            samples,
            valid,
            ..FlightSeries::default()
        }
    }

    #[test]
    fn gaussian_noise_gives_its_sigma_and_a_random_walk_its_step() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let noise = Normal::new(0.0f32, 2.0).unwrap();
        let step = Normal::new(0.0f32, 0.5).unwrap();
        let mut walk = 0.0f32;
        let samples: Vec<Sample> = (0..20_000)
            .map(|_| {
                let mut s = [0f32; N_VARS];
                s[Var::C1 as usize] = 1500.0 + noise.sample(&mut rng);
                walk += step.sample(&mut rng);
                s[Var::Roll as usize] = walk;
                s
            })
            .collect();
        let n = samples.len();
        let st = flight_stats(&series(samples, vec![true; n]));
        let c1 = st.vars[Var::C1 as usize].unwrap();
        assert!((c1.median - 1500.0).abs() < 0.1, "{c1:?}");
        assert!((c1.spread - 2.0).abs() < 0.1, "{c1:?}");
        // The difference of two independent draws: σ·√2.
        assert!((c1.step - 2.0 * 2f64.sqrt()).abs() < 0.15, "{c1:?}");
        assert!((c1.p01 - (1500.0 - 2.326 * 2.0)).abs() < 0.2, "{c1:?}");
        let roll = st.vars[Var::Roll as usize].unwrap();
        assert!((roll.step - 0.5).abs() < 0.03, "{roll:?}");
        // A zero variable: all figures zero, and stuck on every tick.
        let az = st.vars[Var::Az as usize].unwrap();
        assert_eq!(az.figures(), [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        assert!(c1.stuck < 1e-3, "independent draws seldom repeat: {c1:?}");
    }

    #[test]
    fn invalid_ticks_and_the_steps_across_them_do_not_count() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let mut samples = Vec::new();
        let mut valid = Vec::new();
        for i in 0..2_000 {
            let mut s = [0f32; N_VARS];
            // Every tenth tick is a wild, invalid one.
            let bad = i % 10 == 0;
            s[Var::Ax as usize] = if bad {
                1e6
            } else {
                rng.random_range(-1.0..1.0)
            };
            samples.push(s);
            valid.push(!bad);
        }
        let st = flight_stats(&series(samples, valid));
        assert_eq!(st.valid_ticks, 1_800);
        let ax = st.vars[Var::Ax as usize].unwrap();
        assert!(ax.p99 < 1.0 && ax.step < 2.0, "{ax:?}");
    }

    #[test]
    fn stuck_counts_repeated_values_on_valid_pairs_only() {
        let n = 200;
        let samples: Vec<Sample> = (0..n)
            .map(|i| {
                let mut s = [i as f32; N_VARS];
                // c1 holds every other tick; roll never changes.
                s[Var::C1 as usize] = (i / 2) as f32;
                s[Var::Roll as usize] = 0.5;
                s
            })
            .collect();
        // Tick 100 invalid: the pairs (99, 100) and (100, 101) do not count.
        let mut valid = vec![true; n];
        valid[100] = false;
        let st = stuck_shares(&series(samples, valid));
        let share = |v: Var| st[v as usize].unwrap();
        assert_eq!(share(Var::Roll), 1.0);
        assert_eq!(share(Var::Az), 0.0);
        // Pairs (2j, 2j + 1) are stuck: 100 of the 199, less (100, 101).
        assert!((share(Var::C1) - 99.0 / 197.0).abs() < 1e-12, "{st:?}");
        let short = stuck_shares(&series(vec![[0.0; N_VARS]; 10], vec![true; 10]));
        assert!(short.iter().all(Option::is_none));
    }

    #[test]
    fn too_few_valid_ticks_give_no_figures() {
        let n = MIN_TICKS + 20;
        let mut valid = vec![false; n];
        valid[..MIN_TICKS - 1].fill(true);
        let st = flight_stats(&series(vec![[1.0; N_VARS]; n], valid));
        assert!(st.vars.iter().all(Option::is_none));
    }

    #[test]
    fn the_range_spans_the_flights_and_outside_says_by_how_much() {
        let flight = |level: f32| {
            let samples = (0..500)
                .map(|i| [level + (i % 2) as f32; N_VARS])
                .collect::<Vec<_>>();
            flight_stats(&series(samples, vec![true; 500]))
        };
        let r = stats_range(&[flight(1.0), flight(3.0)]);
        assert_eq!(r.flights, 2);
        let c1 = r.vars[0].unwrap();
        assert_eq!(c1[1], [1.5, 3.5]); // median
        assert_eq!(outside(2.0, c1[1]), None);
        let above = outside(7.0, c1[1]).unwrap();
        assert_eq!(above, Outside::Above(7.0, 3.5));
        assert_eq!(above.to_string(), "above (×2.00)");
        assert_eq!(outside(3.51, c1[1]).unwrap().to_string(), "above (×1.003)");
        assert_eq!(
            outside(-1.0, c1[1]).unwrap().to_string(),
            "below (by 2.500)"
        );
    }
}
