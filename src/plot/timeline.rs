//! A diagnosis timeline: a few key variables on top, the diagnosed class
//! over time below (a row per class), and the confidence; injected faults
//! shaded across all of them so misses and false alarms show at a glance.

use std::ops::Range;
use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{bold, pretty_unit, render_png, text, thick_line, Area};
use super::input::{check_series, check_spans, display_source};
use super::palette::{class_color, GRID, INK, SIGNAL};
use super::scale::{padded_range, runs, tick_label, time_range};
use super::shading;
use super::span::ShadedSpan;
use crate::classes::{FaultClass, N_CLASSES};
use crate::series::FlightSeries;
use crate::variables::Var;

/// Width and height of [`plot_timeline`]'s figure, pixels.
pub const TIMELINE_SIZE: (u32, u32) = (1600, 1150);
const TITLE_H: u32 = 50;
/// Same label column on every panel, so their time axes line up.
const Y_LABELS_W: u32 = 110;
/// Variables shown on top, at most.
const MAX_VARS: usize = 4;
/// Shown when neither the faults nor the diagnoses name enough variables.
const DEFAULT_VARS: [Var; MAX_VARS] = [Var::RollRate, Var::PitchRate, Var::YawRate, Var::Az];

/// One diagnosis: what the daemon said at vehicle time `t_s`; it holds until
/// the next entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelineEntry {
    pub t_s: f64,
    pub class: FaultClass,
    /// The variable blamed, for a fault.
    pub var: Option<Var>,
    /// Probability of `class`, 0..=1.
    pub confidence: f32,
}

/// Draw the timeline of `diagnoses` (in time order) over `series` to `path`
/// (PNG). The variables on top are those of the injected faults, then those
/// most often blamed, then roll/pitch/yaw rate and az, four at most.
pub fn plot_timeline(
    series: &FlightSeries,
    diagnoses: &[TimelineEntry],
    injected: &[ShadedSpan],
    path: impl AsRef<Path>,
) -> Result<()> {
    check_series(series, "flight")?;
    if diagnoses.is_empty() {
        bail!("no diagnoses to plot");
    }
    for (i, d) in diagnoses.iter().enumerate() {
        if !d.t_s.is_finite() || !d.confidence.is_finite() {
            bail!(
                "diagnosis {}: time {} s and confidence {} must be finite",
                i + 1,
                d.t_s,
                d.confidence
            );
        }
        if i > 0 && d.t_s < diagnoses[i - 1].t_s {
            bail!(
                "diagnosis {} at {} s comes before the one above it ({} s): diagnoses must be in time order",
                i + 1,
                d.t_s,
                diagnoses[i - 1].t_s
            );
        }
    }
    let tick = 1.0 / series.rate_hz;
    let t_last = series.time_of(series.len() - 1);
    check_spans(injected, series.t0_s - tick / 2.0, t_last + tick / 2.0)?;
    let x = time_range(series.t0_s, t_last, tick);
    let (first, last) = (diagnoses[0].t_s, diagnoses[diagnoses.len() - 1].t_s);
    if last < x.start - tick || first > x.end + tick {
        bail!(
            "diagnoses ({first}..{last} s) lie outside the flight ({}..{} s, vehicle time)",
            x.start,
            x.end
        );
    }
    let vars = key_vars(diagnoses, injected);
    let segments = segments(diagnoses, tick, x.end);

    render_png(path.as_ref(), TIMELINE_SIZE, |root| {
        let (title, body) = root.split_vertically(TITLE_H);
        title.titled(
            &format!("Diagnosis timeline: {}", display_source(series)),
            bold(22).color(&INK),
        )?;
        let h = body.dim_in_pixel().1;
        let (top, rest) = body.split_vertically(h * 58 / 100);
        let (band, conf) = rest.split_vertically(h * 26 / 100);
        for (area, var) in top.split_evenly((vars.len(), 1)).iter().zip(&vars) {
            draw_var(area, series, *var, injected, x.clone())?;
        }
        draw_band(root, &band, &segments, injected, x.clone())?;
        draw_confidence(&conf, diagnoses, injected, x.clone())
    })
}

