//! The daemon's event loop: link events, finished inferences and timers in;
//! messages out. It decides nothing itself — it hands each value to the part
//! that does and sends what comes back.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavMessage, MavSeverity, ATTITUDE_DATA, SERVO_OUTPUT_RAW_DATA,
};
use mavlink::{MavHeader, Message, MessageData};
use tokio::time::{Instant, Interval, MissedTickBehavior};
use tracing::{debug, info, warn};

use super::service_manager::ServiceManager;
use super::worker::{Finished, InferenceWorker};
use crate::daemon::config::Config;
use crate::daemon::health::{CommandView, Responder};
use crate::daemon::host::HostMonitor;
use crate::daemon::latency::LatencyStats;
use crate::daemon::rates::RateMeter;
use crate::daemon::refusals::{RefusalNotices, Refused};
use crate::daemon::requests::StreamRequester;
use crate::daemon::stale::Watchdog;
use crate::diagnosis::decide::StateChange;
use crate::diagnosis::diagnostician::Diagnostician;
use crate::diagnosis::pacing::NamedValuePacer;
use crate::diagnosis::report;
use crate::diagnosis::status::DaemonStatus;
use crate::link::{Link, LinkEvent, LinkSender, LinkStats, Origin};
use crate::telemetry::arming::heartbeat_armed;
use crate::telemetry::config::GyroSource;
use crate::telemetry::imu_choice::PREFERENCE;
use crate::telemetry::pipeline::Pipeline;
use crate::telemetry::resample::Tick;
use crate::telemetry::window::WINDOW_LEN;

/// The watchdog's pseudo-stream for ticks: telemetry that arrives but makes
/// no tick (a frozen clock) is stale too. No MAVLink id is this large.
const TICKS: (u32, &str) = (u32::MAX, "ticks");
/// The watchdog's pseudo-stream for the IMU with `gyro_source = auto`: any
/// IMU message `auto` may read keeps it fresh (a switch between them is no
/// outage).
const ANY_IMU: (u32, &str) = (u32::MAX - 1, "IMU");
/// Period of the stale check, stream requests and status refresh.
const HOUSEKEEPING: Duration = Duration::from_millis(100);
/// Received rates are counted over this many seconds.
const RATE_WINDOW_S: f64 = 5.0;
/// The stale reason while the link is down.
const LINK_DOWN: &str = "link down";
/// Inference errors are logged the first time and then once per this many.
const LOG_EVERY_ERRORS: u64 = 1000;

/// The telemetry pipeline (extraction and resampling) the daemon runs for
/// `cfg`, so that anything replaying its input (the latency bench) makes the
/// same ticks.
pub fn telemetry_pipeline(cfg: &Config) -> anyhow::Result<Pipeline> {
    let (extract, resample) = cfg
        .telemetry
        .pipeline_settings(cfg.link.autopilot_component);
    Pipeline::new(extract, resample)
        .map_err(|e| anyhow::anyhow!("telemetry.rate_hz / telemetry.max_gap_s: {e}"))
}

pub(super) struct Daemon {
    cfg: Config,
    started: Instant,
    out: LinkSender,
    worker: InferenceWorker,
    pipeline: Pipeline,
    diag: Diagnostician,
    watchdog: Watchdog,
    requester: Option<StreamRequester>,
    rates: RateMeter,
    latency: LatencyStats,
    /// When the `diag_*` values go out; None: only on request.
    named: Option<NamedValuePacer>,
    responder: Responder,
    status: DaemonStatus,
    link_stats: LinkStats,
    link_down: bool,
    /// With `auto`: the ids of the IMU messages it may read (watched as
    /// [`ANY_IMU`]), and how many switches were told in the log.
    auto_imu_ids: Vec<u32>,
    imu_switches_told: u64,
    /// What `[link.signing]` refused, told at a bounded rate.
    refusals: RefusalNotices,
}

fn every(period_s: f64) -> Interval {
    let mut i = tokio::time::interval(Duration::from_secs_f64(period_s));
    i.set_missed_tick_behavior(MissedTickBehavior::Skip);
    i
}

