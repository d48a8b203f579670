//! From inferences to what goes back on the link, with no socket: the
//! per-tick diagnostician, the decision state machine, the messages that
//! report it, the status it answers with, and how often it speaks.

pub mod config;
pub mod decide;
pub mod diagnostician;
pub mod pacing;
pub mod report;
pub mod status;

pub use config::DecisionConfig;
pub use diagnostician::{Diagnostician, InferRequest, TickStep};
