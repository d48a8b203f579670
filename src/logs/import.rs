//! A whole log → a [`FlightSeries`] and an [`ImportReport`] of what the log
//! held and what the import made of it.
//!
//! The batch path is built of the incremental pieces: MAVLink (a `.tlog`, or
//! the simulator's messages) goes through [`Pipeline`], exactly as the daemon
//! drives it live; DataFlash (`.bin`, text `.log`) through [`DfExtractor`]
//! and the same [`Resampler`]. After a clock reset the series goes on with the
//! new clock's ticks (the first one invalid); `segments` says where.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::io::{self, Read};
use std::path::Path;

use mavlink::dialects::ardupilotmega::{MavAutopilot, MavMessage};
use mavlink::{MavHeader, Message};

use super::dataflash::{DataflashReader, DfItem, DfSource, DfStats, FMT_TYPE, HEAD};
use super::dataflash_arming::DfArming;
use super::dataflash_extract::{DfConfig, DfExtractStats, DfExtractor, DfRateSource};
use super::dataflash_names as names;
use super::dataflash_text::DataflashTextReader;
use super::tlog::{self, TlogItem, TlogReader, TlogStats};
use crate::series::FlightSeries;
use crate::telemetry::arming::heartbeat_armed;
use crate::telemetry::extract::{ExtractConfig, ExtractStats, GyroSource, ImuSource};
use crate::telemetry::imu_choice::PREFERENCE;
use crate::telemetry::pipeline::Pipeline;
use crate::telemetry::resample::{
    Group, ResampleConfig, ResampleConfigError, ResampleStats, Resampler, Tick,
};
use crate::telemetry::timing::{StreamTimings, TimingMeter};
use crate::variables::Var;

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportConfig {
    pub extract: ExtractConfig,
    pub resample: ResampleConfig,
    pub dataflash: DfConfig,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    Tlog,
    DataflashBin,
    DataflashText,
    /// MAVLink messages handed over in memory (the simulator).
    Messages,
}

impl fmt::Display for LogFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LogFormat::Tlog => "MAVLink telemetry log (.tlog)",
            LogFormat::DataflashBin => "DataFlash binary log (.bin)",
            LogFormat::DataflashText => "DataFlash text log (.log)",
            LogFormat::Messages => "MAVLink messages",
        })
    }
}

/// A run of ticks on one vehicle clock (a reset starts the next).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Segment {
    /// Index in the series of its first tick.
    pub first: usize,
    pub len: usize,
    /// Vehicle time of its first tick.
    pub t0_s: f64,
}

/// Variables the log could not give, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Missing {
    #[serde(serialize_with = "var_names")]
    pub vars: Vec<Var>,
    pub reason: String,
}

fn var_names<S: serde::Serializer>(vars: &[Var], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(vars.iter().map(|v| v.name()))
}

impl fmt::Display for Missing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = self.vars.iter().map(|v| v.name()).collect();
        write!(f, "{}: {}", names.join(", "), self.reason)
    }
}

/// What a log contained and what the import made of it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ImportReport {
    pub source: String,
    pub format: LogFormat,
    pub config: ImportConfig,
    /// Every message read, by type (all senders).
    pub messages: BTreeMap<String, u64>,
    /// MAVLink: messages by sender, "system/component".
    pub senders: BTreeMap<String, u64>,
    /// First and last time stamped in the log: Unix seconds of the records
    /// in a .tlog; in DataFlash, boot seconds of the records used (other
    /// types' time columns may be on other clocks, e.g. GPS time).
    pub first_time_s: Option<f64>,
    pub last_time_s: Option<f64>,
    pub tlog: Option<TlogStats>,
    pub dataflash: Option<DfStats>,
    pub extract: Option<ExtractStats>,
    pub dataflash_extract: Option<DfExtractStats>,
    pub resample: ResampleStats,
    /// How each group's observations arrived on the armed stretches (rate,
    /// jitter, drops, repeats: [`crate::telemetry::timing`]).
    pub timing: StreamTimings,
    pub ticks: usize,
    pub valid_ticks: usize,
    pub segments: Vec<Segment>,
    /// Non-finite values met in the log's fields, by message type (rejected
    /// readings are in `extract`/`dataflash_extract`).
    pub non_finite: BTreeMap<String, u64>,
    pub missing: Vec<Missing>,
    /// The vehicle's arming state at each tick: from its autopilot's
    /// HEARTBEATs (None before the first), or from a DataFlash log's EV and
    /// ARM records ([`super::dataflash_arming`]); None for a log without
    /// either. Read in the same pass as the ticks, so it lines up with them.
    #[serde(skip)]
    pub armed: Option<Vec<Option<bool>>>,
}

impl ImportReport {
    fn new(source: String, format: LogFormat, config: &ImportConfig) -> Self {
        Self {
            source,
            format,
            config: config.clone(),
            messages: BTreeMap::new(),
            senders: BTreeMap::new(),
            first_time_s: None,
            last_time_s: None,
            tlog: None,
            dataflash: None,
            extract: None,
            dataflash_extract: None,
            resample: ResampleStats::default(),
            timing: StreamTimings::default(),
            ticks: 0,
            valid_ticks: 0,
            segments: Vec::new(),
            non_finite: BTreeMap::new(),
            missing: Vec::new(),
            armed: None,
        }
    }

