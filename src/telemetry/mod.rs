//! (being written)
pub mod observation;
