//! Reliability diagram: accuracy against confidence per bin, beside the
//! diagonal of a calibrated model, with the expected calibration error in
//! the title.

use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;

use super::canvas::{bold, render_png, text, thick_line};
use super::palette::{GRID, INK, TRAIN, VALIDATION};

/// Width and height of [`plot_reliability`]'s figure, pixels.
pub const RELIABILITY_SIZE: (u32, u32) = (760, 720);

/// Draws the reliability `points` — per non-empty confidence bin of `bins`
/// equal bins over [0, 1]: (mean confidence, accuracy, windows) — with the
/// expected calibration error `ece` in the title, to `path` (PNG); `what`
/// names the model and windows.
pub fn plot_reliability(
    points: &[(f64, f64, usize)],
    bins: usize,
    ece: f64,
    what: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    if points.is_empty() || bins == 0 {
        bail!("no windows to draw a reliability diagram of");
    }
    let title = format!("Reliability, {what}: ECE {ece:.3}");
    render_png(path.as_ref(), RELIABILITY_SIZE, |root| {
        let (head, body) = root.split_vertically(46);
        head.titled(&title, bold(20).color(&INK))?;
        let mut chart = ChartBuilder::on(&body)
            .margin(16)
            .margin_right(28)
            .x_label_area_size(52)
            .y_label_area_size(64)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(GRID)
            .axis_style(INK)
            .x_desc("confidence (top class probability)")
            .y_desc("accuracy")
            .label_style(text(14).color(&INK))
            .axis_desc_style(text(15).color(&INK))
            .draw()?;
        thick_line(&mut chart, &[(0.0, 0.0), (1.0, 1.0)], VALIDATION)?;
        let width = 1.0 / bins as f64;
        let total: f64 = points.iter().map(|p| p.2 as f64).sum();
        for (conf, acc, n) in points {
            let bin = ((conf * bins as f64) as usize).min(bins - 1) as f64 * width;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(bin + 0.1 * width, 0.0), (bin + 0.9 * width, *acc)],
                TRAIN.mix(0.35 + 0.65 * (*n as f64 / total).sqrt()).filled(),
            )))?;
        }
        let line: Vec<(f64, f64)> = points.iter().map(|(c, a, _)| (*c, *a)).collect();
        thick_line(&mut chart, &line, TRAIN)?;
        chart.draw_series(line.iter().map(|p| Circle::new(*p, 4, TRAIN.filled())))?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_png_and_refuses_an_empty_tally() {
        let dir = std::env::temp_dir().join(format!("uavdiag-rel-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.png");
        assert!(plot_reliability(&[], 10, 0.0, "x", &path).is_err());
        let points = [(0.55, 0.5, 10), (0.75, 0.7, 20), (0.95, 0.9, 30)];
        plot_reliability(&points, 10, 0.05, "test", &path).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), RELIABILITY_SIZE);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