    /// Ticks the log says were armed, and disarmed; `None` when it says
    /// nothing of arming.
    pub fn arming_counts(&self) -> Option<(usize, usize)> {
        let armed = self.armed.as_ref()?;
        let count = |state| armed.iter().filter(|a| **a == Some(state)).count();
        Some((count(true), count(false)))
    }

    /// Time the log spans, first to last stamp.
    pub fn duration_s(&self) -> Option<f64> {
        Some(self.last_time_s? - self.first_time_s?)
    }

    fn stamp(&mut self, t: f64) {
        self.first_time_s = Some(self.first_time_s.map_or(t, |f| f.min(t)));
        self.last_time_s = Some(self.last_time_s.map_or(t, |l| l.max(t)));
    }

    /// Why no usable series can be made (empty when one can).
    pub fn problems(&self) -> Vec<String> {
        let mut p: Vec<String> = self.missing.iter().map(|m| m.to_string()).collect();
        if p.is_empty() && self.valid_ticks == 0 {
            p.push(format!(
                "no valid tick: {} ticks, all in gaps longer than max_gap_s = {} s or at clock resets",
                self.ticks, self.config.resample.max_gap_s
            ));
        }
        p
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: io::Error,
    },
    #[error("{path}: not a .tlog, DataFlash .bin or DataFlash text log (starts with {start})")]
    UnknownFormat { path: String, start: String },
    #[error(transparent)]
    Config(#[from] ResampleConfigError),
    #[error("{}: cannot make a series: {}", .0.source, .0.problems().join("; "))]
    Unusable(Box<ImportReport>),
}

/// Import a log (format recognised from its content). A log that lacks what
/// the 16 variables need is an [`ImportError::Unusable`] carrying the report.
pub fn import_file(
    path: &Path,
    cfg: &ImportConfig,
) -> Result<(FlightSeries, ImportReport), ImportError> {
    usable(scan_file(path, cfg)?)
}

/// Like [`import_file`], but a log that cannot make a usable series still
/// returns its report (and whatever series it made): for `uavdiag inspect`.
pub fn scan_file(
    path: &Path,
    cfg: &ImportConfig,
) -> Result<(FlightSeries, ImportReport), ImportError> {
    cfg.resample.validate()?;
    let source = path.display().to_string();
    let io_err = |source: io::Error| ImportError::Io {
        path: path.display().to_string(),
        source,
    };
    let format = detect_format(path)?;
    let scanned = match format {
        LogFormat::Tlog => scan_tlog(TlogReader::open(path).map_err(io_err)?, source, cfg),
        LogFormat::DataflashBin => {
            let reader = DataflashReader::open(path).map_err(io_err)?;
            scan_dataflash(reader, source, format, cfg)
        }
        LogFormat::DataflashText => {
            let reader = DataflashTextReader::open(path).map_err(io_err)?;
            scan_dataflash(reader, source, format, cfg)
        }
        // detect_format only names file formats.
        LogFormat::Messages => {
            return Err(ImportError::UnknownFormat {
                path: source,
                start: "in-memory messages".into(),
            })
        }
    };
    scanned.map_err(io_err)
}

/// Like [`scan_file`], over a log already in memory whose format is known
/// (a fuzzer's input, a test's bytes): the same readers and import, no file.
pub fn scan_bytes(
    bytes: &[u8],
    format: LogFormat,
    source: &str,
    cfg: &ImportConfig,
) -> Result<(FlightSeries, ImportReport), ImportError> {
    cfg.resample.validate()?;
    let source = source.to_string();
    let scanned = match format {
        LogFormat::Tlog => scan_tlog(TlogReader::new(bytes), source.clone(), cfg),
        LogFormat::DataflashBin => {
            scan_dataflash(DataflashReader::new(bytes), source.clone(), format, cfg)
        }
        LogFormat::DataflashText => {
            scan_dataflash(DataflashTextReader::new(bytes), source.clone(), format, cfg)
        }
        LogFormat::Messages => {
            return Err(ImportError::UnknownFormat {
                path: source,
                start: "in-memory messages are imported by series_from_messages".into(),
            })
        }
    };
    scanned.map_err(|e| ImportError::Io {
        path: source,
        source: e,
    })
}

/// MAVLink messages (the simulator's, or any) → series, through the same
/// pipeline as the daemon.
pub fn series_from_messages<I>(
    messages: I,
    cfg: &ImportConfig,
) -> Result<(FlightSeries, ImportReport), ImportError>
where
    I: IntoIterator<Item = (MavHeader, MavMessage)>,
{
    cfg.resample.validate()?;
    let mut import = MavlinkImport::new("MAVLink messages".into(), LogFormat::Messages, cfg);
    for (header, msg) in messages {
        import.push(&header, &msg);
    }
    usable(import.finish())
}

/// Recognise a log by its first bytes.
pub fn detect_format(path: &Path) -> Result<LogFormat, ImportError> {
    let mut head = Vec::with_capacity(4096);
    std::fs::File::open(path)
        .and_then(|f| f.take(4096).read_to_end(&mut head))
        .map_err(|source| ImportError::Io {
            path: path.display().to_string(),
            source,
        })?;
    if head.starts_with(&HEAD) {
        return Ok(LogFormat::DataflashBin);
    }
    if tlog::starts_with_record(&head) {
        return Ok(LogFormat::Tlog);
    }
    let text = String::from_utf8_lossy(&head);
    if text
        .lines()
        .take(50)
        .any(|l| l.trim_start().starts_with("FMT,"))
    {
        return Ok(LogFormat::DataflashText);
    }
    let start: Vec<String> = head.iter().take(12).map(|b| format!("{b:02x}")).collect();
    Err(ImportError::UnknownFormat {
        path: path.display().to_string(),
        start: if head.is_empty() {
            "nothing: the file is empty".into()
        } else {
            start.join(" ")
        },
    })
}

fn usable(
    (series, report): (FlightSeries, ImportReport),
) -> Result<(FlightSeries, ImportReport), ImportError> {
    if report.problems().is_empty() {
        Ok((series, report))
    } else {
        Err(ImportError::Unusable(Box::new(report)))
    }
}

/// The resampler config must have been validated.
fn resampler(cfg: &ResampleConfig) -> Resampler {
    Resampler::new(*cfg).unwrap_or_else(|e| unreachable!("validated config refused: {e}"))
}

fn scan_tlog<R: Read>(
    mut reader: TlogReader<R>,
    source: String,
    cfg: &ImportConfig,
) -> io::Result<(FlightSeries, ImportReport)> {
    let mut import = MavlinkImport::new(source, LogFormat::Tlog, cfg);
    for item in reader.by_ref() {
        if let TlogItem::Record(r) = item? {
            import.report.stamp(r.unix_us as f64 / 1e6);
            import.push(&r.header, &r.message);
        }
    }
    import.report.tlog = Some(reader.stats().clone());
    Ok(import.finish())
}

fn scan_dataflash<S: DfSource>(
    mut reader: S,
    source: String,
    format: LogFormat,
    cfg: &ImportConfig,
) -> io::Result<(FlightSeries, ImportReport)> {
    let mut report = ImportReport::new(source.clone(), format, cfg);
    let mut series = SeriesBuilder::new(source, &cfg.resample);
    let mut resampler = resampler(&cfg.resample);
    let mut extractor = DfExtractor::new(cfg.dataflash.clone());
    let mut arming = DfArming::default();
    let mut timing = TimingMeter::new(cfg.resample.max_jump_s);
    let mut obs = Vec::new();
    // Names the FMT records declare, to tell "declared, never logged" from
    // "not in this firmware's log at all".
    let mut declared = BTreeSet::new();
    while let Some(item) = reader.next_item()? {
        let DfItem::Message(msg) = item else { continue };
        let Some(format) = reader.format(msg.type_id) else {
            continue;
        };
        if msg.type_id == FMT_TYPE {
            if let Some(name) = msg.values.get(2).and_then(|v| v.text()) {
                declared.insert(name.to_string());
            }
        }
        *report.messages.entry(format.name.clone()).or_default() += 1;
        arming.push(format, &msg);
        extractor.push(format, &msg, &mut obs);
        for o in obs.drain(..) {
            report.stamp(o.t_s);
            timing.push(&o, arming.state());
            resampler.push(o);
            while let Some(tick) = resampler.poll() {
                series.take(tick);
                arming.tick();
            }
        }
    }
    report.non_finite = reader.stats().non_finite.clone();
    report.dataflash = Some(reader.stats().clone());
    report.dataflash_extract = Some(extractor.stats().clone());
    report.missing = missing_dataflash(&resampler, &report, &declared, &cfg.dataflash);
    report.timing = timing.finish(arming.before_first_event());
    let (series, mut report) = series.finish(report, resampler.stats());
    report.armed = arming.finish();
    Ok((series, report))
}

/// The MAVLink side of an import: counts, then the daemon's pipeline.
struct MavlinkImport {
    pipeline: Pipeline,
    series: SeriesBuilder,
    report: ImportReport,
    /// Messages by (type, system, component), to explain what is missing.
    by_sender: BTreeMap<(&'static str, u32, u8), u64>,
    /// The arming state now (from the autopilot's last HEARTBEAT), and at
    /// each tick so far; `heartbeat_seen` once the autopilot sent one.
    armed: Option<bool>,
    armed_at_tick: Vec<Option<bool>>,
    heartbeat_seen: bool,
    timing: TimingMeter,
}

impl MavlinkImport {
    /// The resampler config must have been validated.
    fn new(source: String, format: LogFormat, cfg: &ImportConfig) -> Self {
        let pipeline = Pipeline::new(cfg.extract.clone(), cfg.resample)
            .unwrap_or_else(|e| unreachable!("validated config refused: {e}"));
        Self {
            pipeline,
            series: SeriesBuilder::new(source.clone(), &cfg.resample),
            report: ImportReport::new(source, format, cfg),
            by_sender: BTreeMap::new(),
            armed: None,
            armed_at_tick: Vec::new(),
            heartbeat_seen: false,
            timing: TimingMeter::new(cfg.resample.max_jump_s),
        }
    }

