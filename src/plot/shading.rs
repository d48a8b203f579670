//! What panels shade: telemetry gaps (invalid ticks) and injected faults.

use std::ops::Range;

use anyhow::Result;
use plotters::prelude::*;

use super::canvas::{text, Chart};
use super::palette::{FAULT_LABEL, FAULT_SHADE, GAP_MARK, GAP_SHADE};
use super::scale::runs;
use super::span::ShadedSpan;
use crate::series::FlightSeries;

/// Opacity of the fault shading: the grid and a gap show through it.
pub const FAULT_ALPHA: f64 = 0.55;

/// The time each run of invalid ticks covers (each tick owns ±half a tick).
fn gap_spans(s: &FlightSeries) -> impl Iterator<Item = (f64, f64)> + '_ {
    let half = 0.5 / s.rate_hz;
    runs(&s.valid, false)
        .into_iter()
        .map(move |g| (s.time_of(g.start) - half, s.time_of(g.end - 1) + half))
}

/// Data width of `px` pixels on the chart's time axis.
fn px_width(chart: &Chart, x: &Range<f64>, px: f64) -> f64 {
    let w = chart.plotting_area().dim_in_pixel().0.max(1) as f64;
    (x.end - x.start) * px / w
}

/// Grey behind the lines where ticks are invalid.
pub fn gaps_behind(
    chart: &mut Chart,
    s: &FlightSeries,
    x: &Range<f64>,
    y: &Range<f64>,
) -> Result<()> {
    for (a, b) in gap_spans(s) {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a.max(x.start), y.start), (b.min(x.end), y.end)],
            GAP_SHADE.filled(),
        )))?;
    }
    Ok(())
}

/// A dark mark along the bottom edge for every gap, over the lines and at
/// least two pixels wide, so that a gap shorter than a pixel on a long
/// flight still shows.
pub fn gaps_rug(chart: &mut Chart, s: &FlightSeries, x: &Range<f64>, y: &Range<f64>) -> Result<()> {
    let min_w = px_width(chart, x, 2.0);
    let h = (y.end - y.start) * 0.04;
    for (a, b) in gap_spans(s) {
        let (a, b) = (a.max(x.start), b.min(x.end).max(a + min_w));
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a, y.start), (b, y.start + h)],
            GAP_MARK.filled(),
        )))?;
    }
    Ok(())
}

/// Injected faults, at least two pixels wide; with `labelled`, each names
/// itself at its top left.
pub fn faults<'a>(
    chart: &mut Chart,
    spans: impl IntoIterator<Item = &'a ShadedSpan>,
    x: &Range<f64>,
    y: &Range<f64>,
    labelled: bool,
) -> Result<()> {
    let min_w = px_width(chart, x, 2.0);
    for s in spans {
        let a = s.start_s.clamp(x.start, x.end);
        let b = s.end_s.clamp(x.start, x.end).max(a + min_w);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a, y.start), (b, y.end)],
            FAULT_SHADE.mix(FAULT_ALPHA).filled(),
        )))?;
        if labelled {
            chart.draw_series(std::iter::once(
                EmptyElement::at((a, y.end))
                    + Text::new(s.label.clone(), (4, 3), text(13).color(&FAULT_LABEL)),
            ))?;
        }
    }
    Ok(())
}
