//! Hand-made statistics of one window for the shallow baseline: what a
//! feature engineer would look at to tell the five faults apart, per
//! variable and across the physics that ties the variables.
//!
//! A window is the one the STDGCN sees (`window` ticks × 16 variables, oldest
//! first). Yaw enters its level statistics relative to the window's first
//! sample, as it enters the network: the absolute heading says nothing about
//! the sensor.

use anyhow::{bail, Result};

use crate::variables::{Sample, Var, N_VARS};

/// Statistics computed for every variable.
const PER_VAR: [&str; 12] = [
    "mean",
    "std",
    "min",
    "max",
    "stuck_frac",
    "longest_stuck_frac",
    "zero_frac",
    "slope",
    "diff_mean_abs",
    "diff_std",
    "diff_max_abs",
    "max_step",
];

/// Statistics of each Euler-kinematics residual (measured body rate minus
/// the rate the angle derivatives imply).
const PER_RESIDUAL: [&str; 5] = ["mean", "std", "max_abs", "slope", "gain"];
const RESIDUALS: [&str; 3] = ["p", "q", "r"];

/// Statistics of the fit az ≈ a + b·Σ thrust_i.
const AZ_FIT: [&str; 5] = ["slope", "intercept", "resid_std", "r2", "resid_shift"];

const MOTORS: [Var; 4] = [Var::C1, Var::C2, Var::C3, Var::C4];

/// Number of features of one window.
pub const N_FEATURES: usize =
    N_VARS * PER_VAR.len() + RESIDUALS.len() * PER_RESIDUAL.len() + MOTORS.len() * 2 + AZ_FIT.len();

/// Ticks on each side of a candidate step for `max_step` (1 s at 10 Hz).
const STEP_HALF: usize = 10;

/// Names of the features, in the order [`window_features`] writes them.
pub fn feature_names() -> Vec<String> {
    let mut names = Vec::with_capacity(N_FEATURES);
    for v in Var::ALL {
        for s in PER_VAR {
            names.push(format!("{}.{s}", v.name()));
        }
    }
    for r in RESIDUALS {
        for s in PER_RESIDUAL {
            names.push(format!("kin_resid_{r}.{s}"));
        }
    }
    for m in MOTORS {
        names.push(format!("{}.dev_mean", m.name()));
        names.push(format!("{}.dev_std", m.name()));
    }
    for s in AZ_FIT {
        names.push(format!("az_thrust_fit.{s}"));
    }
    names
}

