//! Fault injection: each of the paper's formulas on a known series, interval
//! boundaries, magnitude, the forms, re-derivation after a gyro fault, the
//! paper protocol, the live per-sample form, and the spec parser.

use uavdiag::classes::FaultClass;
use uavdiag::faults::{
    inject, inject_all_vars, DriftForm, FaultError, FaultSpec, FaultState, LockForm,
};
use uavdiag::series::FlightSeries;
use uavdiag::variables::{Var, N_VARS};

const RATE: f64 = 10.0;
const N: usize = 100;

/// 10 s at 10 Hz; every variable a different known signal, accelerations
/// derived from the rates.
fn series() -> FlightSeries {
    let samples = (0..N)
        .map(|i| {
            let t = i as f32 / RATE as f32;
            let mut s = [0f32; N_VARS];
            for (k, x) in s.iter_mut().enumerate() {
                *x = (k as f32 + 1.0) * (0.5 + (t * (0.7 + 0.1 * k as f32)).sin());
            }
            s[Var::C1.index()] = 1500.0 + 40.0 * (t * 1.3).sin();
            s
        })
        .collect();
    let mut s = FlightSeries {
        rate_hz: RATE,
        t0_s: 123.4,
        samples,
        valid: vec![true; N],
        source: "test series".into(),
    };
    s.derive_angular_acc();
    s
}

/// Population std over valid ticks, computed here independently (f64).
fn std_of(s: &FlightSeries, v: Var) -> f64 {
    let xs: Vec<f64> = s
        .samples
        .iter()
        .zip(&s.valid)
        .filter(|(_, ok)| **ok)
        .map(|(x, _)| x[v.index()] as f64)
        .collect();
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
}

fn col(s: &FlightSeries, v: Var) -> Vec<f64> {
    s.column(v).into_iter().map(|x| x as f64).collect()
}

/// Fault from 2.0 s for 3.0 s: ticks 20..50.
fn spec(var: Var, class: FaultClass) -> FaultSpec {
    FaultSpec::new(var, class, 2.0).with_duration(3.0)
}

fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b}");
}

/// Check y against f(i, x) inside ticks 20..50 and y == x outside.
fn check_interval(var: Var, class: FaultClass, f: impl Fn(usize, f64) -> f64, s: FaultSpec) {
    let healthy = series();
    let mut faulty = healthy.clone();
    inject(&mut faulty, &s).unwrap();
    let (x, y) = (col(&healthy, var), col(&faulty, var));
    for i in 0..N {
        if (20..50).contains(&i) {
            let tol = 1e-4 * (1.0 + f(i, x[i]).abs());
            assert_close(y[i], f(i, x[i]), tol, &format!("{class} tick {i}"));
        } else {
            assert_eq!(y[i], x[i], "{class}: tick {i} outside the fault changed");
        }
    }
}

#[test]
fn damage_is_zero() {
    check_interval(
        Var::Ax,
        FaultClass::Damage,
        |_, _| 0.0,
        spec(Var::Ax, FaultClass::Damage),
    );
}

#[test]
fn bias_adds_the_std() {
    let sd = std_of(&series(), Var::Roll);
    assert!(sd > 0.1);
    check_interval(
        Var::Roll,
        FaultClass::Bias,
        |_, x| x + sd,
        spec(Var::Roll, FaultClass::Bias),
    );
    check_interval(
        Var::Roll,
        FaultClass::Bias,
        |_, x| x + 2.5 * sd,
        spec(Var::Roll, FaultClass::Bias).with_magnitude(2.5),
    );
}

#[test]
fn drift_grows_by_a_hundredth_of_the_std_per_tick() {
    let sd = std_of(&series(), Var::Az);
    check_interval(
        Var::Az,
        FaultClass::Drift,
        |i, x| x + 0.01 * sd * (i - 20) as f64,
        spec(Var::Az, FaultClass::Drift),
    );
    check_interval(
        Var::Az,
        FaultClass::Drift,
        |i, x| x + 3.0 * 0.01 * sd * (i - 20) as f64,
        spec(Var::Az, FaultClass::Drift).with_magnitude(3.0),
    );
}

