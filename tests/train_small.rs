//! A tiny training run on simulated flights: the loss falls, the saved
//! model loads back and says the same thing, and evaluation runs on a flight
//! that was never trained on.

use uavdiag::model::{Diagnoser, ModelConfig, Provenance, TemporalPadding};
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::dataset::{self, Dataset, DatasetConfig};
use uavdiag::training::flights::{self, SimBatch};
use uavdiag::training::train::{self, TrainConfig};

fn flights(seeds: std::ops::Range<u64>) -> Vec<uavdiag::series::FlightSeries> {
    flights::simulate_batch(
        &SimBatch {
            seeds,
            duration_s: 30.0,
            profiles: vec![Profile::Manual, Profile::Mission],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
        },
        false,
    )
    .expect("simulating")
}

fn small_dataset(flights: &[uavdiag::series::FlightSeries]) -> Dataset {
    let cfg = DatasetConfig {
        stride: 40,
        healthy_stride: 40,
        faults_per_flight: 5,
        ..DatasetConfig::onboard()
    };
    Dataset::build(flights, &cfg).expect("dataset")
}

/// The paper's network with valid padding (what the daemon streams).
fn valid_model() -> ModelConfig {
    ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..ModelConfig::default()
    }
}

/// A short, quiet run: `epochs` epochs of batch 16, no early stop.
fn quick(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        batch_size: 16,
        patience: 0,
        progress: false,
        ..TrainConfig::default()
    }
}

/// `train::train` without validation or checkpoints, at 10 Hz, with an
/// empty provenance: how most tests here train.
fn fit(
    ds: &Dataset,
    examples: &[dataset::Example],
    model: &ModelConfig,
    cfg: &TrainConfig,
) -> anyhow::Result<train::Trained> {
    train::train(
        ds,
        examples,
        &[],
        model,
        cfg,
        None,
        10.0,
        Provenance::default(),
    )
}

