//! The Rust forward pass against an independent NumPy reference
//! (`tests/python/reference_forward.py`): random weights (non-trivial batch
//! norm statistics included) and random raw windows are written to a temp
//! dir, Python parses the safetensors file by hand, preprocesses the windows
//! from the metadata and computes both heads in float64; Rust must agree to
//! 1e-4. Same and Valid padding, and the two ablations.
//!
//! Python is `$UAVDIAG_PYTHON`, else `python3`; it needs numpy (`./test.sh`
//! sets up a venv with tests/python/requirements.txt).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use candle_nn::VarMap;
use common::model::{new_network, randomize};
use rand::{Rng, SeedableRng};
use uavdiag::model::{save, Diagnoser, ModelConfig, ModelMeta, Provenance, TemporalPadding};
use uavdiag::variables::{Sample, Var, N_VARS};

fn python() -> String {
    std::env::var("UAVDIAG_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn require_numpy(py: &str) {
    let ok = Command::new(py)
        .args(["-c", "import numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok,
        "`{py}` cannot import numpy, which the reference forward pass needs: \
         run ./test.sh (it creates .venv from tests/python/requirements.txt) \
         or set UAVDIAG_PYTHON to a python with numpy"
    );
}

/// Raw windows that look like flight: random walks around plausible levels,
/// yaw unwrapped past π.
fn windows(n: usize, len: usize, seed: u64) -> Vec<Vec<Sample>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let level = |v: Var| -> (f32, f32) {
        match v {
            Var::C1 | Var::C2 | Var::C3 | Var::C4 => (1500.0, 15.0),
            Var::Roll | Var::Pitch => (0.0, 0.01),
            Var::Yaw => (3.0, 0.02),
            Var::RollRate | Var::PitchRate | Var::YawRate => (0.0, 0.05),
            Var::RollAcc | Var::PitchAcc | Var::YawAcc => (0.0, 0.5),
            Var::Ax | Var::Ay => (0.0, 0.1),
            Var::Az => (-9.8, 0.1),
        }
    };
    (0..n)
        .map(|_| {
            let mut s: Sample = std::array::from_fn(|i| level(Var::ALL[i]).0);
            (0..len)
                .map(|_| {
                    for (i, x) in s.iter_mut().enumerate() {
                        *x += level(Var::ALL[i]).1 * rng.random_range(-1.0f32..1.0);
                    }
                    s[Var::Yaw.index()] += 0.01; // a steady turn
                    s
                })
                .collect()
        })
        .collect()
}

/// Faults for the stuck and zero channels: window 0 has c2 dead (0) from
/// tick 60 and roll frozen from tick 30; window 1 has ax at 0 every fifth
/// tick and yaw frozen over ticks 50..80; window 2 is left as it was.
fn dead_and_frozen(w: &mut [Vec<Sample>]) {
    let (c2, roll, yaw, ax) = (
        Var::C2.index(),
        Var::Roll.index(),
        Var::Yaw.index(),
        Var::Ax.index(),
    );
    let len = w[0].len();
    for t in 0..len {
        if t >= 60 {
            w[0][t][c2] = 0.0;
        }
        if t >= 30 {
            w[0][t][roll] = w[0][29][roll];
        }
        if t % 5 == 0 {
            w[1][t][ax] = 0.0;
        }
        if (50..80).contains(&t) {
            w[1][t][yaw] = w[1][49][yaw];
        }
    }
}

struct Case {
    dir: PathBuf,
}

impl Drop for Case {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn run_reference(
    py: &str,
    weights: &Path,
    windows: &[Vec<Sample>],
    dir: &Path,
) -> serde_json::Value {
    let input = dir.join("windows.json");
    std::fs::write(
        &input,
        serde_json::json!({ "windows": windows }).to_string(),
    )
    .unwrap();
    let out = dir.join("out.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/reference_forward.py");
    let res = Command::new(py)
        .arg(&script)
        .arg(weights)
        .arg(&input)
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    assert!(
        res.status.success(),
        "reference_forward.py failed:\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

fn compare(what: &str, rust: &[Vec<f32>], py: &serde_json::Value, rel: f64) {
    let py = py.as_array().unwrap();
    assert_eq!(rust.len(), py.len(), "{what}: batch");
    let mut worst = 0f64;
    for (b, (r, p)) in rust.iter().zip(py).enumerate() {
        let p = p.as_array().unwrap();
        assert_eq!(r.len(), p.len(), "{what}[{b}]");
        for (k, (r, p)) in r.iter().zip(p).enumerate() {
            let p = p.as_f64().unwrap();
            let err = (*r as f64 - p).abs() / p.abs().max(1.0);
            worst = worst.max(err);
            assert!(err <= rel, "{what}[{b}][{k}]: rust {r}, numpy {p}");
        }
    }
    eprintln!("{what}: worst relative difference {worst:.2e}");
}

fn check(tag: &str, cfg: ModelConfig, seed: u64) {
    let py = python();
    require_numpy(&py);
    let case = Case {
        dir: std::env::temp_dir().join(format!("uavdiag-ref-{tag}-{}", std::process::id())),
    };
    std::fs::create_dir_all(&case.dir).unwrap();

    let vm = VarMap::new();
    let mut model = new_network(&cfg, &vm);
    randomize(&vm, seed);
    let mut w = windows(3, cfg.window, seed + 1);
    if cfg.stuck_zero {
        dead_and_frozen(&mut w);
    }
    // Normalisation roughly matching the windows, yaw relative.
    let mut mean = [0f32; N_VARS];
    let mut std = [1f32; N_VARS];
    for v in Var::ALL {
        let (m, s) = match v {
            Var::C1 | Var::C2 | Var::C3 | Var::C4 => (1490.0, 80.0),
            Var::Yaw => (0.4, 0.3),
            Var::Az => (-9.7, 0.6),
            Var::RollAcc | Var::PitchAcc | Var::YawAcc => (0.1, 3.0),
            _ => (0.02, 0.4),
        };
        mean[v.index()] = m;
        std[v.index()] = s;
    }
    let meta = ModelMeta::new(cfg.clone(), mean, std, 10.0, Provenance::default());
    model.set_zero_levels(&meta.zero_levels()).unwrap();
    let weights = case.dir.join("model.safetensors");
    save(&vm, &meta, &weights).unwrap();

    let reference = run_reference(&py, &weights, &w, &case.dir);

    // From the file, as the daemon would run it.
    let d = Diagnoser::load(&weights).unwrap();
    let refs: Vec<&[Sample]> = w.iter().map(|v| v.as_slice()).collect();
    let x = d.preprocess(&refs).unwrap();
    let (class, node) = d.model().forward_t(&x, false).unwrap();
    compare(
        &format!("{tag} class logits"),
        &class.to_vec2().unwrap(),
        &reference["class_logits"],
        1e-4,
    );
    compare(
        &format!("{tag} node logits"),
        &node.to_vec2().unwrap(),
        &reference["node_logits"],
        1e-4,
    );
    let inf = d.infer_batch(&refs).unwrap();
    let cp: Vec<Vec<f32>> = inf.iter().map(|i| i.class_probs.to_vec()).collect();
    let vp: Vec<Vec<f32>> = inf.iter().map(|i| i.var_probs.to_vec()).collect();
    compare(
        &format!("{tag} class probs"),
        &cp,
        &reference["class_probs"],
        1e-4,
    );
    compare(
        &format!("{tag} var probs"),
        &vp,
        &reference["var_probs"],
        1e-4,
    );

    // The model in memory (training's VarMap) gives the same as the file.
    let (c2, _) = model.forward_t(&x, false).unwrap();
    let diff = (c2 - class).unwrap().abs().unwrap().max_all().unwrap();
    assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0);
}

#[test]
fn same_padding_matches_numpy() {
    check("same", ModelConfig::default(), 10);
}

#[test]
fn valid_padding_matches_numpy() {
    check(
        "valid",
        ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            ..Default::default()
        },
        20,
    );
}

#[test]
fn ablation_without_graph_matches_numpy() {
    check(
        "non-a",
        ModelConfig {
            use_graph: false,
            ..Default::default()
        },
        30,
    );
}

/// The stuck and zero indicator channels, on windows where they fire: the
/// reference computes them from the raw values (equal to the tick before,
/// exactly 0), the network from the normalised ones.
#[test]
fn stuck_zero_channels_match_numpy() {
    check(
        "stuck-zero",
        ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            stuck_zero: true,
            ..Default::default()
        },
        50,
    );
}

/// The edge-mix channels over the difference and indicator channels: the
/// reference masks the weights with Â's pattern itself.
#[test]
fn edge_mix_channels_match_numpy() {
    check(
        "edge-mix",
        ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            stuck_zero: true,
            edge_mix: 3,
            ..Default::default()
        },
        60,
    );
}

#[test]
fn ablation_without_difference_layer_matches_numpy() {
    check(
        "no-diff",
        ModelConfig {
            use_difference: false,
            temporal_padding: TemporalPadding::Valid,
            ..Default::default()
        },
        40,
    );
}