    fn push(&mut self, header: &MavHeader, msg: &MavMessage) {
        let name = msg.message_name();
        *self
            .by_sender
            .entry((name, header.system_id, header.component_id))
            .or_default() += 1;
        if let MavMessage::HEARTBEAT(hb) = msg {
            let want = &self.report.config.extract;
            let from_autopilot = want
                .system_id
                .is_none_or(|s| u32::from(s) == header.system_id)
                && want.component_id.is_none_or(|c| c == header.component_id);
            if from_autopilot && hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                self.armed = Some(heartbeat_armed(hb));
                self.heartbeat_seen = true;
            }
        }
        let (timing, armed) = (&mut self.timing, self.armed);
        self.pipeline
            .push_observed(header, msg, &mut |o| timing.push(o, armed));
        while let Some(tick) = self.pipeline.poll() {
            self.series.take(tick);
            self.armed_at_tick.push(self.armed);
        }
    }

    fn finish(mut self) -> (FlightSeries, ImportReport) {
        let r = &mut self.report;
        for (&(name, sys, comp), &n) in &self.by_sender {
            *r.messages.entry(name.to_string()).or_default() += n;
            *r.senders.entry(format!("{sys}/{comp}")).or_default() += n;
        }
        let extract = self.pipeline.extractor().stats().clone();
        r.non_finite = extract
            .non_finite
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect();
        r.extract = Some(extract);
        r.missing = missing_mavlink(
            self.pipeline.resampler(),
            &self.by_sender,
            &r.config.extract,
        );
        r.armed = self.heartbeat_seen.then_some(self.armed_at_tick);
        r.timing = self.timing.finish(None);
        self.series
            .finish(self.report, self.pipeline.resampler().stats())
    }
}

/// Collects ticks into a series and its segments.
struct SeriesBuilder {
    series: FlightSeries,
    segments: Vec<Segment>,
}

impl SeriesBuilder {
    fn new(source: String, cfg: &ResampleConfig) -> Self {
        Self {
            series: FlightSeries {
                rate_hz: cfg.rate_hz,
                source,
                ..Default::default()
            },
            segments: Vec::new(),
        }
    }

