//! Labelled windows for training and evaluation, under two protocols.
//!
//! - `paper`: the paper's setup (section 4.2), to compare with its tables:
//!   each fault class injected into all 16 variables for the whole flight,
//!   windows of 100 at stride 100, and (optionally) its random 80/20 split of
//!   windows — which mixes windows of the same flight into train and test.
//! - `onboard` (the default, what the shipped model learns): one faulty
//!   *measured* variable per faulty copy of a flight, onset at a random time,
//!   a window labelled with the fault class and variable once the fault
//!   covers enough of it; train, validation and test come from different
//!   flights.
//!
//! A dataset keeps the (faulted) flight copies and indexes windows into
//! them, so memory is one series per copy, not one per window.

use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::classes::FaultClass;
use crate::faults::{self, FaultSpec};
use crate::series::FlightSeries;
use crate::variables::{Sample, Var};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    Paper,
    Onboard,
}

/// How windows are cut and faults placed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DatasetConfig {
    pub protocol: Protocol,
    /// Window length in ticks (the model's input length).
    pub window: usize,
    /// Stride between windows of a faulty copy (paper: 100).
    pub stride: usize,
    /// Stride between healthy windows (onboard; smaller = more healthy windows).
    pub healthy_stride: usize,
    /// Onboard: faulty copies made of each flight.
    pub faults_per_flight: usize,
    /// Onboard: a window is labelled faulty when the fault covers at least
    /// this many of its ticks; windows with less (but some) are left out.
    pub min_fault_ticks: usize,
    /// Onboard: fault magnitude drawn uniformly from this range (1 = paper).
    pub magnitude: (f64, f64),
    /// Seed of fault placement.
    pub seed: u64,
}

impl DatasetConfig {
    pub fn paper() -> Self {
        DatasetConfig {
            protocol: Protocol::Paper,
            window: 100,
            stride: 100,
            healthy_stride: 100,
            faults_per_flight: 5,
            min_fault_ticks: 100,
            magnitude: (1.0, 1.0),
            seed: 0,
        }
    }

    pub fn onboard() -> Self {
        DatasetConfig {
            protocol: Protocol::Onboard,
            window: 100,
            stride: 20,
            healthy_stride: 10,
            faults_per_flight: 10,
            min_fault_ticks: 30,
            magnitude: (1.0, 1.0),
            seed: 0,
        }
    }

    pub fn for_protocol(p: Protocol) -> Self {
        match p {
            Protocol::Paper => Self::paper(),
            Protocol::Onboard => Self::onboard(),
        }
    }
}

/// One labelled window: ticks `start..start+window` of copy `copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Example {
    pub copy: usize,
    pub start: usize,
    pub class: FaultClass,
    /// The faulty variable (onboard protocol); `None` when healthy or when
    /// every variable is faulted (paper protocol).
    pub var: Option<Var>,
}

/// A faulted (or healthy) copy of one source flight.
#[derive(Debug, Clone)]
pub struct FlightCopy {
    /// Index of the source flight (what splits are made on).
    pub flight: usize,
    pub series: FlightSeries,
    pub fault: Option<FaultSpec>,
}

#[derive(Debug, Clone, Default)]
pub struct Dataset {
    pub window: usize,
    /// Names of the source flights, by flight index.
    pub flights: Vec<String>,
    pub copies: Vec<FlightCopy>,
    pub examples: Vec<Example>,
}

/// Variables the onboard protocol faults: the measured ones. The angular
/// accelerations are derived from the rates, not sensors of their own; a
/// gyro fault reaches them through re-derivation.
pub fn measured_vars() -> Vec<Var> {
    Var::ALL
        .iter()
        .copied()
        .filter(|v| !v.info().derived)
        .collect()
}

impl Dataset {
    /// Build a dataset from healthy flights.
    pub fn build(flights: &[FlightSeries], cfg: &DatasetConfig) -> Result<Dataset> {
        if cfg.window == 0 || cfg.stride == 0 || cfg.healthy_stride == 0 {
            bail!("dataset: window, stride and healthy_stride must be > 0");
        }
        let mut ds = Dataset {
            window: cfg.window,
            ..Default::default()
        };
        let mut rng = StdRng::seed_from_u64(cfg.seed);
        for (fi, flight) in flights.iter().enumerate() {
            ds.flights.push(flight.source.clone());
            if flight.len() < cfg.window {
                continue;
            }
            match cfg.protocol {
                Protocol::Paper => ds.add_paper(fi, flight, cfg)?,
                Protocol::Onboard => ds.add_onboard(fi, flight, cfg, &mut rng)?,
            }
        }
        Ok(ds)
    }

