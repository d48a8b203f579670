//! Sensor-fault injection, exactly the paper's section 4.2, on a flight
//! series or on a single live value stream.
//!
//! With x the healthy value and std(x) its standard deviation over the
//! flight's valid ticks, at magnitude k (1 = the paper):
//!
//! | class  | y                                                    |
//! |--------|------------------------------------------------------|
//! | damage | 0                                                    |
//! | bias   | x + k·std(x)                                         |
//! | drift  | x + k·0.01·std(x)·n (n = ticks since onset); `Literal`: x + k·0.01·n |
//! | lock   | k·std(x); `LastValue`: the last healthy value (a frozen sensor) |
//! | scale  | (1 + 0.2·k)·x                                        |
//!
//! The paper writes drift as y = x + 0.01·t in its own units (°/s for a
//! rate); in SI units a literal 0.01 per tick is huge on a rate and invisible
//! on PWM, hence the default slope relative to the variable's std.
//!
//! One definition serves both forms: [`inject`] runs a [`FaultState`] over the
//! series' ticks, so a fault applied live sample by sample is the same fault.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::classes::FaultClass;
use crate::series::FlightSeries;
use crate::variables::{Var, N_VARS};

/// The paper's drift rate: 0.01 per tick.
const DRIFT_PER_TICK: f64 = 0.01;
/// The paper's scale factor is 1.2 = 1 + 0.2.
const SCALE_STEP: f64 = 0.2;
/// Tolerance on fault-interval boundaries (s): tick times computed as i/rate
/// may miss a boundary by rounding.
const BOUNDARY_EPS_S: f64 = 1e-6;

/// How a drift grows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriftForm {
    /// 0.01·std(x) per tick (scale-free; the default).
    #[default]
    RelativeToStd,
    /// 0.01 per tick in the variable's SI unit, as the paper writes it.
    Literal,
}

/// What a locked sensor reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LockForm {
    /// k·std(x), the paper's definition.
    #[default]
    Std,
    /// The last value before the onset: what a frozen sensor really does.
    LastValue,
}

/// One fault: which variable, what kind, when, how strong. Written and read
/// as text (`Display` / `FromStr`).
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    pub var: Var,
    pub class: FaultClass,
    /// Onset (s). For [`inject`], seconds from the series' first tick; for
    /// [`FaultState`], on whatever clock the caller passes to `apply`.
    pub onset_s: f64,
    /// Length (s); `None`: to the end.
    pub duration_s: Option<f64>,
    /// 1.0 is the paper's value: bias k·std, drift slope k·0.01, lock at
    /// k·std, scale 1 + 0.2k. Unused by damage and by lock at last value.
    pub magnitude: f64,
    pub drift: DriftForm,
    pub lock: LockForm,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FaultError {
    #[error("fault spec '{input}': {reason} (expected VAR:KIND@SECONDS[+DURATION][*MAGNITUDE], e.g. roll_rate:drift@30+20)")]
    Parse { input: String, reason: String },
    #[error("fault {spec}: {reason}")]
    Spec { spec: String, reason: String },
    #[error("cannot inject into '{series}': {reason}")]
    Series { series: String, reason: String },
}

impl FaultSpec {
    /// A fault of the paper's magnitude and forms, from `onset_s` to the end.
    pub fn new(var: Var, class: FaultClass, onset_s: f64) -> FaultSpec {
        FaultSpec {
            var,
            class,
            onset_s,
            duration_s: None,
            magnitude: 1.0,
            drift: DriftForm::default(),
            lock: LockForm::default(),
        }
    }

    pub fn with_duration(mut self, duration_s: f64) -> FaultSpec {
        self.duration_s = Some(duration_s);
        self
    }

    pub fn with_magnitude(mut self, magnitude: f64) -> FaultSpec {
        self.magnitude = magnitude;
        self
    }

    /// End of the fault (s), infinite without a duration.
    pub fn end_s(&self) -> f64 {
        self.duration_s.map_or(f64::INFINITY, |d| self.onset_s + d)
    }