    fn take(&mut self, tick: Tick) {
        let s = &mut self.series;
        let dt = 1.0 / s.rate_hz;
        let next_on_grid = |seg: &Segment| seg.t0_s + seg.len as f64 * dt;
        match self.segments.last_mut() {
            Some(seg) if (tick.t_s - next_on_grid(seg)).abs() < dt / 2.0 => seg.len += 1,
            _ => self.segments.push(Segment {
                first: s.samples.len(),
                len: 1,
                t0_s: tick.t_s,
            }),
        }
        if s.samples.is_empty() {
            s.t0_s = tick.t_s;
        }
        s.samples.push(tick.sample);
        s.valid.push(tick.valid);
    }

    fn finish(
        self,
        mut report: ImportReport,
        stats: &ResampleStats,
    ) -> (FlightSeries, ImportReport) {
        report.resample = stats.clone();
        report.ticks = self.series.len();
        report.valid_ticks = self.series.valid.iter().filter(|&&v| v).count();
        report.segments = self.segments;
        (self.series, report)
    }
}

/// Groups of which the resampler never accepted an observation.
fn never_delivered(resampler: &Resampler) -> impl Iterator<Item = Group> + '_ {
    Group::ALL
        .into_iter()
        .filter(|&g| resampler.stats().stream(g).accepted == 0)
}

