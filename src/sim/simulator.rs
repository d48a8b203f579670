//! The simulated vehicle: airframe, wind, sensors, estimator, flight plan,
//! controller and telemetry stepped together at the physics rate. A live
//! vehicle drives it with `run` at wall-clock pace; `fly` runs a whole
//! flight offline.

use mavlink::dialects::ardupilotmega::MavMessage;
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::airframe::{actuator_to_pwm, thrust_to_actuator, Airframe};
use super::config::{AirframeSpec, SimConfig};
use super::controller::{Controller, Feedback, PWM_DISARMED};
use super::domain::{NoiseScale, SimDomain, TelemetryTiming};
use super::dynamics::RigidBody;
use super::estimator::AttitudeEstimator;
use super::flight_mode::FlightMode;
use super::flight_plan::FlightPlan;
use super::mavlink_out::{message, Scheduler, Stream, Telemetry};
use super::mission::WaypointEvent;
use super::motors::Motors;
use super::sensors::{Imu, ImuSample};
use super::truth::TruthSample;
use super::vehicle_view::VehicleView;
use super::wind::Wind;
use super::SimError;

/// A whole flight: the messages in time order with their vehicle time, and
/// the truth every `truth_every` steps.
#[derive(Debug, Clone)]
pub struct SimFlight {
    pub airframe: Airframe,
    pub messages: Vec<(f64, MavMessage)>,
    pub truth: Vec<TruthSample>,
    /// Mission maneuvers as flown (empty for a manual flight).
    pub events: Vec<WaypointEvent>,
    /// Vehicle clock at the start and end (s since boot).
    pub start_s: f64,
    pub end_s: f64,
    /// Unix time (µs) of vehicle-clock zero, as SYSTEM_TIME tells.
    pub unix_at_boot_us: u64,
    pub source: String,
}

/// Fly `cfg` from start to end.
pub fn fly(cfg: SimConfig) -> Result<SimFlight, SimError> {
    let mut sim = Simulator::new(cfg)?;
    let every = sim.cfg.truth_every;
    let steps = (sim.cfg.duration_s * sim.cfg.physics_hz).round() as u64;
    let mut messages = Vec::with_capacity((sim.cfg.duration_s * 110.0) as usize);
    let mut truth = Vec::new();
    if let Some(n) = (steps as usize).checked_div(every) {
        truth.reserve(n + 1);
    }
    for k in 0..steps {
        let sample = sim.step(&mut |t, m| messages.push((t, m)))?;
        if every > 0 && k % every as u64 == 0 {
            truth.push(sample.clone());
        }
    }
    Ok(SimFlight {
        airframe: sim.airframe.clone(),
        events: sim.events().to_vec(),
        start_s: sim.start_s(),
        end_s: sim.time_s(),
        source: sim.source(),
        unix_at_boot_us: sim.unix_at_boot_us,
        messages,
        truth,
    })
}

/// Independent random streams per concern, so that (say) changing a message
/// rate does not change the flight.
fn sub_rng(seed: u64, stream: u64) -> StdRng {
    // splitmix64 of the pair.
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    StdRng::seed_from_u64(z ^ (z >> 31))
}

/// What the domain draws for the flight of `seed`: the IMU's noise factors
/// (stream 10, whose first draw also decides a mixed flight) and the
/// telemetry timing (stream 11; `None`: the configured rates). A nominal
/// flight draws nothing.
pub fn domain_draws(seed: u64, domain: SimDomain) -> (NoiseScale, Option<TelemetryTiming>) {
    let mut rng = sub_rng(seed, 10);
    let domain = domain.resolve(&mut rng);
    let noise = domain.noise_scale(&mut rng);
    (noise, domain.telemetry_timing(&mut sub_rng(seed, 11)))
}

