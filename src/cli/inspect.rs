//! `uavdiag inspect FILE`: what a log contains and what the import made of
//! it — message counts, time span, stream rates, corrupt and skipped data,
//! NaN counts, gaps and clock resets, and which of the 16 variables could be
//! derived (and why not); with `--stats`, how its signals compare with the
//! simulator's ([`super::inspect_stats`]).

use std::fmt::Write as _;
use std::path::PathBuf;

use super::inspect_stats::{log_stats, SimRangeArgs};
use crate::logs::dataflash_extract::DfRateSource;
use crate::logs::import::{scan_file, ImportConfig, ImportReport};
use crate::telemetry::extract::{ExtractStats, GyroSource};
use crate::telemetry::resample::Group;

/// Import options, shared by every command that reads logs.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ImportArgs {
    /// Body-rate source: auto (default: RAW_IMU when the log has it, else
    /// SCALED_IMU, SCALED_IMU2, SCALED_IMU3 or HIGHRES_IMU, whichever
    /// streams), raw-imu, scaled-imu, scaled-imu2, scaled-imu3, highres-imu,
    /// attitude (EKF rates; accelerations from RAW_IMU).
    #[arg(long)]
    pub gyro: Option<GyroSource>,
    /// Only messages from this system id (default: any).
    #[arg(long)]
    pub sysid: Option<u8>,
    /// Only messages from this component id (default 1, the autopilot; 0 = any).
    #[arg(long)]
    pub compid: Option<u8>,
    /// Tick rate, Hz (default 10, at most 50).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Longest silence of a stream that interpolation may bridge, seconds (default 0.5).
    #[arg(long)]
    pub max_gap: Option<f64>,
    /// A clock jump ahead beyond this restarts the resampler, seconds (default 10).
    #[arg(long)]
    pub max_jump: Option<f64>,
    /// DataFlash: IMU instance for gyro and accelerometer (default 0).
    #[arg(long)]
    pub df_imu: Option<u8>,
    /// DataFlash: body rates from imu (default) or rate (RATE R/P/Y, the EKF's view).
    #[arg(long)]
    pub df_rates: Option<DfRateSource>,
}