/// The features of one window sampled at `rate_hz`, appended to `out`.
///
/// Refuses windows shorter than two steps of `max_step`, a rate that is not
/// finite and positive, and any non-finite sample (named by tick and
/// variable): a NaN would silently turn into a tree split otherwise.
pub fn window_features(window: &[Sample], rate_hz: f64, out: &mut Vec<f64>) -> Result<()> {
    if window.len() < 2 * STEP_HALF + 1 {
        bail!(
            "baseline features: a window of {} ticks is too short (need at least {})",
            window.len(),
            2 * STEP_HALF + 1
        );
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        bail!("baseline features: tick rate {rate_hz} Hz must be finite and > 0");
    }
    for (t, s) in window.iter().enumerate() {
        if let Some(v) = s.iter().position(|x| !x.is_finite()) {
            bail!(
                "baseline features: tick {t} of the window has non-finite {} = {}",
                Var::ALL[v],
                s[v]
            );
        }
    }
    let start = out.len();
    let series = |v: Var| -> Vec<f64> { window.iter().map(|s| s[v.index()] as f64).collect() };

    for v in Var::ALL {
        let mut x = series(v);
        if v == Var::Yaw {
            let y0 = x[0];
            x.iter_mut().for_each(|y| *y -= y0);
        }
        per_variable(&x, out);
    }

    let dt = 1.0 / rate_hz;
    let roll = series(Var::Roll);
    let pitch = series(Var::Pitch);
    let yaw = series(Var::Yaw);
    let (p, q, r) = (
        series(Var::RollRate),
        series(Var::PitchRate),
        series(Var::YawRate),
    );
    let (dphi, dtheta, dpsi) = (
        derivative(&roll, dt),
        derivative(&pitch, dt),
        derivative(&yaw, dt),
    );
    // Eq. 21: the body rates the Euler-angle rates imply.
    let n = window.len();
    let mut implied = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    for i in 0..n {
        let (sf, cf) = roll[i].sin_cos();
        let (st, ct) = pitch[i].sin_cos();
        implied[0][i] = dphi[i] - st * dpsi[i];
        implied[1][i] = cf * dtheta[i] + sf * ct * dpsi[i];
        implied[2][i] = -sf * dtheta[i] + cf * ct * dpsi[i];
    }
    for (measured, implied) in [p, q, r].iter().zip(&implied) {
        let resid: Vec<f64> = measured.iter().zip(implied).map(|(m, k)| m - k).collect();
        let (m, s) = mean_std(&resid);
        out.push(m);
        out.push(s);
        out.push(resid.iter().fold(0.0, |a, x| a.max(x.abs())));
        out.push(slope(&resid));
        // A scaled gyro reads k × the implied rate: the gain of the fit shows it.
        out.push(fit(implied, measured).slope);
    }

    let motors: Vec<Vec<f64>> = MOTORS.iter().map(|&m| series(m)).collect();
    let motor_mean: Vec<f64> = (0..n)
        .map(|i| motors.iter().map(|c| c[i]).sum::<f64>() / MOTORS.len() as f64)
        .collect();
    for c in &motors {
        let dev: Vec<f64> = c.iter().zip(&motor_mean).map(|(x, m)| x - m).collect();
        let (m, s) = mean_std(&dev);
        out.push(m);
        out.push(s);
    }

    // Thrust grows with the square of the throttle; ArduPilot's PWM runs
    // 1000 (idle) to 2000 (full).
    let thrust: Vec<f64> = (0..n)
        .map(|i| {
            motors
                .iter()
                .map(|c| ((c[i] - 1000.0) / 1000.0).powi(2))
                .sum()
        })
        .collect();
    let az = series(Var::Az);
    let f = fit(&thrust, &az);
    let resid: Vec<f64> = thrust
        .iter()
        .zip(&az)
        .map(|(u, a)| a - (f.intercept + f.slope * u))
        .collect();
    let third = n / 3;
    out.push(f.slope);
    out.push(f.intercept);
    out.push(mean_std(&resid).1);
    out.push(f.r2);
    out.push(mean(&resid[n - third..]) - mean(&resid[..third]));

    debug_assert_eq!(out.len() - start, N_FEATURES);
    Ok(())
}