#[test]
fn literal_drift_is_a_hundredth_per_tick_in_si_units() {
    let mut s = spec(Var::C1, FaultClass::Drift);
    s.drift = DriftForm::Literal;
    check_interval(
        Var::C1,
        FaultClass::Drift,
        |i, x| x + 0.01 * (i - 20) as f64,
        s,
    );
}

#[test]
fn lock_reads_the_std_or_the_last_value() {
    let sd = std_of(&series(), Var::Pitch);
    check_interval(
        Var::Pitch,
        FaultClass::Lock,
        |_, _| sd,
        spec(Var::Pitch, FaultClass::Lock),
    );
    let last = col(&series(), Var::Pitch)[19];
    let mut s = spec(Var::Pitch, FaultClass::Lock);
    s.lock = LockForm::LastValue;
    check_interval(Var::Pitch, FaultClass::Lock, |_, _| last, s);
}

#[test]
fn scale_multiplies_by_one_point_two() {
    check_interval(
        Var::C1,
        FaultClass::Scale,
        |_, x| 1.2 * x,
        spec(Var::C1, FaultClass::Scale),
    );
    check_interval(
        Var::C1,
        FaultClass::Scale,
        |_, x| 1.5 * x,
        spec(Var::C1, FaultClass::Scale).with_magnitude(2.5),
    );
}

#[test]
fn onset_between_ticks_starts_at_the_next_tick_and_no_duration_runs_to_the_end() {
    let healthy = series();
    let mut f = healthy.clone();
    inject(&mut f, &FaultSpec::new(Var::Ay, FaultClass::Damage, 2.05)).unwrap();
    let (x, y) = (col(&healthy, Var::Ay), col(&f, Var::Ay));
    assert_eq!(y[20], x[20]);
    assert!(y[21..].iter().all(|v| *v == 0.0));
}

#[test]
fn std_is_taken_over_valid_ticks_only() {
    let mut s = series();
    for i in 60..70 {
        s.samples[i][Var::Roll.index()] = 1.0e4;
        s.valid[i] = false;
    }
    let sd = std_of(&s, Var::Roll);
    assert!(sd < 10.0, "the invalid ticks must not count: {sd}");
    let before = col(&s, Var::Roll);
    inject(&mut s, &FaultSpec::new(Var::Roll, FaultClass::Bias, 0.0)).unwrap();
    let after = col(&s, Var::Roll);
    assert_close(after[0] - before[0], sd, 1e-4, "bias");
}

#[test]
fn a_gyro_fault_shows_in_its_derived_acceleration() {
    let healthy = series();
    let mut f = healthy.clone();
    inject(&mut f, &spec(Var::RollRate, FaultClass::Bias)).unwrap();
    let sd = std_of(&healthy, Var::RollRate);
    let (acc0, acc1) = (col(&healthy, Var::RollAcc), col(&f, Var::RollAcc));
    // The step at onset and back at the end, unchanged between.
    assert_close(acc1[20] - acc0[20], sd * RATE, 1e-2, "onset step");
    assert_close(acc1[50] - acc0[50], -sd * RATE, 1e-2, "end step");
    for i in (21..50).chain(51..N) {
        assert_close(acc1[i], acc0[i], 1e-2, &format!("tick {i}"));
    }
    // The other axes are recomputed from unchanged rates: unchanged.
    assert_eq!(col(&f, Var::PitchAcc), col(&healthy, Var::PitchAcc));
    // A fault on the acceleration itself is not undone by re-derivation.
    let mut g = healthy.clone();
    inject(&mut g, &spec(Var::RollAcc, FaultClass::Damage)).unwrap();
    assert!(col(&g, Var::RollAcc)[20..50].iter().all(|v| *v == 0.0));
}