impl ImportArgs {
    /// The defaults, with what was given on the command line.
    pub fn config(&self) -> ImportConfig {
        let mut c = ImportConfig::default();
        if let Some(g) = self.gyro {
            c.extract.gyro_source = g;
        }
        if self.sysid.is_some() {
            c.extract.system_id = self.sysid;
        }
        if let Some(id) = self.compid {
            c.extract.component_id = (id != 0).then_some(id);
        }
        if let Some(r) = self.rate {
            c.resample.rate_hz = r;
        }
        if let Some(g) = self.max_gap {
            c.resample.max_gap_s = g;
        }
        if let Some(j) = self.max_jump {
            c.resample.max_jump_s = j;
        }
        if let Some(i) = self.df_imu {
            c.dataflash.imu_instance = i;
        }
        if let Some(r) = self.df_rates {
            c.dataflash.body_rates = r;
        }
        c
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct InspectArgs {
    /// A .tlog, DataFlash .bin or DataFlash text .log.
    pub file: PathBuf,
    #[command(flatten)]
    pub import: ImportArgs,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also each variable's level, spread and tick-to-tick noise on the
    /// valid (armed) ticks, beside their range over simulated flights.
    #[arg(long)]
    pub stats: bool,
    #[command(flatten)]
    pub sim: SimRangeArgs,
}

pub fn run_cli(args: InspectArgs) -> anyhow::Result<()> {
    let (series, report) = scan_file(&args.file, &args.import.config())?;
    let stats = match args.stats && !series.is_empty() {
        true => Some(log_stats(series, report.armed.as_deref(), &args.sim)?),
        false => None,
    };
    if args.json {
        let value = match &stats {
            Some(s) => serde_json::json!({ "report": report, "stats": s }),
            None => serde_json::to_value(&report)?,
        };
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print!("{}", render(&report));
        if let Some(s) = &stats {
            print!("{}", super::inspect_stats::render(s));
        }
    }
    let problems = report.problems();
    if !problems.is_empty() {
        anyhow::bail!(
            "{} cannot be imported: {}",
            args.file.display(),
            problems.join("; ")
        );
    }
    Ok(())
}

/// The gyro source setting, and with `auto` what it read: `auto
/// (SCALED_IMU)`, `auto (SCALED_IMU at the end; 1 switch)`, `auto (no IMU
/// message)`.
pub fn gyro_source_text(setting: GyroSource, x: &ExtractStats) -> String {
    match (setting, x.imu_source) {
        (GyroSource::Fixed(s), _) => s.to_string(),
        (GyroSource::Auto, None) => "auto (no IMU message)".into(),
        (GyroSource::Auto, Some(s)) if x.imu_switches <= 1 => {
            format!("auto ({})", s.gyro_message())
        }
        (GyroSource::Auto, Some(s)) => {
            let n = x.imu_switches - 1;
            let plural = if n == 1 { "" } else { "es" };
            format!("auto ({} at the end; {n} switch{plural})", s.gyro_message())
        }
    }
}

/// The report as text for a person.
pub fn render(r: &ImportReport) -> String {
    let mut o = String::new();
    let cfg = &r.config;
    let _ = writeln!(o, "file:     {}", r.source);
    let _ = writeln!(o, "format:   {}", r.format);
    if let (Some(a), Some(b)) = (r.first_time_s, r.last_time_s) {
        let clock = match r.format {
            crate::logs::import::LogFormat::Tlog => "Unix time of the records",
            _ => "vehicle clock of the records used",
        };
        let _ = writeln!(o, "span:     {a:.3} .. {b:.3} s ({:.1} s, {clock})", b - a);
    }
    if let Some(t) = &r.tlog {
        let _ = writeln!(
            o,
            "records:  {} good, {} corrupt ({} bytes): {} bad CRC, {} unknown id, {} bad payload, {} unsupported flags, {} garbage, {} truncated",
            t.records, t.corrupt, t.corrupt_bytes, t.bad_crc, t.unknown_id, t.bad_payload,
            t.unsupported_flags, t.garbage, t.truncated
        );
    }
    if let Some(d) = &r.dataflash {
        let _ = writeln!(
            o,
            "records:  {} messages, {} formats; skipped {} stretches ({} bytes): {} garbage, {} bad formats, {} bad lines, {} truncated; {} undecodable",
            d.messages, d.formats, d.skipped, d.skipped_bytes, d.garbage, d.bad_formats,
            d.bad_lines, d.truncated, d.undecodable
        );
    }
    if !r.senders.is_empty() {
        let s: Vec<String> = r.senders.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        let _ = writeln!(o, "senders:  {} (system/component: messages)", s.join(", "));
    }
    let _ = writeln!(o, "messages: {} types", r.messages.len());
    for line in columns(r.messages.iter().map(|(k, v)| format!("{k} {v}")), 4) {
        let _ = writeln!(o, "  {line}");
    }
    if let Some(x) = &r.extract {
        let sys = cfg
            .extract
            .system_id
            .map_or("any".into(), |s| s.to_string());
        let comp = cfg
            .extract
            .component_id
            .map_or("any".into(), |c| c.to_string());
        let _ = writeln!(
            o,
            "extract:  gyro source {}, system {sys}, component {comp}: {} of {} messages used, {} observations; ignored: {} other system, {} other component, {} unwanted type, {} servo port != 0; rejected readings: {} NaN/Inf {:?}, {} Unix-time stamps",
            gyro_source_text(cfg.extract.gyro_source, x), x.used, x.messages, x.observations, x.other_system,
            x.other_component, x.unwanted_type, x.other_port,
            x.non_finite.values().sum::<u64>(), x.non_finite, x.unix_time
        );
    }
    if let Some(x) = &r.dataflash_extract {
        let _ = writeln!(
            o,
            "extract:  IMU instance {}, body rates from {}: {} of {} messages used, {} observations; ignored: {} unwanted type, {} other IMU instance; rejected readings: {} NaN/Inf {:?}",
            cfg.dataflash.imu_instance, cfg.dataflash.body_rates, x.used, x.messages,
            x.observations, x.unwanted_type, x.other_instance,
            x.non_finite.values().sum::<u64>(), x.non_finite
        );
    }
    let nan: Vec<String> = r
        .non_finite
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    let _ = writeln!(
        o,
        "NaN/Inf:  {}",
        if nan.is_empty() {
            "none".to_string()
        } else {
            nan.join(", ")
        }
    );
    let _ = writeln!(o, "streams (vehicle clock):");
    for g in Group::ALL {
        let s = r.resample.stream(g);
        let rate = s.rate_hz().map_or("-".into(), |h| format!("{h:.2} Hz"));
        let _ = writeln!(
            o,
            "  {:<9} {:>7} obs  {:>9}  longest silence {:.2} s  out of order {}  duplicates {}",
            g.name(),
            s.accepted,
            rate,
            s.max_interval_s,
            s.out_of_order,
            s.duplicates
        );
    }
    let _ = writeln!(o, "timing (armed; src/telemetry/timing.rs):");
    for g in Group::ALL {
        let Some(t) = r.timing.group(g) else {
            let _ = writeln!(o, "  {:<9} too few intervals", g.name());
            continue;
        };
        let _ = writeln!(
            o,
            "  {:<9} {:>7} intervals  {:>6.2} Hz  period {:.1} ms  jitter {:.2} ms ({:.1} %)  drops {:.2} %  duplicates {:.2} %  repeats {:.2} % (isolated {:.2} %)",
            g.name(),
            t.intervals,
            t.rate_hz,
            t.period_s * 1e3,
            t.jitter_s * 1e3,
            100.0 * t.jitter_share(),
            100.0 * t.drops,
            100.0 * t.duplicates,
            100.0 * t.repeats,
            100.0 * t.isolated_repeats
        );
    }
    let rs = &r.resample;
    let pct = if r.ticks > 0 {
        100.0 * r.valid_ticks as f64 / r.ticks as f64
    } else {
        0.0
    };
    let _ = writeln!(
        o,
        "ticks:    {} at {} Hz ({:.1} s), {} valid ({pct:.1} %), {} gaps (silence > {} s), {} non-finite observations dropped",
        r.ticks,
        cfg.resample.rate_hz,
        r.ticks as f64 / cfg.resample.rate_hz,
        r.valid_ticks,
        rs.gaps,
        cfg.resample.max_gap_s,
        rs.non_finite
    );
    let _ = writeln!(
        o,
        "clock:    {} resets ({} back: reboot, {} jumps ahead > {} s); {} segment(s)",
        rs.clock_resets(),
        rs.clock_back,
        rs.clock_jumps,
        cfg.resample.max_jump_s,
        r.segments.len()
    );
    for s in &r.segments {
        let _ = writeln!(
            o,
            "  ticks {}..{}: vehicle time {:.1} .. {:.1} s",
            s.first,
            s.first + s.len,
            s.t0_s,
            s.t0_s + (s.len.saturating_sub(1)) as f64 / cfg.resample.rate_hz
        );
    }
    let _ = match r.arming_counts() {
        Some((armed, disarmed)) => writeln!(
            o,
            "arming:   {armed} of {} ticks armed, {disarmed} disarmed (left out of training and evaluation)",
            r.ticks
        ),
        None => writeln!(o, "arming:   unknown (no HEARTBEAT or arming record): every tick is used"),
    };
    if r.missing.is_empty() {
        let _ = writeln!(o, "variables: all 16 derived");
    } else {
        let _ = writeln!(o, "variables: cannot derive");
        for m in &r.missing {
            let _ = writeln!(o, "  {m}");
        }
    }
    o
}

/// Lay items out in rows of `n`, each column padded.
fn columns(items: impl Iterator<Item = String>, n: usize) -> Vec<String> {
    let items: Vec<String> = items.collect();
    let width = items.iter().map(|s| s.len()).max().unwrap_or(0) + 2;
    items
        .chunks(n)
        .map(|row| {
            row.iter()
                .map(|s| format!("{s:<width$}"))
                .collect::<String>()
                .trim_end()
                .to_string()
        })
        .collect()
}
