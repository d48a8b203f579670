//! Training works through every parameter: after one backward pass of the
//! cross-entropy of both heads, every trainable tensor of the VarMap has a
//! non-zero gradient, and batch norm's running statistics (buffers, not
//! parameters) were updated by the training forward.

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::{loss::cross_entropy, VarMap};
use common::model::new_network;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use uavdiag::model::{a_hat, seeded_var_builder, ModelConfig, Stdgcn, TemporalPadding};

fn check(cfg: &ModelConfig) {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let model = new_network(cfg, &vm);
    let x = Tensor::randn(0f32, 1., (4, cfg.window, cfg.n_vars), &dev).unwrap();
    let classes = Tensor::new(&[0u32, 3, 5, 1], &dev).unwrap();
    let nodes = Tensor::new(&[2u32, 7, 15, 0], &dev).unwrap();

    let (class_logits, node_logits) = model.forward_t(&x, true).unwrap();
    let loss = (cross_entropy(&class_logits, &classes).unwrap()
        + cross_entropy(&node_logits, &nodes).unwrap())
    .unwrap();
    assert!(loss.to_scalar::<f32>().unwrap().is_finite());
    let grads = loss.backward().unwrap();

    let data = vm.data().lock().unwrap();
    let mut buffers = 0;
    for (name, var) in data.iter() {
        if name.ends_with(".running_mean") || name.ends_with(".running_var") {
            buffers += 1;
            // Initialised to 0 (mean) and 1 (var); one training step moves them.
            let v = var.as_tensor().to_vec1::<f32>().unwrap();
            let init = if name.ends_with("mean") { 0.0 } else { 1.0 };
            assert!(
                v.iter().any(|x| *x != init),
                "{name} not updated in training"
            );
            continue;
        }
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{cfg:?}: no gradient for {name}"));
        assert_eq!(g.dims(), var.dims(), "{name}");
        let norm = g
            .abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        if name == "head.node.bias" {
            // One bias shared by all 16 node logits: the softmax over nodes
            // is invariant to it, so its exact gradient is 0 and what the
            // backward pass gives is rounding (it was sometimes exactly 0).
            // The parameter is useless; dropping it needs a new weights
            // layout and a retrain (see models/README.md).
            assert!(
                norm.is_finite() && norm < 1e-5,
                "{cfg:?}: gradient of {name} is {norm}, expected 0"
            );
            continue;
        }
        assert!(
            norm > 0.0 && norm.is_finite(),
            "{cfg:?}: gradient of {name} is {norm}"
        );
    }
    assert_eq!(buffers, 2 * cfg.channels.len());
}

#[test]
fn every_parameter_gets_a_gradient_same_padding() {
    check(&ModelConfig::default());
}

#[test]
fn every_parameter_gets_a_gradient_valid_padding_ablations() {
    check(&ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        use_graph: false,
        use_difference: false,
        ..Default::default()
    });
}

/// The gradients are the right ones: central finite differences on the
/// largest-gradient element of a few tensors, through the whole network
/// (eval mode, so the loss is a fixed function of the parameters).
/// Weights and input are seeded: with fresh random ones on every run, a
/// perturbation of ±eps now and then crossed a ReLU kink and the finite
/// difference missed the exact gradient by more than the tolerance
/// (head.temporal: 6.73 against 6.38, once in CI's clean clone).
#[test]
fn gradients_match_finite_differences() {
    let dev = Device::Cpu;
    let cfg = ModelConfig::default();
    let vm = VarMap::new();
    let model = Stdgcn::new(
        &cfg,
        &a_hat(cfg.use_graph, &dev).unwrap(),
        seeded_var_builder(&vm, 11, DType::F32, &dev),
    )
    .unwrap();
    let mut rng = StdRng::seed_from_u64(12);
    let values: Vec<f32> = (0..2 * cfg.window * cfg.n_vars)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let x = Tensor::from_vec(values, (2, cfg.window, cfg.n_vars), &dev).unwrap();
    let classes = Tensor::new(&[4u32, 2], &dev).unwrap();
    let nodes = Tensor::new(&[9u32, 13], &dev).unwrap();
    let loss = || {
        let (c, n) = model.forward_t(&x, false).unwrap();
        (cross_entropy(&c, &classes).unwrap() + cross_entropy(&n, &nodes).unwrap()).unwrap()
    };
    let grads = loss().backward().unwrap();
    let data = vm.data().lock().unwrap();
    for name in [
        "stgcm1.temporal1.weight",
        "stgcm1.graph.weight",
        "stgcm2.temporal2.bias",
        "stgcm2.residual.weight",
        "stgcm2.bn.weight",
        "head.temporal.weight",
        "head.fc1.weight",
        "head.node.weight",
    ] {
        let var = &data[name];
        let g = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap();
        let g = g.to_vec1::<f32>().unwrap();
        let (i, &gi) = g
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .unwrap();
        let original = var
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let eps = 1e-2f32;
        let at = |delta: f32| {
            let mut v = original.clone();
            v[i] += delta;
            var.set(&Tensor::from_vec(v, var.shape(), &dev).unwrap())
                .unwrap();
            loss().to_scalar::<f32>().unwrap() as f64
        };
        let fd = ((at(eps) - at(-eps)) / (2.0 * eps as f64)) as f32;
        at(0.0);
        assert!(
            (fd - gi).abs() <= 0.05 * gi.abs() + 1e-3,
            "{name}[{i}]: backward {gi}, finite difference {fd}"
        );
    }
}
