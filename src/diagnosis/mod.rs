//! From inferences to what goes back on the link: the decision state machine,
//! the messages that report it, answers to requests, and the status client.

pub mod client;
pub mod decide;
pub mod health;
pub mod host;
pub mod latency;
pub mod pacing;
pub mod rates;
pub mod report;
pub mod requests;
pub mod stale;
pub mod status;
