//! Writes a tiny STDGCN weights file (a few kB) for the `weights` seed
//! corpus: the shipped model is 0.9 MB, too large for AFL to mutate well.
//! usage: seed_model OUT.safetensors
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use uavdiag::model::{a_hat, save, ModelConfig, ModelMeta, Provenance, Stdgcn};
use uavdiag::variables::N_VARS;

fn main() {
    let out = std::env::args()
        .nth(1)
        .expect("usage: seed_model OUT.safetensors");
    let cfg = ModelConfig {
        window: 4,
        diff_order: 1,
        channels: vec![1],
        head_channels: 1,
        kernel: 3,
        fc: 2,
        ..ModelConfig::default()
    };
    let dev = Device::Cpu;
    let vm = VarMap::new();
    let a = a_hat(cfg.use_graph, &dev).expect("graph");
    Stdgcn::new(&cfg, &a, VarBuilder::from_varmap(&vm, DType::F32, &dev)).expect("network");
    let meta = ModelMeta::new(
        cfg,
        [0.0; N_VARS],
        [1.0; N_VARS],
        10.0,
        Provenance {
            data: "random weights (fuzz seed)".into(),
            command: "fuzz/src/bin/seed_model.rs".into(),
            ..Provenance::default()
        },
    );
    save(&vm, &meta, &out).expect("save");
}
