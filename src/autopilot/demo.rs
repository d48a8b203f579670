//! `uavdiag demo --autopilot PATH`: the demo with the real autopilot,
//! ArduPilot Copter SITL, in place of the built-in vehicle.
//!
//! - SITL flies a seeded GUIDED flight ([`scripted_flight`]) driven on its
//!   SERIAL0 by our ground station; its SERIAL1 streams to the daemon (the
//!   README's "extra output" wiring) through a [`FaultRelay`].
//! - The demo's faults go in where ArduPilot can make them: a gyro bias or
//!   scale and an accelerometer bias through IMU1's SIM_ parameters
//!   ([`sim_param_for`]), sized by this flight's healthy std; every other
//!   fault (a dead axis, one frozen axis, a drifting attitude, a motor
//!   output) into the telemetry fields by the relay. The table says which.
//! - The flight clock is vehicle time since arming; the daemon's messages
//!   are heard at the relay, printed as a ground station shows them, and
//!   scored as the built-in demo scores them ([`demo_score`]).

use std::cell::RefCell;
use std::io::Write;
use std::path::Path;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::Context;

use super::fault_relay::FaultRelay;
use super::fault_schedule::FaultSchedule;
use super::flight_plan::FlightPlan;
use super::ground_station::GroundStation;
use super::scripted_flight::{self, FlightHooks};
use super::sim_fault::{sim_param_for, SimFault};
use super::sitl::Sitl;
use crate::diagnosis::status::StatusReport;
use crate::faults::FaultSpec;
use crate::vehicle::demo::{
    ended_during_flight, free_udp_port, hear_the_tail, spawn_daemon, status_then_stop,
    write_planned, write_status, DemoPlan, Shutdown,
};
use crate::vehicle::demo_score::{self, Announcement, Score};
use crate::vehicle::demo_timeline::Timeline;
use crate::vehicle::field_faults::FieldFaults;

/// Faults are sized this long before the first onset, on the flight so far.
const MEASURE_BEFORE_S: f64 = 2.0;
/// The flight clock starts at arming; the legs end this much before the
/// planned flight time, which leaves the take-off in it.
const TAKEOFF_S: f64 = 10.0;

/// How one fault was put in.
#[derive(Debug, Clone, PartialEq)]
pub enum Injection {
    /// Through ArduPilot's own sensor simulation: parameter and value.
    SimParam(String, f32),
    /// Into the telemetry fields, by the relay.
    Fields,
}

/// Everything the demo saw.
#[derive(Debug, Clone)]
pub struct AutopilotDemoReport {
    pub score: Score,
    pub announcements: Vec<Announcement>,
    pub injections: Vec<(FaultSpec, Injection)>,
    /// ArduPilot's own STATUSTEXTs during the flight (vehicle ms, text).
    pub autopilot_texts: Vec<(u32, String)>,
    pub status: Option<Result<StatusReport, String>>,
    pub wall_s: f64,
}

/// The demo's faults on the flight clock: the SIM_ ones set and cleared by
/// the ground station, the field ones armed in the relay.
struct DemoFaults<'a> {
    relay: &'a FaultRelay,
    faults: &'a [FaultSpec],
    tick_hz: f64,
    armed_ms: u32,
    /// The faults ArduPilot makes, on the flight clock.
    sim: FaultSchedule,
    injections: Vec<(FaultSpec, Injection)>,
    sized: bool,
    texts_seen: usize,
}

impl DemoFaults<'_> {
    fn flight_s(&self, gs: &GroundStation) -> f64 {
        (f64::from(gs.now_ms()) - f64::from(self.armed_ms)) / 1000.0
    }

    /// Measures std(x) on the flight so far and decides how each fault goes in.
    fn size(&mut self, say: &mut dyn FnMut(&str)) -> anyhow::Result<()> {
        let std = self.relay.healthy_std(self.tick_hz)?;
        let mut fields = Vec::new();
        for f in self.faults {
            match sim_param_for(f, std[f.var.index()]) {
                Some((param, value)) => {
                    say(&format!(
                        "{} {} will go in through ArduPilot: {param}={value:.4}",
                        f.class, f.var
                    ));
                    self.injections
                        .push((f.clone(), Injection::SimParam(param.clone(), value)));
                    self.sim.planned.push(SimFault {
                        param,
                        value,
                        at_s: f.onset_s,
                        for_s: f.duration_s,
                    });
                }
                None => {
                    self.injections.push((f.clone(), Injection::Fields));
                    fields.push(f.clone());
                }
            }
        }
        let field_faults = FieldFaults::new(&fields, Some(&std), self.tick_hz)
            .context("the faults the relay puts into the telemetry")?;
        self.relay.arm(field_faults);
        self.sized = true;
        Ok(())
    }
}

impl FlightHooks for DemoFaults<'_> {
    async fn armed(
        &mut self,
        _: &mut GroundStation,
        armed_ms: u32,
        _: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        self.armed_ms = armed_ms;
        self.relay.set_origin(armed_ms);
        Ok(())
    }

    async fn step(
        &mut self,
        gs: &mut GroundStation,
        _: u32,
        say: &mut dyn FnMut(&str),
    ) -> anyhow::Result<()> {
        let t = self.flight_s(gs);
        let first = self
            .faults
            .iter()
            .map(|f| f.onset_s)
            .fold(f64::INFINITY, f64::min);
        if !self.sized && t >= first - MEASURE_BEFORE_S {
            self.size(say)?;
        }
        // The timeline already shows each injection: the schedule is quiet.
        self.sim.set_due(gs, self.armed_ms, &mut |_| {}).await?;
        let texts = gs.state().statustexts;
        for (ms, text) in &texts[self.texts_seen..] {
            let s = (f64::from(*ms) - f64::from(self.armed_ms)) / 1000.0;
            say(&format!("[{s:6.1} s] ArduPilot: {text}"));
        }
        self.texts_seen = texts.len();
        Ok(())
    }
}

