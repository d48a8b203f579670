//! `uavdiag demo`: the simulated vehicle and a daemon together in one
//! process, on real UDP sockets on 127.0.0.1 (the daemon on `udpin`, as on a
//! companion computer; the vehicle on `udpout` to it, as ArduPilot's
//! `--out`). A flight in accelerated time with faults injected one after
//! another ([`demo_score::schedule`]), what the daemon sends back printed
//! live as a ground station shows it ([`Timeline`]), then the daemon asked
//! for its status as `uavdiag status` does, and a score table. The daemon
//! is pluggable (the CLI runs the real one, [`crate::daemon::run`]).

use std::future::Future;
use std::io::Write;
use std::pin::Pin;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::sync::{mpsc, oneshot, watch};

use super::demo_score::{self, Announcement, Score};
use super::demo_timeline::Timeline;
use super::link::VehicleLink;
use super::sim_vehicle::{self, Heard, SimRunSummary, SimVehicleConfig, VehicleObserver};
use crate::daemon::status_client;
use crate::diagnosis::status::StatusReport;
use crate::faults::FaultSpec;
use crate::sim::{Profile, SimConfig};

/// What a daemon needs to stop: resolved when the demo is over.
pub type Shutdown = Pin<Box<dyn Future<Output = ()> + Send>>;

/// After the flight, how long the daemon's last messages may take to arrive.
const TAIL: Duration = Duration::from_millis(500);
/// How long the daemon may take to stop.
const STOP_TIMEOUT: Duration = Duration::from_secs(10);
/// The daemon's component id (config `link.component_id`'s default).
const DAEMON_COMPONENT: u8 = 191;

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
    /// Print the daemon's NAMED_VALUE diagnosis this often (flight s; 0: never).
    pub values_every_s: f64,
    /// Ask the daemon for its status after the flight, waiting this long
    /// (None: don't ask — a stand-in daemon would not answer).
    pub status_timeout: Option<Duration>,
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
            values_every_s: 10.0,
            status_timeout: Some(Duration::from_secs(3)),
        }
    }
}

/// Everything the demo saw.
#[derive(Debug, Clone)]
pub struct DemoReport {
    pub score: Score,
    pub announcements: Vec<Announcement>,
    pub vehicle: SimRunSummary,
    /// The daemon's answer to a status request after the flight, or why
    /// there is none (None: not asked).
    pub status: Option<Result<StatusReport, String>>,
    pub wall_s: f64,
}

/// A free UDP port on 127.0.0.1 for the daemon's `udpin` (bound and
/// released: the daemon takes a connection string, not a socket).
pub fn free_udp_port() -> anyhow::Result<u16> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
    Ok(s.local_addr()?.port())
}

/// The planned faults, one line each (`clock`: what their times count from).
pub fn write_planned(
    out: &mut (dyn Write + Send),
    faults: &[FaultSpec],
    clock: &str,
) -> std::io::Result<()> {
    for f in faults {
        writeln!(
            out,
            "  fault planned: {} on {} from {:.0} s to {:.0} s{clock}",
            f.class,
            f.var,
            f.onset_s,
            f.end_s()
        )?;
    }
    Ok(())
}

/// Why a daemon task that ended before the flight did is an error.
pub fn ended_during_flight(r: Result<anyhow::Result<()>, tokio::task::JoinError>) -> anyhow::Error {
    match r {
        Ok(Ok(())) => anyhow::anyhow!("the daemon stopped during the flight"),
        Ok(Err(e)) => e.context("the daemon failed"),
        Err(e) => anyhow::anyhow!("the daemon task failed: {e}"),
    }
}

/// Starts `diagnoser` on `url` as a task; the sender stops it.
pub fn spawn_daemon<D, F>(
    diagnoser: D,
    url: String,
) -> (
    oneshot::Sender<()>,
    tokio::task::JoinHandle<anyhow::Result<()>>,
)
where
    D: FnOnce(String, Shutdown) -> F,
    F: Future<Output = anyhow::Result<()>> + Send + 'static,
{
    let (stop, stopped) = oneshot::channel::<()>();
    let shutdown: Shutdown = Box::pin(async move {
        let _ = stopped.await;
    });
    (stop, tokio::spawn(diagnoser(url, shutdown)))
}

/// The flight is over at `flight_s`: the injections left, and what the
/// daemon sent that is still on its way (it counts).
pub async fn hear_the_tail(
    out: &mut (dyn Write + Send),
    timeline: &mut Timeline<'_>,
    heard: &mut mpsc::UnboundedReceiver<Heard>,
    flight_s: f64,
) -> std::io::Result<()> {
    timeline.clock(out, f64::INFINITY, flight_s)?;
    let tail = tokio::time::sleep(TAIL);
    tokio::pin!(tail);
    loop {
        tokio::select! {
            _ = &mut tail => return Ok(()),
            Some(h) = heard.recv() => timeline.heard(out, h.flight_s, &h.header, &h.message)?,
        }
    }
}