impl Daemon {
    pub(super) fn new(
        cfg: Config,
        out: LinkSender,
        worker: InferenceWorker,
    ) -> anyhow::Result<Daemon> {
        let t = &cfg.telemetry;
        let pipeline = telemetry_pipeline(&cfg)?;
        let auto_imu_ids: Vec<u32> = match t.gyro_source {
            GyroSource::Auto => PREFERENCE.iter().map(|s| s.accel_message_id()).collect(),
            GyroSource::Fixed(_) => Vec::new(),
        };
        let imu = match t.gyro_source {
            GyroSource::Auto => ANY_IMU,
            GyroSource::Fixed(_) => (t.imu_message_id(), t.imu_message_name()),
        };
        let needed = [
            (ATTITUDE_DATA::ID, "ATTITUDE"),
            (SERVO_OUTPUT_RAW_DATA::ID, "SERVO_OUTPUT_RAW"),
            imu,
            TICKS,
        ];
        let started = Instant::now();
        Ok(Daemon {
            watchdog: Watchdog::new(cfg.decision.stale_timeout_s, &needed, 0.0),
            requester: t.request_streams.then(|| StreamRequester::for_config(t)),
            rates: RateMeter::new(RATE_WINDOW_S, 0.0),
            latency: LatencyStats::default(),
            named: NamedValuePacer::new(cfg.report.named_value_hz, t.rate_hz),
            responder: Responder::new(&cfg.report.statustext_prefix, HostMonitor::new()),
            status: DaemonStatus::new(WINDOW_LEN, t.imu_message_id()),
            diag: Diagnostician::new(WINDOW_LEN, cfg.decision.clone()),
            link_stats: LinkStats::default(),
            link_down: false,
            auto_imu_ids,
            imu_switches_told: 0,
            refusals: RefusalNotices::default(),
            pipeline,
            started,
            out,
            worker,
            cfg,
        })
    }

    /// Seconds since start: the clock of the watchdog, rates and requests.
    fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Our uptime in ms, for the `time_boot_ms` of what we send.
    fn time_boot_ms(&self) -> u32 {
        u32::try_from(self.started.elapsed().as_millis()).unwrap_or(u32::MAX)
    }

    /// The daemon clock's instant at `s` seconds since start.
    fn instant_at(&self, s: f64) -> Instant {
        self.started + Duration::from_secs_f64(s.clamp(0.0, 1e9))
    }

    /// Sends the `diag_*` values, for a diagnosis just made or on the timer.
    fn report_named(&mut self, for_diagnosis: bool) {
        self.refresh_status();
        for m in crate::diagnosis::status::named_values(&self.status) {
            self.send(m);
        }
        let now = self.now_s();
        if let Some(p) = &mut self.named {
            p.sent(now, for_diagnosis);
        }
    }

    fn send(&self, msg: MavMessage) {
        // A message that cannot go out is counted by the link; periodic ones
        // make up for it.
        self.out.send(msg);
    }

    pub(super) async fn serve(
        mut self,
        mut link: Link,
        shutdown: impl std::future::Future<Output = ()> + Send,
    ) -> anyhow::Result<()> {
        tokio::pin!(shutdown);
        let mut heartbeat = every(1.0 / self.cfg.report.heartbeat_hz);
        let mut named_at = self.named.as_ref().map_or(0.0, NamedValuePacer::timer_at);
        let named_timer = tokio::time::sleep_until(self.instant_at(named_at));
        tokio::pin!(named_timer);
        let mut housekeeping = every(HOUSEKEEPING.as_secs_f64());
        let mut service_manager = ServiceManager::from_env();
        service_manager.ready();
        let result = loop {
            tokio::select! {
                () = &mut shutdown => break Ok(()),
                ev = link.recv() => match ev {
                    Some(ev) => {
                        self.link_stats = link.stats();
                        self.on_event(ev);
                    }
                    None => break Err(anyhow::anyhow!("the link task ended unexpectedly")),
                },
                done = self.worker.recv() => match done {
                    Some(f) => self.on_finished(f),
                    None => break Err(anyhow::anyhow!("the inference thread ended unexpectedly")),
                },
                _ = heartbeat.tick() => self.send(report::heartbeat(self.diag.state())),
                () = &mut named_timer, if self.named.is_some() => self.report_named(false),
                _ = housekeeping.tick() => {
                    self.link_stats = link.stats();
                    self.housekeeping();
                    service_manager.alive(std::time::Instant::now());
                }
            }
            // A report (on the timer or for a diagnosis) moves the timer.
            if let Some(p) = &self.named {
                let at = p.timer_at();
                if at != named_at {
                    named_at = at;
                    named_timer.as_mut().reset(self.instant_at(at));
                }
            }
        };
        info!("stopping");
        service_manager.stopping();
        self.send(report::statustext(
            &self.cfg.report.statustext_prefix,
            MavSeverity::MAV_SEVERITY_NOTICE,
            "stopping",
        ));
        link.close().await;
        let worker = self.worker;
        // Joining waits for an inference in progress: not on the executor.
        let _ = tokio::task::spawn_blocking(move || worker.stop()).await;
        result
    }