#[test]
fn paper_protocol_faults_all_sixteen_without_rederiving() {
    let healthy = series();
    let mut f = healthy.clone();
    inject_all_vars(
        &mut f,
        FaultClass::Bias,
        1.0,
        DriftForm::default(),
        LockForm::default(),
    )
    .unwrap();
    for v in Var::ALL {
        let sd = std_of(&healthy, v);
        let (x, y) = (col(&healthy, v), col(&f, v));
        for i in 0..N {
            assert_close(y[i] - x[i], sd, 1e-3 * (1.0 + sd), &format!("{v} tick {i}"));
        }
    }
    let mut d = healthy.clone();
    inject_all_vars(
        &mut d,
        FaultClass::Damage,
        1.0,
        DriftForm::default(),
        LockForm::default(),
    )
    .unwrap();
    assert!(d.samples.iter().all(|s| s.iter().all(|x| *x == 0.0)));
    let mut h = healthy.clone();
    inject_all_vars(
        &mut h,
        FaultClass::Healthy,
        1.0,
        DriftForm::default(),
        LockForm::default(),
    )
    .unwrap();
    assert_eq!(h.samples, healthy.samples);
}

#[test]
fn bad_injections_are_refused_and_change_nothing() {
    let healthy = series();
    let mut s = healthy.clone();
    let err = inject(&mut s, &FaultSpec::new(Var::Ax, FaultClass::Bias, 10.0)).unwrap_err();
    assert!(err.to_string().contains("not before the end"), "{err}");
    let err = inject(&mut s, &FaultSpec::new(Var::Ax, FaultClass::Healthy, 1.0)).unwrap_err();
    assert!(err.to_string().contains("not a fault"), "{err}");
    let err = inject(&mut s, &FaultSpec::new(Var::Ax, FaultClass::Bias, -1.0)).unwrap_err();
    assert!(err.to_string().contains("≥ 0"), "{err}");
    assert_eq!(s.samples, healthy.samples);

    let mut empty = FlightSeries {
        rate_hz: 10.0,
        source: "empty.tlog".into(),
        ..Default::default()
    };
    let err = inject(&mut empty, &FaultSpec::new(Var::Ax, FaultClass::Bias, 0.0)).unwrap_err();
    assert!(err.to_string().contains("empty.tlog") && err.to_string().contains("empty"));

    let mut nan = healthy.clone();
    nan.samples[5][Var::Ax.index()] = f32::NAN;
    let err = inject(&mut nan, &FaultSpec::new(Var::Ax, FaultClass::Bias, 0.0)).unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");

    let mut none_valid = healthy.clone();
    none_valid.valid = vec![false; N];
    let err = inject(
        &mut none_valid,
        &FaultSpec::new(Var::Ax, FaultClass::Lock, 0.0),
    )
    .unwrap_err();
    assert!(err.to_string().contains("no valid tick"), "{err}");
    // Damage needs no std: fine without valid ticks.
    inject(
        &mut none_valid,
        &FaultSpec::new(Var::Ax, FaultClass::Damage, 0.0),
    )
    .unwrap();
}

#[test]
fn live_state_matches_the_series_and_freezes_online() {
    // Lock at last value, one sample at a time at 25 Hz messages.
    let mut st = FaultState::new("roll_rate:lock_last@2+1".parse().unwrap(), 0.0, 10.0).unwrap();
    let mut out = vec![];
    for i in 0..100 {
        let t = i as f64 / 25.0;
        out.push((t, st.apply(t, i as f32)));
    }
    for (t, y) in out {
        if (2.0..3.0).contains(&t) {
            assert_eq!(y, 49.0, "frozen at the last value before 2 s");
        } else {
            assert_eq!(y, (t * 25.0).round() as f32);
        }
    }
    // Drift per tick of the series' rate, whatever the message rate.
    let mut d =
        FaultState::new(FaultSpec::new(Var::Ax, FaultClass::Drift, 1.0), 2.0, 10.0).unwrap();
    assert_close(
        d.apply(3.0, 0.0) as f64,
        0.01 * 2.0 * 20.0,
        1e-6,
        "drift after 2 s",
    );
    assert_eq!(d.apply(0.5, 7.0), 7.0);
    // The same spec run through `inject` gives the same numbers.
    let healthy = series();
    let mut f = healthy.clone();
    let sp = spec(Var::Az, FaultClass::Drift);
    inject(&mut f, &sp).unwrap();
    let mut st = FaultState::new(sp, std_of(&healthy, Var::Az) as f32, RATE).unwrap();
    for i in 0..N {
        let y = st.apply(i as f64 / RATE, healthy.samples[i][Var::Az.index()]);
        assert_close(
            y as f64,
            f.samples[i][Var::Az.index()] as f64,
            1e-5,
            "live vs series",
        );
    }
}

