//! The colours every figure shares, so a fault or a class looks the same in
//! all of them. Tableau 10 hues: distinct, and legible on white.

use plotters::style::RGBColor;

use crate::classes::FaultClass;

/// The measured (possibly faulted) signal.
pub const SIGNAL: RGBColor = RGBColor(31, 119, 180);
/// The healthy ground truth under an injected fault.
pub const TRUTH: RGBColor = RGBColor(40, 40, 40);
/// Shading of an injected fault.
pub const FAULT_SHADE: RGBColor = RGBColor(255, 187, 120);
/// Text naming an injected fault.
pub const FAULT_LABEL: RGBColor = RGBColor(150, 60, 0);
/// Shading of invalid ticks (telemetry gaps), and their mark on the axis.
pub const GAP_SHADE: RGBColor = RGBColor(205, 205, 205);
pub const GAP_MARK: RGBColor = RGBColor(90, 90, 104);
/// Text and axes.
pub const INK: RGBColor = RGBColor(30, 30, 30);
pub const GRID: RGBColor = RGBColor(230, 230, 230);

/// Train and validation curves.
pub const TRAIN: RGBColor = RGBColor(31, 119, 180);
pub const VALIDATION: RGBColor = RGBColor(214, 39, 40);

/// One colour per diagnosis class.
pub fn class_color(c: FaultClass) -> RGBColor {
    match c {
        FaultClass::Healthy => RGBColor(44, 160, 44),
        FaultClass::Damage => RGBColor(140, 86, 75),
        // Not the signal's blue: the timeline shows both.
        FaultClass::Bias => RGBColor(200, 82, 160),
        FaultClass::Drift => RGBColor(148, 103, 189),
        FaultClass::Lock => RGBColor(23, 190, 207),
        FaultClass::Scale => RGBColor(214, 39, 40),
    }
}

/// White to dark blue, for `x` in 0..=1 (heat maps).
pub fn blues(x: f64) -> RGBColor {
    let x = x.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * x).round() as u8;
    RGBColor(lerp(247.0, 8.0), lerp(251.0, 48.0), lerp(255.0, 107.0))
}