/// The [`PER_VAR`] statistics of one variable's series.
fn per_variable(x: &[f64], out: &mut Vec<f64>) {
    let n = x.len();
    let (m, s) = mean_std(x);
    out.push(m);
    out.push(s);
    out.push(x.iter().copied().fold(f64::INFINITY, f64::min));
    out.push(x.iter().copied().fold(f64::NEG_INFINITY, f64::max));

    let diffs: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let stuck = diffs.iter().filter(|d| **d == 0.0).count();
    let mut longest = 0usize;
    let mut run = 0usize;
    for d in &diffs {
        run = if *d == 0.0 { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    out.push(stuck as f64 / diffs.len() as f64);
    out.push(longest as f64 / diffs.len() as f64);
    out.push(x.iter().filter(|v| **v == 0.0).count() as f64 / n as f64);
    out.push(slope(x));

    out.push(diffs.iter().map(|d| d.abs()).sum::<f64>() / diffs.len() as f64);
    out.push(mean_std(&diffs).1);
    out.push(diffs.iter().fold(0.0, |a, d| a.max(d.abs())));

    // The largest jump between the means of the second before and after a
    // tick: a bias or a lock that starts inside the window.
    let mut best = 0.0f64;
    for k in STEP_HALF..=n - STEP_HALF {
        let step = mean(&x[k..k + STEP_HALF]) - mean(&x[k - STEP_HALF..k]);
        best = best.max(step.abs());
    }
    out.push(best);
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Mean and population standard deviation.
fn mean_std(x: &[f64]) -> (f64, f64) {
    let m = mean(x);
    let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64;
    (m, var.sqrt())
}

/// Least-squares slope of `x` against the tick index.
fn slope(x: &[f64]) -> f64 {
    let t: Vec<f64> = (0..x.len()).map(|i| i as f64).collect();
    fit(&t, x).slope
}

/// Central differences inside, one-sided at the ends.
fn derivative(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (x[b] - x[a]) / ((b - a) as f64 * dt)
        })
        .collect()
}

struct LineFit {
    slope: f64,
    intercept: f64,
    r2: f64,
}

/// Ordinary least squares y ≈ intercept + slope·x. A constant `x` (a level
/// hover, a stuck sensor) has no slope: 0, and R² 0.
fn fit(x: &[f64], y: &[f64]) -> LineFit {
    let (mx, my) = (mean(x), mean(y));
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    if sxx <= f64::EPSILON * x.len() as f64 {
        return LineFit {
            slope: 0.0,
            intercept: my,
            r2: 0.0,
        };
    }
    let slope = sxy / sxx;
    let r2 = if syy > 0.0 {
        (sxy * sxy / (sxx * syy)).min(1.0)
    } else {
        0.0
    };
    LineFit {
        slope,
        intercept: my - slope * mx,
        r2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let t = i as f32 * 0.1;
                let mut s = [0f32; N_VARS];
                for (v, x) in s.iter_mut().enumerate() {
                    *x = (t * (v as f32 + 1.0) * 0.3).sin() + v as f32;
                }
                for (m, c) in s[..4].iter_mut().enumerate() {
                    *c = 1500.0 + 50.0 * (t + m as f32).sin();
                }
                s[Var::Az.index()] = -9.8 + 0.5 * t.cos();
                s
            })
            .collect()
    }

    #[test]
    fn names_match_the_features_and_all_are_finite() {
        let w = window(100);
        let mut f = Vec::new();
        window_features(&w, 10.0, &mut f).unwrap();
        assert_eq!(f.len(), N_FEATURES);
        assert_eq!(feature_names().len(), N_FEATURES);
        assert!(f.iter().all(|x| x.is_finite()), "{f:?}");
    }

    #[test]
    fn a_stuck_zero_sensor_shows_in_its_fractions() {
        let mut w = window(100);
        for s in &mut w[40..] {
            s[Var::Ax.index()] = 0.0;
        }
        let mut f = Vec::new();
        window_features(&w, 10.0, &mut f).unwrap();
        let names = feature_names();
        let at = |n: &str| f[names.iter().position(|x| x == n).unwrap()];
        assert!((at("ax.zero_frac") - 0.6).abs() < 1e-12);
        assert!((at("ax.longest_stuck_frac") - 59.0 / 99.0).abs() < 1e-12);
        assert_eq!(at("ay.zero_frac"), 0.0);
    }

    #[test]
    fn kinematics_residual_is_small_when_rates_match_angles() {
        // Level flight turning at a constant yaw rate: r = ψ̇, p = q = 0.
        let w: Vec<Sample> = (0..100)
            .map(|i| {
                let mut s = [0f32; N_VARS];
                s[Var::Yaw.index()] = 0.2 * i as f32 * 0.1;
                s[Var::YawRate.index()] = 0.2;
                s
            })
            .collect();
        let mut f = Vec::new();
        window_features(&w, 10.0, &mut f).unwrap();
        let names = feature_names();
        let at = |n: &str| f[names.iter().position(|x| x == n).unwrap()];
        assert!(
            at("kin_resid_r.max_abs") < 1e-5,
            "{}",
            at("kin_resid_r.max_abs")
        );
    }

    #[test]
    fn nan_and_bad_rate_are_refused_with_where() {
        let mut w = window(100);
        w[17][Var::Pitch.index()] = f32::NAN;
        let err = window_features(&w, 10.0, &mut Vec::new()).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("tick 17") && msg.contains("pitch"), "{msg}");
        let w = window(100);
        assert!(window_features(&w, 0.0, &mut Vec::new()).is_err());
        assert!(window_features(&w[..5], 10.0, &mut Vec::new()).is_err());
    }
}
