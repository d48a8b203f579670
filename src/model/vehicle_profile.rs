//! A vehicle profile: how one airframe's healthy telemetry sits against the
//! simulator's, per variable, so that the model sees this vehicle as it saw
//! the flights it was trained on. Written by `uavdiag calibrate` from the
//! vehicle's own healthy logs; read by `run`, `diagnose` and `eval`
//! (`--vehicle`, `[vehicle] profile`). A TOML file a user can read and diff.
//!
//! Each variable is mapped before the model's own normalisation:
//! - `level`: x' = x − vehicle.level + reference.level (a motor's hover
//!   point, a trim angle, an accelerometer offset);
//! - `level_spread` (motors only, not written by default): x' =
//!   reference.level + (x − vehicle.level) · reference.spread /
//!   vehicle.spread (the PWM range; one spread for all four, so the
//!   mixer's relative gains are kept);
//! - `none`: as it is (yaw, seen only relative to the window; the derived
//!   angular accelerations, which a level shift of the rates leaves alone).
//!
//! A level shift changes no difference and no derivative, so the dynamics'
//! ties the model relies on (rate ↔ angle differences) hold; a profile whose
//! offsets are larger than a trim or a mounting offset can be ([`level_limit`])
//! is refused: it says the calibration flight was faulty or not this vehicle.
//!
//! The map is affine, so it is folded into the model's normalisation
//! ([`VehicleProfile::apply`]): no weight changes, the batch forward and the
//! streaming runner read the same numbers, and a raw 0 (a dead output) still
//! fires the zero indicator, whose level is computed from them.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::weights::ModelMeta;
use crate::variables::{Var, N_VARS};

/// `[vehicle]` of the daemon's configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// A profile written by `uavdiag calibrate` for this vehicle (none: the
    /// model sees the telemetry as it comes).
    pub profile: Option<std::path::PathBuf>,
}

/// How a variable is mapped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapKind {
    None,
    Level,
    LevelSpread,
}

impl MapKind {
    /// What `calibrate` writes for a variable. The motors' spread is not
    /// mapped by default: on the PXF logs, scaling it to the simulator's
    /// raised the daemon's fault reports (models/README.md).
    pub fn for_var(v: Var) -> MapKind {
        if level_limit(v).is_some() {
            MapKind::Level
        } else {
            MapKind::None
        }
    }

    /// Whether a profile may map `v` this way.
    pub fn allowed(self, v: Var) -> bool {
        match self {
            MapKind::None => true,
            MapKind::Level => MapKind::for_var(v) == MapKind::Level,
            MapKind::LevelSpread => v.is_motor(),
        }
    }
}

/// A variable's robust statistics over healthy armed flight: the median and
/// 1.4826 × the median absolute deviation (the standard deviation, for a
/// normal distribution), in the variable's SI unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stats {
    pub level: f64,
    pub spread: f64,
}

/// One variable's entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VarProfile {
    pub map: MapKind,
    pub vehicle: Stats,
    pub reference: Stats,
}

/// The largest |vehicle.level − reference.level| a profile may map away for
/// `v`, with why (`None`: `v` is never level-mapped).
pub fn level_limit(v: Var) -> Option<(f64, &'static str)> {
    const GYRO: &str = "a gyro offset the autopilot would not arm with";
    const ACCEL: &str = "an accelerometer offset beyond a mounting tilt";
    match v {
        Var::C1 | Var::C2 | Var::C3 | Var::C4 => {
            Some((500.0, "a hover point 500 µs from the simulator's"))
        }
        Var::Roll | Var::Pitch => Some((0.2, "a trim of more than 11°")),
        Var::RollRate | Var::PitchRate | Var::YawRate => Some((0.1, GYRO)),
        Var::Ax | Var::Ay | Var::Az => Some((2.0, ACCEL)),
        Var::Yaw | Var::RollAcc | Var::PitchAcc | Var::YawAcc => None,
    }
}

/// `vehicle.spread / reference.spread` must lie within [1/R, R].
pub const MAX_SPREAD_RATIO: f64 = 4.0;

/// The file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleProfile {
    /// What the vehicle's statistics were measured on.
    pub source: String,
    /// What the reference statistics were measured on.
    pub reference: String,
    /// By variable name (`c1`, `roll_rate`, ...); every variable once.
    pub variables: BTreeMap<String, VarProfile>,
}