/// What a fitted flight's link does to one message.
fn fate(rng: &mut StdRng, drop: f64, repeat: f64) -> Fate {
    let u: f64 = rng.random();
    if u < drop {
        Fate::Lost
    } else if u < drop + repeat {
        Fate::Repeated
    } else {
        Fate::Sent
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Fate {
    Sent,
    Lost,
    /// The previous message's values again, with a new time stamp.
    Repeated,
}

pub struct Simulator {
    cfg: SimConfig,
    airframe: Airframe,
    body: RigidBody,
    motors: Motors,
    wind: Wind,
    air_vel: Vector3<f64>,
    imu: Imu,
    /// Noise of the controller's gyro and of the telemetry's IMU samples.
    feedback_rng: StdRng,
    telemetry_rng: StdRng,
    estimator: AttitudeEstimator,
    controller: Controller,
    plan: FlightPlan,
    scheduler: Scheduler,
    dt: f64,
    steps: u64,
    boot_offset_s: f64,
    unix_at_boot_us: u64,
    pwm: [u16; 4],
    armed: bool,
    mode: FlightMode,
    due: Vec<(f64, Stream)>,
    /// A fitted flight's timing, and the draws of its lost and repeated
    /// messages (stream 12); `None` for a nominal flight.
    timing: Option<(TelemetryTiming, StdRng)>,
    /// What each stream last sent, to repeat it.
    last_sent: [Option<(Telemetry, Option<ImuSample>)>; Stream::ALL.len()],
}

impl Simulator {
    pub fn new(cfg: SimConfig) -> Result<Simulator, SimError> {
        cfg.validate()?;
        let seed = cfg.seed;
        let mut airframe = match &cfg.airframe {
            AirframeSpec::Random => Airframe::random(&mut sub_rng(seed, 1)),
            AirframeSpec::Given(a) => (**a).clone(),
        };
        // Streams 10-12 are the domain's alone: a nominal flight draws nothing.
        let (noise, timing) = domain_draws(seed, cfg.domain);
        airframe.vibration_gyro *= noise.gyro;
        airframe.vibration_accel *= noise.accel;
        let mut imu = Imu::new(sub_rng(seed, 3));
        imu.scale_noise(noise);
        let mut misc = sub_rng(seed, 7);
        let boot_offset_s = cfg
            .boot_offset_s
            .unwrap_or_else(|| misc.random_range(5.0..60.0));
        // Some day of 2024.
        let unix_at_boot_us =
            (1_704_067_200.0 + misc.random_range(0.0..365.0 * 86400.0)) as u64 * 1_000_000;
        let yaw = misc.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let cruise_alt = misc.random_range(5.0..15.0);

        let airborne = !cfg.takeoff;
        let (body, motors, pwm) = if airborne {
            let pwm = actuator_to_pwm(thrust_to_actuator(
                airframe.hover_throttle,
                airframe.thrust_expo,
            ));
            (
                RigidBody::hovering(cruise_alt, yaw),
                Motors::at_speed(airframe.hover_omega()),
                [pwm.round() as u16; 4],
            )
        } else {
            (
                RigidBody::on_ground(yaw),
                Motors::stopped(),
                [PWM_DISARMED; 4],
            )
        };
        let plan = FlightPlan::new(
            cfg.profile,
            cfg.duration_s,
            airborne,
            cfg.landing,
            cruise_alt,
            airframe.hover_throttle,
            sub_rng(seed, 5),
        );
        let dt = 1.0 / cfg.physics_hz;
        Ok(Simulator {
            wind: Wind::new(cfg.wind.clone(), sub_rng(seed, 2)),
            imu,
            feedback_rng: sub_rng(seed, 8),
            telemetry_rng: sub_rng(seed, 9),
            estimator: AttitudeEstimator::new(sub_rng(seed, 4)),
            scheduler: Scheduler::with_timing(
                &cfg.rates,
                boot_offset_s,
                sub_rng(seed, 6),
                timing.as_ref(),
            ),
            timing: timing.map(|t| (t, sub_rng(seed, 12))),
            last_sent: [None; Stream::ALL.len()],
            controller: Controller::new(&airframe),
            air_vel: Vector3::zeros(),
            airframe,
            body,
            motors,
            plan,
            dt,
            steps: 0,
            boot_offset_s,
            unix_at_boot_us,
            pwm,
            armed: airborne,
            // Until the first step decides.
            mode: FlightMode::Stabilize,
            due: Vec::new(),
            cfg,
        })
    }

    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Vehicle clock now (s since boot).
    pub fn time_s(&self) -> f64 {
        self.boot_offset_s + self.flight_time_s()
    }

    /// Vehicle clock at the start of the simulation.
    pub fn start_s(&self) -> f64 {
        self.boot_offset_s
    }

    /// Unix time (µs) of vehicle-clock zero, as SYSTEM_TIME tells.
    pub fn unix_at_boot_us(&self) -> u64 {
        self.unix_at_boot_us
    }

    /// Seconds since the start of the simulation.
    pub fn flight_time_s(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    pub fn events(&self) -> &[WaypointEvent] {
        self.plan.mission().events()
    }

    pub fn source(&self) -> String {
        format!("sim seed={} profile={:?}", self.cfg.seed, self.cfg.profile).to_lowercase()
    }

    /// Run until the vehicle clock reaches `until_s`, handing every message
    /// to `sink` with its send time.
    pub fn run(
        &mut self,
        until_s: f64,
        sink: &mut dyn FnMut(f64, MavMessage),
    ) -> Result<(), SimError> {
        while self.time_s() + 0.5 * self.dt < until_s {
            self.step(sink)?;
        }
        Ok(())
    }

    /// One physics step: decide the mode, send what is due within the step
    /// (sampled at each send time), run the controller, integrate. Returns
    /// the truth of the step.
    pub fn step(&mut self, sink: &mut dyn FnMut(f64, MavMessage)) -> Result<TruthSample, SimError> {
        let tv = self.time_s();
        let view = VehicleView {
            t_s: self.flight_time_s(),
            pos: self.body.pos,
            vel: self.body.vel,
            yaw: self.estimator.attitude(&self.body).euler_angles().2,
            landed: self.body.landed,
        };
        let plan = self.plan.update(&view, self.dt);
        self.armed = plan.armed;
        self.mode = plan.mode;
        // What is due within this step goes out now, from the state at its
        // start (the PWM being output is still the last tick's).
        self.send_due(tv, sink);
        let feedback = Feedback {
            att: self.estimator.attitude(&self.body),
            gyro: self
                .imu
                .sample(
                    &self.airframe,
                    &self.body,
                    &self.motors,
                    0.0,
                    true,
                    &mut self.feedback_rng,
                )
                .gyro,
            pos: self.body.pos,
            vel: self.body.vel,
            landed: self.body.landed,
        };
        self.pwm = self.controller.update(&plan.command, &feedback, self.dt);

        let before = self.body.clone();
        self.motors.update(&self.airframe, &self.pwm, self.dt);
        self.air_vel = self.wind.update(self.flight_time_s(), self.dt);
        let loads = RigidBody::loads(&self.airframe, &self.motors, self.air_vel, self.body.vel);
        self.body.step(&self.airframe, &loads, self.dt);
        self.imu.update_bias(self.dt);
        self.estimator.update(self.dt);
        self.steps += 1;
        self.check_finite(tv)?;

        let (r, p, y) = before.euler();
        Ok(TruthSample {
            t_s: tv,
            pos: before.pos.into(),
            vel: before.vel.into(),
            acc: self.body.acc.into(),
            euler: [r, p, y],
            rates: before.rates.into(),
            ang_acc: self.body.ang_acc.into(),
            specific_force: self.body.specific_force.into(),
            motor_omega: self.motors.omega,
            motor_thrust: loads.thrust,
            torque: loads.torque.into(),
            pwm: self.pwm,
            wind: self.air_vel.into(),
            armed: self.armed,
            landed: before.landed,
            mode: self.mode,
        })
    }

    fn send_due(&mut self, tv: f64, sink: &mut dyn FnMut(f64, MavMessage)) {
        self.due.clear();
        self.scheduler.due_before(tv + self.dt, &mut self.due);
        if self.due.is_empty() {
            return;
        }
        let est = self.estimator.attitude(&self.body);
        let (r, p, y) = est.euler_angles();
        let rates = self
            .imu
            .sample(
                &self.airframe,
                &self.body,
                &self.motors,
                0.0,
                true,
                &mut self.telemetry_rng,
            )
            .gyro;
        let tm = Telemetry {
            euler: Vector3::new(r, p, y),
            rates,
            pwm: self.pwm,
            armed: self.armed,
            mode: self.mode,
            altitude_m: self.body.altitude(),
            unix_at_boot_us: self.unix_at_boot_us,
        };
        for i in 0..self.due.len() {
            let (ts, stream) = self.due[i];
            // Never before now: a send scheduled (with jitter) before the
            // start of the flight goes out at its start.
            let ts = ts.max(tv);
            let fitted = self.timing.as_mut().and_then(|(timing, rng)| {
                let t = stream.timing(timing)?;
                Some(fate(rng, t.drop, t.repeat))
            });
            match (fitted, self.last_sent[stream as usize]) {
                (Some(Fate::Lost), _) => continue,
                (Some(Fate::Repeated), Some((tm, imu))) => {
                    sink(ts, message(stream, ts, &tm, imu.as_ref()));
                    continue;
                }
                _ => {}
            }
            let imu = stream.samples_imu().then(|| {
                self.imu.sample(
                    &self.airframe,
                    &self.body,
                    &self.motors,
                    ts - tv,
                    false,
                    &mut self.telemetry_rng,
                )
            });
            if self.timing.is_some() {
                self.last_sent[stream as usize] = Some((tm, imu));
            }
            sink(ts, message(stream, ts, &tm, imu.as_ref()));
        }
    }

    fn check_finite(&self, tv: f64) -> Result<(), SimError> {
        let b = &self.body;
        let checks: [(&'static str, bool); 5] = [
            ("position", b.pos.iter().all(|x| x.is_finite())),
            ("velocity", b.vel.iter().all(|x| x.is_finite())),
            ("attitude", b.att.coords.iter().all(|x| x.is_finite())),
            ("body rates", b.rates.iter().all(|x| x.is_finite())),
            (
                "rotor speeds",
                self.motors.omega.iter().all(|x| x.is_finite()),
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((what, _)) => Err(SimError::Diverged { t_s: tv, what }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::domain::StreamTiming;
    use crate::sim::{Profile, SimDomain};
    use mavlink::dialects::ardupilotmega::ATTITUDE_DATA;

    fn cfg(seed: u64, domain: SimDomain) -> SimConfig {
        SimConfig {
            seed,
            duration_s: 40.0,
            profile: Profile::Manual,
            takeoff: false,
            landing: false,
            truth_every: 0,
            domain,
            ..SimConfig::default()
        }
    }

    fn stream_of(m: &MavMessage) -> Option<Stream> {
        Some(match m {
            MavMessage::ATTITUDE(_) => Stream::Attitude,
            MavMessage::SERVO_OUTPUT_RAW(_) => Stream::ServoOutputRaw,
            MavMessage::RAW_IMU(_) => Stream::RawImu,
            MavMessage::SCALED_IMU(_) => Stream::ScaledImu,
            _ => return None,
        })
    }

    fn times(messages: &[(f64, MavMessage)], stream: Stream) -> Vec<f64> {
        messages
            .iter()
            .filter(|(_, m)| stream_of(m) == Some(stream))
            .map(|(t, _)| *t)
            .collect()
    }

    #[test]
    fn fitted_flights_send_at_their_drawn_rates_and_nominal_ones_at_the_configured() {
        let mut links = 0;
        for seed in 30..36 {
            for domain in [SimDomain::Nominal, SimDomain::Fitted] {
                let f = fly(cfg(seed, domain)).unwrap();
                let timing = domain_draws(seed, domain).1;
                assert_eq!(timing.is_some(), domain == SimDomain::Fitted);
                links += usize::from(timing.is_some_and(|t| t.link));
                for stream in [
                    Stream::Attitude,
                    Stream::ServoOutputRaw,
                    Stream::RawImu,
                    Stream::ScaledImu,
                ] {
                    let t = times(&f.messages, stream);
                    let rate = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
                    let (want, drop) = match &timing {
                        Some(timing) => {
                            let s = stream.timing(timing).unwrap();
                            (s.rate_hz, s.drop)
                        }
                        None => (25.0, 0.0),
                    };
                    // Lost messages take up to 0.5 % off; a 40 s span, the
                    // end phases up to a period each.
                    let expected = want * (1.0 - drop);
                    assert!(
                        (rate / expected - 1.0).abs() < 0.03,
                        "seed {seed} {domain} {stream:?}: {rate:.3} Hz, drawn {want:.3}"
                    );
                }
            }
        }
        // Some of these seeds fly on a link, and some off one.
        assert!((1..6).contains(&links), "{links}");
    }

    #[test]
    fn lost_and_repeated_messages_come_at_their_odds_with_new_time_stamps() {
        let seed = 4;
        let mut sim = Simulator::new(cfg(seed, SimDomain::Fitted)).unwrap();
        let s = StreamTiming {
            rate_hz: 20.0,
            jitter: 0.05,
            drop: 0.1,
            repeat: 0.2,
        };
        let t = TelemetryTiming {
            link: false,
            pwm: s,
            attitude: s,
            imu: s,
        };
        sim.scheduler =
            Scheduler::with_timing(&sim.cfg.rates, sim.start_s(), sub_rng(seed, 6), Some(&t));
        sim.timing = Some((t, sub_rng(seed, 12)));
        let mut messages = Vec::new();
        sim.run(sim.start_s() + 60.0, &mut |t, m| messages.push((t, m)))
            .unwrap();
        let att: Vec<ATTITUDE_DATA> = messages
            .iter()
            .filter_map(|(_, m)| match m {
                MavMessage::ATTITUDE(a) => Some(a.clone()),
                _ => None,
            })
            .collect();
        // 1200 scheduled in 60 s, a tenth lost (σ of the count: 10).
        assert!((1040..=1120).contains(&att.len()), "{}", att.len());
        // Of those sent, 0.2 / 0.9 repeat the values before them.
        let repeats = att
            .windows(2)
            .filter(|w| (w[0].roll, w[0].pitch, w[0].yaw) == (w[1].roll, w[1].pitch, w[1].yaw))
            .count();
        let share = repeats as f64 / att.len() as f64;
        assert!((share - 0.2 / 0.9).abs() < 0.04, "{share}");
        // Always with a new time stamp.
        assert!(att
            .windows(2)
            .all(|w| w[1].time_boot_ms > w[0].time_boot_ms));
        // HEARTBEAT and SYSTEM_TIME keep their rate, and nothing is lost.
        let heartbeats = messages
            .iter()
            .filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
            .count();
        assert!((59..=61).contains(&heartbeats), "{heartbeats}");
    }
}
