//! The weights file and the inference API: save/load round trip, refusal of
//! every kind of mismatch or damage, input errors, batch = single.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use common::model::new_network;
use common::tempdir::TempDir;
use rand::{Rng, SeedableRng};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use uavdiag::model::{
    save, Diagnoser, ModelConfig, ModelError, ModelMeta, Provenance, Stdgcn, TemporalPadding,
};
use uavdiag::variables::{Sample, Var, N_VARS};

fn model(cfg: &ModelConfig) -> (VarMap, Stdgcn) {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let m = new_network(cfg, &vm);
    // Non-trivial batch-norm statistics, so that they must round-trip too.
    for (name, var) in vm.data().lock().unwrap().iter() {
        if name.ends_with("running_mean") {
            var.set(&Tensor::rand(-0.5f32, 0.5, var.shape(), &dev).unwrap())
                .unwrap();
        } else if name.ends_with("running_var") {
            var.set(&Tensor::rand(0.5f32, 2.0, var.shape(), &dev).unwrap())
                .unwrap();
        }
    }
    (vm, m)
}

fn meta(cfg: &ModelConfig) -> ModelMeta {
    let mean = std::array::from_fn(|i| i as f32 * 0.1);
    let std = std::array::from_fn(|i| 1.0 + i as f32 * 0.05);
    ModelMeta::new(
        cfg.clone(),
        mean,
        std,
        10.0,
        Provenance {
            data: "random weights (test)".into(),
            seed: 7,
            command: "cargo test".into(),
            date: "2025-01-01".into(),
            metrics: serde_json::json!({"accuracy": null}),
        },
    )
}

fn windows(n: usize, len: usize, seed: u64) -> Vec<Vec<Sample>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..len)
                .map(|_| std::array::from_fn(|_| rng.random_range(-2.0f32..2.0)))
                .collect()
        })
        .collect()
}

fn refs(w: &[Vec<Sample>]) -> Vec<&[Sample]> {
    w.iter().map(|v| v.as_slice()).collect()
}

fn saved(dir: &TempDir, cfg: &ModelConfig) -> (PathBuf, Stdgcn, ModelMeta) {
    let (vm, m) = model(cfg);
    let meta = meta(cfg);
    let path = dir.file("model.safetensors");
    save(&vm, &meta, &path).unwrap();
    (path, m, meta)
}

/// Rewrites a weights file with its metadata JSON and tensors edited.
fn rewrite(
    from: &Path,
    to: &Path,
    edit_meta: impl FnOnce(&mut serde_json::Value),
    edit_tensors: impl FnOnce(&mut HashMap<String, (Dtype, Vec<usize>, Vec<u8>)>),
) {
    let bytes = std::fs::read(from).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&header.metadata().as_ref().unwrap()["uavdiag"]).unwrap();
    edit_meta(&mut json);
    let mut tensors: HashMap<String, (Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, (v.dtype(), v.shape().to_vec(), v.data().to_vec())))
        .collect();
    edit_tensors(&mut tensors);
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|(n, (d, s, b))| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    let info = HashMap::from([("uavdiag".to_string(), json.to_string())]);
    safetensors::tensor::serialize_to_file(views, Some(info), to).unwrap();
}

fn load_err(path: &Path) -> ModelError {
    match Diagnoser::load(path) {
        Ok(_) => panic!("{} loaded but should be refused", path.display()),
        Err(e) => e,
    }
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar()
        .unwrap()
}

#[test]
fn round_trip_gives_the_same_model() {
    let dir = TempDir::new("weights-roundtrip");
    for cfg in [
        ModelConfig::default(),
        ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            use_graph: false,
            ..Default::default()
        },
    ] {
        let (path, original, meta) = saved(&dir, &cfg);
        let loaded = Diagnoser::load(&path).unwrap();
        assert_eq!(loaded.meta(), &meta);
        assert_eq!(max_diff(loaded.a_hat(), original.a_hat()), 0.0);
        let w = windows(3, 100, 1);
        let x = loaded.preprocess(&refs(&w)).unwrap();
        let (c0, n0) = original.forward_t(&x, false).unwrap();
        let (c1, n1) = loaded.model().forward_t(&x, false).unwrap();
        assert_eq!(max_diff(&c0, &c1), 0.0, "{cfg:?}");
        assert_eq!(max_diff(&n0, &n1), 0.0, "{cfg:?}");
        // The same through from_parts.
        let parts = Diagnoser::from_parts(original, meta).unwrap();
        assert_eq!(
            parts.infer(&w[0]).unwrap(),
            loaded.infer(&w[0]).unwrap(),
            "{cfg:?}"
        );
    }
}

