//! plot_flight: a PNG of the right size, with the fault shaded where it was
//! injected, gaps shown and the ground truth under the faulted panel.

mod common;

use common::plot::{flight, out_dir, over_white, with_bias, Png};
use uavdiag::plot::palette::{FAULT_SHADE, GAP_MARK, GAP_SHADE, TRUTH};
use uavdiag::plot::{plot_flight, ShadedSpan, FLIGHT_SIZE};
use uavdiag::series::FlightSeries;
use uavdiag::variables::Var;

fn rgb(c: plotters::style::RGBColor) -> (u8, u8, u8) {
    (c.0, c.1, c.2)
}

fn span(var: Option<Var>) -> ShadedSpan {
    ShadedSpan {
        var,
        start_s: 150.0,
        end_s: 160.0,
        label: "bias +std".into(),
    }
}

#[test]
fn a_flight_figure_shows_the_fault_on_its_panel_and_the_gap() {
    let dir = out_dir("flight");
    let healthy = flight();
    let faulty = with_bias(&healthy, Var::RollRate, 300..400);
    let path = dir.join("flight.png");
    plot_flight(&faulty, &[span(Some(Var::RollRate))], Some(&healthy), &path).unwrap();
    let png = Png::read(&path);
    assert_eq!((png.width, png.height), FLIGHT_SIZE);
    assert!(
        png.distinct_colours() > 200,
        "{} colours",
        png.distinct_colours()
    );

    let shade = over_white(rgb(FAULT_SHADE), 0.55);
    let on_one = png.count(shade, 2);
    assert!(on_one > 5_000, "fault shading: {on_one} pixels");
    // The gap is grey on every panel.
    let gap = png.count([GAP_SHADE.0, GAP_SHADE.1, GAP_SHADE.2], 0);
    assert!(gap > 16 * 400, "gap shading: {gap} pixels");

    // Same figure without fault, gap or truth: none of those colours.
    let mut clean = healthy.clone();
    clean.valid.iter_mut().for_each(|v| *v = true);
    let plain = dir.join("plain.png");
    plot_flight(&clean, &[], None, &plain).unwrap();
    let p = Png::read(&plain);
    assert_eq!(p.count(shade, 2), 0);
    assert!(p.count([GAP_SHADE.0, GAP_SHADE.1, GAP_SHADE.2], 0) < gap / 20);
    let truth = [TRUTH.0, TRUTH.1, TRUTH.2];
    assert!(
        png.count(truth, 0) > p.count(truth, 0) + 200,
        "ground truth line: {} vs {} pixels",
        png.count(truth, 0),
        p.count(truth, 0)
    );

    // A fault on all variables shades every panel: many times the area.
    let all = dir.join("all.png");
    plot_flight(&faulty, &[span(None)], None, &all).unwrap();
    let on_all = Png::read(&all).count(shade, 2);
    assert!(on_all > 12 * on_one, "{on_all} vs {on_one}");
}

#[test]
fn the_shading_lands_on_the_faulted_variables_row() {
    let dir = out_dir("flight_rows");
    let f = flight();
    let shade = over_white(rgb(FAULT_SHADE), 0.55);
    let h = FLIGHT_SIZE.1;
    // PWM is the top row, specific force the bottom one.
    for (var, rows) in [(Var::C1, 0..h / 4), (Var::Az, h * 3 / 4..h)] {
        let path = dir.join(format!("{var}.png"));
        plot_flight(&f, &[span(Some(var))], None, &path).unwrap();
        // Left of the side panel (whose legend has a swatch of the shade).
        let at: Vec<(u32, u32)> = Png::read(&path)
            .find(shade, 2)
            .into_iter()
            .filter(|(x, _)| *x < FLIGHT_SIZE.0 * 3 / 4)
            .collect();
        assert!(at.len() > 5_000, "{var}: {} pixels", at.len());
        assert!(
            at.iter().all(|(_, y)| rows.contains(y)),
            "{var} shaded outside its row"
        );
        // And inside the span's share of the time axis: 150..160 s of 120..180 s.
        let xs: Vec<u32> = at.iter().map(|p| p.0).collect();
        let width = xs.iter().max().unwrap() - xs.iter().min().unwrap();
        assert!((50..120).contains(&width), "{var}: shaded {width} px wide");
    }
}

#[test]
fn a_gap_narrower_than_a_pixel_still_shows() {
    let dir = out_dir("flight_long");
    // 1000 s at 10 Hz with one invalid tick: 0.1 s is 0.04 px of a panel.
    let base = flight();
    let n = 10_000;
    let mut f = FlightSeries {
        samples: (0..n).map(|i| base.samples[i % base.len()]).collect(),
        valid: vec![true; n],
        ..base
    };
    let mark = [GAP_MARK.0, GAP_MARK.1, GAP_MARK.2];
    let path = dir.join("no_gap.png");
    plot_flight(&f, &[], None, &path).unwrap();
    assert_eq!(Png::read(&path).count(mark, 0), 0);
    f.valid[5_000] = false;
    let path = dir.join("one_gap.png");
    plot_flight(&f, &[], None, &path).unwrap();
    let marks = Png::read(&path).find(mark, 0);
    // A mark on each of the 16 panels, in the middle of its time axis.
    assert!(marks.len() >= 16 * 2 * 4, "{} gap-mark pixels", marks.len());
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let dir = out_dir("flight_errors");
    let f = flight();
    let path = dir.join("x.png");
    let mut late = span(Some(Var::Roll));
    late.start_s = 500.0;
    late.end_s = 510.0;
    let e = plot_flight(&f, &[late], None, &path).unwrap_err();
    assert!(e.to_string().contains("outside the flight"), "{e}");

    let mut short = f.clone();
    short.samples.truncate(100);
    short.valid.truncate(100);
    let e = plot_flight(&f, &[], Some(&short), &path).unwrap_err();
    assert!(e.to_string().contains("not on the flight's ticks"), "{e}");

    let mut empty = f.clone();
    empty.samples.clear();
    empty.valid.clear();
    assert!(plot_flight(&empty, &[], None, &path)
        .unwrap_err()
        .to_string()
        .contains("no samples"));

    let mut ragged = f.clone();
    ragged.valid.pop();
    assert!(plot_flight(&ragged, &[], None, &path).is_err());
    assert!(!path.exists(), "nothing is written on error");

    let e = plot_flight(&f, &[], None, dir.join("no/such/dir/x.png")).unwrap_err();
    assert!(format!("{e:#}").contains("no/such/dir"), "{e:#}");
}
