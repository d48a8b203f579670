//! `uavdiag demo`: the simulated vehicle and the daemon together in one
//! process, on real UDP sockets on 127.0.0.1 (the daemon on `udpin`, as on a
//! companion computer; the vehicle on `udpout` to it, as ArduPilot's
//! `--out`). A flight in accelerated time with one fault of each kind
//! ([`demo_score::schedule`]), the daemon's STATUSTEXT printed as a ground
//! station shows it, with vehicle time and onset → detection latency, and a
//! summary table at the end. The demo passes only if every fault is
//! diagnosed with the right class and nothing else is alarmed.

use std::future::Future;
use std::io::Write;
use std::path::PathBuf;
use std::pin::Pin;
use std::time::{Duration, Instant};

use anyhow::Context;
use mavlink::dialects::ardupilotmega::{MavMessage, MavSeverity};
use tokio::sync::{mpsc, oneshot, watch};

use super::demo_score::{self, Announcement, Report, Score};
use super::link::VehicleLink;
use super::sim_vehicle::{self, SimRunSummary, SimVehicleConfig, VehicleObserver};
use crate::faults::FaultSpec;
use crate::sim::{Profile, SimConfig};

/// What a daemon needs to stop: resolved when the demo is over.
pub type Shutdown = Pin<Box<dyn Future<Output = ()> + Send>>;

/// After the flight, how long the daemon's last messages may take to arrive.
const TAIL: Duration = Duration::from_millis(500);
/// How long the daemon may take to stop.
const STOP_TIMEOUT: Duration = Duration::from_secs(10);

/// The demo's flight, faults and how it is judged.
#[derive(Debug, Clone)]
pub struct DemoPlan {
    pub sim: SimConfig,
    pub faults: Vec<FaultSpec>,
    pub speed: f64,
    /// How long after a fault's end an announcement still belongs to it and
    /// the daemon may still report it (its window, plus clearing).
    pub memory_s: f64,
    /// The daemon's STATUSTEXT prefix.
    pub prefix: String,
    /// The daemon's tick (Hz), for the drift's slope.
    pub tick_hz: f64,
}

impl DemoPlan {
    /// The standard demo: a mixed (manual and mission) flight from take-off
    /// to landing, the five faults of [`demo_score::schedule`].
    pub fn new(seed: u64, speed: f64) -> DemoPlan {
        DemoPlan {
            sim: SimConfig {
                seed,
                duration_s: demo_score::FLIGHT_S,
                profile: Profile::Mixed,
                truth_every: 0,
                ..SimConfig::default()
            },
            faults: demo_score::schedule(),
            speed,
            // A 100-sample window at 10 Hz, and a few seconds to clear.
            memory_s: 15.0,
            prefix: "uavdiag".to_string(),
            tick_hz: 10.0,
        }
    }
}

/// Everything the demo saw.
#[derive(Debug, Clone)]
pub struct DemoReport {
    pub score: Score,
    pub announcements: Vec<Announcement>,
    pub vehicle: SimRunSummary,
    pub wall_s: f64,
}

/// A free UDP port on 127.0.0.1 for the daemon's `udpin` (bound and
/// released: the daemon takes a connection string, not a socket).
fn free_udp_port() -> anyhow::Result<u16> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
    Ok(s.local_addr()?.port())
}

fn severity_name(s: MavSeverity) -> String {
    format!("{s:?}")
        .trim_start_matches("MAV_SEVERITY_")
        .to_string()
}