#[test]
fn metadata_mismatches_are_refused_naming_the_field() {
    let dir = TempDir::new("weights-meta");
    let (path, _, _) = saved(&dir, &ModelConfig::default());
    let bad = dir.file("bad.safetensors");
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "variables",
            Box::new(|m| m["variables"].as_array_mut().unwrap().swap(0, 1)),
        ),
        (
            "variables",
            Box::new(|m| {
                m["variables"].as_array_mut().unwrap().pop();
            }),
        ),
        (
            "classes",
            Box::new(|m| m["classes"][2] = serde_json::json!("offset")),
        ),
        ("window", Box::new(|m| m["window"] = serde_json::json!(50))),
        (
            "graph_edges",
            Box::new(|m| {
                let e = m["graph_edges"].as_str().unwrap().replace("c1-ax ", "");
                m["graph_edges"] = serde_json::json!(e);
            }),
        ),
        (
            "graph_edges",
            Box::new(|m| m["config"]["use_graph"] = serde_json::json!(false)),
        ),
        (
            "format_version",
            Box::new(|m| m["format_version"] = serde_json::json!(99)),
        ),
        (
            "config.n_vars",
            Box::new(|m| m["config"]["n_vars"] = serde_json::json!(15)),
        ),
        (
            "rate_hz",
            Box::new(|m| m["rate_hz"] = serde_json::json!(0.0)),
        ),
        (
            "norm_std",
            Box::new(|m| m["norm_std"][3] = serde_json::json!(0.0)),
        ),
    ];
    for (field, edit) in cases {
        rewrite(&path, &bad, edit, |_| {});
        match load_err(&bad) {
            ModelError::Mismatch { field: f, .. } => assert_eq!(f, field),
            e => panic!("{field}: unexpected error {e}"),
        }
    }
    // The message names the field and both sides.
    rewrite(
        &path,
        &bad,
        |m| m["variables"].as_array_mut().unwrap().swap(0, 1),
        |_| {},
    );
    let msg = load_err(&bad).to_string();
    assert!(
        msg.contains("`variables`") && msg.contains("c1,c2") && msg.contains("c2,c1"),
        "{msg}"
    );
    // Unknown or missing metadata fields are a metadata error.
    rewrite(
        &path,
        &bad,
        |m| m["dropout"] = serde_json::json!(0.5),
        |_| {},
    );
    assert!(matches!(load_err(&bad), ModelError::BadMetadata { .. }));
    rewrite(
        &path,
        &bad,
        |m| {
            m.as_object_mut().unwrap().remove("norm_mean");
        },
        |_| {},
    );
    let e = load_err(&bad);
    assert!(
        matches!(&e, ModelError::BadMetadata { reason, .. } if reason.contains("norm_mean")),
        "{e}"
    );
}

