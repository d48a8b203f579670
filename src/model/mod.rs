pub mod output;
pub use output::Inference;
