//! `uavdiag sim --to CONN`: the flight simulator as a live MAVLink vehicle.
//!
//! System 1 (configurable), component 1, MAV_TYPE_QUADROTOR,
//! MAV_AUTOPILOT_ARDUPILOTMEGA, armed in flight: the simulator's HEARTBEAT,
//! SYSTEM_TIME, ATTITUDE, SERVO_OUTPUT_RAW, RAW_IMU, SCALED_IMU and
//! HIGHRES_IMU (ArduPilot's units), sent as [`StreamTable`] decides (the
//! ArduCopter defaults, then whatever MAV_CMD_SET_MESSAGE_INTERVAL or
//! REQUEST_DATA_STREAM asks), paced against the wall clock by [`Pacer`].
//!
//! Faults (`--fault`) rewrite the fields that carry their variable
//! ([`FieldFaults`]); their onsets count from the start of the simulation.
//! A reboot (`--reboot-at`) silences the vehicle for [`REBOOT_SILENCE_S`],
//! then its boot clock, sequence numbers and stream settings start again
//! from zero and defaults (the flight itself goes on: this is a test of the
//! receiver's clock-reset handling, not of a crash).

use std::collections::BTreeMap;
use std::future::Future;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};
use mavlink::{MavHeader, MavlinkVersion, Message};
use tokio::sync::{mpsc, watch};
use tracing::info;

use super::commands::CommandTarget;
use super::field_faults::{self, FieldFaults};
use super::healthy_std;
use super::link::{LinkTx, VehicleLink, VehicleLinkStats};
use super::pacer::Pacer;
use super::streams::{stream, StreamTable, BASE_HZ};
use crate::faults::FaultSpec;
use crate::logs::tlog::TlogWriter;
use crate::sim::{SimConfig, Simulator, StreamRates};

/// An autopilot takes a few seconds to boot: silence before its clock restarts.
pub const REBOOT_SILENCE_S: f64 = 4.0;
/// Wall-clock step of the pacing loop.
const PACE_STEP: Duration = Duration::from_millis(5);
/// Vehicle time simulated per step when unpaced (then the loop yields).
const UNPACED_CHUNK_S: f64 = 0.05;
const AUTOPILOT_COMPONENT: u8 = 1;

/// What to fly and how.
#[derive(Debug, Clone)]
pub struct SimVehicleConfig {
    pub sim: SimConfig,
    /// 1 = real time, 10 = ten times faster, 0 = as fast as possible.
    pub speed: f64,
    /// Onsets in seconds from the start of the simulation.
    pub faults: Vec<FaultSpec>,
    pub reboot_at_s: Option<f64>,
    pub record: Option<PathBuf>,
    /// ArduCopter's `SRn_*` stream-group rate before anyone asks (Hz; 0 is
    /// ArduCopter's default: HEARTBEAT only).
    pub stream_rate_hz: f64,
    /// The receiver's tick (Hz), which a drift's "per tick" refers to.
    pub tick_hz: f64,
    pub system_id: u8,
}

impl Default for SimVehicleConfig {
    fn default() -> Self {
        SimVehicleConfig {
            sim: SimConfig::default(),
            speed: 1.0,
            faults: Vec::new(),
            reboot_at_s: None,
            record: None,
            stream_rate_hz: 0.0,
            tick_hz: 10.0,
            system_id: 1,
        }
    }
}

impl SimVehicleConfig {
    fn validate(&self) -> anyhow::Result<()> {
        self.sim.validate()?;
        field_faults::check_specs(&self.faults)?;
        if self.system_id == 0 {
            anyhow::bail!("--system-id 0 is the broadcast id, not a vehicle's");
        }
        if !(self.stream_rate_hz.is_finite() && (0.0..=50.0).contains(&self.stream_rate_hz)) {
            anyhow::bail!(
                "--stream-rate {}: must be 0..50 Hz, like ArduPilot's SRn_ parameters",
                self.stream_rate_hz
            );
        }
        if !(self.tick_hz.is_finite() && self.tick_hz > 0.0 && self.tick_hz <= 100.0) {
            anyhow::bail!("--tick-hz {}: must be in (0, 100]", self.tick_hz);
        }
        if let Some(r) = self.reboot_at_s {
            if !(r.is_finite() && r > 0.0 && r < self.sim.duration_s) {
                anyhow::bail!(
                    "--reboot-at {r}: must be inside the flight (0, {}) s",
                    self.sim.duration_s
                );
            }
        }
        for f in &self.faults {
            if f.onset_s >= self.sim.duration_s {
                anyhow::bail!(
                    "--fault {f}: the onset is after the end of the {} s flight",
                    self.sim.duration_s
                );
            }
        }
        Ok(())
    }
}

