//! Shared by the streaming tests: random models with non-trivial weights
//! (batch-norm statistics included) and flight-like sample sequences.
#![allow(dead_code)]

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use uavdiag::model::{a_hat, Diagnoser, ModelConfig, ModelMeta, Provenance, Stdgcn};
use uavdiag::series::derive_angular_acc;
use uavdiag::variables::{Sample, Var, N_VARS};

pub const RATE_HZ: f64 = 10.0;

/// Per-variable mean and std of a plausible training set (relative yaw).
pub fn normalisation() -> ([f32; N_VARS], [f32; N_VARS]) {
    let mut mean = [0f32; N_VARS];
    let mut std = [1f32; N_VARS];
    for v in Var::ALL {
        let (m, s) = match v {
            Var::C1 | Var::C2 | Var::C3 | Var::C4 => (1500.0, 60.0),
            Var::Roll | Var::Pitch => (0.0, 0.08),
            Var::Yaw => (0.0, 1.5),
            Var::RollRate | Var::PitchRate | Var::YawRate => (0.0, 0.3),
            Var::RollAcc | Var::PitchAcc | Var::YawAcc => (0.0, 2.0),
            Var::Ax | Var::Ay => (0.0, 0.6),
            Var::Az => (-9.8, 0.5),
        };
        mean[v.index()] = m;
        std[v.index()] = s;
    }
    (mean, std)
}

/// Fills every tensor of the VarMap from a seeded generator (scaled so that
/// activations neither vanish nor saturate the softmax).
pub fn randomize(vm: &VarMap, seed: u64) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let data = vm.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let n: usize = dims.iter().product();
        let fan_in: usize = dims.iter().skip(1).product::<usize>().max(1);
        let values: Vec<f32> = if name.ends_with("running_mean") {
            (0..n).map(|_| rng.random_range(-0.5..0.5)).collect()
        } else if name.ends_with("running_var") {
            (0..n).map(|_| rng.random_range(0.3..2.0)).collect()
        } else if name.ends_with("bn.weight") {
            (0..n).map(|_| rng.random_range(0.5..1.5)).collect()
        } else if name.ends_with("bias") {
            (0..n).map(|_| rng.random_range(-0.3..0.3)).collect()
        } else {
            let normal = Normal::new(0.0, 1.3 / (fan_in as f32).sqrt()).unwrap();
            (0..n).map(|_| normal.sample(&mut rng)).collect()
        };
        var.set(&Tensor::from_vec(values, dims, &Device::Cpu).unwrap())
            .unwrap();
    }
}

/// A freshly initialised network of `cfg` (on the association graph, or
/// without it as `cfg.use_graph` says), its parameters in `vm`.
pub fn new_network(cfg: &ModelConfig, vm: &VarMap) -> Stdgcn {
    let dev = Device::Cpu;
    Stdgcn::new(
        cfg,
        &a_hat(cfg.use_graph, &dev).unwrap(),
        VarBuilder::from_varmap(vm, DType::F32, &dev),
    )
    .unwrap()
}

/// A model of `cfg` with random weights, as the inference API holds it, and
/// its VarMap (to save it).
pub fn random_model(cfg: &ModelConfig, seed: u64) -> (VarMap, Diagnoser) {
    let vm = VarMap::new();
    let model = new_network(cfg, &vm);
    randomize(&vm, seed);
    let (mean, std) = normalisation();
    let meta = ModelMeta::new(cfg.clone(), mean, std, RATE_HZ, Provenance::default());
    let diagnoser = Diagnoser::from_parts(model, meta).unwrap();
    (vm, diagnoser)
}

/// A flight-like sequence at 10 Hz: motors around hover, small attitude
/// oscillations, a steady turn plus wander (yaw unwrapped far past ±π), body
/// rates as AR(1) processes with their accelerations derived as everywhere
/// else, accelerometer noise around −g.
pub fn flight(len: usize, seed: u64) -> Vec<Sample> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut noise = |s: f32| -> f32 { s * rng.random_range(-1.0f32..1.0) };
    let mut s: Sample = [0.0; N_VARS];
    for m in [Var::C1, Var::C2, Var::C3, Var::C4] {
        s[m.index()] = 1500.0;
    }
    s[Var::Yaw.index()] = 2.5;
    s[Var::Az.index()] = -9.8;
    let turn = 0.4f32; // rad/s
    let dt = (1.0 / RATE_HZ) as f32;
    let mut out = Vec::with_capacity(len);
    for _ in 0..len {
        for m in [Var::C1, Var::C2, Var::C3, Var::C4] {
            let i = m.index();
            s[i] += 0.05 * (1500.0 - s[i]) + noise(25.0);
        }
        for r in [Var::RollRate, Var::PitchRate] {
            s[r.index()] = 0.9 * s[r.index()] + noise(0.12);
        }
        let yr = Var::YawRate.index();
        s[yr] = turn + 0.9 * (s[yr] - turn) + noise(0.1);
        s[Var::Roll.index()] += dt * s[Var::RollRate.index()] - 0.05 * s[Var::Roll.index()];
        s[Var::Pitch.index()] += dt * s[Var::PitchRate.index()] - 0.05 * s[Var::Pitch.index()];
        s[Var::Yaw.index()] += dt * s[yr];
        s[Var::Ax.index()] = noise(0.5);
        s[Var::Ay.index()] = noise(0.5);
        s[Var::Az.index()] = -9.8 + noise(0.4);
        out.push(s);
    }
    derive_angular_acc(&mut out, RATE_HZ);
    out
}
