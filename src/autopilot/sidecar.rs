//! What a recorded flight was: the `.json` beside a `record`ed `.tlog`
//! (`flight.tlog` → `flight.json`). It is written by `record` and read by
//! `diagnose --sitl-faults`, which scores the daemon against its faults.
//! Times are the vehicle's boot clock (ms), the clock of the tlog's
//! messages and of `diagnose`'s `vehicle_s` column.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::flight_plan::Wind;
use super::sim_fault::{FaultLabel, SimFault};
use crate::classes::FaultClass;
use crate::variables::Var;

/// The sidecar of `tlog`.
pub fn path_of(tlog: &Path) -> PathBuf {
    tlog.with_extension("json")
}

/// One SIM_ fault as it was flown, and what it is in the paper's terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    pub param: String,
    pub value: f32,
    /// Vehicle time just before the PARAM_SET went out.
    pub set_ms: u32,
    /// When it was set back to 0 (None: it lasted till the end).
    pub cleared_ms: Option<u32>,
    /// The paper's class (None: not an IMU1 fault the daemon can see).
    pub class: Option<String>,
    pub vars: Vec<String>,
}

impl FaultRecord {
    pub fn new(fault: &SimFault, set_ms: u32, cleared_ms: Option<u32>) -> FaultRecord {
        let label = fault.label();
        FaultRecord {
            param: fault.param.clone(),
            value: fault.value,
            set_ms,
            cleared_ms,
            class: label.as_ref().map(|l| l.class.name().to_string()),
            vars: label.map_or(Vec::new(), |l| {
                l.vars.iter().map(|v| v.name().to_string()).collect()
            }),
        }
    }

    /// The label, parsed back; an error names the field that is wrong.
    pub fn label(&self) -> anyhow::Result<Option<FaultLabel>> {
        let Some(class) = &self.class else {
            return Ok(None);
        };
        let class: FaultClass = class.parse().context("a fault's class")?;
        let vars = self
            .vars
            .iter()
            .map(|v| v.parse::<Var>())
            .collect::<Result<Vec<_>, _>>()
            .context("a fault's vars")?;
        Ok(Some(FaultLabel { class, vars }))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Note {
    pub ms: u32,
    pub text: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    pub autopilot: String,
    pub speedup: f64,
    pub seed: u64,
    pub takeoff_m: f32,
    pub wind: Wind,
    pub legs: usize,
    pub armed_ms: u32,
    pub takeoff_ms: u32,
    pub landed_ms: u32,
    pub frames: u64,
    pub faults: Vec<FaultRecord>,
    /// The autopilot's STATUSTEXTs (ArduPilot's own view of the faults).
    pub statustexts: Vec<Note>,
}

impl Sidecar {
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
    }

    pub fn read(path: &Path) -> anyhow::Result<Sidecar> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a `uavdiag record` flight file", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sidecar_reads_back_what_was_written_and_its_labels_parse() {
        let fault: SimFault = "SIM_ACC1_BIAS_Y=1@30+20".parse().unwrap();
        let s = Sidecar {
            autopilot: "arducopter".into(),
            speedup: 5.0,
            seed: 3,
            takeoff_m: 10.0,
            wind: Wind {
                speed: 2.0,
                dir_deg: 90.0,
                turbulence: 0.5,
            },
            legs: 12,
            armed_ms: 40_000,
            takeoff_ms: 50_000,
            landed_ms: 200_000,
            frames: 1000,
            faults: vec![FaultRecord::new(&fault, 80_000, Some(100_000))],
            statustexts: vec![Note {
                ms: 81_000,
                text: "EKF3 lane switch 1".into(),
            }],
        };
        let dir = std::env::temp_dir().join(format!("uavdiag-sidecar-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.json");
        s.write(&p).unwrap();
        let back = Sidecar::read(&p).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.faults[0].label().unwrap(), fault.label());
        std::fs::write(&p, "{\"seed\": 1}").unwrap();
        let e = format!("{:#}", Sidecar::read(&p).unwrap_err());
        assert!(e.contains("not a `uavdiag record` flight file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
