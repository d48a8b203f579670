//! The flight from power-on to shutdown: on the ground disarmed, armed at
//! idle, take-off, the profile's body (pilot, mission, or both in turn),
//! landing, disarmed again. Decides the flight mode and the controller's
//! command at every tick.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::config::Profile;
use super::controller::Command;
use super::flight_mode::FlightMode;
use super::mission::MissionRunner;
use super::pilot::{stick_to_throttle, Pilot, PilotTask, ANGLE_MAX, YAW_RATE_MAX};
use super::position_control::PosTarget;
use super::vehicle_view::VehicleView;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    PreArm { until: f64 },
    Idle { until: f64 },
    Takeoff,
    Body,
    Landing,
    Settled { since: f64 },
    Done,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    Manual { until: f64 },
    Mission { until: f64 },
}

/// The plan's decision for one tick.
#[derive(Debug, Clone, Copy)]
pub struct PlanOutput {
    pub command: Command,
    pub mode: FlightMode,
    pub armed: bool,
}

#[derive(Debug, Clone)]
pub struct FlightPlan {
    profile: Profile,
    duration_s: f64,
    landing: bool,
    cruise_alt: f64,
    hover_throttle: f64,
    phase: Phase,
    segment: Segment,
    pilot: Pilot,
    mission: MissionRunner,
    rng: StdRng,
    /// Horizontal hold and descending height target of LAND.
    land_target: Option<PosTarget>,
    /// Started in the air: the segment begins at the first update.
    enter_pending: bool,
}

/// Climb rate of the AUTO take-off (m/s).
const TAKEOFF_SPEED: f64 = 1.5;
/// LAND: fast above 10 m, LAND_SPEED below (m/s).
const LAND_SPEED_HIGH: f64 = 1.5;
const LAND_SPEED: f64 = 0.5;
const LAND_ALT_LOW: f64 = 10.0;
/// Land detector: landed this long before disarming (s).
const LANDED_TO_DISARM_S: f64 = 1.5;

impl FlightPlan {
    /// `airborne`: the flight starts in the air at `cruise_alt` (no take-off).
    pub fn new(
        profile: Profile,
        duration_s: f64,
        airborne: bool,
        landing: bool,
        cruise_alt: f64,
        hover_throttle: f64,
        mut rng: StdRng,
    ) -> FlightPlan {
        let pilot = Pilot::new(StdRng::from_rng(&mut rng), cruise_alt);
        let mission = MissionRunner::new(StdRng::from_rng(&mut rng));
        let phase = if airborne {
            Phase::Body
        } else {
            Phase::PreArm {
                until: rng.random_range(2.0..8.0),
            }
        };
        let mut plan = FlightPlan {
            profile,
            duration_s,
            landing,
            cruise_alt,
            hover_throttle,
            phase,
            segment: Segment::Manual { until: 0.0 },
            pilot,
            mission,
            rng,
            land_target: None,
            enter_pending: airborne,
        };
        plan.segment = plan.first_segment();
        plan
    }

    pub fn mission(&self) -> &MissionRunner {
        &self.mission
    }

    fn first_segment(&mut self) -> Segment {
        let manual = match self.profile {
            Profile::Manual => true,
            Profile::Mission | Profile::Hover => false,
            Profile::Mixed => self.rng.random_bool(0.5),
        };
        self.segment_of(manual, 0.0)
    }

    fn segment_of(&mut self, manual: bool, t: f64) -> Segment {
        let until = match self.profile {
            Profile::Mixed => t + self.rng.random_range(30.0..90.0),
            _ => f64::INFINITY,
        };
        if manual {
            Segment::Manual { until }
        } else {
            Segment::Mission { until }
        }
    }

    fn manual(&self) -> bool {
        matches!(self.segment, Segment::Manual { .. })
    }

    /// Time to get down and disarmed from altitude `alt`, with some margin.
    fn landing_budget(&self, alt: f64) -> f64 {
        let descent = if self.manual() {
            alt / 0.8
        } else {
            (alt - LAND_ALT_LOW).max(0.0) / LAND_SPEED_HIGH + alt.min(LAND_ALT_LOW) / LAND_SPEED
        };
        descent + LANDED_TO_DISARM_S + 6.0
    }

