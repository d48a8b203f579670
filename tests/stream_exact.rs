//! The streaming runner against the batch forward: random valid-padding
//! models (the paper's shape and every ablation, plus random small shapes),
//! flight-like sequences with yaw unwrapped far past ±π; after warm-up every
//! output must equal `Diagnoser::infer` on the last `window` samples to 1e-5
//! (probabilities) and the logits the full forward's, also after `reset()`
//! and after a refused sample. Same padding, and a model that sees yaw's
//! level relative to the window, are refused.

mod common;

use candle_core::{DType, Device, Tensor};
use common::model::{flight, random_model};
use uavdiag::model::stream_kernel::Isa;
use uavdiag::model::{Diagnoser, ModelConfig, StreamError, StreamingStdgcn, TemporalPadding};
use uavdiag::variables::{Sample, Var, N_VARS};

const PROB_TOL: f32 = 1e-5;

fn valid(cfg: ModelConfig) -> ModelConfig {
    ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..cfg
    }
}

/// Worst differences seen, and how much the output moved (so that a
/// comparison of constant outputs cannot pass for a test).
#[derive(Default, Debug)]
struct Worst {
    prob: f32,
    logit_rel: f32,
    compared: usize,
    moved: f32,
}

fn max_abs(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Logits of the full forward on raw windows: (class, node) per window.
fn batch_logits(d: &Diagnoser, windows: &[&[Sample]]) -> Vec<(Vec<f32>, Vec<f32>)> {
    let x = d.preprocess(windows).unwrap();
    let (c, n) = d.model().forward_t(&x, false).unwrap();
    let c: Vec<Vec<f32>> = c.to_vec2().unwrap();
    let n: Vec<Vec<f32>> = n.to_vec2().unwrap();
    c.into_iter().zip(n).collect()
}

/// Windows per batch forward of the reference (`infer_batch` gives the same
/// numbers as `infer` one by one; batching keeps the test quick).
const CHUNK: usize = 8;

/// Pushes `samples` from a fresh (or reset) state, then checks every output
/// against the batch forward of the same window: the probabilities against
/// `Diagnoser::infer_batch`, and for every `every`-th window against
/// `Diagnoser::infer` itself and the logits against the full forward's.
/// Accumulates into `worst`.
fn stream_and_compare(
    d: &Diagnoser,
    s: &mut StreamingStdgcn,
    samples: &[Sample],
    every: usize,
    worst: &mut Worst,
) {
    let w = d.window();
    let mut outputs = Vec::new();
    for (i, sample) in samples.iter().enumerate() {
        let got = s.push(sample).unwrap();
        if i + 1 < w {
            assert!(got.is_none(), "output after {} samples of {w}", i + 1);
            assert!(s.logits().is_none());
            continue;
        }
        let got = got.unwrap_or_else(|| panic!("no output after {} samples", i + 1));
        let (c, n) = s.logits().unwrap();
        outputs.push((i, got, c.to_vec(), n.to_vec()));
    }
    for chunk in outputs.chunks(CHUNK) {
        let windows: Vec<&[Sample]> = chunk
            .iter()
            .map(|(i, ..)| &samples[i + 1 - w..=*i])
            .collect();
        let want = d.infer_batch(&windows).unwrap();
        for (k, ((i, got, ..), want)) in chunk.iter().zip(&want).enumerate() {
            let dp = max_abs(&got.class_probs, &want.class_probs)
                .max(max_abs(&got.var_probs, &want.var_probs));
            assert!(
                dp < PROB_TOL,
                "sample {i}: probabilities differ by {dp}\nstream {got:?}\nbatch  {want:?}"
            );
            worst.prob = worst.prob.max(dp);
            worst.compared += 1;
            if (i + 1 - w).is_multiple_of(every) {
                let one = d.infer(windows[k]).unwrap();
                let dp = max_abs(&got.class_probs, &one.class_probs)
                    .max(max_abs(&got.var_probs, &one.var_probs));
                assert!(dp < PROB_TOL, "sample {i}: infer differs by {dp}");
            }
        }
    }
    // Logits of every `every`-th window against the full forward.
    let picked: Vec<_> = outputs.iter().step_by(every).collect();
    for chunk in picked.chunks(CHUNK) {
        let windows: Vec<&[Sample]> = chunk
            .iter()
            .map(|(i, ..)| &samples[i + 1 - w..=*i])
            .collect();
        for ((i, _, class, node), (bc, bn)) in chunk.iter().zip(batch_logits(d, &windows)) {
            for (got, want) in [(class, &bc), (node, &bn)] {
                let scale = want.iter().fold(1f32, |m, v| m.max(v.abs()));
                let rel = max_abs(got, want) / scale;
                assert!(rel < 1e-5, "sample {i}: logits differ by {rel} (relative)");
                worst.logit_rel = worst.logit_rel.max(rel);
            }
        }
    }
    for pair in outputs.windows(2) {
        worst.moved = worst
            .moved
            .max(max_abs(&pair[0].1.class_probs, &pair[1].1.class_probs));
    }
}

fn check_model(name: &str, cfg: ModelConfig, seed: u64, steps: usize) -> Worst {
    let (_vm, d) = random_model(&cfg, seed);
    check_diagnoser(name, &d, seed, steps)
}

fn check_diagnoser(name: &str, d: &Diagnoser, seed: u64, steps: usize) -> Worst {
    let d = d.clone();
    let mut s = StreamingStdgcn::new(&d).unwrap();
    let samples = flight(d.window() + steps, seed + 100);
    let mut worst = Worst::default();
    stream_and_compare(&d, &mut s, &samples, 10, &mut worst);
    // After a reset: a different flight, as after a gap.
    s.reset();
    assert_eq!(s.samples(), 0);
    assert!(s.logits().is_none());
    let again = flight(d.window() + steps / 4, seed + 200);
    stream_and_compare(&d, &mut s, &again, 10, &mut worst);
    eprintln!("{name}: {worst:?}");
    assert!(
        worst.moved > 1e-3,
        "{name}: the class probabilities hardly moved ({}), the comparison says little",
        worst.moved
    );
    worst
}

#[test]
fn paper_network_streams_exactly() {
    let yaw_span = {
        let f = flight(500, 101);
        f.last().unwrap()[Var::Yaw.index()] - f[0][Var::Yaw.index()]
    };
    assert!(
        yaw_span > 10.0,
        "the test flight should turn past ±π several times"
    );
    check_model("paper", valid(ModelConfig::default()), 1, 200);
}

#[test]
fn without_graph_streams_exactly() {
    check_model(
        "non-a",
        valid(ModelConfig {
            use_graph: false,
            ..Default::default()
        }),
        2,
        100,
    );
}

/// The per-node class head is a training aid beside the two heads the
/// runner computes: a model that has it streams exactly all the same.
#[test]
fn with_the_node_class_head_streams_exactly() {
    check_model(
        "node-classes",
        valid(ModelConfig {
            node_classes: true,
            ..Default::default()
        }),
        5,
        100,
    );
}

/// Per-node biases in every gated convolution (random, so every node's
/// differ): the runner adds each node its own.
#[test]
fn with_per_node_biases_streams_exactly() {
    check_model(
        "node-bias",
        valid(ModelConfig {
            node_bias: true,
            node_classes: true,
            ..Default::default()
        }),
        7,
        100,
    );
}

/// Inputs squashed beyond a few deviations (every variable but yaw): the
/// runner applies the same map per value. The test flight's motors sit at
/// 1500 with the normalisation's own mean and spread, so a small scale
/// squashes a good share of its values.
#[test]
fn squashed_inputs_stream_exactly() {
    let (_vm, d) = random_model(&valid(ModelConfig::default()), 6);
    let mut meta = d.meta().clone();
    meta.input_squash = Some(0.5);
    let squashed = Diagnoser::from_parts(d.model().clone(), meta).unwrap();
    check_diagnoser("squashed", &squashed, 6, 100);
    // And it changes the answer: the squashing is really applied.
    let w = flight(100, 7);
    let a = d.infer(&w).unwrap().class_probs;
    let b = squashed.infer(&w).unwrap().class_probs;
    assert!(max_abs(&a, &b) > 1e-4, "{a:?} vs {b:?}");
}

/// The stuck and zero indicator channels: a flight where c2 dies (0) and
/// roll and yaw freeze part-way, so both indicators fire and clear inside
/// the windows compared; the runner's exact comparisons match the batch
/// layer's (the indicator weights are random, so a runner that missed a
/// firing would give other logits).
#[test]
fn stuck_zero_channels_stream_exactly() {
    let cfg = valid(ModelConfig {
        stuck_zero: true,
        node_bias: true,
        ..Default::default()
    });
    let (_vm, d) = random_model(&cfg, 8);
    let mut samples = flight(d.window() + 150, 108);
    let (c2, roll, yaw) = (Var::C2.index(), Var::Roll.index(), Var::Yaw.index());
    for (t, s) in samples.iter_mut().enumerate() {
        if (60..170).contains(&t) {
            s[c2] = 0.0;
        }
        if t % 7 == 0 {
            s[Var::Ax.index()] = 0.0;
        }
    }
    for t in 120..200 {
        samples[t][roll] = samples[119][roll];
        samples[t][yaw] = samples[119][yaw];
    }
    let mut s = StreamingStdgcn::new(&d).unwrap();
    let mut worst = Worst::default();
    stream_and_compare(&d, &mut s, &samples, 10, &mut worst);
    eprintln!("stuck-zero: {worst:?}");
    assert!(worst.moved > 1e-3, "{worst:?}");
}

/// The edge-mix channels, over the indicators and a yaw that turns through
/// the windows (its level, relative to each window's first sample, must
/// not reach the edge mix either). The weights reading the edge channels
/// are random, so a runner that skipped or misplaced them would differ.
#[test]
fn edge_mix_channels_stream_exactly() {
    let cfg = valid(ModelConfig {
        stuck_zero: true,
        node_bias: true,
        edge_mix: 3,
        ..Default::default()
    });
    let (_vm, d) = random_model(&cfg, 9);
    let mut samples = flight(d.window() + 120, 109);
    let yaw = Var::Yaw.index();
    for (t, s) in samples.iter_mut().enumerate() {
        s[yaw] += 0.02 * t as f32;
        if (50..90).contains(&t) {
            s[Var::Az.index()] = 0.0;
        }
    }
    let mut s = StreamingStdgcn::new(&d).unwrap();
    let mut worst = Worst::default();
    stream_and_compare(&d, &mut s, &samples, 10, &mut worst);
    eprintln!("edge-mix: {worst:?}");
    assert!(worst.moved > 1e-3, "{worst:?}");
}

#[test]
fn without_difference_layer_streams_exactly() {
    check_model(
        "no-diff",
        valid(ModelConfig {
            use_difference: false,
            ..Default::default()
        }),
        3,
        100,
    );
    check_model(
        "no-diff non-a",
        valid(ModelConfig {
            use_difference: false,
            use_graph: false,
            ..Default::default()
        }),
        4,
        60,
    );
}

/// Random small shapes: depth, widths (with and without residual
/// projections), kernels, difference orders, windows, and every kernel
/// variant this CPU has.
#[test]
fn random_small_models_stream_exactly() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let mut compared = 0;
    for case in 0..8u64 {
        let depth = rng.random_range(1..=3);
        let channels: Vec<usize> = (0..depth)
            .map(|_| [4, 6, 8, 8, 12][rng.random_range(0..5)])
            .collect();
        let kernel = [2, 3, 5][rng.random_range(0..3)];
        let use_difference = rng.random_bool(0.75);
        let diff_order = rng.random_range(1..=4);
        let cfg = valid(ModelConfig {
            channels,
            kernel,
            head_channels: rng.random_range(2..=6),
            fc: rng.random_range(8..=40),
            diff_order,
            use_difference,
            use_graph: rng.random_bool(0.5),
            window: 0,
            ..Default::default()
        });
        let cfg = ModelConfig {
            window: cfg.min_window() + rng.random_range(0..20),
            ..cfg
        };
        let (_vm, d) = random_model(&cfg, 1000 + case);
        for isa in Isa::available() {
            let mut s = StreamingStdgcn::with_isa(&d, isa).unwrap();
            assert_eq!(s.isa(), isa);
            let mut samples = flight(cfg.window + 150, 2000 + case);
            if case % 2 == 1 {
                // Hours of turning: unwrapped yaw far from zero, where an f32
                // step is 6e-5 rad.
                samples
                    .iter_mut()
                    .for_each(|s| s[Var::Yaw.index()] += 1000.0);
            }
            let mut worst = Worst::default();
            stream_and_compare(&d, &mut s, &samples, 5, &mut worst);
            compared += worst.compared;
            eprintln!("case {case} {isa:?} {cfg:?}: {worst:?}");
        }
    }
    assert!(compared >= 8 * 150);
}