#[test]
fn tiny_training_lowers_the_loss_and_round_trips() {
    let train_flights = flights(100..104);
    let ds = small_dataset(&train_flights);
    let all: Vec<usize> = (0..train_flights.len()).collect();
    let examples = ds.subset_flights(&all);
    assert!(
        examples.len() >= 30,
        "only {} training windows",
        examples.len()
    );
    let model_cfg = valid_model();
    let cfg = quick(4);
    let provenance = Provenance {
        data: "tests/train_small.rs".into(),
        seed: 0,
        command: "cargo test".into(),
        date: "test".into(),
        metrics: serde_json::Value::Null,
    };
    eprintln!("{} training windows", examples.len());
    let trained = train::train(
        &ds,
        &examples,
        &[],
        &model_cfg,
        &cfg,
        None,
        10.0,
        provenance,
    )
    .expect("training");
    let losses: Vec<f64> = trained.history.iter().map(|h| h.train_loss).collect();
    eprintln!("train losses per epoch: {losses:?}");
    assert_eq!(losses.len(), 4);
    assert!(losses.iter().all(|l| l.is_finite()));
    assert!(losses[3] < 0.9 * losses[0], "loss did not fall: {losses:?}");

    // Saved and loaded, the model gives the same probabilities.
    let dir = std::env::temp_dir().join(format!("uavdiag-train-small-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tiny.safetensors");
    trained.save(&path).expect("saving");
    let loaded = Diagnoser::load(&path).expect("loading");
    let direct = trained.diagnoser().expect("diagnoser");
    let w = ds.window_of(&examples[0]);
    let (a, b) = (direct.infer(w).unwrap(), loaded.infer(w).unwrap());
    for (x, y) in a.class_probs.iter().zip(b.class_probs.iter()) {
        assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
    }

    // Evaluation on a flight it never saw runs and counts every window.
    let held_out = flights(200..201);
    let test_ds = small_dataset(&held_out);
    let conf = train::evaluate(&loaded, &test_ds, &test_ds.examples, 0.9).expect("eval");
    assert_eq!(conf.total() as usize, test_ds.len());
    // Every faulty window is in the breakdown once by variable and once by
    // coverage, with the same right answers as the matrix and variable tally.
    let by_var: Vec<_> = uavdiag::variables::Var::ALL
        .iter()
        .map(|&v| conf.faulty.by_var(v))
        .collect();
    let by_cov = &conf.faulty.by_coverage;
    let faulty = test_ds.examples.iter().filter(|e| e.var.is_some()).count() as u64;
    assert!(faulty > 0);
    assert_eq!(by_var.iter().map(|t| t.windows).sum::<u64>(), faulty);
    assert_eq!(by_cov.iter().map(|t| t.windows).sum::<u64>(), faulty);
    assert_eq!(
        by_var.iter().map(|t| t.var_correct).sum::<u64>(),
        conf.var_correct
    );
    let class_ok: u64 = uavdiag::classes::FaultClass::FAULTS
        .iter()
        .map(|c| conf.matrix[c.index()][c.index()])
        .sum();
    assert_eq!(
        by_cov.iter().map(|t| t.class_correct).sum::<u64>(),
        class_ok
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// All parameters of a trained model, by name.
fn weights(t: &train::Trained) -> Vec<(String, Vec<f32>)> {
    let data = t.varmap.data().lock().unwrap();
    let mut out: Vec<(String, Vec<f32>)> = data
        .iter()
        .map(|(k, v)| {
            let values = v
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            (k.clone(), values)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn the_same_seed_trains_the_same_model() {
    let fl = flights(300..302);
    let ds = small_dataset(&fl);
    let examples = ds.subset_flights(&[0, 1]);
    let run = |seed: u64| {
        let cfg = TrainConfig { seed, ..quick(1) };
        fit(&ds, &examples, &valid_model(), &cfg).expect("training")
    };
    let (a, b, c) = (run(5), run(5), run(6));
    assert_eq!(a.history[0].train_loss, b.history[0].train_loss);
    assert!(weights(&a) == weights(&b), "same seed, different weights");
    assert!(
        weights(&a) != weights(&c),
        "another seed gave the same weights"
    );
}

#[test]
fn flight_split_keeps_every_flight_on_one_side() {
    let (train, test) = dataset::split_flights(20, 0.25, 3);
    assert_eq!(train.len() + test.len(), 20);
    assert_eq!(test.len(), 5);
    assert!(train.iter().all(|f| !test.contains(f)));
}

#[test]
fn training_can_start_from_a_saved_model() {
    let fl = flights(400..403);
    let ds = small_dataset(&fl);
    let valid = valid_model();
    let cfg = quick(1);
    let first = fit(&ds, &ds.subset_flights(&[0, 1]), &valid, &cfg).expect("training");
    let dir = std::env::temp_dir().join(format!("uavdiag-train-init-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("first.safetensors");
    first.save(&path).unwrap();

    // With a learning rate of 0, training on another flight keeps the
    // weights it started from, and their normalisation (not one refitted to
    // the new flight). Batch-norm running statistics do move.
    let frozen = TrainConfig {
        learning_rate: 0.0,
        init: Some(path.clone()),
        ..cfg.clone()
    };
    let second =
        fit(&ds, &ds.subset_flights(&[2]), &valid, &frozen).expect("training from a model");
    assert_eq!(second.meta.norm_mean, first.meta.norm_mean);
    assert_eq!(second.meta.norm_std, first.meta.norm_std);
    let learned = |t: &train::Trained| -> Vec<(String, Vec<f32>)> {
        weights(t)
            .into_iter()
            .filter(|(k, _)| !k.contains("running_"))
            .collect()
    };
    assert!(learned(&second) == learned(&first), "weights moved at lr 0");

    // Another configuration than the file's is refused, naming the file.
    let same = ModelConfig {
        temporal_padding: TemporalPadding::Same,
        ..ModelConfig::default()
    };
    let e = fit(&ds, &ds.subset_flights(&[2]), &same, &frozen)
        .err()
        .expect("a config mismatch is refused");
    assert!(format!("{e:#}").contains("initial model"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_train_command_keeps_every_epoch_when_asked() {
    let dir = std::env::temp_dir().join(format!("uavdiag-train-ckpt-{}", std::process::id()));
    let ckpt = dir.join("checkpoints");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args([
            "train",
            "--flights",
            "3",
            "--seed",
            "500",
            "--duration",
            "30",
        ])
        .args([
            "--healthy-stride",
            "40",
            "--stride",
            "40",
            "--faults-per-flight",
            "2",
        ])
        .args(["--epochs", "2", "--patience", "0", "--quiet"])
        .arg("--out")
        .arg(dir.join("m.safetensors"))
        .arg("--checkpoints")
        .arg(&ckpt)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["epoch-001", "epoch-002", "best"] {
        let p = ckpt.join(format!("{f}.safetensors"));
        Diagnoser::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
    assert!(Diagnoser::load(dir.join("m.safetensors")).is_ok());
    std::fs::remove_dir_all(&dir).ok();
}

/// Training on new flights every epoch, with the shipped recipe's levers
/// (schedule, clipping, node head, order scales, calibration): every epoch
/// trains on new flights, the schedule decays, calibration fits its
/// temperatures, and the saved file (order scales and temperatures folded
/// in; the folding itself is unit-tested in `model::input_scale`) gives the
/// trained model's answers and evaluates.
#[test]
fn fresh_flights_every_epoch_train_fold_and_calibrate() {
    use uavdiag::training::epoch_data::EpochData;
    let val_flights = flights(70_500..70_502);
    let ds = small_dataset(&val_flights);
    let data = EpochData {
        flights: 2,
        first_seed: 71_000,
        duration_s: 30.0,
        profiles: vec![Profile::Manual, Profile::Mission],
        rate_hz: 10.0,
        domain: SimDomain::Nominal,
        dataset: DatasetConfig {
            stride: 40,
            healthy_stride: 40,
            faults_per_flight: 5,
            ..DatasetConfig::onboard()
        },
        healthy_ratio: 1.5,
    };
    let model = ModelConfig {
        channels: vec![4, 4],
        head_channels: 4,
        kernel: 3,
        fc: 16,
        temporal_padding: TemporalPadding::Valid,
        node_classes: true,
        ..ModelConfig::default()
    };
    let cfg = TrainConfig {
        epochs: 2,
        batch_size: 8,
        learning_rate: 1e-2,
        patience: 0,
        progress: false,
        warmup_steps: 2,
        min_lr_ratio: 0.1,
        clip_norm: 1.0,
        node_loss_weight: 0.5,
        scale_orders: true,
        calibrate: true,
        ..TrainConfig::default()
    };
    let trained = train::train_windows(
        train::TrainWindows::Fresh {
            data: &data,
            fixed: &[],
        },
        &ds,
        &ds.examples,
        &model,
        &cfg,
        None,
        10.0,
        Provenance::default(),
    )
    .expect("training");
    assert_eq!(trained.history.len(), 2);
    assert!(trained.windows_seen > 0);
    assert!(trained.history.iter().all(|h| h.val_loss.is_finite()));
    // Past the warm-up the rate decays toward its floor (the schedule's
    // length is estimated from epoch 1's size, so the last step need not
    // sit exactly on the floor).
    let (l1, l2) = (trained.history[0].lr, trained.history[1].lr);
    assert!(
        l2 < l1 && l2 >= cfg.learning_rate * cfg.min_lr_ratio - 1e-12,
        "{l1} {l2}"
    );
    let (t_class, t_var) = trained.temperatures.expect("calibrated");
    assert!(t_class > 0.0 && t_var > 0.0);
    // The trained model and its file answer alike.
    let live = trained.diagnoser().unwrap();
    let dir = std::env::temp_dir().join(format!("uavdiag-fresh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.safetensors");
    trained.save(&path).unwrap();
    let loaded = Diagnoser::load(&path).unwrap();
    assert!(loaded.meta().config.node_classes);
    let w = ds.window_of(&ds.examples[0]);
    let (a, b) = (live.infer(w).unwrap(), loaded.infer(w).unwrap());
    for (x, y) in a.class_probs.iter().zip(&b.class_probs) {
        assert!(
            (x - y).abs() < 1e-5,
            "{:?} vs {:?}",
            a.class_probs,
            b.class_probs
        );
    }
    let conf = train::evaluate(&loaded, &ds, &ds.examples, 0.9).unwrap();
    assert_eq!(conf.total() as usize, ds.examples.len());
    assert_eq!(conf.reliability.total(), ds.examples.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--train-log`: a real log that only trains (faulted afresh every epoch
/// beside the new flights, never validated on), named in the provenance;
/// refused, with the reason, where there are no per-epoch flights.
#[test]
fn train_logs_join_every_epoch_and_never_validation() {
    let dir = std::env::temp_dir().join(format!("uavdiag-train-log-{}", std::process::id()));
    let log = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/real/forum_log_0038_mechanical_failure_quad.bin");
    assert!(log.exists(), "{} missing", log.display());
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_uavdiag"))
            .args([
                "train",
                "--flights",
                "2",
                "--seed",
                "520",
                "--duration",
                "30",
            ])
            .args([
                "--val-fraction",
                "1.0",
                "--stride",
                "40",
                "--healthy-stride",
                "40",
            ])
            .args([
                "--faults-per-flight",
                "2",
                "--epochs",
                "1",
                "--patience",
                "0",
            ])
            .args(["--quiet", "--train-log"])
            .arg(&log)
            .args(extra)
            .arg("--out")
            .arg(dir.join("m.safetensors"))
            .env("RAYON_NUM_THREADS", "1")
            .output()
            .unwrap()
    };
    let refused = run(&[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("--train-log needs --epoch-flights"), "{err}");

    let out = run(&["--epoch-flights", "1", "--epoch-seed", "72000"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = Diagnoser::load(dir.join("m.safetensors")).unwrap();
    let data = &m.meta().provenance.data;
    assert!(
        data.contains("training only: ") && data.contains("forum_log_0038"),
        "{data}"
    );
    // Validation is exactly the two simulated flights' windows (the same
    // flights and cuts built here): none of the log's.
    let sim = flights::simulate_batch(
        &SimBatch {
            seeds: 520..522,
            duration_s: 30.0,
            profiles: vec![Profile::Manual, Profile::Mission, Profile::Mixed],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
        },
        false,
    )
    .unwrap();
    let cuts = DatasetConfig {
        stride: 40,
        healthy_stride: 40,
        faults_per_flight: 2,
        seed: 1,
        ..DatasetConfig::onboard()
    };
    let expected = Dataset::build(&sim, &cuts).unwrap().len();
    assert!(expected > 0);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!("validation ({expected} windows")),
        "expected {expected} validation windows: {stdout}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
