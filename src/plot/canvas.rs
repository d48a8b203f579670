//! Where every figure is drawn: an RGB buffer with the embedded font
//! registered, written out as PNG.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// The font family every figure uses; registered from the `dejavu` crate,
/// because a fresh machine has no system fonts and no fontconfig.
pub const FONT: &str = "sans-serif";

pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Register DejaVu Sans (regular and bold) with plotters, once per process.
fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "embedded DejaVu Sans is not a valid font".to_string())?;
            register_font(FONT, FontStyle::Bold, dejavu::sans::bold())
                .map_err(|_| "embedded DejaVu Sans Bold is not a valid font".to_string())
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// Draw a `size` (width, height) figure on a white background with `draw`
/// and write it to `path` as PNG, whatever the path's extension says.
pub fn render_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> Result<()>,
) -> Result<()> {
    ensure_font()?;
    let (w, h) = size;
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    image::save_buffer_with_format(
        path,
        &buf,
        w,
        h,
        image::ColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("writing {}", path.display()))
}

/// Text in the embedded font, `size` pixels.
pub fn text(size: u32) -> TextStyle<'static> {
    (FONT, f64::from(size)).into_font().into()
}

/// Bold text in the embedded font.
pub fn bold(size: u32) -> TextStyle<'static> {
    (FONT, f64::from(size), FontStyle::Bold).into_font().into()
}

/// A unit as a reader expects it (`us` → `µs`, `^2` → `²`).
pub fn pretty_unit(unit: &str) -> String {
    unit.replace("us", "µs").replace("^2", "²")
}

/// The one kind of chart every figure draws: f64 × f64 on the bitmap.
pub type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A 2-pixel line through `pts` (data coordinates), drawn as three 1-pixel
/// paths a pixel apart: plotters widens thicker strokes into polygons whose
/// joins shoot far out of the panel at sharp turns (a spike in the data).
pub fn thick_line(chart: &mut Chart, pts: &[(f64, f64)], color: RGBColor) -> Result<()> {
    let Some(&first) = pts.first() else {
        return Ok(());
    };
    let origin = chart.backend_coord(&first);
    let mut px: Vec<(i32, i32)> = pts
        .iter()
        .map(|p| {
            let q = chart.backend_coord(p);
            (q.0 - origin.0, q.1 - origin.1)
        })
        .collect();
    px.dedup();
    for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
        let shifted: Vec<(i32, i32)> = px.iter().map(|(x, y)| (x + dx, y + dy)).collect();
        chart
            .plotting_area()
            .draw(&(EmptyElement::at(first) + PathElement::new(shifted, color.stroke_width(1))))?;
    }
    Ok(())
}