#[test]
fn a_refused_sample_changes_nothing() {
    let cfg = valid(ModelConfig {
        channels: vec![8, 16],
        window: 60,
        ..Default::default()
    });
    let (_vm, d) = random_model(&cfg, 5);
    let mut s = StreamingStdgcn::new(&d).unwrap();
    let samples = flight(140, 6);
    let mut worst = Worst::default();
    stream_and_compare(&d, &mut s, &samples[..100], 3, &mut worst);
    let before = s.logits().map(|(c, n)| (*c, *n));
    let n_before = s.samples();
    for (var, value) in [(Var::Roll, f32::NAN), (Var::Az, f32::INFINITY)] {
        let mut bad = samples[100];
        bad[var.index()] = value;
        let e = s.push(&bad).unwrap_err();
        assert!(
            matches!(e, StreamError::NonFinite { var: v, .. } if v == var.name()),
            "{e}"
        );
        assert!(e.to_string().contains(var.name()), "{e}");
    }
    // Finite but not normalisable: (x − mean)/std overflows (std 0.08).
    let mut huge = samples[100];
    huge[Var::Roll.index()] = 1e38;
    let e = s.push(&huge).unwrap_err();
    assert!(
        matches!(e, StreamError::NotNormalisable { var: "roll", .. }),
        "{e}"
    );
    assert_eq!(s.samples(), n_before);
    assert_eq!(s.logits().map(|(c, n)| (*c, *n)), before);
    // The stream goes on as if the bad samples never came.
    let w = d.window();
    for i in 100..samples.len() {
        let got = s.push(&samples[i]).unwrap().unwrap();
        let want = d.infer(&samples[i + 1 - w..=i]).unwrap();
        assert!(max_abs(&got.class_probs, &want.class_probs) < PROB_TOL);
        assert!(max_abs(&got.var_probs, &want.var_probs) < PROB_TOL);
    }
}

