//! A sensor fault set in ArduPilot SITL through its SIM_ parameters, and
//! what it is in the paper's terms: which of the 16 variables it hits and
//! with which class. That label is what a recorded faulty flight is scored
//! against.
//!
//! IMU1 is the IMU the daemon reads (RAW_IMU, SCALED_IMU): gyro X/Y/Z are
//! roll/pitch/yaw rate (and their derived accelerations), accelerometer
//! X/Y/Z are ax/ay/az. A frozen IMU (`SIM_GYR_FAIL_MSK`/`SIM_ACC_FAIL_MSK`
//! bit 0) holds its last value on all three axes: a lock.

use std::fmt;
use std::str::FromStr;

use crate::classes::FaultClass;
use crate::variables::Var;

/// `NAME=VALUE@AT[+FOR]`: set NAME to VALUE at AT seconds of vehicle time
/// after take-off, and back to 0 after FOR seconds (default: till landing).
#[derive(Debug, Clone, PartialEq)]
pub struct SimFault {
    pub param: String,
    pub value: f32,
    pub at_s: f64,
    pub for_s: Option<f64>,
}

/// What a SIM_ fault does to the variables, in the paper's classes.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultLabel {
    pub class: FaultClass,
    pub vars: Vec<Var>,
}

const AXES: [char; 3] = ['X', 'Y', 'Z'];
const RATES: [Var; 3] = [Var::RollRate, Var::PitchRate, Var::YawRate];
const ACCELS: [Var; 3] = [Var::Ax, Var::Ay, Var::Az];

impl SimFault {
    /// The variables and class it hits, if the parameter is one of IMU1's
    /// faults (see ../shared/sitl/README.md).
    pub fn label(&self) -> Option<FaultLabel> {
        let axis = |prefix: &str| {
            let rest = self.param.strip_prefix(prefix)?;
            AXES.iter()
                .position(|a| rest.len() == 1 && rest.starts_with(*a))
        };
        let one = |class, vars: [Var; 3], i: usize| FaultLabel {
            class,
            vars: vec![vars[i]],
        };
        let frozen = |vars: [Var; 3]| FaultLabel {
            class: FaultClass::Lock,
            vars: vars.to_vec(),
        };
        let p = self.param.as_str();
        if let Some(i) = axis("SIM_GYR1_BIAS_") {
            Some(one(FaultClass::Bias, RATES, i))
        } else if let Some(i) = axis("SIM_ACC1_BIAS_") {
            Some(one(FaultClass::Bias, ACCELS, i))
        } else if let Some(i) = axis("SIM_GYR1_SCALE_") {
            Some(one(FaultClass::Scale, RATES, i))
        } else if let Some(i) = axis("SIM_ACC1_SCAL_") {
            Some(one(FaultClass::Scale, ACCELS, i))
        } else if p == "SIM_GYR_FAIL_MSK" && self.value as u32 & 1 == 1 {
            Some(frozen(RATES))
        } else if (p == "SIM_ACC_FAIL_MSK" && self.value as u32 & 1 == 1) || p == "SIM_ACCEL1_FAIL"
        {
            Some(frozen(ACCELS))
        } else {
            None
        }
    }
}

/// The SIM_ parameter and value that make the paper's fault `spec` in
/// ArduPilot itself, where it has one: a bias (k·std) or a scale (×1+0.2k)
/// on one axis of IMU1's gyro, a bias on one axis of its accelerometer.
/// `std` is std(var) of a healthy flight in SI units. The rest (damage,
/// drift, a one-axis lock, motor outputs, attitude, an accelerometer scale,
/// whose SIM_ convention differs) has none: it goes into the message fields.
pub fn sim_param_for(spec: &crate::faults::FaultSpec, std: f32) -> Option<(String, f32)> {
    let k = spec.magnitude as f32;
    let axis = |vars: [Var; 3]| vars.iter().position(|v| *v == spec.var).map(|i| AXES[i]);
    match spec.class {
        FaultClass::Bias => {
            if let Some(a) = axis(RATES) {
                Some((format!("SIM_GYR1_BIAS_{a}"), k * std))
            } else {
                axis(ACCELS).map(|a| (format!("SIM_ACC1_BIAS_{a}"), k * std))
            }
        }
        FaultClass::Scale => axis(RATES).map(|a| (format!("SIM_GYR1_SCALE_{a}"), 0.2 * k)),
        _ => None,
    }
}

#[derive(Debug, thiserror::Error)]
#[error("fault '{text}': {why} (expected NAME=VALUE@AT[+FOR], e.g. SIM_GYR1_BIAS_X=0.2@60+30)")]
pub struct BadSimFault {
    text: String,
    why: String,
}

