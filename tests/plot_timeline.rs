//! plot_timeline: key variables, the diagnosed class band, the confidence.

mod common;

use common::plot::{flight, out_dir, over_white, with_bias, Png};
use uavdiag::classes::FaultClass;
use uavdiag::plot::palette::{class_color, FAULT_SHADE};
use uavdiag::plot::{plot_timeline, ShadedSpan, TimelineEntry, TIMELINE_SIZE};
use uavdiag::variables::Var;

fn rgb(c: plotters::style::RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

/// A diagnosis per tick from t = 130 s: healthy, then bias on roll_rate a
/// second after the injection at 150 s, back to healthy two seconds after
/// it ends at 160 s, with a one-second false lock alarm at 170 s.
fn diagnoses() -> Vec<TimelineEntry> {
    (100..600)
        .map(|i| {
            let t = 120.0 + i as f64 / 10.0;
            let (class, var, confidence) = if (151.0..162.0).contains(&t) {
                (
                    FaultClass::Bias,
                    Some(Var::RollRate),
                    0.8 + 0.1 * ((t - 151.0) / 11.0) as f32,
                )
            } else if (170.0..171.0).contains(&t) {
                (FaultClass::Lock, Some(Var::Az), 0.55)
            } else {
                (FaultClass::Healthy, None, 0.97)
            };
            TimelineEntry {
                t_s: t,
                class,
                var,
                confidence,
            }
        })
        .collect()
}

fn injected() -> Vec<ShadedSpan> {
    vec![ShadedSpan {
        var: Some(Var::RollRate),
        start_s: 150.0,
        end_s: 160.0,
        label: "bias +std".into(),
    }]
}

#[test]
fn the_band_shows_each_diagnosed_class_in_its_colour() {
    let dir = out_dir("timeline");
    let f = with_bias(&flight(), Var::RollRate, 300..400);
    let path = dir.join("timeline.png");
    plot_timeline(&f, &diagnoses(), &injected(), &path).unwrap();
    let png = Png::read(&path);
    assert_eq!((png.width, png.height), TIMELINE_SIZE);
    assert!(png.distinct_colours() > 100);

    let healthy = png.count(rgb(class_color(FaultClass::Healthy)), 0);
    let bias = png.count(rgb(class_color(FaultClass::Bias)), 0);
    let lock = png.count(rgb(class_color(FaultClass::Lock)), 0);
    let drift = png.count(rgb(class_color(FaultClass::Drift)), 0);
    // Healthy holds ~39 s, bias 11 s, lock 1 s, drift never (only its
    // row label is drawn in its colour).
    assert!(healthy > 3 * bias, "healthy {healthy}, bias {bias}");
    assert!(bias > 5 * lock, "bias {bias}, lock {lock}");
    assert!(lock > 300, "lock {lock}");
    assert!(drift < lock / 2, "drift {drift}, lock {lock}");

    // The injected span is shaded down the whole figure, at 150..160 s.
    let shade = png.find(
        over_white((FAULT_SHADE.0, FAULT_SHADE.1, FAULT_SHADE.2), 0.55),
        2,
    );
    assert!(shade.len() > 20_000, "{} shaded pixels", shade.len());
    let ys: Vec<u32> = shade.iter().map(|p| p.1).collect();
    let span_y = ys.iter().max().unwrap() - ys.iter().min().unwrap();
    assert!(
        span_y > TIMELINE_SIZE.1 * 3 / 4,
        "shading spans {span_y} px of height"
    );
}

#[test]
fn bad_timelines_are_refused() {
    let dir = out_dir("timeline_errors");
    let f = flight();
    let path = dir.join("x.png");
    let e = plot_timeline(&f, &[], &injected(), &path).unwrap_err();
    assert!(e.to_string().contains("no diagnoses"), "{e}");
    let mut d = diagnoses();
    d.swap(10, 11);
    let e = plot_timeline(&f, &d, &injected(), &path).unwrap_err();
    assert!(e.to_string().contains("diagnosis 12"), "{e}");
    let mut d = diagnoses();
    d[3].confidence = f32::NAN;
    assert!(plot_timeline(&f, &d, &injected(), &path).is_err());
    // Diagnoses on another clock (e.g. Unix time) shade nothing: refused.
    let mut d = diagnoses();
    d.iter_mut().for_each(|e| e.t_s += 1.7e9);
    let e = plot_timeline(&f, &d, &injected(), &path).unwrap_err();
    assert!(e.to_string().contains("outside the flight"), "{e}");
    assert!(!path.exists());
}
