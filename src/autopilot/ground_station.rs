//! A ground station for a real autopilot (system 255, component 190, as
//! Mission Planner and QGroundControl are): one MAVLink link, what the
//! autopilot last said about itself, and the commands a scripted flight
//! needs — stream intervals, mode, arming, take-off, position and velocity
//! targets, parameters. Every frame the autopilot sends is recorded as a
//! `.tlog` record, stamped on the vehicle's clock (its `time_boot_ms` from
//! the start of the recording's wall time), so that a flight flown at a
//! SITL speed-up replays in real time.
//!
//! Every wait is bounded in wall time; an error says what was awaited and
//! the vehicle time it gave up at.

use std::io::Write;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavMessage, MavModeFlag, MavParamType, MavResult, PositionTargetTypemask,
    COMMAND_LONG_DATA, PARAM_SET_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{MavHeader, Message};
use tokio::sync::{oneshot, watch};
use tokio::task::JoinHandle;

use crate::daemon::requests::{boot_time_ms, set_message_interval};
use crate::link::{frame, transport::Transport, Connection, Endpoint};
use crate::logs::tlog::TlogWriter;
use crate::telemetry::arming::heartbeat_armed;

/// Our identity on the link: a ground station's.
const US: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};
/// The autopilot's component.
const AUTOPILOT: u8 = 1;
/// How long a command waits for its COMMAND_ACK before it is sent again.
const ACK_WAIT: Duration = Duration::from_millis(1500);

/// What the autopilot last said about itself.
#[derive(Debug, Clone, Default)]
pub struct VehicleState {
    /// The latest boot time it sent (ms).
    pub time_boot_ms: u32,
    pub armed: bool,
    pub custom_mode: u32,
    /// Height above home (GLOBAL_POSITION_INT), m.
    pub rel_alt_m: f32,
    pub gps_fix: u8,
    pub ekf_flags: u16,
    /// Every COMMAND_ACK, in order.
    pub acks: Vec<(MavCmd, MavResult)>,
    /// Every PARAM_VALUE, in order (name, value).
    pub params: Vec<(String, f32)>,
    /// Its STATUSTEXTs with the vehicle time they arrived at.
    pub statustexts: Vec<(u32, String)>,
    /// Its system id, from its first HEARTBEAT.
    pub system_id: Option<u8>,
}

/// What the recording wrote when it stopped.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub frames: u64,
}

type Recorder = Box<dyn Write + Send>;

/// One link to one autopilot.
pub struct GroundStation {
    conn: Arc<Connection>,
    state: watch::Receiver<VehicleState>,
    target_system: u8,
    stop: Option<oneshot::Sender<()>>,
    reader: Option<JoinHandle<anyhow::Result<Recorded>>>,
}

impl GroundStation {
    /// Connects to `url` (e.g. `tcpout:127.0.0.1:5760`), retrying until
    /// `timeout`, records every autopilot frame into `record`, and waits for
    /// the autopilot's HEARTBEAT (its system id is learnt from it).
    pub async fn connect(
        url: &str,
        record: Recorder,
        timeout: Duration,
    ) -> anyhow::Result<GroundStation> {
        let endpoint = Endpoint::parse(url).map_err(anyhow::Error::msg)?;
        let mut transport = Transport::new(endpoint);
        let t0 = Instant::now();
        let conn = loop {
            match transport.open().await {
                Ok(c) => break c,
                Err(e) if t0.elapsed() > timeout => {
                    return Err(e).with_context(|| format!("connecting to {url}"))
                }
                Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
            }
        };
        let conn = Arc::new(conn);
        let (state_tx, state) = watch::channel(VehicleState::default());
        let (stop, stopped) = oneshot::channel();
        let reader = tokio::spawn(read_loop(conn.clone(), state_tx, record, stopped));
        let mut gs = GroundStation {
            conn,
            state,
            target_system: 0,
            stop: Some(stop),
            reader: Some(reader),
        };
        gs.wait_for(
            "the autopilot's HEARTBEAT",
            timeout.saturating_sub(t0.elapsed()),
            |s| s.system_id.is_some(),
        )
        .await?;
        gs.target_system = gs.state.borrow().system_id.unwrap_or_default();
        Ok(gs)
    }

    /// The latest state.
    pub fn state(&self) -> VehicleState {
        self.state.borrow().clone()
    }

    pub fn now_ms(&self) -> u32 {
        self.state.borrow().time_boot_ms
    }