/// A run of identical consecutive diagnoses.
struct Segment {
    t: Range<f64>,
    class: FaultClass,
    var: Option<Var>,
}

fn segments(diagnoses: &[TimelineEntry], tick: f64, t_end: f64) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for (i, d) in diagnoses.iter().enumerate() {
        // The last diagnosis holds for one step (its predecessor's spacing).
        let until = diagnoses.get(i + 1).map_or_else(
            || {
                let step = i.checked_sub(1).map_or(tick, |p| d.t_s - diagnoses[p].t_s);
                (d.t_s + step.max(tick)).min(t_end.max(d.t_s))
            },
            |next| next.t_s,
        );
        match out.last_mut() {
            Some(s) if s.class == d.class && s.var == d.var && s.t.end == d.t_s => s.t.end = until,
            _ => out.push(Segment {
                t: d.t_s..until,
                class: d.class,
                var: d.var,
            }),
        }
    }
    out
}

fn key_vars(diagnoses: &[TimelineEntry], injected: &[ShadedSpan]) -> Vec<Var> {
    let mut blamed = [0usize; crate::variables::N_VARS];
    for d in diagnoses.iter().filter(|d| d.class.is_fault()) {
        if let Some(v) = d.var {
            blamed[v.index()] += 1;
        }
    }
    let mut by_blame: Vec<Var> = Var::ALL
        .into_iter()
        .filter(|v| blamed[v.index()] > 0)
        .collect();
    by_blame.sort_by_key(|v| std::cmp::Reverse(blamed[v.index()]));
    let mut vars: Vec<Var> = Vec::new();
    let candidates = injected.iter().filter_map(|s| s.var);
    for v in candidates.chain(by_blame).chain(DEFAULT_VARS) {
        if vars.len() < MAX_VARS && !vars.contains(&v) {
            vars.push(v);
        }
    }
    vars
}

fn draw_var(
    area: &Area,
    s: &FlightSeries,
    var: Var,
    injected: &[ShadedSpan],
    x: Range<f64>,
) -> Result<()> {
    let col = s.column(var);
    let y = padded_range(
        col.iter()
            .zip(&s.valid)
            .filter(|(_, ok)| **ok)
            .map(|(v, _)| *v as f64),
    )
    .unwrap_or(-1.0..1.0);
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .margin_right(20)
        .x_label_area_size(22)
        .y_label_area_size(Y_LABELS_W)
        .build_cartesian_2d(x.clone(), y.clone())?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK)
        .x_labels(10)
        .y_labels(4)
        .x_label_formatter(&tick_label(x.end - x.start))
        .y_label_formatter(&tick_label(y.end - y.start))
        .y_desc(format!("{} [{}]", var.name(), pretty_unit(var.info().unit)))
        .label_style(text(13).color(&INK))
        .axis_desc_style(text(14).color(&INK))
        .draw()?;
    shading::gaps_behind(&mut chart, s, &x, &y)?;
    shading::faults(
        &mut chart,
        injected.iter().filter(|f| f.applies_to(var)),
        &x,
        &y,
        true,
    )?;
    for run in runs(&s.valid, true) {
        let pts: Vec<(f64, f64)> = run.map(|i| (s.time_of(i), col[i] as f64)).collect();
        thick_line(&mut chart, &pts, SIGNAL)?;
    }
    shading::gaps_rug(&mut chart, s, &x, &y)?;
    Ok(())
}

