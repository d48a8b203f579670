//! A confusion matrix as a heat map: counts and row-normalised percentages.

use std::path::Path;

use anyhow::{bail, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::canvas::{bold, render_png, text};
use super::palette::{blues, INK};

const TITLE_H: i32 = 64;
const ROW_LABEL_W: i32 = 190;
const TOTALS_W: i32 = 100;

fn cell_px(n: usize) -> i32 {
    if n <= 8 {
        112
    } else {
        64
    }
}

/// Room under the matrix for the column labels (upright when cells are
/// wide, turned when they are not) and the axis title.
fn bottom_px(n: usize) -> i32 {
    if n <= 8 {
        80
    } else {
        150
    }
}

/// Width and height of [`plot_confusion`]'s figure for `n` classes, pixels.
pub fn confusion_size(n: usize) -> (u32, u32) {
    let m = n as i32 * cell_px(n);
    let w = ROW_LABEL_W + m + TOTALS_W;
    let h = TITLE_H + m + bottom_px(n);
    (w.max(520) as u32, h as u32)
}

/// Draw `matrix` (rows: true class, columns: predicted; `matrix[i][j]` counts
/// samples of class `i` predicted as `j`) to `path` (PNG). Each cell shows
/// its count and its share of the row; colour follows the share, so a good
/// classifier is a dark diagonal whatever the class sizes.
pub fn plot_confusion<R: AsRef<[u64]>>(
    matrix: &[R],
    labels: &[&str],
    title: &str,
    path: impl AsRef<Path>,
) -> Result<()> {
    let n = labels.len();
    if n == 0 {
        bail!("confusion matrix needs at least one label");
    }
    if matrix.len() != n {
        bail!("confusion matrix has {} rows for {n} labels", matrix.len());
    }
    for (i, row) in matrix.iter().enumerate() {
        if row.as_ref().len() != n {
            bail!(
                "confusion matrix row {i} ('{}') has {} columns for {n} labels",
                labels[i],
                row.as_ref().len()
            );
        }
    }
    let rows: Vec<&[u64]> = matrix.iter().map(|r| r.as_ref()).collect();
    let total: u64 = rows.iter().flat_map(|r| r.iter()).sum();
    let correct: u64 = (0..n).map(|i| rows[i][i]).sum();
    let heading = if total > 0 {
        format!(
            "{title} — accuracy {:.2} % (n = {total})",
            100.0 * correct as f64 / total as f64
        )
    } else {
        format!("{title} — no samples")
    };

    let size = confusion_size(n);
    let cell = cell_px(n);
    let wide = n <= 8;
    render_png(path.as_ref(), size, |root| {
        let centre = Pos::new(HPos::Center, VPos::Center);
        root.draw(&Text::new(
            heading.clone(),
            (size.0 as i32 / 2, TITLE_H / 2 - 4),
            bold(if wide { 21 } else { 19 }).color(&INK).pos(centre),
        ))?;
        let (x0, y0) = (ROW_LABEL_W, TITLE_H);
        let m = n as i32 * cell;
        let (count_font, share_font) = if wide { (19, 15) } else { (14, 11) };

        for (i, row) in rows.iter().enumerate() {
            let row_total: u64 = row.iter().sum();
            for (j, &count) in row.iter().enumerate() {
                let share = (row_total > 0).then(|| count as f64 / row_total as f64);
                let (x, y) = (x0 + j as i32 * cell, y0 + i as i32 * cell);
                let fill = blues(share.unwrap_or(0.0));
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell, y + cell)],
                    fill.filled(),
                ))?;
                let ink = if share.unwrap_or(0.0) > 0.5 {
                    WHITE
                } else {
                    INK
                };
                let (cx, cy) = (x + cell / 2, y + cell / 2);
                let gap = if wide { 12 } else { 8 };
                root.draw(&Text::new(
                    count.to_string(),
                    (cx, cy - gap),
                    bold(count_font).color(&ink).pos(centre),
                ))?;
                // A zero cell needs no "0.0 %": less ink, faster reading.
                let share_text = match share {
                    None => Some("–".to_string()),
                    Some(_) if count == 0 => None,
                    Some(s) => Some(format!("{:.1} %", 100.0 * s)),
                };
                if let Some(t) = share_text {
                    root.draw(&Text::new(
                        t,
                        (cx, cy + gap),
                        text(share_font).color(&ink).pos(centre),
                    ))?;
                }
            }
            // Row label on the left, row total on the right.
            let cy = y0 + i as i32 * cell + cell / 2;
            root.draw(&Text::new(
                labels[i].to_string(),
                (x0 - 10, cy),
                text(16)
                    .color(&INK)
                    .pos(Pos::new(HPos::Right, VPos::Center)),
            ))?;
            root.draw(&Text::new(
                format!("n={row_total}"),
                (x0 + m + 10, cy),
                text(14).color(&INK).pos(Pos::new(HPos::Left, VPos::Center)),
            ))?;
        }
        // Thin white lines between cells, and a frame.
        for k in 1..n as i32 {
            let p = k * cell;
            root.draw(&PathElement::new([(x0 + p, y0), (x0 + p, y0 + m)], WHITE))?;
            root.draw(&PathElement::new([(x0, y0 + p), (x0 + m, y0 + p)], WHITE))?;
        }
        root.draw(&Rectangle::new(
            [(x0, y0), (x0 + m, y0 + m)],
            INK.stroke_width(1),
        ))?;

        for (j, label) in labels.iter().enumerate() {
            let cx = x0 + j as i32 * cell + cell / 2;
            let style = if wide {
                text(16).color(&INK).pos(Pos::new(HPos::Center, VPos::Top))
            } else {
                text(15)
                    .transform(FontTransform::Rotate270)
                    .color(&INK)
                    .pos(Pos::new(HPos::Right, VPos::Center))
            };
            root.draw(&Text::new(label.to_string(), (cx, y0 + m + 8), style))?;
        }
        root.draw(&Text::new(
            "predicted",
            (x0 + m / 2, y0 + m + bottom_px(n) - 22),
            text(17).color(&INK).pos(centre),
        ))?;
        root.draw(&Text::new(
            "true",
            (24, y0 + m / 2),
            text(17)
                .transform(FontTransform::Rotate270)
                .color(&INK)
                .pos(centre),
        ))?;
        Ok(())
    })
}
