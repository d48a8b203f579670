//! DataFlash records → [`Observation`]s, in the same units and on the same
//! clock (seconds since boot) as the MAVLink extractor, so a `.bin` or `.log`
//! goes through the same resampler as live telemetry.
//!
//! ATT Roll/Pitch/Yaw (degrees → rad, yaw wrapped to ±π as ATTITUDE sends
//! it); IMU GyrX/Y/Z (rad/s) and AccX/Y/Z (m/s²) of one IMU instance (column
//! `I`, or the message name IMU/IMU2/IMU3 in older logs); RCOU motors 1..4;
//! RATE R/P/Y (deg/s, the attitude controller's EKF view) only when asked
//! for as the body-rate source. Each generation's column names (RCOU
//! `C1`/`Ch1`/`Chan1`, TimeUS or TimeMS, ...) are in [`dataflash_names`].
//!
//! [`dataflash_names`]: super::dataflash_names

use std::collections::{BTreeMap, HashMap};
use std::f64::consts::{PI, TAU};
use std::fmt;
use std::str::FromStr;

use super::dataflash::{DfFormat, DfMessage, FMT_TYPE};
use super::dataflash_names::{self as names, find, time_column};
use crate::telemetry::observation::{Observation, Reading};
use crate::telemetry::resample::reading_is_finite;

/// Where DataFlash body rates come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DfRateSource {
    /// The IMU's own gyro (what a faulty sensor shows in).
    #[default]
    Imu,
    /// RATE R/P/Y: the attitude controller's (EKF) view.
    Rate,
}

impl DfRateSource {
    pub fn name(self) -> &'static str {
        match self {
            DfRateSource::Imu => "imu",
            DfRateSource::Rate => "rate",
        }
    }
}

impl fmt::Display for DfRateSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DfRateSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "imu" => Ok(DfRateSource::Imu),
            "rate" => Ok(DfRateSource::Rate),
            other => Err(format!(
                "unknown DataFlash rate source '{other}' (expected imu or rate)"
            )),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DfConfig {
    /// The IMU whose gyro and accelerometer are used (0 = first).
    pub imu_instance: u8,
    pub body_rates: DfRateSource,
}

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DfExtractStats {
    pub messages: u64,
    /// Messages that gave at least one observation.
    pub used: u64,
    pub observations: u64,
    /// Messages of a type the configured sources do not use.
    pub unwanted_type: u64,
    /// IMU messages of another instance.
    pub other_instance: u64,
    /// Used types whose format lacks a needed column, by name.
    pub missing_columns: BTreeMap<String, String>,
    /// Readings rejected because a value was NaN, infinite or not a number, by message.
    pub non_finite: BTreeMap<String, u64>,
}

/// How to read one message type, worked out once from its format.
#[derive(Debug, Clone)]
enum Plan {
    Att {
        time: (usize, f64),
        angles: [usize; 3],
    },
    Imu {
        time: (usize, f64),
        instance: Instance,
        gyro: [usize; 3],
        accel: [usize; 3],
    },
    Rcou {
        time: (usize, f64),
        channels: [usize; 4],
    },
    Rate {
        time: (usize, f64),
        rates: [usize; 3],
    },
    Unused,
}

#[derive(Debug, Clone, Copy)]
enum Instance {
    Column(usize),
    Fixed(u8),
}

#[derive(Debug, Clone)]
pub struct DfExtractor {
    cfg: DfConfig,
    plans: HashMap<u8, Plan>,
    stats: DfExtractStats,
}

impl DfExtractor {
    pub fn new(cfg: DfConfig) -> Self {
        Self {
            cfg,
            plans: HashMap::new(),
            stats: DfExtractStats::default(),
        }
    }

    pub fn config(&self) -> &DfConfig {
        &self.cfg
    }

    pub fn stats(&self) -> &DfExtractStats {
        &self.stats
    }