    /// Whether the fault acts at time `t_s` (onset inclusive, end exclusive).
    pub fn is_active(&self, t_s: f64) -> bool {
        t_s >= self.onset_s - BOUNDARY_EPS_S && t_s < self.end_s() - BOUNDARY_EPS_S
    }

    /// Whether the fault needs std(x).
    pub fn uses_std(&self) -> bool {
        match self.class {
            FaultClass::Bias => true,
            FaultClass::Drift => self.drift == DriftForm::RelativeToStd,
            FaultClass::Lock => self.lock == LockForm::Std,
            _ => false,
        }
    }

    pub fn validate(&self) -> Result<(), FaultError> {
        let bad = |reason: String| {
            Err(FaultError::Spec {
                spec: self.to_string(),
                reason,
            })
        };
        if self.class == FaultClass::Healthy {
            return bad("'healthy' is not a fault".into());
        }
        if !(self.onset_s.is_finite() && self.onset_s >= 0.0) {
            return bad(format!("onset {} s must be finite and ≥ 0", self.onset_s));
        }
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return bad(format!("duration {d} s must be finite and > 0"));
            }
        }
        if !(self.magnitude.is_finite() && self.magnitude != 0.0) {
            return bad(format!(
                "magnitude {} must be finite and non-zero",
                self.magnitude
            ));
        }
        Ok(())
    }
}

/// A fault applied sample by sample to one value stream (a live message
/// field, or a series column).
#[derive(Debug, Clone)]
pub struct FaultState {
    spec: FaultSpec,
    std: f64,
    tick_hz: f64,
    last_healthy: Option<f32>,
    frozen: Option<f32>,
}

impl FaultState {
    /// `std`: the variable's standard deviation (of a healthy flight);
    /// `tick_hz`: the tick the drift's "per tick" refers to (the series
    /// rate), so a live drift grows in time as it would on the series.
    pub fn new(spec: FaultSpec, std: f32, tick_hz: f64) -> Result<FaultState, FaultError> {
        spec.validate()?;
        let bad = |reason: String| {
            Err(FaultError::Spec {
                spec: spec.to_string(),
                reason,
            })
        };
        if spec.uses_std() && !(std.is_finite() && std >= 0.0) {
            return bad(format!("std {std} of {} must be finite and ≥ 0", spec.var));
        }
        if spec.class == FaultClass::Drift && !(tick_hz.is_finite() && tick_hz > 0.0) {
            return bad(format!("tick rate {tick_hz} Hz must be finite and > 0"));
        }
        Ok(FaultState {
            std: std as f64,
            tick_hz,
            last_healthy: None,
            frozen: None,
            spec,
        })
    }

    pub fn spec(&self) -> &FaultSpec {
        &self.spec
    }

    /// The value a sensor with this fault reports at `t_s` for a true `x`.
    pub fn apply(&mut self, t_s: f64, x: f32) -> f32 {
        if !self.spec.is_active(t_s) {
            if t_s < self.spec.onset_s {
                self.last_healthy = Some(x);
            }
            return x;
        }
        let k = self.spec.magnitude;
        let xf = x as f64;
        let y = match self.spec.class {
            FaultClass::Healthy => xf,
            FaultClass::Damage => 0.0,
            FaultClass::Bias => xf + k * self.std,
            FaultClass::Drift => {
                let unit = match self.spec.drift {
                    DriftForm::RelativeToStd => self.std,
                    DriftForm::Literal => 1.0,
                };
                let ticks = ((t_s - self.spec.onset_s) * self.tick_hz).max(0.0);
                xf + k * DRIFT_PER_TICK * unit * ticks
            }
            FaultClass::Lock => match self.spec.lock {
                LockForm::Std => k * self.std,
                LockForm::LastValue => {
                    let v = *self.frozen.get_or_insert(self.last_healthy.unwrap_or(x));
                    return v;
                }
            },
            FaultClass::Scale => (1.0 + SCALE_STEP * k) * xf,
        };
        y as f32
    }
}

