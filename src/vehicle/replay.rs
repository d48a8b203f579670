//! `uavdiag replay FILE --to CONN`: a recorded flight re-sent with its
//! original timing, at any speed, once or in a loop, all of it or a stretch.
//!
//! A `.tlog` is re-sent record by record at its receive stamps (read by
//! [`TlogReader`]; the mavlink crate's `file:` connection would drop them),
//! as the original bytes, so an unfaulted replay is byte-exact; a record
//! whose fields an active `--fault` rewrote is re-encoded with its original
//! header and MAVLink version. Corrupted stretches are skipped and counted.
//! A DataFlash log (`.bin` or text `.log`) becomes the MAVLink a vehicle
//! would have sent ([`DataflashMavlink`]), as system 1, component 1, at its
//! boot-clock times. A recording cannot answer commands: what the receiver
//! sends is heard and ignored.
//!
//! Times (`--from`, `--until`, fault onsets) are seconds from the log's first
//! record.

use std::collections::BTreeMap;
use std::future::Future;
use std::path::{Path, PathBuf};

use anyhow::Context;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

use super::dataflash_mavlink::DataflashMavlink;
use super::field_faults::{self, FieldFaults};
use super::healthy_std;
use super::link::{VehicleLink, VehicleLinkStats};
use super::pacer::Pacer;
use crate::faults::FaultSpec;
use crate::logs::dataflash::{DataflashReader, DfStats};
use crate::logs::dataflash_extract::DfConfig;
use crate::logs::dataflash_text::DataflashTextReader;
use crate::logs::import::{detect_format, LogFormat};
use crate::logs::tlog::{TlogItem, TlogReader, TlogStats};

#[derive(Debug, Clone)]
pub struct ReplayConfig {
    pub path: PathBuf,
    /// 1 = original timing, 10 = ten times faster, 0 = as fast as possible.
    pub speed: f64,
    /// Start again at the end, until stopped.
    pub looped: bool,
    /// Seconds from the log's start.
    pub from_s: Option<f64>,
    pub until_s: Option<f64>,
    /// Onsets in seconds from the log's start.
    pub faults: Vec<FaultSpec>,
    /// The receiver's tick (Hz), which a drift's "per tick" refers to.
    pub tick_hz: f64,
}

impl ReplayConfig {
    pub fn new(path: impl Into<PathBuf>) -> ReplayConfig {
        ReplayConfig {
            path: path.into(),
            speed: 1.0,
            looped: false,
            from_s: None,
            until_s: None,
            faults: Vec::new(),
            tick_hz: 10.0,
        }
    }