#[test]
fn same_padding_is_refused_naming_why() {
    let (_vm, d) = random_model(&ModelConfig::default(), 7);
    let e = StreamingStdgcn::new(&d).unwrap_err();
    assert!(matches!(e, StreamError::NotValid(TemporalPadding::Same)));
    let msg = e.to_string();
    assert!(
        msg.contains("valid temporal padding") && msg.contains("zero padding"),
        "{msg}"
    );
}

#[test]
fn yaw_level_relative_to_the_window_is_refused_absolute_streams() {
    let cfg = valid(ModelConfig {
        channels: vec![8],
        window: 40,
        yaw_level: true,
        ..Default::default()
    });
    let (_vm, d) = random_model(&cfg, 8);
    let e = StreamingStdgcn::new(&d).unwrap_err();
    assert!(matches!(e, StreamError::YawLevel), "{e}");
    assert!(e.to_string().contains("yaw_level"));
    // Absolute yaw (no per-window offset): its level is just another input.
    let mut meta = d.meta().clone();
    meta.yaw_relative = false;
    let d = Diagnoser::from_parts(d.model().clone(), meta).unwrap();
    let mut s = StreamingStdgcn::new(&d).unwrap();
    let mut worst = Worst::default();
    stream_and_compare(&d, &mut s, &flight(160, 9), 4, &mut worst);
    assert_eq!(worst.compared, 121);
}

