//! A shaded time span: an injected fault (or any interval to point out).

use crate::variables::Var;

/// An interval of vehicle time to shade, on one variable's panel or on all.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadedSpan {
    /// The variable it concerns; `None` shades every panel.
    pub var: Option<Var>,
    /// Vehicle time (the series' clock), seconds.
    pub start_s: f64,
    pub end_s: f64,
    /// Shown next to the shading, e.g. "bias +std".
    pub label: String,
}

impl ShadedSpan {
    /// Whether it is drawn on `var`'s panel.
    pub fn applies_to(&self, var: Var) -> bool {
        self.var.is_none_or(|v| v == var)
    }
}

/// A bias span on roll, for the plot modules' tests.
#[cfg(test)]
pub(crate) fn roll_bias_span(start_s: f64, end_s: f64) -> ShadedSpan {
    ShadedSpan {
        var: Some(Var::Roll),
        start_s,
        end_s,
        label: "bias".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use roll_bias_span as span;

    #[test]
    fn a_span_without_variable_applies_everywhere() {
        let mut s = span(0.0, 1.0);
        assert!(s.applies_to(Var::Roll) && !s.applies_to(Var::Az));
        s.var = None;
        assert!(Var::ALL.iter().all(|v| s.applies_to(*v)));
    }
}