/// Inject one fault into a series (onset counted from its first tick). A
/// fault on a body rate re-derives the angular accelerations, as a faulty
/// gyro shows in its derivative in flight. std(x) is taken over the
/// series' valid ticks before the fault.
pub fn inject(series: &mut FlightSeries, spec: &FaultSpec) -> Result<(), FaultError> {
    spec.validate()?;
    check_series(series)?;
    if spec.onset_s >= series.duration_s() - BOUNDARY_EPS_S {
        return Err(FaultError::Spec {
            spec: spec.to_string(),
            reason: format!(
                "onset {} s is not before the end of the series ({:.3} s)",
                spec.onset_s,
                series.duration_s()
            ),
        });
    }
    let std = std_for(series, spec)?;
    let mut state = FaultState::new(spec.clone(), std, series.rate_hz)?;
    apply_column(series, spec.var, &mut state);
    if matches!(spec.var, Var::RollRate | Var::PitchRate | Var::YawRate) {
        series.derive_angular_acc();
    }
    Ok(())
}

/// The paper's protocol: the same fault on all 16 variables for the whole
/// flight, each with its own std(x) from the healthy series, and no
/// re-derivation (the derived accelerations are faulted like the rest).
/// A healthy class leaves the series as it is.
pub fn inject_all_vars(
    series: &mut FlightSeries,
    class: FaultClass,
    magnitude: f64,
    drift: DriftForm,
    lock: LockForm,
) -> Result<(), FaultError> {
    if class == FaultClass::Healthy {
        return Ok(());
    }
    check_series(series)?;
    let specs: Vec<FaultSpec> = Var::ALL
        .iter()
        .map(|&var| FaultSpec {
            var,
            class,
            onset_s: 0.0,
            duration_s: None,
            magnitude,
            drift,
            lock,
        })
        .collect();
    // All stds from the healthy series, before anything changes.
    let mut states = Vec::with_capacity(N_VARS);
    for spec in &specs {
        spec.validate()?;
        let std = std_for(series, spec)?;
        states.push(FaultState::new(spec.clone(), std, series.rate_hz)?);
    }
    for (spec, state) in specs.iter().zip(states.iter_mut()) {
        apply_column(series, spec.var, state);
    }
    Ok(())
}

fn apply_column(series: &mut FlightSeries, var: Var, state: &mut FaultState) {
    let rate = series.rate_hz;
    let k = var.index();
    for (i, s) in series.samples.iter_mut().enumerate() {
        s[k] = state.apply(i as f64 / rate, s[k]);
    }
}

fn check_series(series: &FlightSeries) -> Result<(), FaultError> {
    let bad = |reason: String| {
        Err(FaultError::Series {
            series: series.source.clone(),
            reason,
        })
    };
    if !(series.rate_hz.is_finite() && series.rate_hz > 0.0) {
        return bad(format!("rate {} Hz must be finite and > 0", series.rate_hz));
    }
    if series.is_empty() {
        return bad("the series is empty".into());
    }
    if series.valid.len() != series.samples.len() {
        return bad(format!(
            "{} validity flags for {} samples",
            series.valid.len(),
            series.samples.len()
        ));
    }
    Ok(())
}

fn std_for(series: &FlightSeries, spec: &FaultSpec) -> Result<f32, FaultError> {
    if !spec.uses_std() {
        return Ok(0.0);
    }
    if !series.valid.iter().any(|v| *v) {
        return Err(FaultError::Series {
            series: series.source.clone(),
            reason: format!("no valid tick to take std({}) over", spec.var),
        });
    }
    // mean_std() would turn a NaN into a std of 0: name the bad tick instead.
    let k = spec.var.index();
    if let Some(i) = series
        .samples
        .iter()
        .zip(&series.valid)
        .position(|(x, ok)| *ok && !x[k].is_finite())
    {
        return Err(FaultError::Series {
            series: series.source.clone(),
            reason: format!(
                "{} is not finite at valid tick {i}: cannot take its std",
                spec.var
            ),
        });
    }
    let (_, std) = series.mean_std();
    let s = std[spec.var.index()];
    if !s.is_finite() {
        return Err(FaultError::Series {
            series: series.source.clone(),
            reason: format!(
                "std({}) is not finite (NaN or infinity in the series)",
                spec.var
            ),
        });
    }
    Ok(s)
}