    /// Append what the record says about the vehicle to `out`.
    pub fn push(&mut self, format: &DfFormat, msg: &DfMessage, out: &mut Vec<Observation>) {
        self.stats.messages += 1;
        if msg.type_id == FMT_TYPE {
            // A (re)declaration: forget what was worked out for that type.
            if let Some(t) = msg.values.first().and_then(|v| v.num()) {
                self.plans.remove(&(t as u8));
            }
            self.stats.unwanted_type += 1;
            return;
        }
        if !self.plans.contains_key(&msg.type_id) {
            let plan = self.plan(format);
            self.plans.insert(msg.type_id, plan);
        }
        let plan = self.plans[&msg.type_id].clone();
        let get = |c: usize| msg.values.get(c).and_then(|v| v.num()).unwrap_or(f64::NAN);
        let before = out.len();
        let mut emit = |stats: &mut DfExtractStats, time: (usize, f64), reading: Reading| {
            let t_s = get(time.0) * time.1;
            if !t_s.is_finite() || !reading_is_finite(&reading) {
                *stats.non_finite.entry(format.name.clone()).or_default() += 1;
            } else {
                out.push(Observation { t_s, reading });
            }
        };
        let rates_from_imu = self.cfg.body_rates == DfRateSource::Imu;
        match plan {
            Plan::Att { time, angles } => {
                let [r, p, y] = angles.map(|c| get(c).to_radians());
                let y = y - TAU * ((y + PI) / TAU).floor();
                let reading = Reading::Attitude([r as f32, p as f32, y as f32]);
                emit(&mut self.stats, time, reading);
            }
            Plan::Imu {
                time,
                instance,
                gyro,
                accel,
            } => {
                let this = match instance {
                    Instance::Column(c) => get(c),
                    Instance::Fixed(i) => i as f64,
                };
                if this != self.cfg.imu_instance as f64 {
                    self.stats.other_instance += 1;
                    return;
                }
                if rates_from_imu {
                    let g = gyro.map(|c| get(c) as f32);
                    emit(&mut self.stats, time, Reading::Gyro(g));
                }
                let a = accel.map(|c| get(c) as f32);
                emit(&mut self.stats, time, Reading::Accel(a));
            }
            Plan::Rcou { time, channels } => {
                let pwm = channels.map(|c| get(c) as f32);
                emit(&mut self.stats, time, Reading::Pwm(pwm));
            }
            Plan::Rate { time, rates } if !rates_from_imu => {
                let g = rates.map(|c| get(c).to_radians() as f32);
                emit(&mut self.stats, time, Reading::Gyro(g));
            }
            Plan::Rate { .. } | Plan::Unused => {
                self.stats.unwanted_type += 1;
                return;
            }
        }
        if out.len() > before {
            self.stats.used += 1;
            self.stats.observations += (out.len() - before) as u64;
        }
    }