    fn on_event(&mut self, ev: LinkEvent) {
        let now = self.now_s();
        match ev {
            LinkEvent::Connected => {
                self.link_down = false;
                if let Some(r) = &mut self.requester {
                    r.restart();
                }
            }
            LinkEvent::Disconnected { reason } => {
                info!("link down: {reason}");
                self.link_down = true;
                // Forget every arrival: after reconnecting, the diagnosis is
                // stale until telemetry really flows again.
                self.watchdog.restart(f64::NEG_INFINITY);
                self.check_stale(now);
            }
            LinkEvent::AutopilotFound {
                system_id,
                component_id,
            } => info!("diagnosing system {system_id}, component {component_id}"),
            LinkEvent::Refused {
                header,
                name,
                command,
                reason,
            } => {
                let r = Refused {
                    reason,
                    name,
                    command,
                    from: (header.system_id, header.component_id),
                };
                if let Some(text) = self.refusals.refused(r, now) {
                    self.tell_refusals(&text);
                }
            }
            LinkEvent::Message {
                header,
                message,
                origin,
            } => {
                if origin == Origin::Autopilot {
                    self.on_autopilot(&header, &message, now);
                }
                // Own echoes never arrive here (the link drops them).
                self.answer(&message);
            }
        }
    }

    fn on_autopilot(&mut self, header: &MavHeader, msg: &MavMessage, now: f64) {
        let id = msg.message_id();
        self.rates.seen(id, now);
        let watched = if self.auto_imu_ids.contains(&id) {
            ANY_IMU.0
        } else {
            id
        };
        self.watchdog.seen(watched, now);
        if let Some(r) = &mut self.requester {
            if r.observe(header, msg, now) {
                info!("the autopilot rebooted: asking for the streams again");
            }
        }
        if let MavMessage::HEARTBEAT(hb) = msg {
            let change = self.diag.set_armed(heartbeat_armed(hb));
            self.announce(change);
        }
        self.pipeline.push(header, msg);
        self.tell_imu_switch();
        while let Some(tick) = self.pipeline.poll() {
            self.on_tick(&tick, now);
        }
    }

    /// Logs `auto`'s change of IMU message, if it just made one.
    fn tell_imu_switch(&mut self) {
        let Some(choice) = self.pipeline.extractor().imu_choice() else {
            return;
        };
        if choice.switches() == self.imu_switches_told {
            return;
        }
        self.imu_switches_told = choice.switches();
        if let Some(s) = choice.last_switch() {
            info!("{s} at vehicle time {:.2} s", s.t_s);
        }
    }

    fn on_tick(&mut self, tick: &Tick, now: f64) {
        self.watchdog.seen(TICKS.0, now);
        let step = self.diag.tick(tick);
        self.announce(step.change);
        if let Some(request) = step.infer {
            if !self.worker.try_submit(request, self.diag.window()) {
                self.status.counters.inferences_skipped += 1;
            }
        }
    }

    fn on_finished(&mut self, f: Finished) {
        self.latency.record(f.elapsed);
        match f.result {
            Ok(inf) => {
                self.status.counters.inferences += 1;
                self.status.last_inference = Some(inf);
                let discarded = self.diag.stats().discarded_results;
                let change = self.diag.inference(&f.request, &inf);
                self.announce(change);
                let diagnosed = self.diag.stats().discarded_results == discarded;
                let now = self.now_s();
                if diagnosed && self.named.as_ref().is_some_and(|p| p.diagnosis_due(now)) {
                    self.report_named(true);
                }
            }
            Err(e) => {
                let n = &mut self.status.counters.inference_errors;
                *n += 1;
                if *n % LOG_EVERY_ERRORS == 1 {
                    warn!("inference failed ({n} so far): {e}");
                }
            }
        }
    }