/// After the flight, while the daemon still runs: its status asked the way
/// a ground station asks (`uavdiag status` on its `udpin` port; how its
/// inference kept up), then the daemon stopped (`stop`) and awaited.
pub async fn status_then_stop(
    port: u16,
    timeout: Option<Duration>,
    stop: oneshot::Sender<()>,
    daemon: tokio::task::JoinHandle<anyhow::Result<()>>,
) -> anyhow::Result<Option<Result<StatusReport, String>>> {
    let status = match timeout {
        Some(timeout) => Some(
            status_client::query(
                &format!("udpout:127.0.0.1:{port}"),
                timeout,
                (0, DAEMON_COMPONENT),
                None,
            )
            .await
            .map_err(|e| e.to_string()),
        ),
        None => None,
    };
    let _ = stop.send(());
    match tokio::time::timeout(STOP_TIMEOUT, daemon).await {
        Ok(Ok(Ok(()))) => Ok(status),
        Ok(Ok(Err(e))) => Err(e.context("the daemon failed while stopping")),
        Ok(Err(e)) => anyhow::bail!("the daemon task failed: {e}"),
        Err(_) => anyhow::bail!("the daemon did not stop within {STOP_TIMEOUT:?}"),
    }
}

/// The status `status_then_stop` got, as `uavdiag status` shows it.
pub fn write_status(
    out: &mut (dyn Write + Send),
    status: &Option<Result<StatusReport, String>>,
) -> std::io::Result<()> {
    match status {
        Some(Ok(r)) => {
            writeln!(
                out,
                "\nthe daemon's status after the flight (as `uavdiag status` shows it):"
            )?;
            for line in r.render().lines() {
                writeln!(out, "  {line}")?;
            }
        }
        Some(Err(e)) => writeln!(out, "\nthe daemon's status after the flight: {e}")?,
        None => {}
    }
    Ok(())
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
    write_planned(out, &plan.faults, "")?;
    let (stop_daemon, mut daemon) = spawn_daemon(diagnoser, daemon_url);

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

    let mut timeline = Timeline::new(
        &plan.faults,
        &plan.prefix,
        plan.memory_s,
        plan.values_every_s,
    );
    let vehicle_result = loop {
        tokio::select! {
            r = &mut vehicle => break r,
            r = &mut daemon => {
                // The daemon ended during the flight: nothing to demonstrate.
                let _ = stop_vehicle.send(());
                let _ = (&mut vehicle).await;
                return Err(ended_during_flight(r));
            }
            Some(h) = heard.recv() => {
                // Injections up to now first, so the lines stay in time order.
                timeline.clock(out, h.flight_s, flight_s)?;
                timeline.heard(out, h.flight_s, &h.header, &h.message)?;
            }
            Ok(()) = clock.changed() => {
                let t = *clock.borrow_and_update();
                timeline.clock(out, t, flight_s)?;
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
    hear_the_tail(out, &mut timeline, &mut heard, flight_s).await?;
    let daemon_heard = timeline.daemon_heard();
    let announcements = timeline.into_announcements();
    let status = status_then_stop(port, plan.status_timeout, stop_daemon, daemon).await?;
    if !daemon_heard {
        anyhow::bail!(
            "nothing was heard from the daemon during the {flight_s:.0} s flight: \
             the link between them did not work"
        );
    }
    let mut score = demo_score::score(&plan.faults, &announcements, plan.memory_s);
    score.healthy_watched_s = Some(demo_score::healthy_watched_s(
        &plan.faults,
        &announcements,
        plan.memory_s,
        vehicle_summary.flight_s,
    ));
    writeln!(
        out,
        "\nflight over: {:.0} s flown in {:.1} s; vehicle sent {} messages ({} faulted), heard {} from the daemon",
        vehicle_summary.flight_s,
        vehicle_summary.wall_s,
        vehicle_summary.sent.values().sum::<u64>(),
        vehicle_summary.faulted,
        vehicle_summary.link.received
    )?;
    for (c, n) in &vehicle_summary.commands {
        writeln!(out, "  daemon asked: {c} ×{n}")?;
    }
    write_status(out, &status)?;
    writeln!(out)?;
    write!(out, "{}", demo_score::table(&score))?;
    Ok(DemoReport {
        score,
        announcements,
        vehicle: vehicle_summary,
        status,
        wall_s: wall0.elapsed().as_secs_f64(),
    })
}