/// A profile that cannot be used: which file, which variable, what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileError {
    pub origin: String,
    pub message: String,
}

impl fmt::Display for ProfileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "vehicle profile {}: {}", self.origin, self.message)
    }
}

impl std::error::Error for ProfileError {}

impl VehicleProfile {
    pub fn load(path: &Path) -> Result<VehicleProfile, ProfileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ProfileError {
            origin: origin.clone(),
            message: format!("cannot read it: {e}"),
        })?;
        Self::parse(&text, &origin)
    }

    /// From TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<VehicleProfile, ProfileError> {
        let p: VehicleProfile = toml::from_str(text).map_err(|e| ProfileError {
            origin: origin.into(),
            message: e.to_string(),
        })?;
        p.validate().map_err(|message| ProfileError {
            origin: origin.into(),
            message,
        })?;
        Ok(p)
    }

    pub fn to_toml(&self) -> String {
        let body = toml::to_string_pretty(self).expect("a profile serialises");
        format!(
            "# uavdiag vehicle profile (`uavdiag calibrate`): per variable, this vehicle's\n\
             # healthy level and spread (median, 1.4826 MAD) and the simulator's, and how\n\
             # the model's input is mapped from one to the other (none, level,\n\
             # level_spread). No weight changes; see src/model/vehicle_profile.rs.\n{body}"
        )
    }

    /// Every variable present once with a finite, positive spread, the map
    /// calibrate would write, and offsets and spread ratios within
    /// [`level_limit`] and [`MAX_SPREAD_RATIO`].
    pub fn validate(&self) -> Result<(), String> {
        if let Some(name) = self.variables.keys().find(|n| n.parse::<Var>().is_err()) {
            return Err(format!("unknown variable `{name}`"));
        }
        for v in Var::ALL {
            let Some(p) = self.variables.get(v.name()) else {
                return Err(format!("no entry for `{}`", v.name()));
            };
            let name = v.name();
            for (what, s) in [("vehicle", p.vehicle), ("reference", p.reference)] {
                if !s.level.is_finite() || !s.spread.is_finite() || s.spread <= 0.0 {
                    return Err(format!(
                        "{name}: {what} level {} and spread {} must be finite, the spread positive",
                        s.level, s.spread
                    ));
                }
            }
            if !p.map.allowed(v) {
                return Err(format!(
                    "{name}: map {:?} is not allowed (use {:?} or none)",
                    p.map,
                    MapKind::for_var(v)
                ));
            }
            if p.map == MapKind::None {
                continue;
            }
            if let Some((max, why)) = level_limit(v) {
                let off = p.vehicle.level - p.reference.level;
                if off.abs() > max {
                    return Err(format!(
                        "{name}: the vehicle's level {:.4} is {off:+.4} from the simulator's \
                         ({why}): was the calibration flight healthy, and this vehicle?",
                        p.vehicle.level
                    ));
                }
            }
            if p.map == MapKind::LevelSpread {
                let ratio = p.vehicle.spread / p.reference.spread;
                if !(1.0 / MAX_SPREAD_RATIO..=MAX_SPREAD_RATIO).contains(&ratio) {
                    return Err(format!(
                        "{name}: the vehicle's spread is {ratio:.2}× the simulator's \
                         (at most {MAX_SPREAD_RATIO}× either way)"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Per variable (node order): the factor r and offset c of x' = r·x + c.
    pub fn affine(&self) -> [(f64, f64); N_VARS] {
        std::array::from_fn(|k| {
            let p = &self.variables[Var::ALL[k].name()];
            let r = match p.map {
                MapKind::None => return (1.0, 0.0),
                MapKind::Level => 1.0,
                MapKind::LevelSpread => p.reference.spread / p.vehicle.spread,
            };
            (r, p.reference.level - r * p.vehicle.level)
        })
    }

    /// Folds the map into `meta`'s normalisation: (x' − mean)/std equals
    /// (x − mean')/std' with mean' = (mean − c)/r and std' = std/r.
    pub fn apply(&self, meta: &mut ModelMeta) {
        for (k, (r, c)) in self.affine().into_iter().enumerate() {
            let (mean, std) = (f64::from(meta.norm_mean[k]), f64::from(meta.norm_std[k]));
            meta.norm_mean[k] = ((mean - c) / r) as f32;
            meta.norm_std[k] = (std / r) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ModelConfig, Provenance};

    fn profile() -> VehicleProfile {
        let variables = Var::ALL
            .iter()
            .map(|&v| {
                let (vehicle, reference) = match v {
                    Var::C1 | Var::C2 | Var::C3 | Var::C4 => (
                        Stats {
                            level: 1400.0,
                            spread: 100.0,
                        },
                        Stats {
                            level: 1500.0,
                            spread: 50.0,
                        },
                    ),
                    Var::Roll => (
                        Stats {
                            level: 0.05,
                            spread: 0.1,
                        },
                        Stats {
                            level: 0.0,
                            spread: 0.1,
                        },
                    ),
                    _ => (
                        Stats {
                            level: 0.0,
                            spread: 1.0,
                        },
                        Stats {
                            level: 0.0,
                            spread: 1.0,
                        },
                    ),
                };
                let p = VarProfile {
                    // The motors' spread too, to test that map.
                    map: if v.is_motor() {
                        MapKind::LevelSpread
                    } else {
                        MapKind::for_var(v)
                    },
                    vehicle,
                    reference,
                };
                (v.name().to_string(), p)
            })
            .collect();
        VehicleProfile {
            source: "test".into(),
            reference: "test".into(),
            variables,
        }
    }

    /// The folded normalisation gives what mapping the raw value first
    /// and normalising with the model's own would.
    #[test]
    fn apply_folds_the_map_into_the_normalisation() {
        let p = profile();
        let mean = [1.0f32; N_VARS];
        let std = [2.0f32; N_VARS];
        let meta0 = ModelMeta::new(
            ModelConfig::default(),
            mean,
            std,
            10.0,
            Provenance::default(),
        );
        let mut meta = meta0.clone();
        p.apply(&mut meta);
        let affine = p.affine();
        for (k, x) in [(0usize, 1450.0f64), (4, 0.08), (6, 1.3), (13, -0.4)] {
            let (r, c) = affine[k];
            let mapped = r * x + c;
            let want = (mapped - f64::from(meta0.norm_mean[k])) / f64::from(meta0.norm_std[k]);
            let got = (x - f64::from(meta.norm_mean[k])) / f64::from(meta.norm_std[k]);
            assert!((got - want).abs() < 1e-4, "{k}: {got} vs {want}");
        }
        // c1: 1400 is the vehicle's hover, the simulator's 1500; half the spread.
        assert_eq!(affine[0], (0.5, 800.0));
        assert_eq!(affine[Var::Yaw.index()], (1.0, 0.0));
    }

    #[test]
    fn the_file_round_trips_and_bad_ones_say_what_is_wrong() {
        let p = profile();
        let text = p.to_toml();
        assert_eq!(VehicleProfile::parse(&text, "x").unwrap(), p);

        let mut off = p.clone();
        off.variables.get_mut("roll").unwrap().vehicle.level = 0.5;
        let e = VehicleProfile::parse(&off.to_toml(), "v.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("v.toml") && e.contains("roll") && e.contains("11°"),
            "{e}"
        );

        let mut wide = p.clone();
        wide.variables.get_mut("c3").unwrap().vehicle.spread = 1000.0;
        let e = VehicleProfile::parse(&wide.to_toml(), "v")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c3") && e.contains("spread"), "{e}");

        let mut yaw = p.clone();
        yaw.variables.get_mut("yaw").unwrap().map = MapKind::Level;
        let e = VehicleProfile::parse(&yaw.to_toml(), "v")
            .unwrap_err()
            .to_string();
        assert!(e.contains("yaw") && e.contains("not allowed"), "{e}");

        let mut missing = p.clone();
        missing.variables.remove("az");
        let e = VehicleProfile::parse(&missing.to_toml(), "v")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no entry for `az`"), "{e}");

        let e = VehicleProfile::parse("source = 3", "v")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("vehicle profile v:"), "{e}");
        let nan = text.replacen("spread = 100.0", "spread = nan", 1);
        let e = VehicleProfile::parse(&nan, "v").unwrap_err().to_string();
        assert!(e.contains("finite"), "{e}");
    }
}