    fn push_copy(
        &mut self,
        flight: usize,
        series: FlightSeries,
        fault: Option<FaultSpec>,
    ) -> usize {
        self.copies.push(FlightCopy {
            flight,
            series,
            fault,
        });
        self.copies.len() - 1
    }

    fn add_paper(&mut self, fi: usize, flight: &FlightSeries, cfg: &DatasetConfig) -> Result<()> {
        for class in FaultClass::ALL {
            let mut s = flight.clone();
            if class.is_fault() {
                faults::inject_all_vars(&mut s, class, 1.0, Default::default(), Default::default())
                    .with_context(|| format!("injecting {class} into {}", flight.source))?;
            }
            let c = self.push_copy(fi, s, None);
            for start in valid_starts(&self.copies[c].series, cfg.window, cfg.stride) {
                self.examples.push(Example {
                    copy: c,
                    start,
                    class,
                    var: None,
                });
            }
        }
        Ok(())
    }

    fn add_onboard(
        &mut self,
        fi: usize,
        flight: &FlightSeries,
        cfg: &DatasetConfig,
        rng: &mut StdRng,
    ) -> Result<()> {
        let healthy = self.push_copy(fi, flight.clone(), None);
        for start in valid_starts(flight, cfg.window, cfg.healthy_stride) {
            self.examples.push(Example {
                copy: healthy,
                start,
                class: FaultClass::Healthy,
                var: None,
            });
        }
        let vars = measured_vars();
        let n = flight.len();
        let dur = flight.duration_s();
        for _ in 0..cfg.faults_per_flight {
            let class = FaultClass::FAULTS[rng.random_range(0..FaultClass::FAULTS.len())];
            let var = vars[rng.random_range(0..vars.len())];
            // Onset anywhere a window can still be filled after it.
            let latest = (dur - cfg.window as f64 / flight.rate_hz).max(0.0);
            let onset_s = rng.random_range(0.0..=latest.max(1e-9));
            let magnitude = if cfg.magnitude.0 < cfg.magnitude.1 {
                rng.random_range(cfg.magnitude.0..=cfg.magnitude.1)
            } else {
                cfg.magnitude.0
            };
            let spec = FaultSpec {
                magnitude,
                ..FaultSpec::new(var, class, onset_s)
            };
            let mut s = flight.clone();
            faults::inject(&mut s, &spec)
                .with_context(|| format!("injecting {spec:?} into {}", flight.source))?;
            let onset = (onset_s * flight.rate_hz).ceil() as usize;
            let c = self.push_copy(fi, s, Some(spec));
            let series = &self.copies[c].series;
            for start in valid_starts(series, cfg.window, cfg.stride) {
                let end = start + cfg.window;
                let covered = end.saturating_sub(onset.max(start)).min(cfg.window);
                // Only windows that show the fault: the healthy ones before the
                // onset are copies of the healthy flight's windows.
                if onset < n && covered >= cfg.min_fault_ticks {
                    self.examples.push(Example {
                        copy: c,
                        start,
                        class,
                        var: Some(var),
                    });
                }
            }
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.examples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.examples.is_empty()
    }

    /// The window of an example, oldest tick first.
    pub fn window_of(&self, e: &Example) -> &[Sample] {
        &self.copies[e.copy].series.samples[e.start..e.start + self.window]
    }

    /// How many ticks of an example's window its copy's fault covers (`None`
    /// without a single-variable fault).
    pub fn fault_ticks(&self, e: &Example) -> Option<usize> {
        let copy = &self.copies[e.copy];
        let spec = copy.fault.as_ref()?;
        let rate = copy.series.rate_hz;
        Some(
            (e.start..e.start + self.window)
                .filter(|&i| spec.is_active(i as f64 / rate))
                .count(),
        )
    }

    /// Source flight of an example.
    pub fn flight_of(&self, e: &Example) -> usize {
        self.copies[e.copy].flight
    }

    /// Examples per class, in class order.
    pub fn class_counts(&self) -> [usize; crate::classes::N_CLASSES] {
        let mut c = [0; crate::classes::N_CLASSES];
        for e in &self.examples {
            c[e.class.index()] += 1;
        }
        c
    }

    /// Keep only the examples whose source flight is in `flights`.
    pub fn subset_flights(&self, flights: &[usize]) -> Vec<Example> {
        self.examples
            .iter()
            .filter(|e| flights.contains(&self.flight_of(e)))
            .copied()
            .collect()
    }

    /// The paper's split: windows shuffled and cut at `test_fraction`,
    /// regardless of flight (so a flight's windows land on both sides).
    pub fn random_window_split(
        &self,
        test_fraction: f64,
        seed: u64,
    ) -> (Vec<Example>, Vec<Example>) {
        let mut ex = self.examples.clone();
        ex.shuffle(&mut StdRng::seed_from_u64(seed));
        let n_test = ((ex.len() as f64) * test_fraction).round() as usize;
        let test = ex.split_off(ex.len() - n_test);
        (ex, test)
    }
}

/// Split flight indices `0..n` into (train, test): no flight in both.
pub fn split_flights(n: usize, test_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut StdRng::seed_from_u64(seed));
    let n_test = ((n as f64) * test_fraction)
        .round()
        .clamp(if n > 1 { 1.0 } else { 0.0 }, n as f64) as usize;
    let test = idx.split_off(n - n_test);
    (idx, test)
}