/// Groups that never delivered an observation, explained for MAVLink.
fn missing_mavlink(
    resampler: &Resampler,
    by_sender: &BTreeMap<(&'static str, u32, u8), u64>,
    cfg: &ExtractConfig,
) -> Vec<Missing> {
    let count = |name: &str, wanted_only: bool| -> u64 {
        by_sender
            .iter()
            .filter(|((n, sys, comp), _)| {
                *n == name
                    && (!wanted_only
                        || (cfg.system_id.is_none_or(|s| s as u32 == *sys)
                            && cfg.component_id.is_none_or(|c| c == *comp)))
            })
            .map(|(_, k)| k)
            .sum()
    };
    let from = match (cfg.system_id, cfg.component_id) {
        (Some(s), Some(c)) => format!("system {s} component {c}"),
        (Some(s), None) => format!("system {s}"),
        (None, Some(c)) => format!("component {c}"),
        (None, None) => "any sender".into(),
    };
    let explain = |message: &str, what: &str| -> String {
        let all = count(message, false);
        let ours = count(message, true);
        if all == 0 {
            format!("no {message} in this log{what}")
        } else if ours == 0 {
            format!("{all} {message} in this log, none from {from}{what}; see --sysid/--compid")
        } else {
            format!("all {ours} {message} from {from} were rejected{what} (see the extract counts)")
        }
    };
    let imu_hint = |needed: &dyn Fn(ImuSource) -> &'static str| -> String {
        let others: Vec<String> = ImuSource::ALL
            .into_iter()
            .filter(|&s| GyroSource::Fixed(s) != cfg.gyro_source && count(needed(s), true) > 0)
            .map(|s| format!("--gyro {s}"))
            .collect();
        if others.is_empty() {
            String::new()
        } else {
            format!("; try {}", others.join(" or "))
        }
    };
    // What a fixed source lacks (`what`: rates or their accelerations), or
    // why `auto` found no IMU message to read.
    let imu_reason = |fixed: &dyn Fn(ImuSource) -> &'static str, what: &str| -> String {
        let src = match cfg.gyro_source {
            GyroSource::Fixed(s) => s,
            GyroSource::Auto => {
                let names: Vec<&str> = PREFERENCE.iter().map(|s| s.gyro_message()).collect();
                let all: u64 = names.iter().map(|n| count(n, false)).sum();
                let ours: u64 = names.iter().map(|n| count(n, true)).sum();
                let list = names.join(", ");
                return if all == 0 {
                    format!("no IMU message ({list}) in this log (gyro source auto)")
                } else if ours == 0 {
                    format!("{all} IMU messages in this log, none from {from} (gyro source auto); see --sysid/--compid")
                } else {
                    format!("none of the {ours} IMU messages from {from} was usable (gyro source auto: Unix-time stamps or NaN; see the extract counts)")
                };
            }
        };
        let src_text = format!(" ({what}gyro source {src})");
        explain(fixed(src), &src_text) + &imu_hint(fixed)
    };
    let mut out = Vec::new();
    for g in never_delivered(resampler) {
        let reason = match g {
            Group::Pwm if count("SERVO_OUTPUT_RAW", true) > 0 => format!(
                "the {} SERVO_OUTPUT_RAW from {from} are all for servo ports other than 0 (motors 1..4)",
                count("SERVO_OUTPUT_RAW", true)
            ),
            Group::Pwm => explain("SERVO_OUTPUT_RAW", ""),
            Group::Attitude => explain("ATTITUDE", ""),
            Group::Gyro => imu_reason(&ImuSource::gyro_message, ""),
            Group::Accel => imu_reason(&ImuSource::accel_message, "accelerations of "),
        };
        out.push(Missing {
            vars: g.needed_by(),
            reason,
        });
    }
    out
}

