//! The shipped model, re-evaluated on freshly simulated flights whose seeds
//! (hence airframes, winds and pilots) it never saw in training (it was
//! trained on seeds from 1,000,000, 2,000,000, 3,000,000, 6,000,000,
//! 7,000,000, 8,000,000 and 9,000,000 and validated on 90000..90012;
//! models/README.md). Measured here: 87.6 % accuracy, 96.3 % faulty variable
//! over 299 windows (the stage-6 file: 85.6 % and 94.7 %). The floors sit
//! just below, so a broken model, a changed extraction path or a changed
//! simulator fails this test.

use std::path::Path;

use uavdiag::logs::import::ImportConfig;
use uavdiag::model::{Diagnoser, TemporalPadding};
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::dataset::{Dataset, DatasetConfig};
use uavdiag::training::flights::{self, SimBatch};
use uavdiag::training::metrics::Confusion;
use uavdiag::training::train;

/// Window accuracy floor on the fresh flights (see models/README.md).
const ACCURACY_FLOOR: f64 = 0.86;
/// Faulty-variable accuracy floor on the fresh flights' faulty windows.
const VARIABLE_FLOOR: f64 = 0.95;
/// The same floors for `models/stdgcn-real.safetensors`.
const REAL_ACCURACY_FLOOR: f64 = 0.62;
const REAL_VARIABLE_FLOOR: f64 = 0.82;
/// Its alarms on the held-out real tlog's healthy windows, at most.
const REAL_LOG_ALARM_CEILING: u64 = 50;

fn shipped() -> Diagnoser {
    load("models/stdgcn.safetensors")
}

fn load(file: &str) -> Diagnoser {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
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
    let conf = on_fresh_flights(&shipped());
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

/// The score of `d` on three fresh simulated flights (seeds 70000..70003).
fn on_fresh_flights(d: &Diagnoser) -> Confusion {
    let flights = flights::simulate_batch(
        &SimBatch {
            seeds: 70_000..70_003,
            duration_s: 120.0,
            profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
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
    let conf = train::evaluate(d, &ds, &ds.examples, 0.9).expect("evaluating");
    eprintln!("{}", conf.to_text());
    assert!(conf.total() >= 200, "only {} windows", conf.total());
    conf
}

/// `models/stdgcn-real.safetensors`: the stage-3 file fine-tuned with six
/// real logs beside new simulated flights (models/README.md, stage 4). On
/// the same fresh flights it must stay a detector (measured 66.2 % and
/// 86.2 %; floors a margin below).
#[test]
fn real_trained_model_on_flights_it_never_saw() {
    above_floors(
        "models/stdgcn-real.safetensors",
        REAL_ACCURACY_FLOOR,
        REAL_VARIABLE_FLOOR,
    );
}

fn above_floors(file: &str, accuracy: f64, variable: f64) {
    let d = load(file);
    let meta = d.meta();
    assert_eq!(meta.rate_hz, 10.0);
    assert_eq!(meta.config.temporal_padding, TemporalPadding::Valid);
    let conf = on_fresh_flights(&d);
    assert!(
        conf.accuracy() >= accuracy,
        "{file}: {:.4}",
        conf.accuracy()
    );
    assert!(
        conf.var_accuracy() >= variable,
        "{file}: {:.4}",
        conf.var_accuracy()
    );
}

/// On the healthy armed flight of a real log it never trained on (the
/// dronekit tlog, held out), the real-trained file alarms on far fewer
/// windows than the simulation-only file (measured: 36, and 152 of 193 with
/// the stage-6 default; stage 5: 100).
#[test]
fn real_trained_model_alarms_less_on_a_real_log_it_never_saw() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/real/dronekit_flight_replay_2015-07-05_quad.tlog");
    let series = flights::from_log(&path, &ImportConfig::default()).expect("importing the tlog");
    let cfg = DatasetConfig {
        faults_per_flight: 0,
        seed: 30_000,
        ..DatasetConfig::onboard()
    };
    let ds = Dataset::build(&[series], &cfg).expect("dataset");
    let alarms = |d: &Diagnoser| {
        let conf = train::evaluate(d, &ds, &ds.examples, 0.9).expect("evaluating");
        assert!(conf.total() >= 150, "only {} windows", conf.total());
        conf.healthy_alarms
    };
    let (sim_only, real) = (
        alarms(&shipped()),
        alarms(&load("models/stdgcn-real.safetensors")),
    );
    eprintln!(
        "healthy windows alarmed of {}: sim-only file {sim_only}, real-trained file {real}",
        ds.examples.len()
    );
    assert!(real <= REAL_LOG_ALARM_CEILING, "{real} alarms");
    assert!(real * 2 <= sim_only, "{real} vs {sim_only}");
}