impl FromStr for SimFault {
    type Err = BadSimFault;
    fn from_str(text: &str) -> Result<SimFault, BadSimFault> {
        let bad = |why: &str| BadSimFault {
            text: text.to_string(),
            why: why.to_string(),
        };
        let (param, rest) = text.split_once('=').ok_or_else(|| bad("no '='"))?;
        let (value, when) = rest.split_once('@').ok_or_else(|| bad("no '@AT'"))?;
        let (at, dur) = match when.split_once('+') {
            Some((a, d)) => (a, Some(d)),
            None => (when, None),
        };
        let param = param.trim().to_ascii_uppercase();
        if !param.starts_with("SIM_") || param.len() > 16 {
            return Err(bad("not a SIM_ parameter of at most 16 characters"));
        }
        let number = |s: &str, what: &str| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(&format!("{what} '{s}' is not a number")))
        };
        let value = number(value, "value")? as f32;
        let at_s = number(at, "time")?;
        let for_s = dur.map(|d| number(d, "duration")).transpose()?;
        if at_s < 0.0 || for_s.is_some_and(|d| d <= 0.0) {
            return Err(bad("times must be positive"));
        }
        Ok(SimFault {
            param,
            value,
            at_s,
            for_s,
        })
    }
}

impl fmt::Display for SimFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}@{}", self.param, self.value, self.at_s)?;
        if let Some(d) = self.for_s {
            write!(f, "+{d}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(s: &str) -> SimFault {
        s.parse().unwrap()
    }

    #[test]
    fn parses_and_prints_a_fault() {
        let x = f("SIM_GYR1_BIAS_X=0.2@60+30");
        assert_eq!(
            x,
            SimFault {
                param: "SIM_GYR1_BIAS_X".into(),
                value: 0.2,
                at_s: 60.0,
                for_s: Some(30.0)
            }
        );
        assert_eq!(x.to_string(), "SIM_GYR1_BIAS_X=0.2@60+30");
        assert_eq!(f("sim_acc1_bias_z=-1.5@10").for_s, None);
    }

    #[test]
    fn refuses_what_is_not_a_fault_and_says_why() {
        for (s, why) in [
            ("SIM_GYR1_BIAS_X=0.2", "no '@AT'"),
            ("GPS_TYPE=0@3", "not a SIM_"),
            ("SIM_GYR1_BIAS_X=abc@3", "value 'abc'"),
            ("SIM_GYR1_BIAS_X=0.1@-3", "positive"),
            ("SIM_GYR1_BIAS_X=0.1@3+0", "positive"),
            ("SIM_GYR1_BIAS_X=nan@3", "not a number"),
        ] {
            let e = s.parse::<SimFault>().unwrap_err().to_string();
            assert!(e.contains(why), "{s}: {e}");
        }
    }

    #[test]
    fn the_paper_faults_arducopter_can_make_map_to_their_sim_parameters() {
        use crate::faults::FaultSpec;
        let p = |var, class| sim_param_for(&FaultSpec::new(var, class, 10.0), 0.5);
        assert_eq!(
            p(Var::Az, FaultClass::Bias),
            Some(("SIM_ACC1_BIAS_Z".into(), 0.5))
        );
        assert_eq!(
            p(Var::PitchRate, FaultClass::Bias),
            Some(("SIM_GYR1_BIAS_Y".into(), 0.5))
        );
        let (name, v) = p(Var::YawRate, FaultClass::Scale).unwrap();
        assert_eq!(name, "SIM_GYR1_SCALE_Z");
        assert!((v - 0.2).abs() < 1e-6);
        for (var, class) in [
            (Var::RollRate, FaultClass::Damage),
            (Var::Pitch, FaultClass::Drift),
            (Var::YawRate, FaultClass::Lock),
            (Var::C2, FaultClass::Scale),
            (Var::Ax, FaultClass::Scale),
        ] {
            assert_eq!(p(var, class), None, "{var} {class}");
        }
        // And back: the parameter's label is the fault it was made for.
        let f = SimFault {
            param: "SIM_ACC1_BIAS_Z".into(),
            value: 0.5,
            at_s: 0.0,
            for_s: None,
        };
        assert_eq!(f.label().unwrap().vars, vec![Var::Az]);
    }

    #[test]
    fn labels_say_which_variables_and_class() {
        let l = |s: &str| f(s).label();
        let one = |class, v| {
            Some(FaultLabel {
                class,
                vars: vec![v],
            })
        };
        assert_eq!(
            l("SIM_GYR1_BIAS_X=0.2@1"),
            one(FaultClass::Bias, Var::RollRate)
        );
        assert_eq!(l("SIM_ACC1_BIAS_Z=1@1"), one(FaultClass::Bias, Var::Az));
        assert_eq!(
            l("SIM_GYR1_SCALE_Y=0.3@1"),
            one(FaultClass::Scale, Var::PitchRate)
        );
        assert_eq!(l("SIM_ACC1_SCAL_X=0.2@1"), one(FaultClass::Scale, Var::Ax));
        assert_eq!(l("SIM_GYR_FAIL_MSK=1@1").unwrap().vars, RATES.to_vec());
        assert_eq!(l("SIM_ACC_FAIL_MSK=1@1").unwrap().class, FaultClass::Lock);
        // IMU2 only, or not a sensor fault: no label.
        assert_eq!(l("SIM_GYR_FAIL_MSK=2@1"), None);
        assert_eq!(l("SIM_WIND_SPD=5@1"), None);
        assert_eq!(l("SIM_GYR1_BIAS_W=1@1"), None);
    }
}
