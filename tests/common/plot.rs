//! Shared by the plot tests: a synthetic flight, and reading PNGs back.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use uavdiag::series::FlightSeries;
use uavdiag::variables::{Var, N_VARS};

/// A fresh directory under cargo's per-target temp dir (kept after the run,
/// so the figures can be looked at).
pub fn out_dir(test: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("plot")
        .join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create test output dir");
    d
}

/// 60 s of a hovering, gently manoeuvring quad at 10 Hz, on a vehicle clock
/// that starts at 120 s; ticks 200..215 (t = 140.0..141.5 s) are a gap.
pub fn flight() -> FlightSeries {
    let rate = 10.0;
    let n = 600;
    let mut samples = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 / rate;
        let mut s = [0f32; N_VARS];
        let w = 0.6;
        let roll = 0.12 * (w * t).sin() + 0.01 * (3.1 * t).sin();
        let pitch = 0.08 * (0.4 * t).cos() - 0.08;
        let yaw = 0.5 + 0.02 * t + 0.05 * (0.2 * t).sin();
        s[Var::Roll.index()] = roll as f32;
        s[Var::Pitch.index()] = pitch as f32;
        s[Var::Yaw.index()] = yaw as f32;
        s[Var::RollRate.index()] = (0.12 * w * (w * t).cos() + 0.031 * (3.1 * t).cos()) as f32;
        s[Var::PitchRate.index()] = (-0.032 * (0.4 * t).sin()) as f32;
        s[Var::YawRate.index()] = (0.02 + 0.01 * (0.2 * t).cos()) as f32;
        for (k, c) in [Var::C1, Var::C2, Var::C3, Var::C4].iter().enumerate() {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            s[c.index()] =
                (1500.0 + sign * 60.0 * roll / 0.12 + 15.0 * (1.7 * t + k as f64).sin()) as f32;
        }
        s[Var::Ax.index()] = (9.81 * pitch.sin()) as f32;
        s[Var::Ay.index()] = (-9.81 * roll.sin()) as f32;
        s[Var::Az.index()] = (-9.81 + 0.15 * (2.3 * t).sin()) as f32;
        samples.push(s);
    }
    let mut f = FlightSeries {
        rate_hz: rate,
        t0_s: 120.0,
        samples,
        valid: (0..n).map(|i| !(200..215).contains(&i)).collect(),
        source: "synthetic hover".into(),
    };
    f.derive_angular_acc();
    f
}

/// `f` with a bias of +std on `var` over ticks `range`.
pub fn with_bias(f: &FlightSeries, var: Var, range: std::ops::Range<usize>) -> FlightSeries {
    let (_, std) = f.mean_std();
    let mut g = f.clone();
    for i in range {
        g.samples[i][var.index()] += std[var.index()];
    }
    g.derive_angular_acc();
    g
}

pub struct Png {
    pub width: u32,
    pub height: u32,
    pixels: Vec<[u8; 3]>,
}

impl Png {
    pub fn read(path: &Path) -> Png {
        let img = image::open(path)
            .unwrap_or_else(|e| panic!("decoding {}: {e}", path.display()))
            .to_rgb8();
        Png {
            width: img.width(),
            height: img.height(),
            pixels: img.pixels().map(|p| p.0).collect(),
        }
    }

    pub fn distinct_colours(&self) -> usize {
        let mut v = self.pixels.clone();
        v.sort_unstable();
        v.dedup();
        v.len()
    }

    /// Positions (x, y) of pixels within `tol` of `rgb` on every channel.
    pub fn find(&self, rgb: [u8; 3], tol: u8) -> Vec<(u32, u32)> {
        self.pixels
            .iter()
            .enumerate()
            .filter(|(_, p)| (0..3).all(|c| p[c].abs_diff(rgb[c]) <= tol))
            .map(|(i, _)| (i as u32 % self.width, i as u32 / self.width))
            .collect()
    }

    pub fn count(&self, rgb: [u8; 3], tol: u8) -> usize {
        self.find(rgb, tol).len()
    }
}

/// What `rgb` at opacity `alpha` looks like over white.
pub fn over_white(rgb: (u8, u8, u8), alpha: f64) -> [u8; 3] {
    let f = |c: u8| (c as f64 * alpha + 255.0 * (1.0 - alpha)).round() as u8;
    [f(rgb.0), f(rgb.1), f(rgb.2)]
}