    fn plan(&mut self, f: &DfFormat) -> Plan {
        let name = f.name.as_str();
        let time = time_column(f);
        let plan = if name == names::ATT {
            time.zip(find(f, names::ATT_ANGLES))
                .map(|(time, angles)| Plan::Att { time, angles })
        } else if name == names::RATE {
            time.zip(find(f, names::RATE_RATES))
                .map(|(time, rates)| Plan::Rate { time, rates })
        } else if name == names::RCOU {
            time.zip(find(f, names::RCOU_MOTORS))
                .map(|(time, channels)| Plan::Rcou { time, channels })
        } else if let Some(fixed) = names::imu_instance_of(name) {
            let instance = match f.column(names::IMU_INSTANCE) {
                Some(c) => Instance::Column(c),
                None => Instance::Fixed(fixed),
            };
            let gyro = find(f, names::IMU_GYRO);
            let accel = find(f, names::IMU_ACCEL);
            time.zip(gyro.zip(accel))
                .map(|(time, (gyro, accel))| Plan::Imu {
                    time,
                    instance,
                    gyro,
                    accel,
                })
        } else {
            return Plan::Unused;
        };
        plan.unwrap_or_else(|| {
            self.stats
                .missing_columns
                .insert(f.name.clone(), format!("columns {}", f.columns.join(",")));
            Plan::Unused
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logs::dataflash::DfValue;

    fn msg(type_id: u8, values: &[f64]) -> DfMessage {
        DfMessage {
            type_id,
            offset: 0,
            values: values.iter().map(|&x| DfValue::Num(x)).collect(),
        }
    }

    /// A default extractor fed one record of `fmt`: it and what it read.
    fn extract_one(fmt: &DfFormat, values: &[f64]) -> (DfExtractor, Vec<Observation>) {
        let mut x = DfExtractor::new(DfConfig::default());
        let mut out = Vec::new();
        x.push(fmt, &msg(fmt.type_id, values), &mut out);
        (x, out)
    }

    fn att() -> DfFormat {
        DfFormat::new(1, 19, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw")
    }
    fn imu(name: &str, id: u8) -> DfFormat {
        DfFormat::new(
            id,
            31,
            name,
            "Iffffff",
            "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
        )
    }
    fn imu_i() -> DfFormat {
        DfFormat::new(
            5,
            32,
            "IMU",
            "QBffffff",
            "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
        )
    }

    #[test]
    fn maps_att_to_radians_on_the_boot_clock_with_yaw_wrapped() {
        let mut x = DfExtractor::new(DfConfig::default());
        let mut out = Vec::new();
        x.push(
            &att(),
            &msg(1, &[2_500_000.0, 10.0, -20.0, 270.0]),
            &mut out,
        );
        assert_eq!(out.len(), 1);
        assert!((out[0].t_s - 2.5).abs() < 1e-12);
        let Reading::Attitude(a) = out[0].reading else {
            panic!("{out:?}")
        };
        assert!((a[0] - 10f32.to_radians()).abs() < 1e-6);
        assert!((a[1] + 20f32.to_radians()).abs() < 1e-6);
        assert!((a[2] + 90f32.to_radians()).abs() < 1e-6, "270° is -90°");
    }

    #[test]
    fn takes_one_imu_instance_by_name_or_by_column() {
        let mut out = Vec::new();
        let mut x = DfExtractor::new(DfConfig {
            imu_instance: 1,
            ..Default::default()
        });
        let row = [1000.0, 0.1, 0.2, 0.3, 1.0, 2.0, -9.8];
        x.push(&imu("IMU", 2), &msg(2, &row), &mut out);
        assert!(out.is_empty());
        x.push(&imu("IMU2", 3), &msg(3, &row), &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].reading, Reading::Gyro([0.1, 0.2, 0.3]));
        assert_eq!(out[1].reading, Reading::Accel([1.0, 2.0, -9.8]));
        assert!((out[0].t_s - 1.0).abs() < 1e-12);
        out.clear();
        let with_i = |i: f64| msg(5, &[3e6, i, 0.1, 0.2, 0.3, 1.0, 2.0, -9.8]);
        x.push(&imu_i(), &with_i(0.0), &mut out);
        assert!(out.is_empty());
        x.push(&imu_i(), &with_i(1.0), &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(x.stats().other_instance, 2);
    }

    #[test]
    fn rate_only_when_asked_and_then_not_the_imu_gyro() {
        let rate = DfFormat::new(7, 15, "RATE", "Qfff", "TimeUS,R,P,Y");
        let row = msg(7, &[1e6, 90.0, 0.0, -180.0]);
        let mut out = Vec::new();
        let mut x = DfExtractor::new(DfConfig::default());
        x.push(&rate, &row, &mut out);
        assert!(out.is_empty());
        let mut x = DfExtractor::new(DfConfig {
            body_rates: DfRateSource::Rate,
            ..Default::default()
        });
        x.push(&rate, &row, &mut out);
        let Reading::Gyro(g) = out[0].reading else {
            panic!()
        };
        assert!((g[0] as f64 - PI / 2.0).abs() < 1e-6 && (g[2] as f64 + PI).abs() < 1e-6);
        out.clear();
        x.push(
            &imu("IMU", 2),
            &msg(2, &[1000.0, 0.1, 0.2, 0.3, 1.0, 2.0, -9.8]),
            &mut out,
        );
        assert_eq!(out.len(), 1, "accel only");
        assert!(matches!(out[0].reading, Reading::Accel(_)));
    }

    #[test]
    fn every_generation_of_att_imu_and_rcou_gives_the_same_observations() {
        // The FMT rows of the real logs, oldest first: Copter 3.1
        // (joeydouglas), 3.3-dev (Erle PXF 218), 3.4 (forum_log_0038), and
        // 4.1+ (one IMU message with an instance column).
        let gens = [
            (
                DfFormat::new(
                    1,
                    19,
                    "ATT",
                    "IccccCC",
                    "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw",
                ),
                DfFormat::new(
                    131,
                    31,
                    "IMU",
                    "Iffffff",
                    "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
                ),
                DfFormat::new(
                    134,
                    23,
                    "RCOU",
                    "Ihhhhhhhh",
                    "TimeMS,Chan1,Chan2,Chan3,Chan4,Chan5,Chan6,Chan7,Chan8",
                ),
                1e3,
            ),
            (
                DfFormat::new(
                    1,
                    23,
                    "ATT",
                    "IccccCCCC",
                    "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw",
                ),
                DfFormat::new(
                    131,
                    31,
                    "IMU",
                    "Iffffff",
                    "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
                ),
                DfFormat::new(
                    134,
                    31,
                    "RCOU",
                    "Ihhhhhhhhhhhh",
                    "TimeMS,Ch1,Ch2,Ch3,Ch4,Ch5,Ch6,Ch7,Ch8,Ch9,Ch10,Ch11,Ch12",
                ),
                1e3,
            ),
            (
                DfFormat::new(
                    167,
                    27,
                    "ATT",
                    "QccccCCCC",
                    "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw",
                ),
                DfFormat::new(
                    132,
                    49,
                    "IMU",
                    "QffffffIIfBB",
                    "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp,GyHlt,AcHlt",
                ),
                DfFormat::new(
                    135,
                    39,
                    "RCOU",
                    "QHHHHHHHHHHHHHH",
                    "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14",
                ),
                1e6,
            ),
            (
                DfFormat::new(
                    167,
                    28,
                    "ATT",
                    "QccccCCCCB",
                    "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF",
                ),
                DfFormat::new(
                    132,
                    54,
                    "IMU",
                    "QBffffffIIfBBHH",
                    "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
                ),
                DfFormat::new(
                    135,
                    39,
                    "RCOU",
                    "QHHHHHHHHHHHHHH",
                    "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14",
                ),
                1e6,
            ),
        ];
        let mut seen = Vec::new();
        for (att, imu, rcou, ticks_per_s) in gens {
            for f in [&att, &imu, &rcou] {
                assert!(f.decodable, "{f:?}");
            }
            // A row of the format with the named columns set, zeros elsewhere.
            let row = |f: &DfFormat, set: &[(&str, f64)]| {
                let mut v = vec![0.0; f.columns.len()];
                v[0] = 2.0 * ticks_per_s;
                for &(name, x) in set {
                    v[f.column(name).unwrap()] = x;
                }
                msg(f.type_id, &v)
            };
            let mut x = DfExtractor::new(DfConfig::default());
            let mut out = Vec::new();
            x.push(
                &att,
                &row(&att, &[("Roll", 10.0), ("Pitch", -5.0), ("Yaw", 90.0)]),
                &mut out,
            );
            let imu_row = [("GyrX", 0.1), ("GyrY", 0.2), ("GyrZ", 0.3), ("AccZ", -9.8)];
            x.push(&imu, &row(&imu, &imu_row), &mut out);
            let pwm: Vec<(&str, f64)> = rcou.columns[1..5]
                .iter()
                .zip([1100.0, 1200.0, 1300.0, 1400.0])
                .map(|(c, x)| (c.as_str(), x))
                .collect();
            x.push(&rcou, &row(&rcou, &pwm), &mut out);
            assert!(x.stats().missing_columns.is_empty(), "{:?}", x.stats());
            assert!(out.iter().all(|o| (o.t_s - 2.0).abs() < 1e-12), "{out:?}");
            seen.push(out.into_iter().map(|o| o.reading).collect::<Vec<_>>());
        }
        let r = |d: f64| d.to_radians() as f32;
        assert_eq!(
            seen[0],
            [
                Reading::Attitude([r(10.0), r(-5.0), r(90.0)]),
                Reading::Gyro([0.1, 0.2, 0.3]),
                Reading::Accel([0.0, 0.0, -9.8]),
                Reading::Pwm([1100.0, 1200.0, 1300.0, 1400.0]),
            ]
        );
        assert!(seen.iter().all(|s| *s == seen[0]), "{seen:?}");
    }

    #[test]
    fn a_format_without_a_time_column_is_named_not_used() {
        // Copter 3.0's ATT.
        let att = DfFormat::new(
            1,
            17,
            "ATT",
            "cccccCC",
            "RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw",
        );
        let (x, out) = extract_one(&att, &[0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0]);
        assert!(out.is_empty());
        assert_eq!(
            x.stats().missing_columns["ATT"],
            "columns RollIn,Roll,PitchIn,Pitch,YawIn,Yaw,NavYaw"
        );
    }

    #[test]
    fn old_rcou_channel_names_and_nan_rejection() {
        let rcou = DfFormat::new(
            9,
            23,
            "RCOU",
            "Ihhhhhhhh",
            "TimeMS,Chan1,Chan2,Chan3,Chan4,Chan5,Chan6,Chan7,Chan8",
        );
        let values = [100.0, 1100.0, 1200.0, 1300.0, 1400.0, 0.0, 0.0, 0.0, 0.0];
        let (mut x, mut out) = extract_one(&rcou, &values);
        assert_eq!(
            out[0].reading,
            Reading::Pwm([1100.0, 1200.0, 1300.0, 1400.0])
        );
        x.push(&att(), &msg(1, &[2e6, f64::NAN, 0.0, 0.0]), &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(x.stats().non_finite.get("ATT"), Some(&1));
    }
}
