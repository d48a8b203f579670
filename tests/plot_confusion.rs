//! plot_confusion: a heat map whose cell colours follow the row shares.

mod common;

use common::plot::{out_dir, Png};
use uavdiag::classes;
use uavdiag::plot::palette::blues;
use uavdiag::plot::{confusion_size, plot_confusion};
use uavdiag::variables;

/// A 6-class result like the paper's: mostly right, drift and lock confused.
const SIX: [[u64; 6]; 6] = [
    [90, 2, 3, 3, 1, 1],
    [0, 100, 0, 0, 0, 0],
    [4, 0, 88, 4, 2, 2],
    [2, 0, 6, 80, 10, 2],
    [1, 0, 2, 12, 85, 0],
    [3, 0, 2, 1, 0, 94],
];

#[test]
fn cells_are_coloured_by_their_share_of_the_row() {
    let dir = out_dir("confusion");
    let path = dir.join("classes.png");
    let labels = classes::names();
    plot_confusion(&SIX, &labels, "STDGCN, test set", &path).unwrap();
    let png = Png::read(&path);
    assert_eq!((png.width, png.height), confusion_size(6));
    assert!(png.distinct_colours() > 30);
    // Damage is always right: its diagonal cell is the darkest blue, and
    // the only one (no other row has a 100 % cell).
    let full = blues(1.0);
    let n_full = png.count([full.0, full.1, full.2], 0);
    assert!(n_full > 80 * 80, "darkest cell: {n_full} pixels");
    assert!(n_full < 2 * 112 * 112, "darkest cell: {n_full} pixels");
    // The drift row's 80 % diagonal has its own shade.
    let drift = blues(0.8);
    assert!(png.count([drift.0, drift.1, drift.2], 0) > 80 * 80);
    // An empty cell is (almost) white.
    let empty = blues(0.0);
    assert!(png.count([empty.0, empty.1, empty.2], 0) > 5 * 80 * 80);
}

#[test]
fn sixteen_variables_as_vectors_fit_too() {
    let dir = out_dir("confusion16");
    let n = variables::N_VARS;
    let m: Vec<Vec<u64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| if i == j { 40 } else { (i + j) as u64 % 3 })
                .collect()
        })
        .collect();
    let path = dir.join("variables.png");
    plot_confusion(&m, &variables::names(), "faulty variable", &path).unwrap();
    let png = Png::read(&path);
    assert_eq!((png.width, png.height), confusion_size(n));
    assert!(png.width >= 16 * 60 && png.height >= 16 * 60);
}

#[test]
fn malformed_matrices_are_refused() {
    let dir = out_dir("confusion_errors");
    let path = dir.join("x.png");
    let e = plot_confusion(&SIX[..5], &classes::names(), "t", &path).unwrap_err();
    assert!(e.to_string().contains("5 rows for 6 labels"), "{e}");
    let ragged: Vec<Vec<u64>> = vec![vec![1, 2], vec![3]];
    let e = plot_confusion(&ragged, &["a", "b"], "t", &path).unwrap_err();
    assert!(e.to_string().contains("row 1 ('b') has 1 columns"), "{e}");
    assert!(plot_confusion(&Vec::<Vec<u64>>::new(), &[], "t", &path).is_err());
    assert!(!path.exists());
    // All zero is a valid (if sad) matrix.
    plot_confusion(&[[0u64; 2]; 2], &["a", "b"], "nothing yet", &path).unwrap();
}
