//! A whole flight: the 16 variables in small panels, injected faults shaded,
//! telemetry gaps shown (the paper's Figure 10, for every variable).

use std::ops::Range;
use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;

use super::canvas::{bold, pretty_unit, render_png, text, thick_line, Area, Chart};
use super::input::{check_series, check_spans, display_source};
use super::palette::{FAULT_SHADE, GAP_MARK, GAP_SHADE, GRID, INK, SIGNAL, TRUTH};
use super::scale::{padded_range, runs, tick_label, time_range};
use super::shading::{self, FAULT_ALPHA};
use super::span::ShadedSpan;
use crate::series::FlightSeries;
use crate::variables::Var;

/// Width and height of [`plot_flight`]'s figure, pixels.
pub const FLIGHT_SIZE: (u32, u32) = (1800, 1300);
const TITLE_H: u32 = 50;

/// Draw `series` to `path` (PNG): one panel per variable, a row per kind of
/// quantity (PWM; angles; rates; angular accelerations; specific force) with
/// the roll/pitch/yaw (x/y/z) axes in columns, and a side panel that says what
/// is shown. `faults` are shaded on their variable's panel (every panel when
/// `var` is `None`); invalid ticks are grey and break the line. With `truth`
/// (the same flight without the fault), the faulted panels show it under the
/// signal, as Figure 10 compares injected data with the ground truth.
pub fn plot_flight(
    series: &FlightSeries,
    faults: &[ShadedSpan],
    truth: Option<&FlightSeries>,
    path: impl AsRef<Path>,
) -> Result<()> {
    check_series(series, "flight")?;
    if let Some(t) = truth {
        check_series(t, "ground truth")?;
        check_same_ticks(series, t)?;
    }
    let tick = 1.0 / series.rate_hz;
    let t_last = series.time_of(series.len() - 1);
    check_spans(faults, series.t0_s - tick / 2.0, t_last + tick / 2.0)?;
    let x = time_range(series.t0_s, t_last, tick);

    render_png(path.as_ref(), FLIGHT_SIZE, |root| {
        let (title, body) = root.split_vertically(TITLE_H);
        title.titled(
            &format!("Flight: {}", display_source(series)),
            bold(24).color(&INK),
        )?;
        let (w, h) = body.dim_in_pixel();
        let (pwm_row, rest) = body.split_vertically(h / 5);
        let (grid, info) = rest.split_horizontally(w * 3 / 4);
        let cells: Vec<Area> = pwm_row
            .split_evenly((1, 4))
            .into_iter()
            .chain(grid.split_evenly((4, 3)))
            .collect();
        // Row-major over the rows above is node order: c1..c4, then
        // roll, pitch, yaw, roll_rate, ... az.
        for (cell, var) in cells.iter().zip(Var::ALL) {
            let spans: Vec<&ShadedSpan> = faults.iter().filter(|f| f.applies_to(var)).collect();
            let under = truth.filter(|_| !spans.is_empty());
            let bottom_row = matches!(var, Var::Ax | Var::Ay | Var::Az);
            draw_panel(cell, series, var, &spans, under, x.clone(), bottom_row)?;
        }
        draw_info(&info, series, faults, truth.is_some())
    })
}

fn check_same_ticks(a: &FlightSeries, b: &FlightSeries) -> Result<()> {
    let tick = 1.0 / a.rate_hz;
    if a.len() != b.len() || a.rate_hz != b.rate_hz || (a.t0_s - b.t0_s).abs() > tick / 2.0 {
        bail!(
            "ground truth '{}' ({} ticks at {} Hz from {} s) is not on the flight's ticks ({} at {} Hz from {} s)",
            b.source, b.len(), b.rate_hz, b.t0_s, a.len(), a.rate_hz, a.t0_s
        );
    }
    Ok(())
}

fn draw_panel(
    area: &Area,
    series: &FlightSeries,
    var: Var,
    spans: &[&ShadedSpan],
    truth: Option<&FlightSeries>,
    x: Range<f64>,
    x_desc: bool,
) -> Result<()> {
    let info = var.info();
    let signal = series.column(var);
    let truth_col = truth.map(|t| t.column(var));
    let valid_values = |col: &[f32], valid: &[bool]| -> Vec<f64> {
        col.iter()
            .zip(valid)
            .filter(|(_, ok)| **ok)
            .map(|(v, _)| *v as f64)
            .collect()
    };
    let mut values = valid_values(&signal, &series.valid);
    if let (Some(t), Some(col)) = (truth, &truth_col) {
        values.extend(valid_values(col, &t.valid));
    }
    let y = padded_range(values).unwrap_or(-1.0..1.0);

    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .margin_right(14)
        .caption(
            format!("{} [{}]", info.name, pretty_unit(info.unit)),
            text(17).color(&INK),
        )
        .x_label_area_size(if x_desc { 40 } else { 24 })
        .y_label_area_size(64)
        .build_cartesian_2d(x.clone(), y.clone())?;
    let (x_fmt, y_fmt) = (tick_label(x.end - x.start), tick_label(y.end - y.start));
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK)
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(text(13).color(&INK));
    if x_desc {
        mesh.x_desc("t [s]").axis_desc_style(text(14).color(&INK));
    }
    mesh.draw()?;

    // Shading first, lines over it, gap marks over the lines.
    shading::gaps_behind(&mut chart, series, &x, &y)?;
    shading::faults(&mut chart, spans.iter().copied(), &x, &y, true)?;
    if let (Some(t), Some(col)) = (truth, &truth_col) {
        draw_line(&mut chart, t, col, TRUTH, false)?;
    }
    draw_line(&mut chart, series, &signal, SIGNAL, true)?;
    shading::gaps_rug(&mut chart, series, &x, &y)?;
    if series.valid.iter().all(|ok| !ok) {
        chart.draw_series(std::iter::once(Text::new(
            "no valid tick",
            (x.start, (y.start + y.end) / 2.0),
            text(15).color(&INK),
        )))?;
    }
    Ok(())
}

