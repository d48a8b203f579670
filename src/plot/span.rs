//! A shaded time span: an injected fault (or any interval to point out).

use anyhow::{bail, Result};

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

/// Reject spans that are malformed or lie wholly outside `[t_min, t_max]`
/// (a span that shades nothing is almost always a time given on the wrong
/// clock, and a silent figure would hide it).
pub fn check_spans(spans: &[ShadedSpan], t_min: f64, t_max: f64) -> Result<()> {
    for (i, s) in spans.iter().enumerate() {
        let name = describe(i, s);
        if !s.start_s.is_finite() || !s.end_s.is_finite() {
            bail!(
                "{name}: start and end must be finite, got {}..{}",
                s.start_s,
                s.end_s
            );
        }
        if s.end_s < s.start_s {
            bail!(
                "{name}: ends ({} s) before it starts ({} s)",
                s.end_s,
                s.start_s
            );
        }
        if s.end_s < t_min || s.start_s > t_max {
            bail!(
                "{name}: {}..{} s lies outside the flight ({t_min}..{t_max} s, vehicle time)",
                s.start_s,
                s.end_s
            );
        }
    }
    Ok(())
}

fn describe(i: usize, s: &ShadedSpan) -> String {
    let on = s
        .var
        .map_or("all variables".to_string(), |v| v.name().to_string());
    format!("shaded span {} ('{}' on {on})", i + 1, s.label)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn span(start_s: f64, end_s: f64) -> ShadedSpan {
        ShadedSpan {
            var: Some(Var::Roll),
            start_s,
            end_s,
            label: "bias".into(),
        }
    }

    #[test]
    fn spans_outside_the_flight_or_reversed_are_rejected() {
        assert!(check_spans(&[span(1.0, 2.0), span(9.0, 12.0)], 0.0, 10.0).is_ok());
        let e = check_spans(&[span(1.0, 2.0), span(11.0, 12.0)], 0.0, 10.0).unwrap_err();
        assert!(e.to_string().contains("span 2"), "{e}");
        assert!(e.to_string().contains("outside"), "{e}");
        assert!(check_spans(&[span(3.0, 2.0)], 0.0, 10.0).is_err());
        assert!(check_spans(&[span(f64::NAN, 2.0)], 0.0, 10.0).is_err());
    }

    #[test]
    fn a_span_without_variable_applies_everywhere() {
        let mut s = span(0.0, 1.0);
        assert!(s.applies_to(Var::Roll) && !s.applies_to(Var::Az));
        s.var = None;
        assert!(Var::ALL.iter().all(|v| s.applies_to(*v)));
    }
}