    /// Waits (at most `wall` of wall time) until `cond` holds.
    pub async fn wait_for(
        &mut self,
        what: &str,
        wall: Duration,
        cond: impl Fn(&VehicleState) -> bool,
    ) -> anyhow::Result<()> {
        let waited = tokio::time::timeout(wall, async {
            self.state.wait_for(|s| cond(s)).await.map(|_| ())
        })
        .await;
        match waited {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(_)) => bail!(
                "the link to the autopilot closed while waiting for {what} (vehicle time {} ms)",
                self.now_ms()
            ),
            Err(_) => bail!(
                "timed out after {wall:?} waiting for {what} (vehicle time {} ms)",
                self.now_ms()
            ),
        }
    }

    /// Lets `vehicle_s` seconds of vehicle time pass (bounded by `wall`).
    pub async fn fly_for(&mut self, vehicle_s: f64, wall: Duration) -> anyhow::Result<()> {
        let until = self.now_ms() + (vehicle_s * 1000.0) as u32;
        self.wait_for(&format!("{vehicle_s:.1} s of vehicle time"), wall, |s| {
            s.time_boot_ms >= until
        })
        .await
    }

    async fn send(&self, msg: &MavMessage) -> anyhow::Result<()> {
        self.conn
            .send(&US, msg)
            .await
            .with_context(|| format!("sending {}", msg.message_name()))?;
        Ok(())
    }

    /// Asks for `message_id` every `interval_us` (not waiting for the ACK:
    /// the stream shows whether it was heard).
    pub async fn request_stream(&self, message_id: u32, interval_us: u32) -> anyhow::Result<()> {
        let target = (self.target_system, AUTOPILOT);
        self.send(&set_message_interval(target, message_id, interval_us, 0))
            .await
    }

    /// Sends COMMAND_LONG until it is ACCEPTED (an autopilot refuses arming
    /// until its pre-arm checks pass), for at most `wall`.
    pub async fn command(
        &mut self,
        what: &str,
        command: MavCmd,
        params: [f32; 7],
        wall: Duration,
    ) -> anyhow::Result<()> {
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < wall {
            let seen = self.state.borrow().acks.len();
            self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                target_system: self.target_system,
                target_component: AUTOPILOT,
                command,
                confirmation: 0,
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
            }))
            .await?;
            let answered = |s: &VehicleState| s.acks[seen..].iter().any(|(c, _)| *c == command);
            if self.wait_for(what, ACK_WAIT, answered).await.is_ok() {
                let s = self.state.borrow();
                last = s.acks[seen..]
                    .iter()
                    .rev()
                    .find(|(c, _)| *c == command)
                    .map(|(_, r)| *r);
                if last == Some(MavResult::MAV_RESULT_ACCEPTED) {
                    return Ok(());
                }
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let texts = self.recent_texts(3);
        bail!("{what}: not accepted within {wall:?} (last answer {last:?}; the autopilot said {texts:?})")
    }

    /// The autopilot's last `n` STATUSTEXTs.
    fn recent_texts(&self, n: usize) -> Vec<String> {
        let s = self.state.borrow();
        s.statustexts
            .iter()
            .rev()
            .take(n)
            .map(|(_, t)| t.clone())
            .collect()
    }

    /// Switches to ArduCopter flight mode `custom_mode` (GUIDED 4, LAND 9)
    /// and waits until its HEARTBEAT shows it.
    pub async fn set_mode(&mut self, custom_mode: u32, wall: Duration) -> anyhow::Result<()> {
        let what = format!("mode {custom_mode}");
        let enabled = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        let params = [enabled, custom_mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        self.command(&what, MavCmd::MAV_CMD_DO_SET_MODE, params, wall)
            .await?;
        self.wait_for(&what, wall, |s| s.custom_mode == custom_mode)
            .await
    }

    /// Sets a parameter and waits for the autopilot to echo the value.
    /// Returns the vehicle time just before it was sent: the change took
    /// effect between then and the echo.
    pub async fn set_param(&mut self, name: &str, value: f32) -> anyhow::Result<u32> {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            let (before, seen) = {
                let s = self.state.borrow();
                (s.time_boot_ms, s.params.len())
            };
            self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: self.target_system,
                target_component: AUTOPILOT,
                param_id: name.into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }))
            .await?;
            let echoed = |s: &VehicleState| {
                s.params[seen..]
                    .iter()
                    .any(|(n, v)| n == name && (v - value).abs() <= 1e-6 * value.abs().max(1.0))
            };
            if self
                .wait_for(name, Duration::from_secs(1), echoed)
                .await
                .is_ok()
            {
                return Ok(before);
            }
        }
        bail!("PARAM_SET {name}={value}: the autopilot never echoed it (unknown parameter?)")
    }

    /// A GUIDED position target, north/east/up from home in metres, with a
    /// heading (rad, None: keep the autopilot's own choice).
    pub async fn goto(
        &self,
        north: f32,
        east: f32,
        up: f32,
        yaw: Option<f32>,
    ) -> anyhow::Result<()> {
        use PositionTargetTypemask as M;
        let mut mask = M::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        if yaw.is_none() {
            mask |= M::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        }
        self.position_target(mask, [north, east, -up], [0.0; 3], yaw.unwrap_or(0.0), 0.0)
            .await
    }

    /// A GUIDED velocity target (north, east, up, m/s) with a yaw rate
    /// (rad/s). ArduCopter holds it for 3 s unless it is sent again.
    pub async fn velocity(&self, v: [f32; 3], yaw_rate: f32) -> anyhow::Result<()> {
        use PositionTargetTypemask as M;
        let mask = M::POSITION_TARGET_TYPEMASK_X_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Z_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        self.position_target(mask, [0.0; 3], [v[0], v[1], -v[2]], 0.0, yaw_rate)
            .await
    }

    async fn position_target(
        &self,
        type_mask: PositionTargetTypemask,
        p: [f32; 3],
        v: [f32; 3],
        yaw: f32,
        yaw_rate: f32,
    ) -> anyhow::Result<()> {
        self.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: self.now_ms(),
                x: p[0],
                y: p[1],
                z: p[2],
                vx: v[0],
                vy: v[1],
                vz: v[2],
                afx: 0.0,
                afy: 0.0,
                afz: 0.0,
                yaw,
                yaw_rate,
                type_mask,
                target_system: self.target_system,
                target_component: AUTOPILOT,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            },
        ))
        .await
    }

    /// Stops recording and closes the link; the recording's totals.
    pub async fn close(mut self) -> anyhow::Result<Recorded> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        let reader = self.reader.take().expect("closed once");
        reader.await.context("the recording task failed")?
    }
}