/// Runs the demo against the SITL binary `autopilot` with `diagnoser` as
/// the daemon (given its `udpin` connection string and a stop future);
/// `plan.speed` is SITL's speed-up. Prints live to `out`.
pub async fn run_autopilot_demo<D, F>(
    plan: &DemoPlan,
    autopilot: &Path,
    diagnoser: D,
    out: &mut (dyn Write + Send),
) -> anyhow::Result<AutopilotDemoReport>
where
    D: FnOnce(String, Shutdown) -> F,
    F: std::future::Future<Output = anyhow::Result<()>> + Send + 'static,
{
    let wall0 = Instant::now();
    let flight_s = plan.sim.duration_s;
    let port = free_udp_port()?;
    let daemon_url = format!("udpin:127.0.0.1:{port}");
    let (relay, mut heard) = FaultRelay::start(port).await?;
    let sitl = Sitl::start(
        autopilot,
        plan.speed,
        &[
            "--serial1".into(),
            format!("udpclient:127.0.0.1:{}", relay.autopilot_port()),
        ],
    )?;
    writeln!(
        out,
        "uavdiag demo: ArduPilot SITL {} (pid {}), seed {}, {flight_s:.0} s flight at {}×; \
         daemon on {daemon_url}, SITL SERIAL1 → relay 127.0.0.1:{} → daemon",
        autopilot.display(),
        sitl.pid(),
        plan.sim.seed,
        plan.speed,
        relay.autopilot_port()
    )?;
    write_planned(out, &plan.faults, " after arming")?;
    let (stop_daemon, mut daemon) = spawn_daemon(diagnoser, daemon_url);

    let url = format!("tcpout:127.0.0.1:{}", sitl.serial0_port());
    let mut gs =
        GroundStation::connect(&url, Box::new(std::io::sink()), Duration::from_secs(30)).await?;
    let flight = FlightPlan::random(plan.sim.seed, (flight_s - TAKEOFF_S).max(10.0));
    let mut hooks = DemoFaults {
        relay: &relay,
        faults: &plan.faults,
        tick_hz: plan.tick_hz,
        armed_ms: u32::MAX,
        sim: FaultSchedule::default(),
        injections: Vec::new(),
        sized: false,
        texts_seen: 0,
    };
    let lines = Rc::new(RefCell::new(Vec::<String>::new()));
    let mut say = {
        let lines = lines.clone();
        move |s: &str| lines.borrow_mut().push(s.to_string())
    };
    let mut timeline = Timeline::new(
        &plan.faults,
        &plan.prefix,
        plan.memory_s,
        plan.values_every_s,
    );
    let result = {
        let fly = scripted_flight::fly(&mut gs, &flight, plan.speed, &mut hooks, &mut say);
        tokio::pin!(fly);
        let mut clock = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                r = &mut fly => break r,
                r = &mut daemon => return Err(ended_during_flight(r)),
                Some(h) = heard.recv() => {
                    timeline.clock(out, h.flight_s, flight_s)?;
                    timeline.heard(out, h.flight_s, &h.header, &h.message)?;
                }
                _ = clock.tick() => {
                    for l in lines.borrow_mut().drain(..) {
                        writeln!(out, "  {l}")?;
                    }
                    if relay.flight_s() > 0.0 {
                        timeline.clock(out, relay.flight_s(), flight_s)?;
                    }
                }
            }
        }
    };
    for l in lines.borrow_mut().drain(..) {
        writeln!(out, "  {l}")?;
    }
    let injections = hooks.injections.clone();
    let flown = result.context("the SITL flight")?;
    hear_the_tail(out, &mut timeline, &mut heard, flight_s).await?;
    let daemon_heard = timeline.daemon_heard();
    let announcements = timeline.into_announcements();
    let status = status_then_stop(port, plan.status_timeout, stop_daemon, daemon).await?;
    if !daemon_heard {
        anyhow::bail!("nothing was heard from the daemon: the link through SITL did not work");
    }
    let flown_s = (f64::from(flown.landed_ms) - f64::from(flown.armed_ms)) / 1000.0;
    let mut score = demo_score::score(&plan.faults, &announcements, plan.memory_s);
    score.healthy_watched_s = Some(demo_score::healthy_watched_s(
        &plan.faults,
        &announcements,
        plan.memory_s,
        flown_s,
    ));
    let autopilot_texts = gs.state().statustexts;
    writeln!(
        out,
        "\nflight over: {flown_s:.0} s armed, {:.1} s of wall time; the relay rewrote {} frames",
        wall0.elapsed().as_secs_f64(),
        relay.faulted()
    )?;
    for (f, how) in &injections {
        let how = match how {
            Injection::SimParam(p, v) => format!("ArduPilot's own IMU1 simulation, {p}={v:.4}"),
            Injection::Fields => "the telemetry fields (relay)".to_string(),
        };
        writeln!(out, "  {} {}: through {how}", f.class, f.var)?;
    }
    write_status(out, &status)?;
    writeln!(out)?;
    write!(out, "{}", demo_score::table(&score))?;
    drop(gs);
    drop(sitl);
    Ok(AutopilotDemoReport {
        score,
        announcements,
        injections,
        autopilot_texts,
        status,
        wall_s: wall0.elapsed().as_secs_f64(),
    })
}
