//! Faulty windows no model can tell apart by construction, with the reason.
//!
//! A model with `yaw_level = false` (the shipped one: heading carries no
//! sensor-health information and an exact streaming runner needs columns
//! that do not move with the window) sees yaw only through its backward
//! differences. Two kinds of yaw fault then leave no trace a model could
//! use:
//! - a bias that covers the whole window: a constant offset has the same
//!   differences as the healthy series, so the window is identical to a
//!   healthy one;
//! - lock and damage, at any coverage: both hold yaw at a constant (k·std or
//!   0), so after the onset every difference is zero in both; the step at
//!   the onset is the distance from the unseen heading to that constant, so
//!   it tells nothing either. One of the two answers is a coin toss.
//!
//! The evaluation reports accuracy with and without these windows.

use crate::classes::FaultClass;
use crate::variables::Var;

/// Why a faulty window is invisible to a model that sees yaw only through
/// its differences, or `None` if a model could see it.
pub fn blind_spot(
    var: Var,
    class: FaultClass,
    covered_ticks: usize,
    window: usize,
    yaw_level: bool,
) -> Option<&'static str> {
    if yaw_level || var != Var::Yaw {
        return None;
    }
    match class {
        FaultClass::Bias if covered_ticks >= window => Some(
            "yaw bias over the whole window: the differences of an offset are the healthy ones",
        ),
        FaultClass::Lock | FaultClass::Damage => {
            Some("yaw lock or damage: both hold yaw constant, their differences are the same zeros")
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_yaw_cells_that_leave_no_trace() {
        let w = 100;
        assert!(blind_spot(Var::Yaw, FaultClass::Bias, 100, w, false).is_some());
        assert!(blind_spot(Var::Yaw, FaultClass::Bias, 60, w, false).is_none());
        for c in [FaultClass::Lock, FaultClass::Damage] {
            assert!(blind_spot(Var::Yaw, c, 30, w, false).is_some());
            assert!(blind_spot(Var::Yaw, c, 30, w, true).is_none());
        }
        for c in [FaultClass::Drift, FaultClass::Scale] {
            assert!(blind_spot(Var::Yaw, c, 100, w, false).is_none());
        }
        assert!(blind_spot(Var::Roll, FaultClass::Bias, 100, w, false).is_none());
    }

    /// The claim behind the bias cell, checked on the difference layer
    /// itself: an offset changes order 0 only.
    #[test]
    fn an_offset_leaves_every_difference_unchanged() {
        use crate::model::difference::Difference;
        use crate::model::TemporalPadding;
        use candle_core::{Device, Tensor};
        use candle_nn::Module;
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1., (1, 1, 50, 1), &dev).unwrap();
        let d = Difference::new(4, TemporalPadding::Valid);
        let a = d.forward(&x).unwrap();
        let b = d.forward(&(x + 2.5).unwrap()).unwrap();
        let diff = (a - b).unwrap().abs().unwrap().narrow(1, 1, 4).unwrap();
        let m = diff.max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(m < 1e-5, "{m}");
    }
}
