//! The comparison networks of issue 15 (DNN, RNN, GRU, LSTM, CNN, LeNet)
//! beside the STDGCN, at tiny sizes: each trains through the one training
//! loop and its loss falls, saves and reloads with the same outputs, records
//! its architecture, evaluates without a faulty-variable head, and is refused
//! by the diagnoser and the daemon's engine with a message naming it.

mod common;

use std::collections::HashMap;
use std::path::Path;
use std::sync::OnceLock;

use common::tempdir::TempDir;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use uavdiag::model::arch::{Arch, ArchSizes, ArchSpec};
use uavdiag::model::classifier::{Classifier, WindowClassifier};
use uavdiag::model::{weights, Diagnoser, Engine, ModelConfig, ModelError, Provenance};
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::dataset::{Dataset, DatasetConfig, Example};
use uavdiag::training::flights::{self, SimBatch};
use uavdiag::training::train::{self, TrainConfig};
use uavdiag::variables::Sample;

/// Two short simulated flights, faulted, cut into windows.
fn data() -> &'static (Dataset, Vec<Example>) {
    static DATA: OnceLock<(Dataset, Vec<Example>)> = OnceLock::new();
    DATA.get_or_init(|| {
        let flights = flights::simulate_batch(
            &SimBatch {
                seeds: 300..302,
                duration_s: 30.0,
                profiles: vec![Profile::Manual, Profile::Mission],
                rate_hz: 10.0,
                domain: SimDomain::Nominal,
            },
            false,
        )
        .expect("simulating");
        let cfg = DatasetConfig {
            stride: 40,
            healthy_stride: 40,
            faults_per_flight: 5,
            ..DatasetConfig::onboard()
        };
        let ds = Dataset::build(&flights, &cfg).expect("dataset");
        let ex = ds.subset_flights(&[0, 1]);
        (ds, ex)
    })
}

/// Each network at a few hundred to a few thousand parameters.
fn tiny(arch: Arch) -> Option<ArchSpec> {
    let sizes = match arch {
        Arch::Stdgcn => return None,
        Arch::Dnn => ArchSizes::Dense { hidden: vec![16] },
        Arch::Rnn | Arch::Gru | Arch::Lstm => ArchSizes::Recurrent {
            hidden: 8,
            layers: 2,
            fc: vec![8],
        },
        Arch::Cnn => ArchSizes::Conv {
            channels: vec![4],
            kernel: 3,
            pool: 4,
            fc: vec![16, 8],
        },
        Arch::Lenet => ArchSizes::Conv {
            channels: vec![2, 4],
            kernel: 3,
            pool: 2,
            fc: vec![16, 8],
        },
    };
    Some(ArchSpec { arch, sizes })
}

/// A tiny STDGCN for the same checks (its own tests cover it in depth).
fn tiny_stdgcn() -> ModelConfig {
    ModelConfig {
        channels: vec![4, 6],
        head_channels: 4,
        kernel: 3,
        fc: 8,
        temporal_padding: uavdiag::model::TemporalPadding::Valid,
        ..ModelConfig::default()
    }
}

fn trained(arch: Arch, epochs: usize) -> train::Trained {
    let (ds, ex) = data();
    let cfg = TrainConfig {
        epochs,
        batch_size: 16,
        learning_rate: 3e-3,
        patience: 0,
        progress: false,
        arch: tiny(arch),
        ..TrainConfig::default()
    };
    let model_cfg = match arch {
        Arch::Stdgcn => tiny_stdgcn(),
        _ => ModelConfig::default(),
    };
    train::train(
        ds,
        ex,
        &[],
        &model_cfg,
        &cfg,
        None,
        10.0,
        Provenance::default(),
    )
    .expect("training")
}

fn windows(n: usize) -> Vec<&'static [Sample]> {
    let (ds, ex) = data();
    ex.iter().take(n).map(|e| ds.window_of(e)).collect()
}

/// Trains, checks the loss fell, saves, reloads and checks the reloaded
/// file answers exactly as the network in memory, and that it records its
/// architecture and sizes. Returns the saved file.
fn train_save_reload(arch: Arch, dir: &TempDir) -> std::path::PathBuf {
    let t = trained(arch, 6);
    let losses: Vec<f64> = t.history.iter().map(|h| h.train_loss).collect();
    eprintln!("{arch}: train losses {losses:?}");
    assert!(losses.iter().all(|l| l.is_finite()), "{arch}: {losses:?}");
    assert!(
        losses[5] < 0.95 * losses[0],
        "{arch}: the loss did not fall: {losses:?}"
    );
    let path = dir.file(&format!("{arch}.safetensors"));
    t.save(&path).expect("saving");
    let (meta, _) = weights::load(&path).expect("reading back");
    assert_eq!(meta.arch, arch);
    assert_eq!(meta.arch_sizes, tiny(arch).map(|s| s.sizes));

    let loaded = Classifier::load(&path).expect("loading");
    assert_eq!(loaded.arch(), arch);
    let w = windows(8);
    let a = t.classifier().unwrap().classify(&w).unwrap();
    let b = loaded.classify(&w).unwrap();
    assert_eq!(a, b, "{arch}: the reloaded file answers differently");
    assert_eq!(
        b[0].var_probs.is_some(),
        arch == Arch::Stdgcn,
        "{arch}: only the STDGCN has a faulty-variable head"
    );
    path
}