/// A message the vehicle heard, stamped with the time it was heard.
#[derive(Debug, Clone)]
pub struct Heard {
    /// Seconds since the start of the simulation (the faults' clock).
    pub flight_s: f64,
    pub header: MavHeader,
    pub message: MavMessage,
}

/// Where a run reports what happens (for the demo; all optional).
#[derive(Debug, Default)]
pub struct VehicleObserver {
    pub heard: Option<mpsc::UnboundedSender<Heard>>,
    /// Seconds since the start of the simulation, as it advances.
    pub clock: Option<watch::Sender<f64>>,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct SimRunSummary {
    /// Seconds of flight simulated, and the wall-clock seconds it took.
    pub flight_s: f64,
    pub wall_s: f64,
    pub sent: BTreeMap<String, u64>,
    /// Messages an active fault rewrote.
    pub faulted: u64,
    pub commands: BTreeMap<String, u64>,
    pub rebooted: bool,
    pub link: VehicleLinkStats,
    /// Whether the run was stopped before the end of the flight.
    pub interrupted: bool,
}

/// Base rates the simulator produces everything at; [`StreamTable`] picks.
fn base_rates() -> StreamRates {
    let hz = |id: u32| stream(id).map_or(BASE_HZ, |s| s.base_hz);
    use mavlink::dialects::ardupilotmega::*;
    use mavlink::MessageData;
    StreamRates {
        attitude_hz: hz(ATTITUDE_DATA::ID),
        servo_output_raw_hz: hz(SERVO_OUTPUT_RAW_DATA::ID),
        raw_imu_hz: hz(RAW_IMU_DATA::ID),
        scaled_imu_hz: hz(SCALED_IMU_DATA::ID),
        highres_imu_hz: hz(HIGHRES_IMU_DATA::ID),
        heartbeat_hz: hz(HEARTBEAT_DATA::ID),
        system_time_hz: hz(SYSTEM_TIME_DATA::ID),
        ..StreamRates::default()
    }
}

/// Rewrites the boot-time fields for a clock that restarted `boot_zero_s`
/// (sim vehicle clock) ago: `tv` is the new boot time.
fn restamp(msg: &mut MavMessage, tv: f64) {
    let ms = (tv * 1e3).floor().max(0.0) as u32;
    let us = (tv * 1e6).round().max(0.0) as u64;
    match msg {
        MavMessage::ATTITUDE(m) => m.time_boot_ms = ms,
        MavMessage::SCALED_IMU(m) => m.time_boot_ms = ms,
        MavMessage::SYSTEM_TIME(m) => m.time_boot_ms = ms,
        MavMessage::RAW_IMU(m) => m.time_usec = us,
        MavMessage::HIGHRES_IMU(m) => m.time_usec = us,
        // u32 µs: wraps after 71.6 min, as on the vehicle.
        MavMessage::SERVO_OUTPUT_RAW(m) => m.time_usec = us as u32,
        _ => {}
    }
}

type Recorder = TlogWriter<BufWriter<std::fs::File>>;

/// The vehicle's state between messages.
struct Vehicle {
    id: CommandTarget,
    streams: StreamTable,
    faults: FieldFaults,
    seq: u8,
    start_s: f64,
    unix_at_boot_us: u64,
    reboot_at_s: Option<f64>,
    /// Sim vehicle-clock time of the reboot, once it happened.
    boot_zero_s: Option<f64>,
    recorder: Option<(PathBuf, Recorder)>,
    summary: SimRunSummary,
    packet: Vec<u8>,
}

impl Vehicle {
    fn header(&mut self) -> MavHeader {
        let h = MavHeader {
            system_id: u32::from(self.id.system_id),
            component_id: self.id.component_id,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        h
    }

    fn encode(&mut self, msg: &MavMessage) -> anyhow::Result<Vec<u8>> {
        self.packet.clear();
        let h = self.header();
        mavlink::write_versioned_msg(&mut self.packet, MavlinkVersion::V2, h, msg)
            .with_context(|| format!("encoding {}", msg.message_name()))?;
        Ok(self.packet.clone())
    }

    /// Send (and record) one message the vehicle produced at sim time `t`.
    async fn emit(&mut self, tx: &LinkTx, t: f64, msg: &MavMessage) -> anyhow::Result<()> {
        let packet = self.encode(msg)?;
        if let Some((path, rec)) = &mut self.recorder {
            let unix_us = self.unix_at_boot_us + (t.max(0.0) * 1e6).round() as u64;
            rec.write_raw(unix_us, &packet)
                .with_context(|| format!("recording to {}", path.display()))?;
        }
        *self
            .summary
            .sent
            .entry(msg.message_name().to_string())
            .or_default() += 1;
        tx.send(packet).await
    }

    /// One message from the simulator, produced at sim vehicle time `t`.
    async fn produced(&mut self, tx: &LinkTx, t: f64, mut msg: MavMessage) -> anyhow::Result<()> {
        let flight_s = t - self.start_s;
        if let Some(r) = self.reboot_at_s {
            if self.boot_zero_s.is_none() && flight_s >= r {
                info!("rebooting at {flight_s:.1} s of flight: silent for {REBOOT_SILENCE_S} s, then the clock restarts");
                self.boot_zero_s = Some(t);
                self.seq = 0;
                self.streams.reset();
                self.summary.rebooted = true;
            }
            if self.boot_zero_s.is_some() && flight_s < r + REBOOT_SILENCE_S {
                return Ok(());
            }
        }
        if !self.streams.due(msg.message_id(), flight_s) {
            return Ok(());
        }
        if self.faults.apply(flight_s, &mut msg) {
            self.summary.faulted += 1;
        }
        if let Some(zero) = self.boot_zero_s {
            restamp(&mut msg, t - zero);
        }
        self.emit(tx, t, &msg).await
    }

    /// A message heard from the link.
    async fn heard(&mut self, tx: &LinkTx, t: f64, msg: &MavMessage) -> anyhow::Result<()> {
        let handled = self.id.handle(msg, &mut self.streams);
        if let Some((cmd, result)) = handled.command {
            info!("{cmd:?} → {result:?}");
            *self
                .summary
                .commands
                .entry(command_line(cmd, result, msg))
                .or_default() += 1;
        }
        for reply in &handled.replies {
            self.emit(tx, t, reply).await?;
        }
        Ok(())
    }
}

/// "SET_MESSAGE_INTERVAL RAW_IMU 50000 µs: ACCEPTED", for the summary.
#[allow(deprecated)] // GET_MESSAGE_INTERVAL: see commands.rs
fn command_line(cmd: MavCmd, result: MavResult, msg: &MavMessage) -> String {
    let (p1, p2) = match msg {
        MavMessage::COMMAND_LONG(c) => (c.param1, c.param2),
        MavMessage::COMMAND_INT(c) => (c.param1, c.param2),
        _ => (0.0, 0.0),
    };
    let name = format!("{cmd:?}");
    let name = name.trim_start_matches("MAV_CMD_");
    let result = format!("{result:?}");
    let result = result.trim_start_matches("MAV_RESULT_");
    let target = || {
        let id = p1 as u32;
        stream(id).map_or_else(|| format!("message {id}"), |s| s.name.to_string())
    };
    match cmd {
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => format!("{name} {} {p2} µs: {result}", target()),
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL | MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            format!("{name} {}: {result}", target())
        }
        _ => format!("{name}: {result}"),
    }
}

/// Flies `cfg` on `link` until the end of the flight or `shutdown`.
pub async fn run(
    cfg: SimVehicleConfig,
    mut link: VehicleLink,
    observer: VehicleObserver,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<SimRunSummary> {
    cfg.validate()?;
    let std = if field_faults::needs_std(&cfg.faults) {
        Some(healthy_std::of_simulated_flight(&cfg.sim, cfg.tick_hz)?)
    } else {
        None
    };
    let faults = FieldFaults::new(&cfg.faults, std.as_ref(), cfg.tick_hz)?;
    let mut sim_cfg = cfg.sim.clone();
    sim_cfg.truth_every = 0;
    sim_cfg.rates = base_rates();
    let mut sim = Simulator::new(sim_cfg)?;
    let recorder = match &cfg.record {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            Some((path.clone(), TlogWriter::new(BufWriter::new(f))))
        }
        None => None,
    };
    let mut v = Vehicle {
        id: CommandTarget {
            system_id: cfg.system_id,
            component_id: AUTOPILOT_COMPONENT,
        },
        streams: StreamTable::new(cfg.stream_rate_hz),
        faults,
        seq: 0,
        start_s: sim.start_s(),
        unix_at_boot_us: sim.unix_at_boot_us(),
        reboot_at_s: cfg.reboot_at_s,
        boot_zero_s: None,
        recorder,
        summary: SimRunSummary::default(),
        packet: Vec::with_capacity(280),
    };
    tokio::pin!(shutdown);
    // Like SITL, the flight starts once someone can hear it.
    tokio::select! {
        r = link.wait_up() => r?,
        _ = &mut shutdown => {
            v.summary.interrupted = true;
            v.summary.link = link.close().await;
            return Ok(v.summary);
        }
    }
    let tx = link.sender();
    let end_s = cfg.sim.duration_s;
    let mut pacer = Pacer::new(cfg.speed, 0.0)?;
    pacer.rebase(0.0);
    let wall0 = std::time::Instant::now();
    let mut ticker = tokio::time::interval(PACE_STEP);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut produced: Vec<(f64, MavMessage)> = Vec::new();
    let mut incoming_open = true;
    loop {
        let flight_s = sim.flight_time_s();
        if flight_s >= end_s - 0.5 * sim.dt() {
            break;
        }
        tokio::select! {
            biased;
            _ = &mut shutdown => {
                v.summary.interrupted = true;
                break;
            }
            m = link.recv(), if incoming_open => match m {
                Some((header, msg)) => {
                    let from_us = header.system_id == u32::from(cfg.system_id)
                        && header.component_id == AUTOPILOT_COMPONENT;
                    if !from_us {
                        v.heard(&tx, sim.time_s(), &msg).await?;
                        if let Some(h) = &observer.heard {
                            let _ = h.send(Heard { flight_s, header, message: msg });
                        }
                    }
                }
                None => incoming_open = false,
            },
            _ = ticker.tick(), if !pacer.unpaced() => {
                let target = pacer.target(tokio::time::Instant::now()).min(end_s);
                step(&mut sim, &mut v, &tx, target, &mut produced).await?;
            }
            _ = tokio::task::yield_now(), if pacer.unpaced() => {
                let target = (flight_s + UNPACED_CHUNK_S).min(end_s);
                step(&mut sim, &mut v, &tx, target, &mut produced).await?;
            }
        }
        if let Some(c) = &observer.clock {
            let _ = c.send(sim.flight_time_s());
        }
    }
    if let Some((path, rec)) = &mut v.recorder {
        rec.flush()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    v.summary.flight_s = sim.flight_time_s();
    v.summary.wall_s = wall0.elapsed().as_secs_f64();
    v.summary.link = link.close().await;
    Ok(v.summary)
}

/// Simulate up to flight time `target_s` and send what is due.
async fn step(
    sim: &mut Simulator,
    v: &mut Vehicle,
    tx: &LinkTx,
    target_s: f64,
    produced: &mut Vec<(f64, MavMessage)>,
) -> anyhow::Result<()> {
    let until = sim.start_s() + target_s;
    sim.run(until, &mut |t, m| produced.push((t, m)))?;
    for (t, m) in produced.drain(..) {
        v.produced(tx, t, m).await?;
    }
    Ok(())
}