/// Groups that never delivered an observation, explained for DataFlash;
/// `declared` are the message names the log's FMT records declare.
fn missing_dataflash(
    resampler: &Resampler,
    report: &ImportReport,
    declared: &BTreeSet<String>,
    cfg: &DfConfig,
) -> Vec<Missing> {
    let has = |name: &str| report.messages.get(name).copied().unwrap_or(0) > 0;
    // No usable `message`: records without the columns looked for (their
    // columns follow), declared and never logged, or not in this log at all.
    let none = |message: &str, columns: String| {
        if has(message) {
            format!("no {message} with columns {columns} in this log")
        } else if declared.contains(message) {
            format!(
                "no {message} record in this log (its FMT declares {message}, but none was logged)"
            )
        } else {
            format!("no {message} ({columns}) in this log")
        }
    };
    let imus: Vec<&str> = names::IMU_MESSAGES
        .iter()
        .map(|&(n, _)| n)
        .filter(|n| has(n))
        .collect();
    let imu_reason = |what: &str| {
        let mut r = format!(
            "no {what} from IMU instance {} in this log",
            cfg.imu_instance
        );
        if !imus.is_empty() {
            r += &format!(" (it has {}; see --df-imu)", imus.join(", "));
        }
        r
    };
    // A used type whose format lacks the columns looked for.
    let odd_formats: String = report
        .dataflash_extract
        .iter()
        .flat_map(|s| &s.missing_columns)
        .map(|(name, cols)| format!("; {name} has {cols}"))
        .collect();
    let mut out = Vec::new();
    for g in never_delivered(resampler) {
        let reason = match g {
            Group::Pwm => none(names::RCOU, names::describe(names::RCOU_MOTORS)),
            Group::Attitude => none(names::ATT, names::describe(names::ATT_ANGLES)),
            Group::Gyro if cfg.body_rates == DfRateSource::Rate => {
                none(names::RATE, names::describe(names::RATE_RATES))
                    + " (body rates from RATE); try --df-rates imu"
            }
            Group::Gyro => {
                let what = format!("gyro (IMU {})", names::describe(names::IMU_GYRO));
                let mut r = imu_reason(&what);
                if has(names::RATE) {
                    r += "; or take the EKF's rates with --df-rates rate";
                }
                r
            }
            Group::Accel => {
                let what = format!("accelerometer (IMU {})", names::describe(names::IMU_ACCEL));
                imu_reason(&what)
            }
        };
        out.push(Missing {
            vars: g.needed_by(),
            reason: reason + &odd_formats,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logs::dataflash::{encode_fmt, encode_record};
    use crate::logs::tlog::TlogWriter;
    use mavlink::dialects::ardupilotmega::{
        ATTITUDE_DATA, RAW_IMU_DATA, SCALED_IMU2_DATA, SERVO_OUTPUT_RAW_DATA,
    };
    use mavlink::MavlinkVersion;

    const AUTOPILOT: MavHeader = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };

    /// `secs` of a hovering vehicle: ATTITUDE 20 Hz, RAW_IMU and SCALED_IMU2
    /// 50 Hz, SERVO_OUTPUT_RAW 10 Hz, roll rate a slow sine, from boot time 5 s.
    fn flight(secs: u32) -> Vec<(MavHeader, MavMessage)> {
        let mut m = Vec::new();
        for ms in (5000..5000 + secs * 1000).step_by(10) {
            let t = ms as f64 / 1e3;
            if ms % 50 == 0 {
                m.push(MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: ms,
                    roll: (0.1 * t.sin()) as f32,
                    yaw: 1.0,
                    ..Default::default()
                }));
            }
            if ms % 20 == 0 {
                let gyro = (100.0 * t.cos()) as i16;
                m.push(MavMessage::RAW_IMU(RAW_IMU_DATA {
                    time_usec: ms as u64 * 1000,
                    xgyro: gyro,
                    zacc: -1000,
                    ..Default::default()
                }));
                m.push(MavMessage::SCALED_IMU2(SCALED_IMU2_DATA {
                    time_boot_ms: ms,
                    xgyro: gyro,
                    zacc: -1000,
                    ..Default::default()
                }));
            }
            if ms % 100 == 0 {
                m.push(MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: ms * 1000,
                    servo1_raw: 1500,
                    servo2_raw: 1510,
                    servo3_raw: 1520,
                    servo4_raw: 1530,
                    ..Default::default()
                }));
            }
        }
        m.into_iter().map(|msg| (AUTOPILOT, msg)).collect()
    }

    fn unusable(r: Result<(FlightSeries, ImportReport), ImportError>) -> Box<ImportReport> {
        match r {
            Err(ImportError::Unusable(report)) => report,
            Err(e) => panic!("expected an unusable import, got {e}"),
            Ok(_) => panic!("expected an unusable import, got a series"),
        }
    }

    fn temp_path(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("uavdiag-import-{}-{name}", std::process::id()))
    }

    #[test]
    fn messages_make_a_series_on_the_tick_with_a_report() {
        let cfg = ImportConfig::default();
        let (series, report) = series_from_messages(flight(20), &cfg).unwrap();
        assert_eq!(series.rate_hz, 10.0);
        assert!((series.t0_s - 5.0).abs() < 1e-9);
        // 5.0 to 24.9 s: the last tick needs every stream at or after it.
        assert_eq!(series.len(), 200);
        assert_eq!(series.valid.iter().filter(|v| !**v).count(), 1);
        assert_eq!(report.messages["ATTITUDE"], 400);
        assert_eq!(report.messages["SERVO_OUTPUT_RAW"], 200);
        assert_eq!(report.senders["1/1"], 2600);
        assert_eq!(report.segments.len(), 1);
        assert!(report.missing.is_empty() && report.problems().is_empty());
        let s = &series.samples[100];
        let t = series.time_of(100);
        assert!((s[Var::RollRate.index()] as f64 - 0.1 * t.cos()).abs() < 2e-3);
        assert!((s[Var::Roll.index()] as f64 - 0.1 * t.sin()).abs() < 1e-3);
        assert!((s[Var::Az.index()] + 9.80665).abs() < 1e-5);
        assert_eq!(s[Var::C3.index()], 1520.0);
        let stream = report.resample.stream(Group::Gyro);
        assert!((stream.rate_hz().unwrap() - 50.0).abs() < 1e-6);
    }

    #[test]
    fn a_missing_gyro_source_is_an_error_that_says_what_to_try() {
        let no_raw: Vec<_> = flight(5)
            .into_iter()
            .filter(|(_, m)| !matches!(m, MavMessage::RAW_IMU(_)))
            .collect();
        let mut raw_imu = ImportConfig::default();
        raw_imu.extract.gyro_source = ImuSource::RawImu.into();
        let report = unusable(series_from_messages(no_raw.clone(), &raw_imu));
        assert_eq!(report.missing.len(), 2);
        let gyro = report.missing[0].to_string();
        assert_eq!(
            gyro,
            "roll_rate, pitch_rate, yaw_rate, roll_acc, pitch_acc, yaw_acc: no RAW_IMU in this \
             log (gyro source raw-imu); try --gyro scaled-imu2 or --gyro attitude"
        );
        assert!(report.missing[1]
            .to_string()
            .starts_with("ax, ay, az: no RAW_IMU"));
        // The error message carries the reasons too.
        let err = series_from_messages(no_raw.clone(), &raw_imu).unwrap_err();
        assert!(err.to_string().contains("try --gyro scaled-imu2"), "{err}");
        // Following the hint works.
        let mut cfg = ImportConfig::default();
        cfg.extract.gyro_source = ImuSource::ScaledImu2.into();
        assert!(series_from_messages(no_raw.clone(), &cfg).is_ok());
        // So does the default, auto, which finds SCALED_IMU2 by itself.
        let (_, report) = series_from_messages(no_raw, &ImportConfig::default()).unwrap();
        let x = report.extract.unwrap();
        assert_eq!(x.imu_source, Some(ImuSource::ScaledImu2));
        assert_eq!(x.imu_switches, 1);
    }

    #[test]
    fn auto_without_any_imu_message_names_them_all() {
        let no_imu: Vec<_> = flight(3)
            .into_iter()
            .filter(|(_, m)| !matches!(m, MavMessage::RAW_IMU(_) | MavMessage::SCALED_IMU2(_)))
            .collect();
        let report = unusable(series_from_messages(no_imu, &ImportConfig::default()));
        assert_eq!(
            report.missing[0].reason,
            "no IMU message (RAW_IMU, SCALED_IMU, SCALED_IMU2, SCALED_IMU3, HIGHRES_IMU) \
             in this log (gyro source auto)"
        );
        assert_eq!(report.missing[1].vars, [Var::Ax, Var::Ay, Var::Az]);
    }

    #[test]
    fn auto_reads_raw_imu_exactly_as_the_fixed_source_does() {
        let mut raw_imu = ImportConfig::default();
        raw_imu.extract.gyro_source = ImuSource::RawImu.into();
        let (fixed, _) = series_from_messages(flight(10), &raw_imu).unwrap();
        let (auto, report) = series_from_messages(flight(10), &ImportConfig::default()).unwrap();
        assert_eq!(auto.t0_s, fixed.t0_s);
        assert_eq!(auto.valid, fixed.valid);
        assert!(auto.samples == fixed.samples, "the same values");
        assert_eq!(report.extract.unwrap().imu_source, Some(ImuSource::RawImu));
    }

    #[test]
    fn messages_from_another_component_are_named_in_the_reason() {
        let elsewhere: Vec<_> = flight(3)
            .into_iter()
            .map(|(h, m)| match m {
                MavMessage::ATTITUDE(_) => (
                    MavHeader {
                        component_id: 2,
                        ..h
                    },
                    m,
                ),
                _ => (h, m),
            })
            .collect();
        let report = unusable(series_from_messages(elsewhere, &ImportConfig::default()));
        assert_eq!(
            report.missing[0].to_string(),
            "roll, pitch, yaw: 60 ATTITUDE in this log, none from component 1; see --sysid/--compid"
        );
    }

    #[test]
    fn servo_outputs_on_another_port_are_named_in_the_reason() {
        let port1: Vec<_> = flight(3)
            .into_iter()
            .map(|(h, m)| match m {
                MavMessage::SERVO_OUTPUT_RAW(d) => (
                    h,
                    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA { port: 1, ..d }),
                ),
                m => (h, m),
            })
            .collect();
        let report = unusable(series_from_messages(port1, &ImportConfig::default()));
        assert_eq!(
            report.missing[0].to_string(),
            "c1, c2, c3, c4: the 30 SERVO_OUTPUT_RAW from component 1 are all for servo ports \
             other than 0 (motors 1..4)"
        );
    }

    #[test]
    fn a_tlog_file_imports_like_its_messages() {
        let messages = flight(12);
        let path = temp_path("flight.tlog");
        let mut w = TlogWriter::new(Vec::new());
        for (i, (h, m)) in messages.iter().enumerate() {
            w.write(
                1_700_000_000_000_000 + i as u64 * 500,
                MavlinkVersion::V2,
                *h,
                m,
            )
            .unwrap();
        }
        std::fs::write(&path, w.into_inner()).unwrap();
        let cfg = ImportConfig::default();
        assert_eq!(detect_format(&path).unwrap(), LogFormat::Tlog);
        let (from_file, report) = import_file(&path, &cfg).unwrap();
        std::fs::remove_file(&path).unwrap();
        let (from_messages, _) = series_from_messages(messages, &cfg).unwrap();
        assert_eq!(from_file.samples, from_messages.samples);
        assert_eq!(from_file.valid, from_messages.valid);
        assert_eq!(report.tlog.as_ref().unwrap().records, 1560);
        assert!((report.duration_s().unwrap() - 1559.0 * 500e-6).abs() < 1e-6);
    }

    #[test]
    fn a_bin_file_is_recognised_and_imported() {
        let mut log = encode_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        log.extend(encode_fmt(1, "ATT", "Qccc", "TimeUS,Roll,Pitch,Yaw"));
        log.extend(encode_fmt(
            2,
            "IMU",
            "Qffffff",
            "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
        ));
        log.extend(encode_fmt(3, "RCOU", "QHHHH", "TimeUS,C1,C2,C3,C4"));
        for i in 0..100u64 {
            let us = 1_000_000 + i * 40_000;
            let mut imu = us.to_le_bytes().to_vec();
            for v in [0.5f32, 0.0, 0.0, 0.0, 0.0, -9.8] {
                imu.extend_from_slice(&v.to_le_bytes());
            }
            log.extend(encode_record(2, &imu));
            if i % 2 == 0 {
                let mut att = us.to_le_bytes().to_vec();
                for v in [1000i16, 0, -9000] {
                    att.extend_from_slice(&v.to_le_bytes());
                }
                log.extend(encode_record(1, &att));
                let mut rcou = us.to_le_bytes().to_vec();
                for v in [1100u16, 1200, 1300, 1400] {
                    rcou.extend_from_slice(&v.to_le_bytes());
                }
                log.extend(encode_record(3, &rcou));
            }
        }
        let path = temp_path("flight.bin");
        std::fs::write(&path, &log).unwrap();
        let result = import_file(&path, &ImportConfig::default());
        std::fs::remove_file(&path).unwrap();
        let (series, report) = result.unwrap();
        assert_eq!(report.format, LogFormat::DataflashBin);
        assert_eq!(report.messages["IMU"], 100);
        assert_eq!(series.t0_s, 1.0);
        let s = &series.samples[5];
        assert!((s[Var::Roll.index()] - 10f32.to_radians()).abs() < 1e-6);
        assert!((s[Var::Yaw.index()] + 90f32.to_radians()).abs() < 1e-6);
        assert_eq!(s[Var::RollRate.index()], 0.5);
        assert_eq!(s[Var::C4.index()], 1400.0);
    }

    /// A .bin of `formats` and `records` (type, payload), imported.
    fn import_bin(
        name: &str,
        formats: &[(u8, &str, &str, &str)],
        records: &[(u8, Vec<u8>)],
    ) -> Box<ImportReport> {
        let mut log = encode_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        for &(id, name, format, columns) in formats {
            log.extend(encode_fmt(id, name, format, columns));
        }
        for (id, payload) in records {
            log.extend(encode_record(*id, payload));
        }
        let path = temp_path(name);
        std::fs::write(&path, &log).unwrap();
        let result = import_file(&path, &ImportConfig::default());
        std::fs::remove_file(&path).unwrap();
        unusable(result)
    }

    #[test]
    fn motor_outputs_declared_but_never_logged_are_named_so() {
        // As Copter 3.1.3's joeydouglas log: RCOU in the FMTs, no record.
        let att_fmt = (
            1,
            "ATT",
            "IccccCC",
            "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw",
        );
        let imu_fmt = (
            131,
            "IMU",
            "Iffffff",
            "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ",
        );
        let mut records = Vec::new();
        for i in 0..50u32 {
            let ms = 1000 + 20 * i;
            let mut imu = ms.to_le_bytes().to_vec();
            for v in [0.0f32, 0.0, 0.0, 0.0, 0.0, -9.8] {
                imu.extend_from_slice(&v.to_le_bytes());
            }
            records.push((131, imu));
            let mut att = ms.to_le_bytes().to_vec();
            att.extend_from_slice(&[0; 12]);
            records.push((1, att));
        }
        let rcou_fmt = (
            134,
            "RCOU",
            "Ihhhhhhhh",
            "TimeMS,Chan1,Chan2,Chan3,Chan4,Chan5,Chan6,Chan7,Chan8",
        );
        let report = import_bin("declared.bin", &[att_fmt, imu_fmt, rcou_fmt], &records);
        assert_eq!(report.missing.len(), 1, "{:?}", report.missing);
        assert_eq!(
            report.missing[0].to_string(),
            "c1, c2, c3, c4: no RCOU record in this log (its FMT declares RCOU, but none was logged)"
        );
        // Not declared at all: the names looked for.
        let report = import_bin("undeclared.bin", &[att_fmt, imu_fmt], &records);
        assert_eq!(
            report.missing[0].to_string(),
            "c1, c2, c3, c4: no RCOU (C1..C4, Ch1..Ch4 or Chan1..Chan4) in this log"
        );
        // Logged with columns of no known generation: those columns.
        let odd_fmt = (134, "RCOU", "Ihhhh", "TimeMS,M1,M2,M3,M4");
        let mut with_odd = records.clone();
        with_odd.push((134, [1000u32.to_le_bytes().to_vec(), vec![0; 8]].concat()));
        let report = import_bin("odd.bin", &[att_fmt, imu_fmt, odd_fmt], &with_odd);
        assert_eq!(
            report.missing[0].to_string(),
            "c1, c2, c3, c4: no RCOU with columns C1..C4, Ch1..Ch4 or Chan1..Chan4 in this log; \
             RCOU has columns TimeMS,M1,M2,M3,M4"
        );
    }

    #[test]
    fn what_is_no_log_is_refused_by_name() {
        let path = temp_path("notes.txt");
        std::fs::write(&path, "hello, this is not a flight log\n").unwrap();
        let err = import_file(&path, &ImportConfig::default()).unwrap_err();
        std::fs::write(&path, "").unwrap();
        let empty = import_file(&path, &ImportConfig::default()).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(err, ImportError::UnknownFormat { .. }));
        assert!(err.to_string().contains("starts with 68 65 6c 6c"), "{err}");
        assert!(empty.to_string().contains("the file is empty"), "{empty}");
        let missing = import_file(&temp_path("nope.tlog"), &ImportConfig::default()).unwrap_err();
        assert!(matches!(missing, ImportError::Io { .. }), "{missing}");
    }

    #[test]
    fn a_bad_resample_config_is_refused_before_reading() {
        let mut cfg = ImportConfig::default();
        cfg.resample.rate_hz = 200.0;
        let err = series_from_messages(flight(1), &cfg).unwrap_err();
        assert!(err.to_string().contains("rate_hz = 200"), "{err}");
    }
}