/// Runs the demo with `diagnoser` as the daemon: it is given the connection
/// string to listen on and a future that resolves when it should stop.
/// Prints live to `out`; returns what was seen and its score.
pub async fn run_demo<D, F>(
    plan: &DemoPlan,
    diagnoser: D,
    out: &mut (dyn Write + Send),
) -> anyhow::Result<DemoReport>
where
    D: FnOnce(String, Shutdown) -> F,
    F: Future<Output = anyhow::Result<()>> + Send + 'static,
{
    let wall0 = Instant::now();
    let port = free_udp_port()?;
    let daemon_url = format!("udpin:127.0.0.1:{port}");
    let vehicle_url = format!("udpout:127.0.0.1:{port}");
    let flight_s = plan.sim.duration_s;
    writeln!(
        out,
        "uavdiag demo: seed {}, {:.0} s {} flight at {}× ({}); daemon on {daemon_url}, vehicle on {vehicle_url}",
        plan.sim.seed,
        flight_s,
        format!("{:?}", plan.sim.profile).to_lowercase(),
        plan.speed,
        if plan.speed > 0.0 {
            format!("about {:.0} s", flight_s / plan.speed)
        } else {
            "as fast as possible".into()
        }
    )?;
    for f in &plan.faults {
        writeln!(
            out,
            "  fault planned: {} on {} from {:.0} s to {:.0} s",
            f.class,
            f.var,
            f.onset_s,
            f.end_s()
        )?;
    }

    let (stop_daemon, daemon_stop) = oneshot::channel::<()>();
    let shutdown: Shutdown = Box::pin(async move {
        let _ = daemon_stop.await;
    });
    let mut daemon = tokio::spawn(diagnoser(daemon_url, shutdown));

    let link = VehicleLink::open(&vehicle_url).await?;
    let (heard_tx, mut heard) = mpsc::unbounded_channel();
    let (clock_tx, mut clock) = watch::channel(0.0f64);
    let (stop_vehicle, vehicle_stop) = oneshot::channel::<()>();
    let cfg = SimVehicleConfig {
        sim: plan.sim.clone(),
        speed: plan.speed,
        faults: plan.faults.clone(),
        tick_hz: plan.tick_hz,
        ..SimVehicleConfig::default()
    };
    let observer = VehicleObserver {
        heard: Some(heard_tx),
        clock: Some(clock_tx),
    };
    let mut vehicle = tokio::spawn(sim_vehicle::run(cfg, link, observer, async move {
        let _ = vehicle_stop.await;
    }));

    let mut printer = Printer {
        plan,
        announcements: Vec::new(),
        next_marker: 0,
        markers: markers(&plan.faults),
    };
    let vehicle_result = loop {
        tokio::select! {
            r = &mut vehicle => break r,
            r = &mut daemon => {
                // The daemon ended during the flight: nothing to demonstrate.
                let _ = stop_vehicle.send(());
                let _ = (&mut vehicle).await;
                return match r {
                    Ok(Ok(())) => Err(anyhow::anyhow!("the daemon stopped during the flight")),
                    Ok(Err(e)) => Err(e.context("the daemon failed")),
                    Err(e) => Err(anyhow::anyhow!("the daemon task failed: {e}")),
                };
            }
            Some(h) = heard.recv() => printer.heard(out, h.flight_s, &h.message)?,
            Ok(()) = clock.changed() => {
                let t = *clock.borrow_and_update();
                printer.clock(out, t)?;
            }
        }
    };
    let vehicle_summary = match vehicle_result {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => {
            let _ = stop_daemon.send(());
            return Err(e.context("the simulated vehicle failed"));
        }
        Err(e) => {
            let _ = stop_daemon.send(());
            return Err(anyhow::anyhow!("the vehicle task failed: {e}"));
        }
    };
    printer.clock(out, f64::INFINITY)?;
    // The vehicle is silent now; what the daemon still sends is its last word.
    let tail = tokio::time::sleep(TAIL);
    tokio::pin!(tail);
    loop {
        tokio::select! {
            _ = &mut tail => break,
            Some(h) = heard.recv() => printer.heard(out, h.flight_s, &h.message)?,
        }
    }
    let _ = stop_daemon.send(());
    match tokio::time::timeout(STOP_TIMEOUT, daemon).await {
        Ok(Ok(Ok(()))) => {}
        Ok(Ok(Err(e))) => return Err(e.context("the daemon failed while stopping")),
        Ok(Err(e)) => anyhow::bail!("the daemon task failed: {e}"),
        Err(_) => anyhow::bail!("the daemon did not stop within {STOP_TIMEOUT:?}"),
    }
    let score = demo_score::score(&plan.faults, &printer.announcements, plan.memory_s);
    writeln!(
        out,
        "\nflight over: {:.0} s flown in {:.1} s; vehicle sent {} messages ({} faulted), heard {}",
        vehicle_summary.flight_s,
        wall0.elapsed().as_secs_f64(),
        vehicle_summary.sent.values().sum::<u64>(),
        vehicle_summary.faulted,
        vehicle_summary.link.received
    )?;
    for (c, n) in &vehicle_summary.commands {
        writeln!(out, "  daemon asked: {c} ×{n}")?;
    }
    writeln!(out)?;
    write!(out, "{}", demo_score::table(&score))?;
    Ok(DemoReport {
        score,
        announcements: printer.announcements,
        vehicle: vehicle_summary,
        wall_s: wall0.elapsed().as_secs_f64(),
    })
}