/// Why streaming is exact with a relative yaw: with `yaw_level = false` the
/// batch forward does not see a constant added to the yaw input (the
/// per-window offset), and with `yaw_level = true` it does.
#[test]
fn the_yaw_offset_reaches_no_column() {
    let dev = Device::Cpu;
    let yaw = Var::Yaw.index();
    let x = Tensor::randn(0f32, 1., (1, 100, N_VARS), &dev).unwrap();
    let mut shift = vec![0f32; 100 * N_VARS];
    for t in 0..100 {
        shift[t * N_VARS + yaw] = 2.75;
    }
    let shifted = (&x + Tensor::from_vec(shift, (1, 100, N_VARS), &dev).unwrap()).unwrap();
    for use_difference in [true, false] {
        for yaw_level in [false, true] {
            let cfg = valid(ModelConfig {
                use_difference,
                yaw_level,
                ..Default::default()
            });
            let (_vm, d) = random_model(&cfg, 10);
            let logits = |x: &Tensor| -> Vec<f32> {
                let (c, n) = d.model().forward_t(x, false).unwrap();
                Tensor::cat(&[c, n], 1)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_dtype(DType::F32)
                    .unwrap()
                    .to_vec1()
                    .unwrap()
            };
            let diff = max_abs(&logits(&x), &logits(&shifted));
            if yaw_level {
                assert!(
                    diff > 1e-3,
                    "diff={use_difference}: the level should show ({diff})"
                );
            } else {
                assert!(
                    diff < 1e-5,
                    "diff={use_difference}: the offset leaks ({diff})"
                );
            }
        }
    }
}
