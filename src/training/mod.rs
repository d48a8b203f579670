//! Training and evaluation: labelled windows from flights, the training
//! loop, and the scores of a model on flights it never saw.
//!
//! - [`flights`]: simulated and imported flights, in parallel;
//!   [`flight_stats`]: their level, spread and noise per variable.
//! - [`dataset`]: windows, labels, splits, protocols.
//! - [`train`]: the training loop; [`network`]: the STDGCN or a comparison
//!   network, which it trains.
//! - [`metrics`], [`breakdown`]: accuracy, confusion, per-condition scores.
//! - [`epoch_data`]: new flights and fault placements for every epoch.
//! - [`calibration`]: temperature fit and reliability of probabilities.
//! - [`blind_spots`]: faulty windows no model can see, and why.
//! - [`baseline`]: the shallow feature baseline (boosted trees).
//! - [`progress`]: progress lines on stderr.
//! - [`vehicle_calibration`]: a vehicle profile from its healthy logs.
pub mod baseline;
pub mod blind_spots;
pub mod breakdown;
pub mod calibration;
pub mod dataset;
pub mod epoch_data;
pub mod flight_stats;
pub mod flights;
pub mod metrics;
pub mod network;
pub mod progress;
pub mod train;
pub mod vehicle_calibration;