#[test]
fn tensor_problems_are_refused_naming_the_tensor() {
    let dir = TempDir::new("weights-tensors");
    let (path, _, _) = saved(&dir, &ModelConfig::default());
    let bad = dir.file("bad.safetensors");

    rewrite(
        &path,
        &bad,
        |_| {},
        |t| {
            t.remove("stgcm2.bn.running_var");
        },
    );
    let e = load_err(&bad);
    assert!(
        matches!(&e, ModelError::MissingTensor { name, .. } if name == "stgcm2.bn.running_var"),
        "{e}"
    );

    rewrite(
        &path,
        &bad,
        |_| {},
        |t| {
            let (_, s, b) = t.get_mut("head.fc1.weight").unwrap();
            *s = vec![128, 512];
            let _ = b;
        },
    );
    let e = load_err(&bad);
    assert!(
        matches!(&e, ModelError::TensorShape { name, found, .. } if name == "head.fc1.weight" && found == &[128, 512]),
        "{e}"
    );

    rewrite(
        &path,
        &bad,
        |_| {},
        |t| {
            t.insert("extra.weight".into(), (Dtype::F32, vec![1], vec![0; 4]));
        },
    );
    assert!(
        matches!(load_err(&bad), ModelError::UnexpectedTensor { name } if name == "extra.weight")
    );

    rewrite(
        &path,
        &bad,
        |_| {},
        |t| {
            let (d, s, b) = t.get_mut("head.node.bias").unwrap();
            *d = Dtype::I32;
            let _ = (s, b);
        },
    );
    assert!(
        matches!(load_err(&bad), ModelError::TensorDtype { name, .. } if name == "head.node.bias")
    );

    rewrite(
        &path,
        &bad,
        |_| {},
        |t| {
            let (_, _, b) = t.get_mut("stgcm1.graph.weight").unwrap();
            b[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
        },
    );
    assert!(
        matches!(load_err(&bad), ModelError::NonFiniteTensor { name } if name == "stgcm1.graph.weight")
    );

    // A valid-padding config in the metadata with same-padding tensors is
    // fine (same names and shapes), but a different channel list is not.
    rewrite(
        &path,
        &bad,
        |m| m["config"]["channels"] = serde_json::json!([32, 48]),
        |_| {},
    );
    assert!(matches!(
        load_err(&bad),
        ModelError::TensorShape { .. } | ModelError::MissingTensor { .. }
    ));
}

#[test]
fn damaged_and_foreign_files_are_refused() {
    let dir = TempDir::new("weights-damaged");
    let (path, _, _) = saved(&dir, &ModelConfig::default());
    let bytes = std::fs::read(&path).unwrap();
    let bad = dir.file("bad.safetensors");

    for cut in [0, 5, 100, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&bad, &bytes[..cut]).unwrap();
        let e = load_err(&bad);
        assert!(
            matches!(e, ModelError::NotSafetensors { .. }),
            "cut at {cut}: {e}"
        );
    }

    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let garbage: Vec<u8> = (0..4096).map(|_| rng.random()).collect();
    std::fs::write(&bad, &garbage).unwrap();
    assert!(matches!(load_err(&bad), ModelError::NotSafetensors { .. }));
    std::fs::write(&bad, b"{\"not\": \"safetensors\"}").unwrap();
    assert!(matches!(load_err(&bad), ModelError::NotSafetensors { .. }));

    // A valid safetensors file from elsewhere.
    let x = Tensor::zeros((2, 2), DType::F32, &Device::Cpu).unwrap();
    candle_core::safetensors::save(&HashMap::from([("w".to_string(), x)]), &bad).unwrap();
    let e = load_err(&bad);
    assert!(matches!(e, ModelError::Foreign { .. }), "{e}");
    assert!(e.to_string().contains("not a uavdiag weights file"));

    // Corrupt JSON in the metadata.
    let st_bytes = {
        let views: Vec<(String, TensorView)> = vec![];
        let info = HashMap::from([("uavdiag".to_string(), "{format_version: 1".to_string())]);
        safetensors::tensor::serialize(views, Some(info)).unwrap()
    };
    std::fs::write(&bad, st_bytes).unwrap();
    assert!(matches!(load_err(&bad), ModelError::BadMetadata { .. }));

    let missing = dir.file("nope.safetensors");
    assert!(matches!(load_err(&missing), ModelError::Read { .. }));
}

#[test]
fn save_refuses_inconsistent_inputs_and_leaves_nothing() {
    let dir = TempDir::new("weights-save");
    let cfg = ModelConfig::default();
    let (vm, _) = model(&cfg);
    let path = dir.file("m.safetensors");
    let mut m = meta(&cfg);
    m.norm_std[0] = f32::NAN;
    assert!(matches!(
        save(&vm, &m, &path),
        Err(ModelError::Mismatch {
            field: "norm_std",
            ..
        })
    ));
    // A VarMap of another configuration.
    let other = ModelConfig {
        channels: vec![16, 64],
        ..Default::default()
    };
    let (vm_other, _) = model(&other);
    assert!(matches!(
        save(&vm_other, &meta(&cfg), &path),
        Err(ModelError::TensorShape { .. })
    ));
    assert!(!path.exists());
    assert!(std::fs::read_dir(&dir.0).unwrap().next().is_none());
}