fn draw_band(
    root: &Area,
    area: &Area,
    segments: &[Segment],
    injected: &[ShadedSpan],
    x: Range<f64>,
) -> Result<()> {
    let y = 0.0..N_CLASSES as f64;
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .margin_right(20)
        .caption(
            "diagnosed class (shaded: injected fault)",
            text(16).color(&INK),
        )
        .x_label_area_size(22)
        .y_label_area_size(Y_LABELS_W)
        .build_cartesian_2d(x.clone(), y.clone())?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK)
        .x_labels(10)
        .x_label_formatter(&tick_label(x.end - x.start))
        .label_style(text(13).color(&INK))
        .draw()?;
    shading::faults(&mut chart, injected, &x, &y, false)?;
    // Healthy on top, then the faults in class order.
    let row = |c: FaultClass| (N_CLASSES - 1 - c.index()) as f64;
    for c in FaultClass::ALL {
        let (px, py) = chart.backend_coord(&(x.start, row(c) + 0.5));
        root.draw(&Text::new(
            c.name(),
            (px - 10, py),
            text(15)
                .color(&class_color(c))
                .pos(Pos::new(HPos::Right, VPos::Center)),
        ))?;
    }
    for s in segments {
        let r = row(s.class);
        let (a, b) = (s.t.start.max(x.start), s.t.end.min(x.end));
        if b <= a {
            continue; // outside the flight
        }
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a, r + 0.15), (b, r + 0.85)],
            class_color(s.class).filled(),
        )))?;
        // Name the blamed variable where the bar is wide enough to hold it.
        if let (Some(v), true) = (s.var, s.class.is_fault()) {
            let (pa, _) = chart.backend_coord(&(a, r));
            let (pb, _) = chart.backend_coord(&(b, r));
            if pb - pa > 9 * v.name().len() as i32 {
                chart.draw_series(std::iter::once(Text::new(
                    v.name(),
                    ((a + b) / 2.0, r + 0.5),
                    text(13)
                        .color(&WHITE)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )))?;
            }
        }
    }
    Ok(())
}

fn draw_confidence(
    area: &Area,
    diagnoses: &[TimelineEntry],
    injected: &[ShadedSpan],
    x: Range<f64>,
) -> Result<()> {
    let y = 0.0..1.05;
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(Y_LABELS_W)
        .build_cartesian_2d(x.clone(), y.clone())?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK)
        .x_labels(10)
        .y_labels(3)
        .x_label_formatter(&tick_label(x.end - x.start))
        .x_desc("t [s] (vehicle time)")
        .y_desc("confidence")
        .label_style(text(13).color(&INK))
        .axis_desc_style(text(14).color(&INK))
        .draw()?;
    shading::faults(&mut chart, injected, &x, &y, false)?;
    let pts = diagnoses
        .iter()
        .filter(|d| d.t_s >= x.start && d.t_s <= x.end)
        .map(|d| (d.t_s, d.confidence.clamp(0.0, 1.0) as f64));
    chart.draw_series(LineSeries::new(pts, INK.stroke_width(1)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(t_s: f64, class: FaultClass, var: Option<Var>) -> TimelineEntry {
        TimelineEntry {
            t_s,
            class,
            var,
            confidence: 0.9,
        }
    }

    #[test]
    fn identical_consecutive_diagnoses_merge_into_one_segment() {
        let d = [
            entry(0.0, FaultClass::Healthy, None),
            entry(0.1, FaultClass::Healthy, None),
            entry(0.2, FaultClass::Bias, Some(Var::Roll)),
            entry(0.3, FaultClass::Bias, Some(Var::Roll)),
            entry(0.4, FaultClass::Bias, Some(Var::Pitch)),
        ];
        let s = segments(&d, 0.1, 10.0);
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].t.start, s[0].t.end), (0.0, 0.2));
        assert_eq!((s[1].class, s[1].var), (FaultClass::Bias, Some(Var::Roll)));
        assert_eq!(s[1].t.end, 0.4);
        assert!((s[2].t.end - 0.5).abs() < 1e-9, "{:?}", s[2].t);
    }

    #[test]
    fn key_variables_put_the_injected_one_first() {
        let spans = [ShadedSpan {
            var: Some(Var::Ay),
            start_s: 0.0,
            end_s: 1.0,
            label: "lock".into(),
        }];
        let d = [
            entry(0.0, FaultClass::Lock, Some(Var::Yaw)),
            entry(0.1, FaultClass::Lock, Some(Var::Ay)),
        ];
        let v = key_vars(&d, &spans);
        assert_eq!(v, vec![Var::Ay, Var::Yaw, Var::RollRate, Var::PitchRate]);
    }
}
