//! Properties of fault injection over random series and random specs.

use proptest::prelude::*;
use uavdiag::classes::FaultClass;
use uavdiag::faults::{inject, DriftForm, FaultSpec, LockForm};
use uavdiag::series::FlightSeries;
use uavdiag::variables::{Var, N_VARS};

const RATE: f64 = 10.0;

fn series_from(values: &[[f32; N_VARS]]) -> FlightSeries {
    let mut s = FlightSeries {
        rate_hz: RATE,
        t0_s: 0.0,
        samples: values.to_vec(),
        valid: vec![true; values.len()],
        source: "prop".into(),
    };
    s.derive_angular_acc();
    s
}

fn arb_series() -> impl Strategy<Value = FlightSeries> {
    prop::collection::vec(prop::array::uniform16(-2000.0f32..2000.0), 20..200)
        .prop_map(|v| series_from(&v))
}

/// A measured (not derived) variable.
fn arb_measured_var() -> impl Strategy<Value = Var> {
    (0..N_VARS)
        .prop_map(|i| Var::ALL[i])
        .prop_filter("measured", |v| !v.info().derived)
}

fn in_fault(spec: &FaultSpec, i: usize) -> bool {
    spec.is_active(i as f64 / RATE)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn scale_then_divide_recovers_x(
        s in arb_series(),
        var in arb_measured_var(),
        onset_frac in 0.0f64..0.9,
        dur in prop::option::of(0.1f64..30.0),
        k in 0.1f64..5.0,
    ) {
        let onset = onset_frac * s.duration_s();
        let spec = FaultSpec { duration_s: dur, ..FaultSpec::new(var, FaultClass::Scale, onset).with_magnitude(k) };
        let mut f = s.clone();
        inject(&mut f, &spec).unwrap();
        for i in 0..s.len() {
            let (x, y) = (s.samples[i][var.index()] as f64, f.samples[i][var.index()] as f64);
            if in_fault(&spec, i) {
                let back = y / (1.0 + 0.2 * k);
                prop_assert!((back - x).abs() <= 1e-5 * (1.0 + x.abs()), "tick {}: {} -> {} -> {}", i, x, y, back);
            } else {
                prop_assert_eq!(y, x);
            }
        }
    }

    #[test]
    fn damage_zeroes_exactly_the_interval_and_nothing_else(
        s in arb_series(),
        var in arb_measured_var(),
        onset_frac in 0.0f64..0.9,
        dur in prop::option::of(0.1f64..30.0),
    ) {
        let onset = onset_frac * s.duration_s();
        let spec = FaultSpec { duration_s: dur, ..FaultSpec::new(var, FaultClass::Damage, onset) };
        let mut f = s.clone();
        inject(&mut f, &spec).unwrap();
        let rederived = matches!(var, Var::RollRate | Var::PitchRate | Var::YawRate);
        for i in 0..s.len() {
            for v in Var::ALL {
                let (x, y) = (s.samples[i][v.index()], f.samples[i][v.index()]);
                if v == var {
                    if in_fault(&spec, i) {
                        prop_assert_eq!(y, 0.0);
                    } else {
                        prop_assert_eq!(y, x);
                    }
                } else if !(rederived && v.derived_from() == Some(var)) {
                    prop_assert_eq!(y, x, "{} changed at tick {}", v, i);
                }
            }
        }
        // Ticks at and after the onset are in, those before are out.
        let first = (0..s.len()).find(|&i| in_fault(&spec, i));
        if let Some(first) = first {
            prop_assert!(first as f64 / RATE >= onset - 1e-6);
            prop_assert!(first == 0 || ((first - 1) as f64 / RATE) < onset);
        }
    }

    #[test]
    fn bias_offsets_by_the_std_and_lock_holds_one_value(
        s in arb_series(),
        var in arb_measured_var(),
        onset_frac in 0.0f64..0.9,
        k in 0.1f64..5.0,
    ) {
        let onset = onset_frac * s.duration_s();
        let (_, std) = s.mean_std();
        let sd = std[var.index()] as f64;
        let mut f = s.clone();
        inject(&mut f, &FaultSpec::new(var, FaultClass::Bias, onset).with_magnitude(k)).unwrap();
        let mut l = s.clone();
        let mut lock = FaultSpec::new(var, FaultClass::Lock, onset);
        lock.lock = LockForm::LastValue;
        inject(&mut l, &lock).unwrap();
        let spec = FaultSpec::new(var, FaultClass::Bias, onset);
        let first = (0..s.len()).find(|&i| in_fault(&spec, i)).unwrap();
        let frozen = s.samples[first.saturating_sub(1)][var.index()];
        for i in first..s.len() {
            let (x, y) = (s.samples[i][var.index()] as f64, f.samples[i][var.index()] as f64);
            prop_assert!((y - x - k * sd).abs() <= 1e-3 * (1.0 + x.abs() + k * sd));
            prop_assert_eq!(l.samples[i][var.index()], frozen);
        }
    }

    #[test]
    fn drift_is_linear_in_ticks_since_onset(
        s in arb_series(),
        var in arb_measured_var(),
        onset_tick in 0usize..15,
        literal in any::<bool>(),
    ) {
        let onset = onset_tick as f64 / RATE;
        let mut spec = FaultSpec::new(var, FaultClass::Drift, onset);
        if literal {
            spec.drift = DriftForm::Literal;
        }
        let (_, std) = s.mean_std();
        let unit = if literal { 1.0 } else { std[var.index()] as f64 };
        let mut f = s.clone();
        inject(&mut f, &spec).unwrap();
        for i in onset_tick..s.len() {
            let d = f.samples[i][var.index()] as f64 - s.samples[i][var.index()] as f64;
            let want = 0.01 * unit * (i - onset_tick) as f64;
            prop_assert!((d - want).abs() <= 1e-3 * (1.0 + s.samples[i][var.index()].abs() as f64 + want), "tick {}: {} vs {}", i, d, want);
        }
    }

    #[test]
    fn specs_round_trip_through_text(
        vi in 0..N_VARS,
        ci in 1usize..6,
        onset in 0.0f64..1000.0,
        dur in prop::option::of(0.01f64..500.0),
        k in prop::sample::select(vec![1.0, 0.5, 2.0, 3.25]),
        literal in any::<bool>(),
        last in any::<bool>(),
    ) {
        let class = FaultClass::ALL[ci];
        let spec = FaultSpec {
            var: Var::ALL[vi],
            class,
            onset_s: onset,
            duration_s: dur,
            magnitude: k,
            drift: if literal && class == FaultClass::Drift { DriftForm::Literal } else { DriftForm::RelativeToStd },
            lock: if last && class == FaultClass::Lock { LockForm::LastValue } else { LockForm::Std },
        };
        let text = spec.to_string();
        let back: FaultSpec = text.parse().unwrap();
        prop_assert_eq!(back, spec);
    }
}
