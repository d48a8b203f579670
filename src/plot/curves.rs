//! Training curves: loss and accuracy per epoch, training and validation
//! (the paper's Figures 12 and 13).

use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;

use super::canvas::{bold, render_png, text, thick_line, Area};
use super::palette::{GRID, INK, TRAIN, VALIDATION};
use super::scale::{padded_range, tick_label};

/// Width and height of [`plot_training_curves`]' figure, pixels.
pub const CURVES_SIZE: (u32, u32) = (1400, 560);

/// What one epoch of training measured. Accuracies are fractions (0..=1).
/// A non-finite value means "not measured" and is left out of the figure.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochStats {
    pub epoch: usize,
    pub train_loss: f32,
    pub train_acc: f32,
    pub val_loss: f32,
    pub val_acc: f32,
}

/// Draw loss (left) and accuracy in % (right) against epoch, training and
/// validation, to `path` (PNG).
pub fn plot_training_curves(history: &[EpochStats], path: impl AsRef<Path>) -> Result<()> {
    if history.is_empty() {
        bail!("no epochs to plot");
    }
    if let Some(w) = history.windows(2).find(|w| w[1].epoch <= w[0].epoch) {
        bail!(
            "epochs must increase: epoch {} follows epoch {}",
            w[1].epoch,
            w[0].epoch
        );
    }
    let pick = |f: fn(&EpochStats) -> f32, scale: f64| -> Vec<(f64, f64)> {
        history
            .iter()
            .map(|e| (e.epoch as f64, f(e) as f64 * scale))
            .filter(|(_, v)| v.is_finite())
            .collect()
    };
    let loss = [
        ("train", pick(|e| e.train_loss, 1.0)),
        ("validation", pick(|e| e.val_loss, 1.0)),
    ];
    let acc = [
        ("train", pick(|e| e.train_acc, 100.0)),
        ("validation", pick(|e| e.val_acc, 100.0)),
    ];
    if loss.iter().chain(&acc).all(|(_, pts)| pts.is_empty()) {
        bail!("no finite loss or accuracy in {} epochs", history.len());
    }
    let (first, last) = (
        history[0].epoch as f64,
        history[history.len() - 1].epoch as f64,
    );
    let x = if last > first {
        first..last
    } else {
        first - 0.5..first + 0.5
    };

    render_png(path.as_ref(), CURVES_SIZE, |root| {
        let (title, body) = root.split_vertically(46);
        title.titled(&heading(history), bold(22).color(&INK))?;
        let halves = body.split_evenly((1, 2));
        let loss_y = padded_range(loss.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)))
            .map(|r| r.start.min(0.0)..r.end)
            .unwrap_or(0.0..1.0);
        // Loss falls and accuracy rises: keep each legend off its curves' end.
        draw_panel(
            &halves[0],
            "loss",
            x.clone(),
            loss_y,
            &loss,
            SeriesLabelPosition::UpperRight,
        )?;
        draw_panel(
            &halves[1],
            "accuracy [%]",
            x.clone(),
            0.0..100.0,
            &acc,
            SeriesLabelPosition::LowerRight,
        )
    })
}

/// "Training: 50 epochs — last: train 99.3 %, validation 94.4 %".
fn heading(history: &[EpochStats]) -> String {
    let mut h = format!("Training: {} epochs", history.len());
    let last = |f: fn(&EpochStats) -> f32| {
        history
            .iter()
            .rev()
            .map(f)
            .find(|v| v.is_finite())
            .map(|v| format!("{:.1} %", 100.0 * v))
    };
    let parts: Vec<String> = [
        ("train", last(|e| e.train_acc)),
        ("validation", last(|e| e.val_acc)),
    ]
    .into_iter()
    .filter_map(|(name, v)| v.map(|v| format!("{name} {v}")))
    .collect();
    if !parts.is_empty() {
        h += &format!(" — last accuracy: {}", parts.join(", "));
    }
    h
}

fn draw_panel(
    area: &Area,
    name: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    curves: &[(&str, Vec<(f64, f64)>); 2],
    legend_at: SeriesLabelPosition,
) -> Result<()> {
    let y_fmt = tick_label(y.end - y.start);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(24)
        .caption(name, text(19).color(&INK))
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK)
        .x_desc("epoch")
        // Epochs are whole: a tick between two epochs gets no label (it
        // would round to a repeated number).
        .x_label_formatter(&|e: &f64| {
            if (e - e.round()).abs() < 1e-6 {
                format!("{e:.0}")
            } else {
                String::new()
            }
        })
        .y_label_formatter(&y_fmt)
        .label_style(text(14).color(&INK))
        .axis_desc_style(text(15).color(&INK))
        .draw()?;
    for ((label, pts), color) in curves.iter().zip([TRAIN, VALIDATION]) {
        if pts.is_empty() {
            continue;
        }
        thick_line(&mut chart, pts, color)?;
        // An empty series, to carry the legend entry.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), u32>>())?
            .label(*label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 1), (x + 24, y + 1)], color.filled()));
        // Markers while they stay apart; a long run reads better as a line.
        if pts.len() <= 60 {
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color.filled())))?;
        }
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .background_style(WHITE.mix(0.85))
        .border_style(INK)
        .label_font(text(15).color(&INK))
        .draw()?;
    Ok(())
}
