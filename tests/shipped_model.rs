//! The shipped model, re-evaluated on freshly simulated flights whose seeds
//! (hence airframes, winds and pilots) it never saw in training (it was
//! trained on seeds from 1,000,000, 2,000,000 and 3,000,000 and validated
//! on 90000..90012; models/README.md). Measured here: 76.3 % accuracy,
//! 87.0 % faulty variable over 299 windows (the previous file: 53.2 % and
//! 73.2 %). The floors sit below the
//! held-out figures of models/README.md by a margin for the small sample
//! drawn here, so a broken model, a changed extraction path or a changed
//! simulator fails this test.

use std::path::Path;

use uavdiag::model::{Diagnoser, TemporalPadding};
use uavdiag::sim::Profile;
use uavdiag::training::dataset::{Dataset, DatasetConfig};
use uavdiag::training::flights::{self, SimBatch};
use uavdiag::training::train;

/// Window accuracy floor on the fresh flights (see models/README.md).
const ACCURACY_FLOOR: f64 = 0.72;
/// Faulty-variable accuracy floor on the fresh flights' faulty windows.
const VARIABLE_FLOOR: f64 = 0.84;

fn shipped() -> Diagnoser {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/stdgcn.safetensors");
    Diagnoser::load(&path).unwrap_or_else(|e| panic!("loading {}: {e}", path.display()))
}

#[test]
fn shipped_model_is_the_streaming_kind_at_ten_hertz() {
    let d = shipped();
    let meta = d.meta();
    assert_eq!(meta.rate_hz, 10.0);
    assert_eq!(meta.config.temporal_padding, TemporalPadding::Valid);
    assert!(!meta.config.yaw_level);
    assert!(meta.config.use_graph && meta.config.use_difference);
}

#[test]
fn shipped_model_on_flights_it_never_saw() {
    let d = shipped();
    let flights = flights::simulate_batch(
        &SimBatch {
            seeds: 70_000..70_003,
            duration_s: 120.0,
            profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
            rate_hz: 10.0,
        },
        false,
    )
    .expect("simulating");
    let cfg = DatasetConfig {
        stride: 60,
        healthy_stride: 60,
        faults_per_flight: 8,
        seed: 70_000,
        ..DatasetConfig::onboard()
    };
    let ds = Dataset::build(&flights, &cfg).expect("dataset");
    let conf = train::evaluate(&d, &ds, &ds.examples, 0.9).expect("evaluating");
    eprintln!("{}", conf.to_text());
    assert!(conf.total() >= 200, "only {} windows", conf.total());
    assert!(
        conf.accuracy() >= ACCURACY_FLOOR,
        "accuracy {:.4} below the floor {ACCURACY_FLOOR}",
        conf.accuracy()
    );
    assert!(
        conf.var_accuracy() >= VARIABLE_FLOOR,
        "faulty-variable accuracy {:.4} below the floor {VARIABLE_FLOOR}",
        conf.var_accuracy()
    );
}