    fn validate(&self) -> anyhow::Result<()> {
        field_faults::check_specs(&self.faults)?;
        let ok = |t: Option<f64>| t.is_none_or(|t| t.is_finite() && t >= 0.0);
        if !ok(self.from_s) || !ok(self.until_s) {
            anyhow::bail!("--from/--until must be seconds ≥ 0 from the start of the log");
        }
        if let (Some(a), Some(b)) = (self.from_s, self.until_s) {
            if b <= a {
                anyhow::bail!("--until {b} must be after --from {a}");
            }
        }
        if !(self.tick_hz.is_finite() && self.tick_hz > 0.0 && self.tick_hz <= 100.0) {
            anyhow::bail!("--tick-hz {}: must be in (0, 100]", self.tick_hz);
        }
        Ok(())
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
pub struct ReplaySummary {
    /// Records sent, in all passes, and by message type.
    pub sent: u64,
    pub by_type: BTreeMap<String, u64>,
    /// Records an active fault rewrote (re-encoded).
    pub faulted: u64,
    /// Records before `--from`, read and not sent (reading stops at `--until`).
    pub before_from: u64,
    /// The reader's counts of the last pass (corrupt stretches skipped): a
    /// .tlog's, or a DataFlash log's.
    pub tlog: Option<TlogStats>,
    pub dataflash: Option<DfStats>,
    /// Completed passes over the log.
    pub passes: u32,
    /// Log seconds replayed (one pass), wall-clock seconds taken (all).
    pub span_s: f64,
    pub wall_s: f64,
    /// Messages the receiver sent us (ignored).
    pub heard: u64,
    pub link: VehicleLinkStats,
    pub interrupted: bool,
}

enum Pass {
    Done,
    Stopped,
}

/// Replays `cfg.path` on `link` until its end (or, looped, until `shutdown`).
pub async fn replay(
    cfg: ReplayConfig,
    mut link: VehicleLink,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<ReplaySummary> {
    cfg.validate()?;
    // Fail on a missing file before waiting for a peer.
    std::fs::metadata(&cfg.path).with_context(|| format!("{}", cfg.path.display()))?;
    let std = if field_faults::needs_std(&cfg.faults) {
        Some(healthy_std::of_log(&cfg.path, cfg.tick_hz)?)
    } else {
        None
    };
    let faults = FieldFaults::new(&cfg.faults, std.as_ref(), cfg.tick_hz)?;
    let mut summary = ReplaySummary::default();
    tokio::pin!(shutdown);
    tokio::select! {
        r = link.wait_up() => r?,
        _ = &mut shutdown => {
            summary.interrupted = true;
            summary.link = link.close().await;
            return Ok(summary);
        }
    }
    let wall0 = std::time::Instant::now();
    loop {
        let mut pass_faults = faults.clone();
        let outcome = one_pass(
            &cfg,
            &mut link,
            &mut pass_faults,
            &mut summary,
            &mut shutdown,
        )
        .await?;
        match outcome {
            Pass::Stopped => {
                summary.interrupted = true;
                break;
            }
            Pass::Done => summary.passes += 1,
        }
        if !cfg.looped || summary.sent == 0 {
            break;
        }
    }
    summary.wall_s = wall0.elapsed().as_secs_f64();
    summary.link = link.close().await;
    Ok(summary)
}

/// One message to send, at `t_s` on the log's clock (Unix seconds in a
/// .tlog, boot seconds in DataFlash).
struct Item {
    t_s: f64,
    header: MavHeader,
    version: MavlinkVersion,
    message: MavMessage,
    /// The packet as recorded (a .tlog); None: to be encoded.
    raw: Option<Vec<u8>>,
    offset: Option<u64>,
}

type File = std::io::BufReader<std::fs::File>;

/// The records of a log, whatever its format.
enum Source {
    Tlog(TlogReader<File>),
    Bin(DataflashMavlink<DataflashReader<File>>, u8),
    Text(DataflashMavlink<DataflashTextReader<File>>, u8),
}

impl Source {
    fn open(path: &Path) -> anyhow::Result<Source> {
        let io = |e: std::io::Error| anyhow::anyhow!("{}: {e}", path.display());
        Ok(match detect_format(path)? {
            LogFormat::Tlog => Source::Tlog(TlogReader::open(path).map_err(io)?),
            LogFormat::DataflashBin => Source::Bin(
                DataflashMavlink::new(
                    DataflashReader::open(path).map_err(io)?,
                    DfConfig::default(),
                ),
                0,
            ),
            LogFormat::DataflashText => Source::Text(
                DataflashMavlink::new(
                    DataflashTextReader::open(path).map_err(io)?,
                    DfConfig::default(),
                ),
                0,
            ),
            LogFormat::Messages => anyhow::bail!("{}: not a log file", path.display()),
        })
    }

    fn next(&mut self) -> std::io::Result<Option<Item>> {
        let (converted, seq) = match self {
            Source::Tlog(r) => loop {
                match r.next().transpose()? {
                    None => return Ok(None),
                    Some(TlogItem::Corrupt { .. }) => continue,
                    Some(TlogItem::Record(rec)) => {
                        let rec = *rec;
                        return Ok(Some(Item {
                            t_s: rec.unix_us as f64 * 1e-6,
                            header: rec.header,
                            version: rec.version,
                            message: rec.message,
                            raw: Some(rec.raw),
                            offset: Some(rec.offset),
                        }));
                    }
                }
            },
            Source::Bin(c, seq) => (c.next_message()?, seq),
            Source::Text(c, seq) => (c.next_message()?, seq),
        };
        Ok(converted.map(|(t_s, message)| {
            let header = MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: *seq,
            };
            *seq = seq.wrapping_add(1);
            Item {
                t_s,
                header,
                version: MavlinkVersion::V2,
                message,
                raw: None,
                offset: None,
            }
        }))
    }

    fn stats(&self) -> (Option<TlogStats>, Option<DfStats>) {
        match self {
            Source::Tlog(r) => (Some(r.stats().clone()), None),
            Source::Bin(c, _) => (None, Some(c.stats().clone())),
            Source::Text(c, _) => (None, Some(c.stats().clone())),
        }
    }
}

async fn one_pass<S: Future<Output = ()> + Unpin>(
    cfg: &ReplayConfig,
    link: &mut VehicleLink,
    faults: &mut FieldFaults,
    summary: &mut ReplaySummary,
    shutdown: &mut S,
) -> anyhow::Result<Pass> {
    let mut source = Source::open(&cfg.path)?;
    let tx = link.sender();
    let from = cfg.from_s.unwrap_or(0.0);
    let until = cfg.until_s.unwrap_or(f64::INFINITY);
    let mut pacer = Pacer::new(cfg.speed, from)?;
    let mut t0: Option<f64> = None;
    let mut last_rel = from;
    let mut started = false;
    let mut packet = Vec::with_capacity(280);
    let mut span = 0.0f64;
    while let Some(item) = source
        .next()
        .with_context(|| format!("reading {}", cfg.path.display()))?
    {
        let t0 = *t0.get_or_insert(item.t_s);
        let rel = (item.t_s - t0).max(0.0);
        if rel < from {
            summary.before_from += 1;
            continue;
        }
        if rel >= until {
            // The rest is later still (give or take reordering): stop reading.
            break;
        }
        if !started {
            // The clock starts at the first record sent.
            pacer.rebase(from);
            started = true;
        }
        // Stamps that go back are sent at once, never waited for.
        last_rel = last_rel.max(rel);
        span = span.max(rel - from);
        let deadline = pacer.deadline(last_rel);
        if deadline > tokio::time::Instant::now() {
            let sleep = tokio::time::sleep_until(deadline);
            tokio::pin!(sleep);
            loop {
                tokio::select! {
                    biased;
                    _ = &mut *shutdown => return Ok(Pass::Stopped),
                    m = link.recv() => {
                        if m.is_some() {
                            summary.heard += 1;
                        } else {
                            (&mut sleep).await;
                            break;
                        }
                    }
                    _ = &mut sleep => break,
                }
            }
        }
        let name = item.message.message_name();
        let mut msg = item.message;
        let faulted = !faults.is_empty() && faults.apply(rel, &mut msg);
        let bytes = match item.raw {
            Some(raw) if !faulted => raw,
            _ => {
                summary.faulted += u64::from(faulted);
                packet.clear();
                mavlink::write_versioned_msg(&mut packet, item.version, item.header, &msg)
                    .with_context(|| match item.offset {
                        Some(o) => format!("re-encoding the faulted {name} at offset {o}"),
                        None => format!("encoding {name}"),
                    })?;
                packet.clone()
            }
        };
        tx.send(bytes).await?;
        summary.sent += 1;
        *summary.by_type.entry(name.to_string()).or_default() += 1;
    }
    (summary.tlog, summary.dataflash) = source.stats();
    summary.span_s = summary.span_s.max(span);
    Ok(Pass::Done)
}