impl Drop for GroundStation {
    fn drop(&mut self) {
        if let Some(reader) = &self.reader {
            reader.abort();
        }
    }
}

/// Receives until stopped or the link closes: books the autopilot's frames
/// into the state and appends them to the recording.
async fn read_loop(
    conn: Arc<Connection>,
    state: watch::Sender<VehicleState>,
    record: Recorder,
    mut stop: oneshot::Receiver<()>,
) -> anyhow::Result<Recorded> {
    let mut tlog = TlogWriter::new(std::io::BufWriter::new(record));
    let start_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    let mut frames = 0u64;
    loop {
        let raw = tokio::select! {
            _ = &mut stop => break,
            r = conn.recv_raw() => match r {
                Ok(raw) => raw,
                // A frame the crate could not read is skipped; a closed link ends.
                Err(mavlink::error::MessageReadError::Io(e)) => {
                    if frames == 0 {
                        return Err(e).context("reading from the autopilot");
                    }
                    break;
                }
                Err(_) => continue,
            },
        };
        if raw.component_id() != AUTOPILOT {
            continue;
        }
        let Ok(msg) = frame::message(&raw) else {
            continue;
        };
        // SITL boots at 0 when the link connects: the vehicle clock from
        // the recording's start.
        let stamp = start_us + u64::from(state.borrow().time_boot_ms) * 1000;
        tlog.write_raw(stamp, frame::bytes(&raw))
            .context("writing the recording")?;
        frames += 1;
        let system = u8::try_from(raw.system_id()).unwrap_or(u8::MAX);
        state.send_modify(|s| book(s, system, &msg));
    }
    tlog.flush().context("writing the recording")?;
    Ok(Recorded { frames })
}

/// What one autopilot message (from `system`) says about the vehicle.
fn book(s: &mut VehicleState, system: u8, msg: &MavMessage) {
    if let Some(t) = boot_time_ms(msg) {
        s.time_boot_ms = s.time_boot_ms.max(t);
    }
    match msg {
        MavMessage::HEARTBEAT(hb) => {
            s.system_id.get_or_insert(system);
            s.armed = heartbeat_armed(hb);
            s.custom_mode = hb.custom_mode;
        }
        MavMessage::GLOBAL_POSITION_INT(m) => {
            s.time_boot_ms = s.time_boot_ms.max(m.time_boot_ms);
            s.rel_alt_m = m.relative_alt as f32 / 1000.0;
        }
        MavMessage::GPS_RAW_INT(m) => s.gps_fix = m.fix_type as u8,
        MavMessage::EKF_STATUS_REPORT(m) => s.ekf_flags = m.flags.bits(),
        MavMessage::COMMAND_ACK(m) => s.acks.push((m.command, m.result)),
        MavMessage::PARAM_VALUE(m) => {
            let name = m.param_id.to_str().unwrap_or_default().to_string();
            s.params.push((name, m.param_value));
        }
        MavMessage::STATUSTEXT(m) => {
            let text = String::from_utf8_lossy(&*m.text)
                .trim_end_matches('\0')
                .to_string();
            s.statustexts.push((s.time_boot_ms, text));
        }
        _ => {}
    }
}
