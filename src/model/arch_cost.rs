//! What each network costs, counted analytically: trainable parameters and
//! multiply-adds of one forward at batch 1. Same convention as the STDGCN's
//! [`crate::model::info`]: a multiply-add is a product of a weight with an
//! activation (matrix products, convolutions); element-wise work (biases,
//! gates' products, activations, pooling) is not counted.

use super::arch::{Arch, ArchSizes, ArchSpec};
use crate::model::config::ModelConfig;
use crate::model::info;
use crate::model::weights::ModelMeta;

/// Parameters and multiply-adds of fully connected layers `input → widths…
/// → outputs`.
fn mlp(input: usize, widths: &[usize], outputs: usize) -> (u64, u64) {
    let mut c_in = input as u64;
    let (mut params, mut macs) = (0, 0);
    for &w in widths.iter().chain(std::iter::once(&outputs)) {
        let w = w as u64;
        params += c_in * w + w;
        macs += c_in * w;
        c_in = w;
    }
    (params, macs)
}

/// (trainable parameters, multiply-adds per window) of a comparison network
/// for windows of `cfg`.
pub fn spec_cost(spec: &ArchSpec, cfg: &ModelConfig) -> (u64, u64) {
    let (t, n, classes) = (cfg.window as u64, cfg.n_vars as u64, cfg.n_classes);
    match &spec.sizes {
        ArchSizes::Dense { hidden } => mlp((t * n) as usize, hidden, classes),
        ArchSizes::Recurrent { hidden, layers, fc } => {
            let g = match spec.arch {
                Arch::Rnn => 1,
                Arch::Gru => 3,
                _ => 4,
            };
            let h = *hidden as u64;
            let (mut params, mut macs) = mlp(*hidden, fc, classes);
            for i in 0..*layers {
                let c_in = if i == 0 { n } else { h };
                // W_ih, W_hh and their two biases (PyTorch's layout).
                params += g * h * (c_in + h) + 2 * g * h;
                macs += t * g * h * (c_in + h);
            }
            (params, macs)
        }
        ArchSizes::Conv {
            channels,
            kernel,
            pool,
            fc,
        } => {
            let k2 = (*kernel * *kernel) as u64;
            let (mut h, mut w) = (t, n);
            let (mut params, mut macs, mut c_in) = (0, 0, 1u64);
            for &c in channels {
                let c = c as u64;
                params += c * c_in * k2 + c;
                // Size-keeping padding: one output per input position.
                macs += c * c_in * k2 * h * w;
                h /= *pool as u64;
                w /= *pool as u64;
                c_in = c;
            }
            let (p, m) = mlp((c_in * h * w) as usize, fc, classes);
            (params + p, macs + m)
        }
    }
}

/// (trainable parameters, multiply-adds per window) of the network a file
/// describes, whatever its architecture.
pub fn model_cost(meta: &ModelMeta) -> (u64, u64) {
    match meta.arch_spec() {
        Some(spec) => spec_cost(&spec, &meta.config),
        None => (
            info::parameter_count(&meta.config) as u64,
            info::total_multiply_adds(&meta.config),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::arch::ArchNet;
    use candle_core::{DType, Device};
    use candle_nn::{VarBuilder, VarMap};

    fn varmap_params(spec: &ArchSpec, cfg: &ModelConfig) -> u64 {
        let vm = VarMap::new();
        ArchNet::new(
            spec,
            cfg,
            VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu),
        )
        .unwrap();
        let data = vm.data().lock().unwrap();
        data.values().map(|v| v.elem_count() as u64).sum()
    }

    /// The count is the networks' own at their default sizes.
    #[test]
    fn parameter_counts_match_the_built_networks() {
        let cfg = ModelConfig::default();
        for arch in Arch::ALL.into_iter().skip(1) {
            let spec = ArchSpec::default_for(arch).unwrap();
            assert_eq!(
                spec_cost(&spec, &cfg).0,
                varmap_params(&spec, &cfg),
                "{arch}"
            );
        }
    }

    /// LeNet at its default sizes, counted by hand layer by layer.
    #[test]
    fn lenet_multiply_adds_by_hand() {
        let spec = ArchSpec::default_for(Arch::Lenet).unwrap();
        // conv1: 6 filters of 1×5×5 at every one of the 100×16 positions.
        let conv1 = 6 * 25 * 100 * 16; // 240,000
                                       // pool → 50×8; conv2: 16 filters of 6×5×5 at 50×8 positions.
        let conv2 = 16 * 6 * 25 * 50 * 8; // 960,000
                                          // pool → 25×4 × 16 channels = 1600 inputs; 1600·120 + 120·84 + 84·6.
        let fc = 1600 * 120 + 120 * 84 + 84 * 6; // 202,584
                                                 // Parameters: conv1 6·25 + 6, conv2 16·6·25 + 16, then each fully
                                                 // connected layer's weights and biases.
        assert_eq!(
            spec_cost(&spec, &ModelConfig::default()),
            (156 + 2_416 + 192_120 + 10_164 + 510, conv1 + conv2 + fc)
        );
        // The LSTM: 100 ticks × 4 gates × 320 × (16 + 320) for layer 1 and
        // × (320 + 320) for layer 2, plus 320·128 + 128·6.
        let lstm = ArchSpec::default_for(Arch::Lstm).unwrap();
        let want = 100 * 4 * 320 * (16 + 320) + 100 * 4 * 320 * 640 + 320 * 128 + 128 * 6;
        assert_eq!(spec_cost(&lstm, &ModelConfig::default()).1, want);
    }
}
