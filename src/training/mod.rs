//! Training and evaluation: labelled windows from flights, the training
//! loop, and the scores of a model on flights it never saw.
//!
//! - [`flights`]: simulated and imported flights, in parallel.
//! - [`dataset`]: windows, labels, splits, protocols.
//! - [`train`]: the training loop.
//! - [`metrics`], [`breakdown`]: accuracy, confusion, per-condition scores.
//! - [`progress`]: progress lines on stderr.
pub mod breakdown;
pub mod dataset;
pub mod flights;
pub mod metrics;
pub mod progress;
pub mod train;