/// Starts of windows made only of valid ticks, every `stride` ticks.
fn valid_starts(s: &FlightSeries, window: usize, stride: usize) -> Vec<usize> {
    let n = s.len();
    if n < window {
        return Vec::new();
    }
    // Prefix count of invalid ticks: a window is usable when it holds none.
    let mut bad = vec![0usize; n + 1];
    for i in 0..n {
        bad[i + 1] = bad[i] + usize::from(!s.valid[i]);
    }
    (0..=n - window)
        .step_by(stride)
        .filter(|&st| bad[st + window] == bad[st])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::N_VARS;

    fn flight(n: usize, seed: u64) -> FlightSeries {
        let mut rng = StdRng::seed_from_u64(seed);
        FlightSeries {
            rate_hz: 10.0,
            t0_s: 0.0,
            samples: (0..n)
                .map(|_| {
                    let mut x = [0f32; N_VARS];
                    for v in x.iter_mut() {
                        *v = rng.random_range(-1.0..1.0);
                    }
                    x
                })
                .collect(),
            valid: vec![true; n],
            source: format!("test{seed}"),
        }
    }

    #[test]
    fn windows_never_cross_a_gap() {
        let mut f = flight(350, 1);
        f.valid[150] = false;
        let starts = valid_starts(&f, 100, 10);
        assert!(
            starts.iter().all(|&s| s + 100 <= 150 || s > 150),
            "{starts:?}"
        );
        assert!(starts.contains(&50) && starts.contains(&160) && !starts.contains(&60));
    }

    #[test]
    fn paper_protocol_has_all_classes_at_stride_100() {
        let flights = [flight(1000, 1), flight(600, 2)];
        let ds = Dataset::build(&flights, &DatasetConfig::paper()).unwrap();
        // 10 + 6 windows per class.
        assert_eq!(ds.class_counts(), [16; 6]);
        assert!(ds
            .examples
            .iter()
            .all(|e| e.start % 100 == 0 && e.var.is_none()));
        let (train, test) = ds.random_window_split(0.2, 3);
        assert_eq!(train.len() + test.len(), ds.len());
        assert_eq!(test.len(), 19);
    }

    #[test]
    fn onboard_labels_match_the_injected_fault() {
        let flights = [flight(800, 1)];
        let cfg = DatasetConfig::onboard();
        let ds = Dataset::build(&flights, &cfg).unwrap();
        let counts = ds.class_counts();
        assert!(
            counts[0] > 0 && counts[1..].iter().sum::<usize>() > 0,
            "{counts:?}"
        );
        for e in &ds.examples {
            let copy = &ds.copies[e.copy];
            match (&copy.fault, e.class) {
                (None, FaultClass::Healthy) => {
                    assert!(e.var.is_none());
                    assert_eq!(ds.fault_ticks(e), None);
                }
                (Some(spec), class) => {
                    assert_eq!(spec.class, class);
                    assert_eq!(Some(spec.var), e.var);
                    assert!(!spec.var.info().derived);
                    let onset = (spec.onset_s * 10.0).ceil() as usize;
                    let covered = e.start + 100 - onset.max(e.start);
                    assert!(covered >= cfg.min_fault_ticks);
                    assert_eq!(ds.fault_ticks(e), Some(covered));
                }
                other => panic!("mislabelled example {other:?}"),
            }
        }
    }

    #[test]
    fn flight_split_is_disjoint_and_covers_all() {
        let (train, test) = split_flights(10, 0.3, 7);
        assert_eq!(test.len(), 3);
        let mut all: Vec<_> = train.iter().chain(&test).copied().collect();
        all.sort();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert!(train.iter().all(|f| !test.contains(f)));
    }
}