#[test]
fn parser_reads_good_specs() {
    let s: FaultSpec = "roll_rate:drift@30+20".parse().unwrap();
    assert_eq!(
        s,
        FaultSpec {
            var: Var::RollRate,
            class: FaultClass::Drift,
            onset_s: 30.0,
            duration_s: Some(20.0),
            magnitude: 1.0,
            drift: DriftForm::RelativeToStd,
            lock: LockForm::Std,
        }
    );
    let s: FaultSpec = " AZ:Lock_Last@12.5 ".parse().unwrap();
    assert_eq!(
        (s.var, s.class, s.lock, s.duration_s),
        (Var::Az, FaultClass::Lock, LockForm::LastValue, None)
    );
    assert_eq!(s.onset_s, 12.5);
    let s: FaultSpec = "c1:bias@0*2".parse().unwrap();
    assert_eq!(
        (s.class, s.magnitude, s.onset_s),
        (FaultClass::Bias, 2.0, 0.0)
    );
    let s: FaultSpec = "pitch:drift_literal@1+0.5*0.5".parse().unwrap();
    assert_eq!(
        (s.drift, s.duration_s, s.magnitude),
        (DriftForm::Literal, Some(0.5), 0.5)
    );
    for text in [
        "roll_rate:drift@30+20",
        "az:lock_last@12.5",
        "c1:bias@0*2",
        "yaw:scale@3+4*1.5",
    ] {
        let s: FaultSpec = text.parse().unwrap();
        assert_eq!(s.to_string(), text);
        assert_eq!(s.to_string().parse::<FaultSpec>().unwrap(), s);
    }
}

#[test]
fn parser_names_what_is_wrong() {
    let cases = [
        ("", "empty"),
        ("roll_rate", "missing ':'"),
        ("gyro:bias@3", "unknown variable 'gyro'"),
        ("roll_rate:bias", "missing '@SECONDS'"),
        ("roll_rate:stuck@3", "unknown fault kind 'stuck'"),
        ("roll_rate:healthy@3", "'healthy' is not a fault"),
        ("roll_rate:bias@abc", "onset 'abc' is not a number"),
        ("roll_rate:bias@", "onset is missing"),
        ("roll_rate:bias@-3", "onset -3 s must be finite and ≥ 0"),
        ("roll_rate:bias@3+0", "duration 0 s must be finite and > 0"),
        ("roll_rate:bias@3+x", "duration 'x' is not a number"),
        (
            "roll_rate:bias@3*0",
            "magnitude 0 must be finite and non-zero",
        ),
        ("roll_rate:bias@3*nan", "magnitude NaN must be finite"),
        ("roll_rate:bias@inf", "onset inf s must be finite"),
    ];
    for (input, expect) in cases {
        let err = input.parse::<FaultSpec>().unwrap_err();
        assert!(matches!(err, FaultError::Parse { .. }), "{input}: {err:?}");
        let msg = err.to_string();
        assert!(msg.contains(expect), "'{input}': '{msg}' lacks '{expect}'");
        assert!(
            msg.contains(&format!("'{input}'")),
            "'{input}': the message quotes the input"
        );
    }
}
