//! The live half of `uavdiag sim`: with `--to CONN` the simulated flight is
//! flown as a MAVLink vehicle instead of being written offline.

use std::path::PathBuf;

use crate::faults::FaultSpec;
use crate::sim::SimConfig;

use crate::vehicle::link::VehicleLink;
use crate::vehicle::sim_vehicle::{self, SimRunSummary, SimVehicleConfig, VehicleObserver};

#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// Be a live MAVLink vehicle on this connection: udpout:127.0.0.1:14550
    /// (to a daemon on udpin), tcpin:0.0.0.0:5760 (a daemon with tcpout
    /// connects, as to SITL), udpin:, tcpout:, serial:PATH:BAUD.
    #[arg(long, value_name = "CONN")]
    pub to: Option<String>,
    /// Vehicle time per wall-clock time: 1 real time, 10 ten times faster,
    /// 0 as fast as possible.
    #[arg(long, default_value_t = 1.0, requires = "to")]
    pub speed: f64,
    /// Inject a sensor fault, VAR:KIND@SECONDS[+DURATION][*MAGNITUDE] with
    /// SECONDS from the start of the simulation, e.g. roll_rate:bias@60+30.
    /// Repeatable.
    #[arg(long, value_name = "SPEC", requires = "to")]
    pub fault: Vec<FaultSpec>,
    /// Reboot the autopilot at this many seconds: silent a moment, then its
    /// boot clock, sequence numbers and stream rates start again.
    #[arg(long, value_name = "SECONDS", requires = "to")]
    pub reboot_at: Option<f64>,
    /// Record what the vehicle sends to this .tlog.
    #[arg(long, value_name = "FILE.tlog", requires = "to")]
    pub record: Option<PathBuf>,
    /// Stream-group rate before anyone asks (ArduPilot's SRn_ parameters,
    /// Hz); 0, ArduCopter's default, sends only HEARTBEAT until asked.
    #[arg(long, default_value_t = 0.0, value_name = "HZ", requires = "to")]
    pub stream_rate: f64,
    /// The receiver's tick, which a drift's "per tick" refers to (Hz).
    #[arg(long, default_value_t = 10.0, value_name = "HZ", requires = "to")]
    pub tick_hz: f64,
    /// The vehicle's MAVLink system id.
    #[arg(long, default_value_t = 1, requires = "to")]
    pub system_id: u8,
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

/// Fly `sim` live on `args.to` until the end of the flight or Ctrl-C.
pub fn run_cli(sim: SimConfig, args: LiveArgs) -> anyhow::Result<()> {
    let Some(to) = args.to.clone() else {
        anyhow::bail!("--to CONN is needed for a live vehicle");
    };
    let cfg = SimVehicleConfig {
        sim,
        speed: args.speed,
        faults: args.fault,
        reboot_at_s: args.reboot_at,
        record: args.record.clone(),
        stream_rate_hz: args.stream_rate,
        tick_hz: args.tick_hz,
        system_id: args.system_id,
    };
    runtime()?.block_on(async move {
        let link = VehicleLink::open(&to).await?;
        match link.local_addr() {
            Some(a) if to.starts_with("tcpin") => {
                println!("vehicle: listening on tcp {a}; the flight starts when a client connects")
            }
            Some(a) => println!(
                "vehicle: listening on udp {a}; the flight starts when a peer speaks \
                 (a daemon on udpout needs a fixed link.system_id to speak first)"
            ),
            None => println!("vehicle: system {} on {to}", cfg.system_id),
        }
        for f in &cfg.faults {
            println!("fault: {f}");
        }
        let ctrl_c = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        let summary = sim_vehicle::run(cfg, link, VehicleObserver::default(), ctrl_c).await?;
        print_summary(&summary, args.record.as_deref());
        Ok(())
    })
}

fn print_summary(s: &SimRunSummary, record: Option<&std::path::Path>) {
    let how = if s.interrupted { " (interrupted)" } else { "" };
    println!(
        "flew {:.1} s of flight in {:.1} s{how}",
        s.flight_s, s.wall_s
    );
    let sent: Vec<String> = s.sent.iter().map(|(k, n)| format!("{k} {n}")).collect();
    println!(
        "sent: {}",
        if sent.is_empty() {
            "nothing".into()
        } else {
            sent.join(", ")
        }
    );
    if s.faulted > 0 {
        println!(
            "faulted: {} messages rewritten by an active fault",
            s.faulted
        );
    }
    for (c, n) in &s.commands {
        println!("command: {c} ×{n}");
    }
    if s.rebooted {
        println!("rebooted once");
    }
    let l = &s.link;
    println!(
        "link: {} packets sent, {} dropped while down, {} send errors, {} received",
        l.sent, l.dropped_down, l.send_errors, l.received
    );
    if let Some(p) = record {
        println!("recorded: {}", p.display());
    }
}
