//! What the network costs: parameters, multiply-adds, stage shapes (Table 3),
//! and a quick timing of one forward.

use std::fmt::Write as _;
use std::time::Instant;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};

use super::config::ModelConfig;
use super::network::{a_hat, Stdgcn};

/// Trainable parameters (batch-norm running statistics are buffers, not
/// counted). Equal to the trainable tensors a `VarMap` holds for the model.
pub fn parameter_count(cfg: &ModelConfig) -> usize {
    let k = cfg.kernel;
    // Bias entries per gated-convolution output row.
    let nb = cfg.bias_nodes().unwrap_or(1);
    let mut total = 0;
    if cfg.edge_mix > 0 {
        // The whole [C·N, M·N] matrix is a tensor, though only the entries on
        // the graph's pattern are ever used (and move).
        let (c, m, n) = (cfg.difference_channels(), cfg.edge_mix, cfg.n_vars);
        total += c * n * m * n + m * n;
    }
    let mut c_in = cfg.input_channels();
    for &c in &cfg.channels {
        total += 2 * c * c_in * k + 2 * c * nb; // temporal1
        total += c * c + c; // graph
        total += 2 * c * c * k + 2 * c * nb; // temporal2
        total += 2 * c; // bn γ, β
        if c_in != c {
            total += c * c_in + c; // residual 1×1
        }
        c_in = c;
    }
    let h = cfg.head_channels;
    total += 2 * h * c_in * k + 2 * h * nb; // head.temporal
    total += h * cfg.n_vars * cfg.fc + cfg.fc; // fc1
    total += cfg.fc * cfg.n_classes + cfg.n_classes; // fc2
    total += h + 1; // node head
    if cfg.node_classes {
        total += h * cfg.n_classes + cfg.n_classes;
    }
    total
}

/// Multiply-adds of one forward at batch 1, per stage. Counted: every
/// product of a weight (or Â entry) with an activation — convolutions, Â,
/// channel mixing, 1×1 residuals, fully connected layers. Not counted:
/// element-wise work (differences, GLU gating, sigmoid, biases, batch norm,
/// pooling).
pub fn multiply_adds(cfg: &ModelConfig) -> Vec<(String, u64)> {
    let n = cfg.n_vars as u64;
    let k = cfg.kernel as u64;
    let shrink = cfg.conv_shrink() as u64;
    let mut stages = Vec::new();
    let mut t = cfg.time_after_difference() as u64;
    if cfg.edge_mix > 0 {
        // One product per (output channel, input channel, entry of A + I).
        let pattern =
            crate::graph::AssociationGraph::for_model(cfg.use_graph).adjacency_with_self_loops();
        let entries = pattern.iter().filter(|a| **a != 0.0).count() as u64;
        let (c, m) = (cfg.difference_channels() as u64, cfg.edge_mix as u64);
        stages.push(("edge_mix".into(), m * c * entries * t));
    }
    let mut c_in = cfg.input_channels() as u64;
    for (i, &c) in cfg.channels.iter().enumerate() {
        let c = c as u64;
        let name = format!("stgcm{}", i + 1);
        t -= shrink;
        stages.push((format!("{name}.temporal1"), 2 * c * c_in * k * t * n));
        stages.push((format!("{name}.graph"), c * n * n * t + c * c * t * n));
        t -= shrink;
        stages.push((format!("{name}.temporal2"), 2 * c * c * k * t * n));
        if c_in != c {
            stages.push((format!("{name}.residual"), c * c_in * t * n));
        }
        c_in = c;
    }
    let h = cfg.head_channels as u64;
    t -= shrink;
    stages.push(("head.temporal".into(), 2 * h * c_in * k * t * n));
    stages.push(("head.fc1".into(), h * n * cfg.fc as u64));
    stages.push(("head.fc2".into(), cfg.fc as u64 * cfg.n_classes as u64));
    stages.push(("head.node".into(), h * n));
    stages
}

