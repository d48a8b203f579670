//! The feature baseline learns the onboard task: fitted on a few short
//! simulated flights, it beats a constant answer on flights (seeds, hence
//! airframes, winds and pilots) it never saw, both at the class and at the
//! faulty variable.

use uavdiag::classes::N_CLASSES;
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::baseline::{Baseline, BaselineConfig};
use uavdiag::training::dataset::{measured_vars, Dataset, DatasetConfig};
use uavdiag::training::flights::{self, SimBatch};

fn dataset(seeds: std::ops::Range<u64>, fault_seed: u64) -> Dataset {
    let flights = flights::simulate_batch(
        &SimBatch {
            seeds,
            duration_s: 90.0,
            profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
        },
        false,
    )
    .expect("simulating");
    let cfg = DatasetConfig {
        stride: 20,
        healthy_stride: 20,
        faults_per_flight: 10,
        seed: fault_seed,
        ..DatasetConfig::onboard()
    };
    Dataset::build(&flights, &cfg).expect("dataset")
}

#[test]
fn baseline_beats_a_constant_answer_on_new_flights() {
    let train = dataset(0..8, 0);
    let test = dataset(50_000..50_004, 1);
    let cfg = BaselineConfig {
        rounds: 60,
        ..BaselineConfig::default()
    };
    let b = Baseline::fit(&train, &train.examples, 10.0, &cfg).expect("fitting");
    let conf = b.evaluate(&test, &test.examples, 0.9).expect("scoring");
    eprintln!("{}", conf.to_text());

    // A constant answer scores the largest class's share, and 1 / 13 on the
    // variable at best in expectation (one variable for every window).
    let counts = test.class_counts();
    let total: usize = counts.iter().sum();
    let constant = *counts.iter().max().unwrap() as f64 / total as f64;
    assert!(total >= 300, "only {total} windows");
    assert!(
        conf.accuracy() > constant + 0.15,
        "accuracy {:.3} vs constant {constant:.3}",
        conf.accuracy()
    );
    let chance_var = 1.0 / measured_vars().len() as f64;
    assert!(
        conf.var_accuracy() > chance_var + 0.25,
        "variable accuracy {:.3} vs chance {chance_var:.3}",
        conf.var_accuracy()
    );
    // Probabilities are a distribution.
    let w = test.window_of(&test.examples[0]);
    let a = &b.predict(&[w]).expect("predicting")[0];
    let sum: f32 = a.class_probs.iter().sum();
    assert!((sum - 1.0).abs() < 1e-4 && a.class_probs.len() == N_CLASSES);
}

#[test]
fn baseline_refuses_a_window_with_nan() {
    let train = dataset(0..3, 0);
    let b = Baseline::fit(
        &train,
        &train.examples,
        10.0,
        &BaselineConfig {
            rounds: 5,
            ..BaselineConfig::default()
        },
    )
    .expect("fitting");
    let mut w = train.window_of(&train.examples[0]).to_vec();
    w[42][5] = f32::NAN;
    let err = b.predict(&[&w]).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("tick 42") && msg.contains("pitch"), "{msg}");
}
