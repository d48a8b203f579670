//! plot_training_curves: loss and accuracy, train and validation.

mod common;

use common::plot::{out_dir, Png};
use uavdiag::plot::palette::{TRAIN, VALIDATION};
use uavdiag::plot::{plot_training_curves, EpochStats, CURVES_SIZE};

/// 50 epochs that learn like the paper's Figure 12: fast at first, then flat.
fn history() -> Vec<EpochStats> {
    (1..=50)
        .map(|e| {
            let k = (-(e as f32) / 6.0).exp();
            EpochStats {
                epoch: e,
                train_loss: 1.8 * k + 0.05,
                train_acc: 1.0 - 0.83 * k,
                val_loss: 1.8 * k + 0.12 + 0.03 * ((e as f32) * 1.3).sin(),
                val_acc: 0.95 - 0.78 * k + 0.01 * ((e as f32) * 0.7).sin(),
            }
        })
        .collect()
}

#[test]
fn both_curves_are_drawn_in_their_colours() {
    let dir = out_dir("curves");
    let path = dir.join("curves.png");
    plot_training_curves(&history(), &path).unwrap();
    let png = Png::read(&path);
    assert_eq!((png.width, png.height), CURVES_SIZE);
    assert!(png.distinct_colours() > 50, "{}", png.distinct_colours());
    let train = png.count([TRAIN.0, TRAIN.1, TRAIN.2], 0);
    let val = png.count([VALIDATION.0, VALIDATION.1, VALIDATION.2], 0);
    assert!(
        train > 2_000 && val > 2_000,
        "train {train}, validation {val} pixels"
    );
    // Each curve on both panels: some of its pixels left of the middle, some right.
    for c in [TRAIN, VALIDATION] {
        let at = png.find([c.0, c.1, c.2], 0);
        let mid = CURVES_SIZE.0 / 2;
        assert!(at.iter().filter(|p| p.0 < mid).count() > 500);
        assert!(at.iter().filter(|p| p.0 > mid).count() > 500);
    }
}

#[test]
fn missing_validation_and_one_epoch_still_plot() {
    let dir = out_dir("curves_partial");
    let mut h = history();
    for e in &mut h {
        e.val_loss = f32::NAN;
        e.val_acc = f32::NAN;
    }
    let path = dir.join("train_only.png");
    plot_training_curves(&h, &path).unwrap();
    let png = Png::read(&path);
    assert!(png.count([TRAIN.0, TRAIN.1, TRAIN.2], 0) > 2_000);
    // Only the legend keeps... nothing: an absent curve has no legend entry.
    assert_eq!(png.count([VALIDATION.0, VALIDATION.1, VALIDATION.2], 0), 0);

    let path = dir.join("one.png");
    plot_training_curves(&h[..1], &path).unwrap();
    assert_eq!(
        (Png::read(&path).width, Png::read(&path).height),
        CURVES_SIZE
    );
}

#[test]
fn bad_histories_are_refused() {
    let dir = out_dir("curves_errors");
    let path = dir.join("x.png");
    assert!(plot_training_curves(&[], &path)
        .unwrap_err()
        .to_string()
        .contains("no epochs"));
    let mut h = history();
    h.swap(3, 4);
    let e = plot_training_curves(&h, &path).unwrap_err();
    assert!(e.to_string().contains("epoch 4 follows epoch 5"), "{e}");
    let nan = EpochStats {
        epoch: 1,
        train_loss: f32::NAN,
        train_acc: f32::NAN,
        val_loss: f32::NAN,
        val_acc: f32::NAN,
    };
    assert!(plot_training_curves(&[nan], &path).is_err());
    assert!(!path.exists());
}
