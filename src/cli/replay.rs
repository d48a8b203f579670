//! `uavdiag replay FILE --to CONN`: a recorded log re-sent with its
//! original timing, optionally faulted.

use std::path::{Path, PathBuf};

use crate::faults::FaultSpec;
use crate::vehicle::link::VehicleLink;
use crate::vehicle::replay::{replay, ReplayConfig, ReplaySummary};

/// `uavdiag replay` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recorded flight: a .tlog (8-byte big-endian Unix µs + MAVLink
    /// packet), or a DataFlash .bin or text .log (sent as the MAVLink the
    /// vehicle would have sent).
    pub file: PathBuf,
    /// Where to send it: udpout:127.0.0.1:14550 (a daemon on udpin),
    /// tcpin:0.0.0.0:5760 (a daemon with tcpout connects), udpin:, tcpout:,
    /// serial:PATH:BAUD.
    #[arg(long, value_name = "CONN")]
    pub to: String,
    /// Log time per wall-clock time: 1 original timing, 10 ten times faster,
    /// 0 as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start again at the end, until Ctrl-C.
    #[arg(long = "loop")]
    pub looped: bool,
    /// Start at this many seconds from the start of the log.
    #[arg(long, value_name = "SECONDS")]
    pub from: Option<f64>,
    /// Stop at this many seconds from the start of the log.
    #[arg(long, value_name = "SECONDS")]
    pub until: Option<f64>,
    /// Inject a sensor fault, VAR:KIND@SECONDS[+DURATION][*MAGNITUDE] with
    /// SECONDS from the start of the log. Repeatable.
    #[arg(long, value_name = "SPEC")]
    pub fault: Vec<FaultSpec>,
    /// The receiver's tick, which a drift's "per tick" refers to (Hz).
    #[arg(long, default_value_t = 10.0, value_name = "HZ")]
    pub tick_hz: f64,
}

pub fn run_cli(args: ReplayArgs) -> anyhow::Result<()> {
    let cfg = ReplayConfig {
        path: args.file,
        speed: args.speed,
        looped: args.looped,
        from_s: args.from,
        until_s: args.until,
        faults: args.fault,
        tick_hz: args.tick_hz,
    };
    let path = cfg.path.clone();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let link = VehicleLink::open(&args.to).await?;
        if let Some(a) = link.local_addr() {
            println!("replay: listening on {a}; starts when the peer connects or speaks");
        }
        let ctrl_c = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        let s = replay(cfg, link, ctrl_c).await?;
        print_summary(&path, &s);
        Ok(())
    })
}

fn print_summary(path: &Path, s: &ReplaySummary) {
    let how = if s.interrupted { " (interrupted)" } else { "" };
    println!(
        "replayed {}: {} records in {} pass(es), {:.1} s of log in {:.1} s{how}",
        path.display(),
        s.sent,
        s.passes,
        s.span_s,
        s.wall_s
    );
    if let Some(l) = &s.tlog {
        println!(
            "corrupt skipped: {} stretches ({} bytes): {} bad CRC, {} unknown id, {} bad payload, {} unsupported flags, {} garbage, {} truncated",
            l.corrupt, l.corrupt_bytes, l.bad_crc, l.unknown_id, l.bad_payload, l.unsupported_flags, l.garbage, l.truncated
        );
    }
    if let Some(d) = &s.dataflash {
        println!(
            "DataFlash: {} records, {} stretches skipped ({} bytes): {} garbage, {} bad formats, {} bad lines, {} truncated",
            d.messages, d.skipped, d.skipped_bytes, d.garbage, d.bad_formats, d.bad_lines, d.truncated
        );
    }
    if s.before_from > 0 {
        println!("before --from: {} records not sent", s.before_from);
    }
    if s.faulted > 0 {
        println!(
            "faulted: {} records rewritten by an active fault",
            s.faulted
        );
    }
    let by: Vec<String> = s.by_type.iter().map(|(k, n)| format!("{k} {n}")).collect();
    println!("by type: {}", by.join(", "));
    println!(
        "link: {} packets sent, {} dropped while down, {} send errors; {} messages heard (ignored)",
        s.link.sent, s.link.dropped_down, s.link.send_errors, s.heard
    );
}