/// What the daemon and `diagnose` load: the STDGCN runs, the others are
/// refused naming their architecture.
fn engine_runs_only_the_stdgcn(arch: Arch, path: &Path) {
    let engine = Engine::load_full(path);
    let diag = Diagnoser::load(path);
    if arch == Arch::Stdgcn {
        assert!(engine.is_ok() && diag.is_ok());
        return;
    }
    let msg = engine.unwrap_err().to_string();
    assert!(
        msg.contains(&format!("holds a `{arch}` network")) && msg.contains("runs only the STDGCN"),
        "{msg}"
    );
    assert!(
        matches!(diag, Err(ModelError::WrongArch { arch: a, .. }) if a == arch),
        "{arch}"
    );
}

fn check_arch(arch: Arch) {
    let dir = TempDir::new(&format!("arch-{arch}"));
    let path = train_save_reload(arch, &dir);
    engine_runs_only_the_stdgcn(arch, &path);
    // Evaluation: class figures for all, variable figures only with the head.
    let (ds, ex) = data();
    let c = Classifier::load(&path).unwrap();
    let conf = train::evaluate(&c, ds, ex, 0.9).unwrap();
    assert_eq!(conf.total(), ex.len() as u64);
    assert_eq!(conf.var_total > 0, arch == Arch::Stdgcn, "{arch}");
    assert_eq!(conf.faulty.is_empty(), arch != Arch::Stdgcn, "{arch}");
}

#[test]
fn dnn() {
    check_arch(Arch::Dnn);
}

#[test]
fn rnn() {
    check_arch(Arch::Rnn);
}

#[test]
fn gru() {
    check_arch(Arch::Gru);
}

#[test]
fn lstm() {
    check_arch(Arch::Lstm);
}

#[test]
fn cnn() {
    check_arch(Arch::Cnn);
}

#[test]
fn lenet() {
    check_arch(Arch::Lenet);
}

#[test]
fn stdgcn() {
    check_arch(Arch::Stdgcn);
}

/// Rewrites `from`'s metadata with `edit` into `to`.
fn rewrite_meta(from: &Path, to: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let bytes = std::fs::read(from).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&header.metadata().as_ref().unwrap()["uavdiag"]).unwrap();
    edit(&mut json);
    let tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    let info = HashMap::from([("uavdiag".to_string(), json.to_string())]);
    safetensors::tensor::serialize_to_file(views, Some(info), to).unwrap();
}

#[test]
fn an_unknown_or_inconsistent_arch_is_refused_naming_it() {
    let dir = TempDir::new("arch-refused");
    let path = dir.file("dnn.safetensors");
    trained(Arch::Dnn, 1).save(&path).unwrap();

    let unknown = dir.file("unknown.safetensors");
    rewrite_meta(&path, &unknown, |j| j["arch"] = "transformer".into());
    let e = Classifier::load(&unknown).unwrap_err().to_string();
    assert!(
        e.contains("architecture `transformer`") && e.contains("stdgcn, dnn, rnn, gru, lstm"),
        "{e}"
    );

    // The DNN's tensors under another architecture's name: refused by the
    // sizes check, before any tensor is read.
    let relabelled = dir.file("relabelled.safetensors");
    rewrite_meta(&path, &relabelled, |j| j["arch"] = "lstm".into());
    let e = Classifier::load(&relabelled).unwrap_err().to_string();
    assert!(e.contains("arch_sizes") && e.contains("lstm"), "{e}");

    // Sizes that do not match the tensors: a tensor error naming it.
    let resized = dir.file("resized.safetensors");
    rewrite_meta(&path, &resized, |j| {
        j["arch_sizes"] = serde_json::json!({"dense": {"hidden": [17]}})
    });
    let e = Classifier::load(&resized).unwrap_err().to_string();
    assert!(e.contains("tensor `fc1."), "{e}");

    // An STDGCN file claiming comparison sizes.
    let stdgcn = dir.file("stdgcn.safetensors");
    rewrite_meta(&path, &stdgcn, |j| j["arch"] = "stdgcn".into());
    let e = Classifier::load(&stdgcn).unwrap_err().to_string();
    assert!(e.contains("arch_sizes"), "{e}");
}

/// A file written before `arch` existed (no `arch` key: the shipped file,
/// stripped of one should it have it) loads as the STDGCN, in the
/// diagnoser and in the classifier.
#[test]
fn a_file_without_arch_loads_as_the_stdgcn() {
    let dir = TempDir::new("arch-legacy");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/stdgcn.safetensors");
    let legacy = dir.file("legacy.safetensors");
    rewrite_meta(&shipped, &legacy, |j| {
        let m = j.as_object_mut().unwrap();
        m.remove("arch");
        m.remove("arch_sizes");
    });
    for path in [shipped.as_path(), legacy.as_path()] {
        let c = Classifier::load(path).expect("an STDGCN file");
        assert_eq!(c.arch(), Arch::Stdgcn);
        assert!(c.has_variable_head());
        assert!(Diagnoser::load(path).is_ok());
        let cfg = &c.meta().config;
        assert_eq!(
            c.cost(),
            (
                uavdiag::model::info::parameter_count(cfg) as u64,
                uavdiag::model::info::total_multiply_adds(cfg)
            )
        );
    }
}

/// Options that only the STDGCN has are refused for the others, not
/// silently dropped.
#[test]
fn stdgcn_only_options_are_refused_for_other_archs() {
    let (ds, ex) = data();
    let cfg = TrainConfig {
        epochs: 1,
        progress: false,
        calibrate: true,
        arch: tiny(Arch::Gru),
        ..TrainConfig::default()
    };
    let e = train::train(
        ds,
        ex,
        &[],
        &ModelConfig::default(),
        &cfg,
        None,
        10.0,
        Provenance::default(),
    )
    .err()
    .expect("calibration of a GRU should be refused")
    .to_string();
    assert!(e.contains("calibration") && e.contains("`gru`"), "{e}");
}