    pub fn update(&mut self, v: &VehicleView, dt: f64) -> PlanOutput {
        if self.enter_pending {
            self.enter_pending = false;
            self.enter_segment(v);
        }
        if self.landing
            && matches!(self.phase, Phase::Body | Phase::Takeoff)
            && v.t_s + self.landing_budget(v.altitude()) >= self.duration_s
        {
            self.begin_landing(v);
        }
        match self.phase {
            Phase::PreArm { until } => {
                if v.t_s >= until {
                    self.phase = Phase::Idle {
                        until: v.t_s + self.rng.random_range(1.5..4.0),
                    };
                }
                self.output(Command::Disarmed, false)
            }
            Phase::Idle { until } => {
                if v.t_s >= until {
                    self.phase = Phase::Takeoff;
                    if !self.manual() {
                        self.mission.takeoff(v, self.cruise_alt, TAKEOFF_SPEED);
                    }
                }
                self.output(Command::GroundIdle, true)
            }
            Phase::Takeoff => {
                let done = if self.manual() {
                    !v.landed && v.altitude() > 0.8 * self.cruise_alt
                } else {
                    self.mission.stopped()
                };
                if done {
                    self.phase = Phase::Body;
                    self.enter_segment(v);
                }
                if self.manual() {
                    let s = self
                        .pilot
                        .sticks(v, PilotTask::TakeOff(self.cruise_alt), dt);
                    self.output(self.stabilize(s), true)
                } else {
                    let t = self.mission.target(v);
                    self.output(Command::Position(t), true)
                }
            }
            Phase::Body => self.body(v, dt),
            Phase::Landing => {
                if v.landed {
                    self.phase = Phase::Settled { since: v.t_s };
                }
                self.landing_command(v, dt)
            }
            Phase::Settled { since } => {
                if v.t_s - since >= LANDED_TO_DISARM_S {
                    self.phase = Phase::Done;
                }
                if self.manual() {
                    self.landing_command(v, dt)
                } else {
                    // LAND spools down to ground idle before disarming.
                    self.output(Command::GroundIdle, true)
                }
            }
            Phase::Done => self.output(Command::Disarmed, false),
        }
    }

    fn body(&mut self, v: &VehicleView, dt: f64) -> PlanOutput {
        // Mixed: switch at the end of a segment (a mission segment first
        // finishes its maneuver).
        match self.segment {
            Segment::Manual { until } if v.t_s >= until => {
                self.segment = self.segment_of(false, v.t_s);
                self.enter_segment(v);
            }
            Segment::Mission { until } if v.t_s >= until => {
                self.mission.wind_down();
                if self.mission.stopped() {
                    self.segment = self.segment_of(true, v.t_s);
                    self.enter_segment(v);
                }
            }
            _ => {}
        }
        if self.manual() {
            let s = self.pilot.sticks(v, PilotTask::Fly, dt);
            self.output(self.stabilize(s), true)
        } else {
            let t = self.mission.target(v);
            self.output(Command::Position(t), true)
        }
    }

    fn enter_segment(&mut self, v: &VehicleView) {
        if self.manual() {
            self.pilot.take_over(v);
        } else {
            self.mission.start(v);
            if self.profile == Profile::Hover {
                // Hold the point after the settling hover.
                self.mission.wind_down();
            }
        }
    }

    fn begin_landing(&mut self, v: &VehicleView) {
        self.phase = Phase::Landing;
        if !self.manual() {
            self.mission.abort(v);
            self.land_target = Some(PosTarget::hold(v.pos, v.yaw));
        }
    }

    fn landing_command(&mut self, v: &VehicleView, dt: f64) -> PlanOutput {
        if self.manual() {
            let s = self.pilot.sticks(v, PilotTask::Land, dt);
            return self.output(self.stabilize(s), true);
        }
        let mut t = self
            .land_target
            .unwrap_or_else(|| PosTarget::hold(v.pos, v.yaw));
        let speed = if v.altitude() > LAND_ALT_LOW {
            LAND_SPEED_HIGH
        } else {
            LAND_SPEED
        };
        // The height target leads the vehicle by at most a metre, and goes
        // below ground so that LAND keeps pushing down until touchdown.
        t.pos.z = (t.pos.z + speed * dt).min(v.pos.z + 1.0);
        t.vel = Vector3::new(0.0, 0.0, speed);
        self.land_target = Some(t);
        self.output(Command::Position(t), true)
    }

    fn stabilize(&self, s: super::pilot::Sticks) -> Command {
        Command::Stabilize {
            roll: s.roll * ANGLE_MAX,
            pitch: s.pitch * ANGLE_MAX,
            yaw_rate: s.yaw * YAW_RATE_MAX,
            throttle: stick_to_throttle(s.throttle, self.hover_throttle),
        }
    }

    fn output(&self, command: Command, armed: bool) -> PlanOutput {
        let mode = match self.phase {
            Phase::Landing | Phase::Settled { .. } if !self.manual() => FlightMode::Land,
            _ if self.manual() => FlightMode::Stabilize,
            Phase::Body if self.profile == Profile::Hover => FlightMode::Loiter,
            _ => FlightMode::Auto,
        };
        PlanOutput {
            command,
            mode,
            armed,
        }
    }
}
