//! Axis ranges and runs of valid ticks: the small decisions every panel makes.

use std::ops::Range;

/// A y range that holds every finite value, padded so lines do not sit on
/// the frame; a flat signal gets a band around its value. `None` when there
/// is no finite value at all.
pub fn padded_range(values: impl IntoIterator<Item = f64>) -> Option<Range<f64>> {
    let (lo, hi) =
        values
            .into_iter()
            .filter(|v| v.is_finite())
            .fold(None, |acc: Option<(f64, f64)>, v| match acc {
                None => Some((v, v)),
                Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
            })?;
    let span = hi - lo;
    let pad = if span > 0.0 {
        span * 0.08
    } else {
        (lo.abs() * 0.1).max(1e-3)
    };
    Some(lo - pad..hi + pad)
}

/// Maximal runs of consecutive `true` (valid ticks) or `false` (gaps).
pub fn runs(flags: &[bool], want: bool) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &f) in flags.iter().enumerate() {
        match (f == want, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push(s..i);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push(s..flags.len());
    }
    out
}

/// A time range that shows at least one tick's width.
pub fn time_range(t_first: f64, t_last: f64, tick_s: f64) -> Range<f64> {
    if t_last > t_first {
        t_first..t_last
    } else {
        t_first - tick_s / 2.0..t_first + tick_s / 2.0
    }
}

/// Tick labels with as many decimals as a range of `span` needs (no
/// "1550.0" on PWM, no "-0.0" for a rounding error around zero).
pub fn tick_label(span: f64) -> impl Fn(&f64) -> String {
    let step = span.abs() / 8.0;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().max(0.0) as usize
    } else {
        1
    };
    move |v: &f64| {
        let v = if v.abs() < step * 1e-6 { 0.0 } else { *v };
        let s = format!("{v:.decimals$}");
        // "-0.00" when v rounds to zero from below.
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_valid_and_invalid_ticks() {
        let f = [true, true, false, true, false, false];
        assert_eq!(runs(&f, true), vec![0..2, 3..4]);
        assert_eq!(runs(&f, false), vec![2..3, 4..6]);
        assert!(runs(&[], true).is_empty());
    }

    #[test]
    fn ranges_pad_and_ignore_non_finite_values() {
        let r = padded_range([1.0, f64::NAN, 3.0]).unwrap();
        assert!(r.start < 1.0 && r.end > 3.0 && r.end < 3.5);
        let flat = padded_range([2.0, 2.0]).unwrap();
        assert!(flat.start < 2.0 && flat.end > 2.0);
        assert!(padded_range([0.0]).unwrap().end > 0.0);
        assert!(padded_range([f64::NAN]).is_none());
    }

    #[test]
    fn tick_labels_carry_the_decimals_the_range_needs() {
        assert_eq!(tick_label(150.0)(&1550.0), "1550");
        assert_eq!(tick_label(0.3)(&-0.05), "-0.05");
        assert_eq!(tick_label(0.3)(&-1e-17), "0.00");
        assert_eq!(tick_label(0.003)(&0.0015), "0.0015");
        assert_eq!(tick_label(60.0)(&120.0), "120");
    }
}