#[test]
fn bad_input_is_refused_naming_window_tick_and_variable() {
    let cfg = ModelConfig::default();
    let (_, m) = model(&cfg);
    let d = Diagnoser::from_parts(m, meta(&cfg)).unwrap();
    let mut w = windows(2, 100, 5);
    w[1][42][Var::PitchRate.index()] = f32::NAN;
    match d.infer_batch(&refs(&w)) {
        Err(ModelError::NonFinite {
            window: 1,
            tick: 42,
            var: "pitch_rate",
            value,
        }) => assert!(value.is_nan()),
        r => panic!("{r:?}"),
    }
    w[1][42][Var::PitchRate.index()] = 0.0;
    w[0][0][Var::Az.index()] = f32::INFINITY;
    let e = d.infer(&w[0]).unwrap_err();
    assert!(e.to_string().contains("tick 0: `az` is inf"), "{e}");
    w[0][0][Var::Az.index()] = -9.8;

    let short = &w[0][..99];
    assert!(matches!(
        d.infer(short),
        Err(ModelError::WindowLength {
            window: 0,
            expected: 100,
            found: 99
        })
    ));
    assert!(matches!(d.infer_batch(&[]), Err(ModelError::EmptyBatch)));
    assert!(d.infer_batch(&refs(&w)).is_ok());

    // The tensor API refuses a wrong number of variables.
    let x = Tensor::zeros((1, 100, 15), DType::F32, &Device::Cpu).unwrap();
    let e = d.model().forward_t(&x, false).unwrap_err().to_string();
    assert!(e.contains("16 variables"), "{e}");

    // from_parts refuses metadata of another configuration.
    let (_, m2) = model(&cfg);
    let other = meta(&ModelConfig {
        use_graph: false,
        ..Default::default()
    });
    assert!(matches!(
        Diagnoser::from_parts(m2, other),
        Err(ModelError::Mismatch {
            field: "config",
            ..
        })
    ));
}

/// Agreement to float rounding: gemm blocks a [4·…] product differently from
/// a [1·…] one, so the last bits may differ (seen: 1e-6 on a probability).
#[test]
fn batch_and_single_inference_agree() {
    for padding in [TemporalPadding::Same, TemporalPadding::Valid] {
        let cfg = ModelConfig {
            temporal_padding: padding,
            ..Default::default()
        };
        let (_, m) = model(&cfg);
        let d = Diagnoser::from_parts(m, meta(&cfg)).unwrap();
        let w = windows(4, 100, 9);
        let batch = d.infer_batch(&refs(&w)).unwrap();
        assert_eq!(batch.len(), 4);
        for (i, window) in w.iter().enumerate() {
            let single = d.infer(window).unwrap();
            for k in 0..6 {
                assert!(
                    (single.class_probs[k] - batch[i].class_probs[k]).abs() < 1e-5,
                    "{padding:?} window {i} class {k}: {} vs {}",
                    single.class_probs[k],
                    batch[i].class_probs[k]
                );
            }
            for k in 0..N_VARS {
                assert!((single.var_probs[k] - batch[i].var_probs[k]).abs() < 1e-5);
            }
            let s: f32 = single.class_probs.iter().sum();
            let v: f32 = single.var_probs.iter().sum();
            assert!((s - 1.0).abs() < 1e-5 && (v - 1.0).abs() < 1e-5);
        }
    }
}

#[test]
fn preprocessing_makes_yaw_relative_then_normalises() {
    let cfg = ModelConfig::default();
    let (_, m) = model(&cfg);
    let meta = meta(&cfg);
    let d = Diagnoser::from_parts(m, meta.clone()).unwrap();
    let mut w = windows(1, 100, 11);
    w[0][0][Var::Yaw.index()] = 3.0;
    w[0][10][Var::Yaw.index()] = 3.5;
    let x = d.preprocess(&refs(&w)).unwrap().to_vec3::<f32>().unwrap();
    let yaw = Var::Yaw.index();
    let want = |raw: f32, k: usize| (raw - meta.norm_mean[k]) / meta.norm_std[k];
    assert!((x[0][0][yaw] - want(0.0, yaw)).abs() < 1e-6);
    assert!((x[0][10][yaw] - want(0.5, yaw)).abs() < 1e-6);
    let k = Var::C2.index();
    assert!((x[0][7][k] - want(w[0][7][k], k)).abs() < 1e-6);
    // A heading offset of the whole window changes nothing.
    let mut turned = w.clone();
    for s in &mut turned[0] {
        s[yaw] += 1.25;
    }
    let (a, b) = (d.infer(&w[0]).unwrap(), d.infer(&turned[0]).unwrap());
    for k in 0..6 {
        assert!((a.class_probs[k] - b.class_probs[k]).abs() < 1e-5);
    }
}
