//! A shallow baseline for the STDGCN: gradient-boosted trees on hand-made
//! statistics of the same windows the network sees, so that the network's
//! numbers have something to beat (issue 13, item 3).

pub mod classifier;
pub mod cpu_time;
pub mod features;

pub use classifier::{Baseline, BaselineAnswer, BaselineConfig};