/// Onsets and ends in time order: (time, fault index, is onset).
fn markers(faults: &[FaultSpec]) -> Vec<(f64, usize, bool)> {
    let mut m: Vec<(f64, usize, bool)> = faults
        .iter()
        .enumerate()
        .flat_map(|(i, f)| [(f.onset_s, i, true), (f.end_s(), i, false)])
        .collect();
    m.sort_by(|a, b| a.0.total_cmp(&b.0));
    m
}

struct Printer<'a> {
    plan: &'a DemoPlan,
    announcements: Vec<Announcement>,
    markers: Vec<(f64, usize, bool)>,
    next_marker: usize,
}

impl Printer<'_> {
    /// Vehicle time has reached `t`: announce the injections it passed.
    fn clock(&mut self, out: &mut (dyn Write + Send), t: f64) -> std::io::Result<()> {
        while let Some(&(tm, i, onset)) = self.markers.get(self.next_marker) {
            if tm > t || tm > self.plan.sim.duration_s {
                break;
            }
            self.next_marker += 1;
            let f = &self.plan.faults[i];
            if onset {
                writeln!(
                    out,
                    "[{tm:6.1} s] >>> injecting {} on {} (until {:.0} s)",
                    f.class,
                    f.var,
                    f.end_s()
                )?;
            } else {
                writeln!(
                    out,
                    "[{tm:6.1} s] <<< {} {} removed: {} healthy again",
                    f.class, f.var, f.var
                )?;
            }
        }
        Ok(())
    }

    fn heard(
        &mut self,
        out: &mut (dyn Write + Send),
        t: f64,
        msg: &MavMessage,
    ) -> std::io::Result<()> {
        let MavMessage::STATUSTEXT(s) = msg else {
            return Ok(());
        };
        let text = String::from_utf8_lossy(&s.text[..])
            .trim_end_matches('\0')
            .to_string();
        let Some(a) = demo_score::parse(&self.plan.prefix, t, s.severity, &text) else {
            return Ok(());
        };
        // Injections up to now first, so the lines stay in time order.
        self.clock(out, t)?;
        let note = match &a.report {
            Report::Fault { .. } => match self
                .plan
                .faults
                .iter()
                .find(|f| t >= f.onset_s && t < f.end_s() + self.plan.memory_s)
            {
                Some(f) => format!(
                    "   ← {} {} injected at {:.0} s: +{:.1} s",
                    f.class,
                    f.var,
                    f.onset_s,
                    t - f.onset_s
                ),
                None => "   ← no fault injected: FALSE ALARM".to_string(),
            },
            _ => String::new(),
        };
        writeln!(
            out,
            "[{t:6.1} s] {:<8} {text}{note}",
            severity_name(a.severity)
        )?;
        self.announcements.push(a);
        Ok(())
    }
}

/// `uavdiag demo` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Seed of the simulated flight (airframe, wind, pilot, mission, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Vehicle time per wall-clock time (10: the 450 s flight takes about 45 s).
    #[arg(long, default_value_t = 10.0)]
    pub speed: f64,
    /// Weights file of the daemon's model.
    #[arg(long, value_name = "PATH", default_value = "models/stdgcn.safetensors")]
    pub model: PathBuf,
}
