//! A streaming step allocates nothing: a counting global allocator counts
//! the allocations made on this test's thread while it pushes samples (the
//! warm-up after a reset, steady-state results, refused samples). The model
//! is the paper's network with valid padding.

mod common;
#[path = "common/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::{counted, Counting};

use common::model::{flight, random_model};
use uavdiag::model::stream_kernel::Isa;
use uavdiag::model::{ModelConfig, StreamingStdgcn, TemporalPadding};
use uavdiag::variables::Var;

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocator calls made on this thread by `f`.
fn allocations(f: impl FnOnce()) -> u64 {
    counted(f).1
}

#[test]
fn the_counter_sees_allocations() {
    let n = allocations(|| {
        let v: Vec<u64> = (0..100).collect();
        std::hint::black_box(v);
    });
    assert_eq!(n, 2, "one allocation and one free");
}

#[test]
fn a_streaming_step_allocates_nothing() {
    let cfg = ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..Default::default()
    };
    let (_vm, d) = random_model(&cfg, 11);
    let samples = flight(400, 12);
    for isa in Isa::available() {
        let mut s = StreamingStdgcn::with_isa(&d, isa).unwrap();
        let mut results = 0;
        // From construction: warm-up and then 300 results.
        let n = allocations(|| {
            for x in &samples {
                if s.push(x).unwrap().is_some() {
                    results += 1;
                }
            }
        });
        assert_eq!(results, 301);
        assert_eq!(n, 0, "{isa:?}: {n} allocator calls in 400 steps");
        // Reset, warm-up again, refused samples in the middle.
        let mut bad = samples[0];
        bad[Var::PitchRate.index()] = f32::NAN;
        let mut huge = samples[0];
        huge[Var::Roll.index()] = 1e38;
        let mut refused = 0;
        let n = allocations(|| {
            s.reset();
            for (i, x) in samples.iter().take(150).enumerate() {
                if i % 10 == 5 {
                    refused += s.push(&bad).is_err() as usize;
                    refused += s.push(&huge).is_err() as usize;
                }
                std::hint::black_box(s.push(x).unwrap());
            }
        });
        assert_eq!(refused, 30);
        assert_eq!(n, 0, "{isa:?}: {n} allocator calls after reset");
    }
}
