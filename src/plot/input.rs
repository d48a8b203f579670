//! What every figure checks before it draws: a figure of bad input would
//! look plausible and mislead, so it is refused with the reason.

use anyhow::{bail, Result};

use super::span::ShadedSpan;
use crate::series::FlightSeries;

/// A series that can be drawn: samples, a positive rate, a finite start,
/// one validity flag per sample. `what` names it in the error.
pub fn check_series(s: &FlightSeries, what: &str) -> Result<()> {
    if s.is_empty() {
        bail!("{what} '{}' has no samples", s.source);
    }
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0) {
        bail!(
            "{what} '{}' has rate {} Hz (must be positive)",
            s.source,
            s.rate_hz
        );
    }
    if !s.t0_s.is_finite() {
        bail!("{what} '{}' starts at t0 = {} s", s.source, s.t0_s);
    }
    if s.valid.len() != s.samples.len() {
        bail!(
            "{what} '{}' has {} samples but {} validity flags",
            s.source,
            s.samples.len(),
            s.valid.len()
        );
    }
    Ok(())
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

/// The series' source for a title.
pub fn display_source(s: &FlightSeries) -> &str {
    if s.source.is_empty() {
        "(unnamed)"
    } else {
        &s.source
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::span::roll_bias_span as span;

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
    fn series_without_samples_rate_or_flags_are_refused() {
        let mut s = FlightSeries {
            rate_hz: 10.0,
            samples: vec![[0.0; 16]; 3],
            valid: vec![true; 3],
            ..Default::default()
        };
        assert!(check_series(&s, "flight").is_ok());
        s.valid.pop();
        assert!(check_series(&s, "flight")
            .unwrap_err()
            .to_string()
            .contains("validity flags"));
        s.valid.push(true);
        s.rate_hz = 0.0;
        assert!(check_series(&s, "flight")
            .unwrap_err()
            .to_string()
            .contains("rate 0 Hz"));
        s.rate_hz = 10.0;
        s.samples.clear();
        s.valid.clear();
        assert!(check_series(&s, "flight")
            .unwrap_err()
            .to_string()
            .contains("no samples"));
    }
}