pub fn total_multiply_adds(cfg: &ModelConfig) -> u64 {
    multiply_adds(cfg).iter().map(|(_, m)| m).sum()
}

/// A model with fresh random weights, for shapes and timing.
fn random_model(cfg: &ModelConfig) -> Result<(VarMap, Stdgcn)> {
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let model = Stdgcn::new(
        cfg,
        &a_hat(cfg.use_graph, &dev)?,
        VarBuilder::from_varmap(&vm, DType::F32, &dev),
    )?;
    Ok((vm, model))
}

/// Output shape of every stage for one window (batch 1), in order: the
/// paper's Table 3 plus the node head.
pub fn stage_shapes(cfg: &ModelConfig) -> Result<Vec<(String, Vec<usize>)>> {
    let (_vm, model) = random_model(cfg)?;
    let x = Tensor::zeros((1, cfg.window, cfg.n_vars), DType::F32, &Device::Cpu)?;
    let mut shapes = Vec::new();
    model.forward_tapped(&x, false, &mut |name, t| {
        shapes.push((name.to_string(), t.dims().to_vec()))
    })?;
    Ok(shapes)
}

/// The text `uavdiag graph --model` prints.
pub fn report(cfg: &ModelConfig) -> Result<String> {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "STDGCN ({:?} padding, graph {}, difference layer {})",
        cfg.temporal_padding,
        on(cfg.use_graph),
        on(cfg.use_difference)
    );
    let _ = writeln!(out, "\nStage output shapes (batch 1):");
    for (name, shape) in stage_shapes(cfg)? {
        let _ = writeln!(out, "  {name:<18} {shape:?}");
    }
    let _ = writeln!(out, "\nTrainable parameters: {}", parameter_count(cfg));
    let _ = writeln!(out, "\nMultiply-adds of one forward (batch 1):");
    let total = total_multiply_adds(cfg);
    for (name, m) in multiply_adds(cfg) {
        let _ = writeln!(
            out,
            "  {name:<18} {m:>12}  {:>5.1} %",
            100.0 * m as f64 / total as f64
        );
    }
    let _ = writeln!(
        out,
        "  {:<18} {total:>12}  ({:.1} M)",
        "total",
        total as f64 / 1e6
    );
    Ok(out)
}

fn on(b: bool) -> &'static str {
    if b {
        "on"
    } else {
        "off"
    }
}