/// Kind names in specs: the class, with the non-default forms as suffixes.
fn kind_name(spec: &FaultSpec) -> &'static str {
    match (spec.class, spec.drift, spec.lock) {
        (FaultClass::Drift, DriftForm::Literal, _) => "drift_literal",
        (FaultClass::Lock, _, LockForm::LastValue) => "lock_last",
        (c, _, _) => c.name(),
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}@{}", self.var, kind_name(self), self.onset_s)?;
        if let Some(d) = self.duration_s {
            write!(f, "+{d}")?;
        }
        if self.magnitude != 1.0 {
            write!(f, "*{}", self.magnitude)?;
        }
        Ok(())
    }
}

/// `VAR:KIND@SECONDS[+DURATION][*MAGNITUDE]`, e.g. `roll_rate:drift@30+20`,
/// `az:lock_last@12.5`, `c1:bias@0*2`. Kinds: damage, bias, drift,
/// drift_literal, lock, lock_last, scale.
impl FromStr for FaultSpec {
    type Err = FaultError;

    fn from_str(input: &str) -> Result<Self, Self::Err> {
        let fail = |reason: String| FaultError::Parse {
            input: input.to_string(),
            reason,
        };
        let s = input.trim();
        if s.is_empty() {
            return Err(fail("empty".into()));
        }
        let (var_s, rest) = s
            .split_once(':')
            .ok_or_else(|| fail("missing ':' between variable and kind".into()))?;
        let var: Var = var_s.parse().map_err(|e| fail(format!("{e}")))?;
        let (kind_s, when) = rest
            .split_once('@')
            .ok_or_else(|| fail("missing '@SECONDS' (the onset)".into()))?;
        let (when, magnitude) = match when.split_once('*') {
            Some((w, m)) => (w, number(m, "magnitude").map_err(fail)?),
            None => (when, 1.0),
        };
        let (onset_s, duration_s) = match when.split_once('+') {
            Some((o, d)) => (
                number(o, "onset").map_err(fail)?,
                Some(number(d, "duration").map_err(fail)?),
            ),
            None => (number(when, "onset").map_err(fail)?, None),
        };
        let (class, drift, lock) = match kind_s.trim().to_ascii_lowercase().as_str() {
            "drift_literal" => (FaultClass::Drift, DriftForm::Literal, LockForm::Std),
            "lock_last" => (FaultClass::Lock, DriftForm::RelativeToStd, LockForm::LastValue),
            "healthy" => return Err(fail("'healthy' is not a fault kind".into())),
            k => match k.parse::<FaultClass>() {
                Ok(c) => (c, DriftForm::default(), LockForm::default()),
                Err(_) => {
                    return Err(fail(format!(
                        "unknown fault kind '{}' (expected damage, bias, drift, drift_literal, lock, lock_last or scale)",
                        kind_s.trim()
                    )))
                }
            },
        };
        let spec = FaultSpec {
            var,
            class,
            onset_s,
            duration_s,
            magnitude,
            drift,
            lock,
        };
        spec.validate().map_err(|e| match e {
            FaultError::Spec { reason, .. } => fail(reason),
            other => other,
        })?;
        Ok(spec)
    }
}

fn number(s: &str, what: &str) -> Result<f64, String> {
    let t = s.trim();
    if t.is_empty() {
        return Err(format!("{what} is missing"));
    }
    t.parse::<f64>()
        .map_err(|_| format!("{what} '{t}' is not a number"))
}