    /// Replies to a command addressed to us (health on request).
    fn answer(&mut self, msg: &MavMessage) {
        if CommandView::of(msg).is_none() {
            return;
        }
        let Some(us) = self.out.our_ids() else {
            return;
        };
        self.refresh_status();
        let ms = self.time_boot_ms();
        let replies = self.responder.handle(msg, us, &self.status, ms);
        for m in replies {
            self.send(m);
        }
    }

    /// Log and STATUSTEXT for what signing refused (rate-limited by
    /// [`RefusalNotices`]), with the totals in the log.
    fn tell_refusals(&self, text: &str) {
        let l = &self.link_stats.signing_counts;
        warn!(
            "signing: {text} (so far refused: {} unsigned, {} bad signature, {} replayed; {} commands)",
            l.refused_unsigned, l.refused_bad_signature, l.refused_replay, l.refused_commands
        );
        self.send(report::statustext(
            &self.cfg.report.statustext_prefix,
            MavSeverity::MAV_SEVERITY_WARNING,
            text,
        ));
    }

    fn housekeeping(&mut self) {
        let now = self.now_s();
        if let Some(text) = self.refusals.due(now) {
            self.tell_refusals(&text);
        }
        self.check_stale(now);
        if let Some(r) = &mut self.requester {
            if let Some(m) = r.poll(now) {
                debug!("asking the autopilot: {m:?}");
                self.out.send(m);
            }
        }
        self.refresh_status();
    }

    /// STALE while the link is down or a needed stream (or the ticks) is
    /// late. While stale, the first reason stands until everything is back
    /// (one STATUSTEXT for an outage, not one per stream as they return),
    /// except that "link down" gives way to what is missing once it is up.
    fn check_stale(&mut self, now: f64) {
        let reason = if self.link_down {
            Some(LINK_DOWN.to_string())
        } else {
            self.watchdog
                .check(now)
                .map(|late| match self.diag.stale_reason() {
                    Some(current) if current != LINK_DOWN => current.to_string(),
                    _ => late,
                })
        };
        let change = self.diag.set_stale(reason);
        self.announce(change);
    }

    /// Tells a change of diagnosis: log and STATUSTEXT.
    fn announce(&mut self, change: Option<StateChange>) {
        let Some(change) = change else { return };
        let (_, text) = report::change_text(&change);
        info!(
            "{} -> {} at vehicle time {:.2} s: {text}",
            change.from.name(),
            change.to.name(),
            change.t_s
        );
        self.send(report::change_statustext(
            &self.cfg.report.statustext_prefix,
            &change,
        ));
        self.status.state = change.to;
    }

    /// Brings the status up to date (cheap: counters and a few copies).
    fn refresh_status(&mut self) {
        let now = self.now_s();
        let s = &mut self.status;
        s.state = self.diag.state().clone();
        s.state_time_boot_ms = (self.diag.as_of_s() * 1e3)
            .round()
            .clamp(0.0, u32::MAX as f64) as u32;
        s.window_fill = self.diag.window().fill();
        s.window_len = self.diag.window().capacity();
        s.rates = self.rates.rates(now);
        let l = &self.link_stats;
        let x = self.pipeline.extractor().stats();
        let r = self.pipeline.resampler().stats();
        s.imu_source = x.imu_source;
        s.imu_message_id = x
            .imu_source
            .map_or(self.cfg.telemetry.imu_message_id(), |i| {
                i.accel_message_id()
            });
        let c = &mut s.counters;
        c.corrupt_frames = l.corrupt_frames;
        c.lost_frames = l.lost_frames;
        c.foreign_messages = l.foreign_messages;
        c.reconnects = l.reconnects;
        c.dropped_outgoing = l.dropped_outgoing();
        c.signing = match (l.signing, l.signing_outgoing) {
            (false, _) => 0,
            (true, false) => 1,
            (true, true) => 2,
        };
        c.signing_counts = l.signing_counts;
        c.nan_rejected = x.non_finite.values().sum::<u64>() + r.non_finite;
        c.gaps = r.gaps;
        c.clock_resets = r.clock_resets();
        s.inference_last_ms = self.latency.last_ms();
        s.inference_median_ms = self.latency.median_ms();
        s.inference_p99_ms = self.latency.p99_ms();
        s.uptime_s = now;
    }
}