/// One line per run of valid ticks (a gap breaks it); a lone valid tick
/// between gaps is a dot.
fn draw_line(
    chart: &mut Chart,
    s: &FlightSeries,
    col: &[f32],
    color: RGBColor,
    thick: bool,
) -> Result<()> {
    for run in runs(&s.valid, true) {
        let pts: Vec<(f64, f64)> = run.map(|i| (s.time_of(i), col[i] as f64)).collect();
        if pts.len() == 1 {
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 2, color.filled())))?;
        } else if thick {
            thick_line(chart, &pts, color)?;
        } else {
            chart.draw_series(LineSeries::new(pts, color.stroke_width(1)))?;
        }
    }
    Ok(())
}

/// The side panel: what the figure shows and how to read it.
fn draw_info(area: &Area, s: &FlightSeries, faults: &[ShadedSpan], has_truth: bool) -> Result<()> {
    let area = area.margin(30, 10, 24, 10);
    let n = s.len();
    let n_valid = s.valid.iter().filter(|ok| **ok).count();
    let gaps = runs(&s.valid, false).len();
    let lines = [
        format!("{} ticks at {} Hz", n, s.rate_hz),
        format!(
            "t = {:.1} .. {:.1} s ({:.1} s)",
            s.t0_s,
            s.time_of(n - 1),
            s.duration_s()
        ),
        "vehicle time, s since boot".to_string(),
        format!(
            "valid: {n_valid} of {n} ({:.1} %)",
            100.0 * n_valid as f64 / n as f64
        ),
        format!("gaps: {gaps}"),
    ];
    let mut y = 0i32;
    area.draw(&Text::new(
        "About this flight",
        (0, y),
        bold(17).color(&INK),
    ))?;
    y += 30;
    for l in &lines {
        area.draw(&Text::new(l.clone(), (0, y), text(15).color(&INK)))?;
        y += 24;
    }

    y += 16;
    area.draw(&Text::new("Legend", (0, y), bold(17).color(&INK)))?;
    y += 30;
    let swatch = |y: i32, label: &str, draw: &dyn Fn(i32) -> Result<()>| -> Result<()> {
        draw(y)?;
        area.draw(&Text::new(label.to_string(), (48, y), text(15).color(&INK)))?;
        Ok(())
    };
    swatch(y, "signal", &|y| {
        area.draw(&Rectangle::new([(0, y + 7), (36, y + 9)], SIGNAL.filled()))?;
        Ok(())
    })?;
    y += 24;
    if has_truth {
        swatch(y, "ground truth (faulted panels)", &|y| {
            area.draw(&PathElement::new(
                [(0, y + 8), (36, y + 8)],
                TRUTH.stroke_width(1),
            ))?;
            Ok(())
        })?;
        y += 24;
    }
    // Only what the figure shows.
    if !faults.is_empty() {
        swatch(y, "injected fault", &|y| {
            area.draw(&Rectangle::new(
                [(0, y), (36, y + 16)],
                FAULT_SHADE.mix(FAULT_ALPHA).filled(),
            ))?;
            Ok(())
        })?;
        y += 24;
    }
    if gaps > 0 {
        swatch(y, "invalid tick (gap)", &|y| {
            area.draw(&Rectangle::new([(0, y), (36, y + 16)], GAP_SHADE.filled()))?;
            area.draw(&Rectangle::new(
                [(0, y + 13), (36, y + 16)],
                GAP_MARK.filled(),
            ))?;
            Ok(())
        })?;
        y += 24;
    }

    if !faults.is_empty() {
        y += 16;
        area.draw(&Text::new("Injected faults", (0, y), bold(17).color(&INK)))?;
        y += 30;
        for f in faults.iter().take(12) {
            let on = f.var.map_or("all", |v| v.name());
            let l = format!("{} on {on}: {:.1}..{:.1} s", f.label, f.start_s, f.end_s);
            area.draw(&Text::new(l, (0, y), text(14).color(&INK)))?;
            y += 22;
        }
        if faults.len() > 12 {
            area.draw(&Text::new(
                format!("... and {} more", faults.len() - 12),
                (0, y),
                text(14).color(&INK),
            ))?;
        }
    }
    Ok(())
}