/// Times `n` batch-1 forwards in eval mode (random weights and input) after
/// a warm-up, on the calling thread, and the median time of every stage.
/// A measurement to read, not a test.
pub fn time_forward(cfg: &ModelConfig, n: usize) -> Result<String> {
    let (_vm, model) = random_model(cfg)?;
    let x = Tensor::randn(0f32, 1., (1, cfg.window, cfg.n_vars), &Device::Cpu)?;
    for _ in 0..5 {
        model.forward_t(&x, false)?;
    }
    let n = n.max(1);
    let mut total = Vec::with_capacity(n);
    let mut stages: Vec<(String, Vec<f64>)> = Vec::new();
    for _ in 0..n {
        let t0 = Instant::now();
        let mut last = t0;
        let mut i = 0;
        model.forward_tapped(&x, false, &mut |name, _| {
            let now = Instant::now();
            if stages.len() <= i {
                stages.push((name.to_string(), Vec::with_capacity(n)));
            }
            stages[i].1.push((now - last).as_secs_f64() * 1e3);
            last = now;
            i += 1;
        })?;
        total.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut out = String::new();
    let _ = writeln!(out, "\nMedian time per stage, batch 1 ({n} runs):");
    for (name, v) in &mut stages {
        let _ = writeln!(out, "  {name:<18} {:>7.3} ms", median(v));
    }
    let mean = total.iter().sum::<f64>() / n as f64;
    let med = median(&mut total);
    let _ = writeln!(
        out,
        "Forward, batch 1: min {:.2} ms, median {med:.2} ms, mean {mean:.2} ms (RAYON_NUM_THREADS={})",
        total[0],
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TemporalPadding;

    #[test]
    fn table_3_shapes_stage_by_stage() {
        let shapes = stage_shapes(&ModelConfig::default()).unwrap();
        let want: &[(&str, &[usize])] = &[
            ("input", &[1, 100, 16]),
            ("difference", &[1, 5, 100, 16]), // Difference layer
            ("stgcm1.temporal1", &[1, 32, 100, 16]), // Gated convolutional layer_1
            ("stgcm1.graph", &[1, 32, 100, 16]), // Graph convolutional layer_1
            ("stgcm1.temporal2", &[1, 32, 100, 16]), // Gated convolutional layer_2
            ("stgcm1.bn", &[1, 32, 100, 16]), // Batch normalization layer_1
            ("stgcm2.temporal1", &[1, 64, 100, 16]), // Gated convolutional layer_3
            ("stgcm2.graph", &[1, 64, 100, 16]), // Graph convolutional layer_2
            ("stgcm2.temporal2", &[1, 64, 100, 16]), // Gated convolutional layer_4
            ("stgcm2.bn", &[1, 64, 100, 16]), // Batch normalization layer_2
            ("head.temporal", &[1, 16, 100, 16]), // Gated convolutional layer_5
            ("head.pool", &[1, 16, 1, 16]),   // Global average pooling layer
            ("head.fc1", &[1, 256]),          // Fully connected layer_1
            ("head.fc2", &[1, 6]),            // Fully connected layer_2
            ("head.node", &[1, 16]),          // faulty-variable head (ours)
        ];
        let got: Vec<(&str, &[usize])> = shapes
            .iter()
            .map(|(n, s)| (n.as_str(), s.as_slice()))
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn valid_padding_shapes() {
        let cfg = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            ..Default::default()
        };
        let shapes = stage_shapes(&cfg).unwrap();
        let t: Vec<usize> = shapes[1..11].iter().map(|(_, s)| s[2]).collect();
        assert_eq!(t, [96, 88, 88, 80, 80, 72, 72, 64, 64, 56]);
        assert_eq!(shapes.last().unwrap().1, [1, 16]);
    }

    #[test]
    fn parameter_count_matches_the_varmap_and_the_paper() {
        for cfg in [
            ModelConfig::default(),
            ModelConfig {
                use_difference: false,
                use_graph: false,
                ..Default::default()
            },
            ModelConfig {
                channels: vec![32, 32, 64],
                ..Default::default()
            },
            ModelConfig {
                node_bias: true,
                node_classes: true,
                ..Default::default()
            },
            ModelConfig {
                stuck_zero: true,
                edge_mix: 4,
                ..Default::default()
            },
        ] {
            let (vm, _model) = random_model(&cfg).unwrap();
            let trainable: usize = vm
                .data()
                .lock()
                .unwrap()
                .iter()
                .filter(|(name, _)| {
                    !name.ends_with("running_mean") && !name.ends_with("running_var")
                })
                .map(|(_, v)| v.elem_count())
                .sum();
            assert_eq!(parameter_count(&cfg), trainable, "{cfg:?}");
        }
        // ≈226 k with the 1×1 residual projections (225,798 for the paper's
        // layers, + 17 for the node head).
        assert_eq!(parameter_count(&ModelConfig::default()), 225_815);
    }

    #[test]
    fn multiply_adds_of_the_paper_network() {
        let cfg = ModelConfig::default();
        let total = total_multiply_adds(&cfg);
        assert_eq!(total, 254_787_328);
        let gated: u64 = multiply_adds(&cfg)
            .iter()
            .filter(|(n, _)| n.contains("temporal"))
            .map(|(_, m)| m)
            .sum();
        assert!((0.94..0.95).contains(&(gated as f64 / total as f64)));
        let valid = ModelConfig {
            temporal_padding: TemporalPadding::Valid,
            ..cfg
        };
        assert!(total_multiply_adds(&valid) < total);
    }
}
