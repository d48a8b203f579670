//! New training data for every epoch.
//!
//! The simulator flies a 120 s flight in well under a second, so data costs
//! next to nothing while a fixed set of flights is memorised within a few
//! epochs. Each epoch here flies flights it has never flown (their own
//! seeds, hence their own airframes), re-injects faults with new variables,
//! onsets and magnitudes into them and into the fixed training flights (a
//! user's logs), and balances the classes.

use anyhow::Result;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;

use crate::classes::{FaultClass, N_CLASSES};
use crate::series::FlightSeries;
use crate::sim::{Profile, SimDomain};
use crate::training::dataset::{Dataset, DatasetConfig, Example};
use crate::training::flights::{self, SimBatch};

/// What every epoch draws.
#[derive(Debug, Clone)]
pub struct EpochData {
    /// New simulated flights per epoch (0: only the fixed flights).
    pub flights: u64,
    /// Epoch e flies seeds `first_seed + e·flights ..`; keep this range
    /// away from the validation and evaluation seeds.
    pub first_seed: u64,
    pub duration_s: f64,
    pub profiles: Vec<Profile>,
    pub rate_hz: f64,
    /// The simulated flights' sensor range.
    pub domain: SimDomain,
    /// How windows are cut and faults placed; the fault seed is replaced
    /// per epoch.
    pub dataset: DatasetConfig,
    /// Healthy windows kept per window of the rarest fault class (the
    /// fault classes are cut to the rarest one's count).
    pub healthy_ratio: f64,
}

/// One epoch's windows.
pub struct Epoch {
    pub dataset: Dataset,
    pub examples: Vec<Example>,
}

impl EpochData {
    /// The windows of epoch `epoch` (1-based): the fixed flights and this
    /// epoch's new ones, faulted afresh, classes balanced, shuffled.
    pub fn epoch(&self, epoch: usize, fixed: &[FlightSeries], seed: u64) -> Result<Epoch> {
        let e = epoch as u64;
        let mut flights = fixed.to_vec();
        if self.flights > 0 {
            let start = self.first_seed + (e - 1) * self.flights;
            let batch = SimBatch {
                seeds: start..start + self.flights,
                duration_s: self.duration_s,
                profiles: self.profiles.clone(),
                rate_hz: self.rate_hz,
                domain: self.domain,
            };
            flights.extend(flights::simulate_batch(&batch, false)?);
        }
        let cfg = DatasetConfig {
            seed: seed.wrapping_mul(1_000_003).wrapping_add(e),
            ..self.dataset.clone()
        };
        let dataset = Dataset::build(&flights, &cfg)?;
        let mut rng = StdRng::seed_from_u64(cfg.seed);
        let examples = balance(&dataset.examples, self.healthy_ratio, &mut rng);
        Ok(Epoch { dataset, examples })
    }
}

/// Cuts every fault class to the rarest one's count and the healthy class
/// to `healthy_ratio` times that (a class absent from the set is ignored),
/// then shuffles.
pub fn balance(examples: &[Example], healthy_ratio: f64, rng: &mut StdRng) -> Vec<Example> {
    let mut by_class: Vec<Vec<Example>> = vec![Vec::new(); N_CLASSES];
    for e in examples {
        by_class[e.class.index()].push(*e);
    }
    let rarest = FaultClass::FAULTS
        .iter()
        .map(|c| by_class[c.index()].len())
        .filter(|&n| n > 0)
        .min();
    let mut out = Vec::new();
    for (i, mut class) in by_class.into_iter().enumerate() {
        class.shuffle(rng);
        let keep = match rarest {
            None => class.len(),
            Some(r) if i == FaultClass::Healthy.index() => {
                ((r as f64 * healthy_ratio).round() as usize).max(1)
            }
            Some(r) => r,
        };
        class.truncate(keep);
        out.extend(class);
    }
    out.shuffle(rng);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::training::dataset::Protocol;

    fn epoch_data() -> EpochData {
        EpochData {
            flights: 2,
            first_seed: 500_000,
            duration_s: 40.0,
            profiles: vec![Profile::Manual, Profile::Mission],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
            dataset: DatasetConfig {
                stride: 25,
                healthy_stride: 25,
                faults_per_flight: 10,
                ..DatasetConfig::onboard()
            },
            healthy_ratio: 1.5,
        }
    }

    #[test]
    fn every_epoch_flies_new_flights_with_balanced_classes() {
        let d = epoch_data();
        let a = d.epoch(1, &[], 7).unwrap();
        let b = d.epoch(2, &[], 7).unwrap();
        assert_eq!(a.dataset.flights.len(), 2);
        // Other seeds: no flight in both epochs.
        assert!(a
            .dataset
            .flights
            .iter()
            .all(|f| !b.dataset.flights.contains(f)));
        for ep in [&a, &b] {
            let mut counts = [0usize; N_CLASSES];
            for e in &ep.examples {
                counts[e.class.index()] += 1;
            }
            let faults: Vec<usize> = counts[1..].iter().copied().filter(|&n| n > 0).collect();
            assert!(!faults.is_empty(), "{counts:?}");
            assert!(faults.iter().all(|&n| n == faults[0]), "{counts:?}");
            let want = (faults[0] as f64 * 1.5).round() as usize;
            assert!(counts[0] <= want && counts[0] > 0, "{counts:?}");
            assert_eq!(
                ep.dataset.copies.len() > 2,
                d.dataset.protocol == Protocol::Onboard
            );
        }
        // The same epoch again is the same data (reproducible).
        let again = d.epoch(1, &[], 7).unwrap();
        assert_eq!(again.examples, a.examples);
    }

    #[test]
    fn fixed_flights_get_new_faults_every_epoch() {
        let d = EpochData {
            flights: 0,
            ..epoch_data()
        };
        let fixed = flights::simulate_batch(
            &SimBatch {
                seeds: 9..10,
                duration_s: 40.0,
                profiles: vec![Profile::Manual],
                rate_hz: 10.0,
                domain: SimDomain::Nominal,
            },
            false,
        )
        .unwrap();
        let faults = |epoch| {
            d.epoch(epoch, &fixed, 3)
                .unwrap()
                .dataset
                .copies
                .iter()
                .filter_map(|c| c.fault.as_ref().map(|f| (f.var, f.class, f.onset_s)))
                .collect::<Vec<_>>()
        };
        let (a, b) = (faults(1), faults(2));
        assert_eq!(a.len(), 10);
        assert_ne!(a, b);
    }
}
