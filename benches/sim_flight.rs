//! Simulator speed: a 5-minute flight (target: well under a second).

use criterion::{criterion_group, criterion_main, Criterion};
use uavdiag::sim::{fly, Profile, SimConfig};

fn five_minutes(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    for profile in [Profile::Manual, Profile::Mission, Profile::Mixed] {
        g.bench_function(format!("fly_300s_{profile:?}").to_lowercase(), |b| {
            b.iter(|| {
                let f = fly(SimConfig {
                    seed: 1,
                    duration_s: 300.0,
                    profile,
                    truth_every: 0,
                    ..Default::default()
                })
                .expect("flight");
                std::hint::black_box(f.messages.len())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, five_minutes);
criterion_main!(benches);
