//! Figures as PNG: a flight's 16 variables, training curves, a confusion
//! matrix, a reliability diagram and a diagnosis timeline.
//!
//! Every figure is drawn into an RGB buffer with DejaVu Sans (embedded, from
//! the `dejavu` crate) and written as PNG, so plotting works on a machine
//! with no fonts installed. Sizes are fixed per kind of figure (the `*_SIZE`
//! constants) so that figures of one kind compare side by side.

mod canvas;
mod confusion;
mod curves;
mod flight;
mod input;
pub mod palette;
mod reliability;
mod scale;
mod shading;
mod span;
mod timeline;

pub use canvas::FONT;
pub use confusion::{confusion_size, plot_confusion};
pub use curves::{plot_training_curves, EpochStats, CURVES_SIZE};
pub use flight::{plot_flight, FLIGHT_SIZE};
pub use reliability::{plot_reliability, RELIABILITY_SIZE};
pub use span::ShadedSpan;
pub use timeline::{plot_timeline, TimelineEntry, TIMELINE_SIZE};
