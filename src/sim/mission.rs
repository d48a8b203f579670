//! The autopilot's mission: the paper's maneuvers (translation, rotation,
//! circle, ascent, descent, hover) drawn at random and flown one after the
//! other as smooth trajectories (jerk-limited speed profiles), each checked
//! off when the vehicle has actually reached its end point.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::position_control::PosTarget;
use super::shaping::wrap_pi;
use super::vehicle_view::VehicleView;

/// WPNAV_ACCEL-like limits of the trajectories.
const ACCEL_XY: f64 = 2.0;
const ACCEL_Z: f64 = 1.0;
const YAW_ACCEL: f64 = 0.8;
/// AUTO's yaw slew rate (rad/s).
const YAW_SLEW: f64 = 0.8;
/// How close counts as reached (m, m, rad, m/s).
const REACH_XY_M: f64 = 1.0;
const REACH_Z_M: f64 = 0.7;
const REACH_YAW: f64 = 0.17;
const REACH_SPEED: f64 = 1.0;
/// Mission area: within this of home, between these altitudes.
const AREA_M: f64 = 60.0;
const ALT_MIN: f64 = 4.0;
const ALT_MAX: f64 = 40.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ManeuverKind {
    Takeoff,
    Translation,
    Rotation,
    Circle,
    Ascent,
    Descent,
    Hover,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Reached,
    /// Not reached within its time allowance (a control problem).
    TimedOut,
    /// Cut short by a landing or a switch to manual.
    Aborted,
}

/// One maneuver as flown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointEvent {
    pub index: usize,
    pub kind: ManeuverKind,
    /// Flight time (s since the start of the simulation).
    pub t_start_s: f64,
    pub t_end_s: f64,
    /// End point (NED, m) and heading (rad) it was to reach.
    pub target: [f64; 3],
    pub target_yaw: f64,
    /// Where the vehicle was when it ended.
    pub position: [f64; 3],
    pub outcome: Outcome,
}

/// Distance along a path with a jerk-limited speed profile, as ArduPilot's
/// S-curves: the acceleration rises and falls as a raised cosine (peak
/// `a_max`), cruises at `v_max`, and mirrors that to a stop.
#[derive(Debug, Clone, Copy)]
struct SCurve {
    dist: f64,
    v: f64,
    a: f64,
    t_acc: f64,
    t_total: f64,
}

impl SCurve {
    fn new(dist: f64, v_max: f64, a_max: f64) -> SCurve {
        let dist = dist.max(0.0);
        // Speeding up to v over t_acc = 2v/a covers v²/a.
        let v = if 2.0 * v_max * v_max / a_max > dist {
            (dist * a_max / 2.0).sqrt()
        } else {
            v_max
        };
        let t_acc = if v > 0.0 { 2.0 * v / a_max } else { 0.0 };
        let d_acc = if a_max > 0.0 { v * v / a_max } else { 0.0 };
        let t_cruise = if v > 0.0 {
            (dist - 2.0 * d_acc).max(0.0) / v
        } else {
            0.0
        };
        SCurve {
            dist,
            v,
            a: a_max,
            t_acc,
            t_total: 2.0 * t_acc + t_cruise,
        }
    }

    /// Distance, speed, acceleration over the speeding-up part.
    fn ramp(&self, t: f64) -> (f64, f64, f64) {
        let w = std::f64::consts::TAU / self.t_acc;
        let (sw, cw) = (w * t).sin_cos();
        (
            0.5 * self.a * (0.5 * t * t + (cw - 1.0) / (w * w)),
            0.5 * self.a * (t - sw / w),
            0.5 * self.a * (1.0 - cw),
        )
    }

    /// Distance, speed, acceleration at time `t` from the start.
    fn at(&self, t: f64) -> (f64, f64, f64) {
        if self.dist <= 0.0 || t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if t >= self.t_total {
            return (self.dist, 0.0, 0.0);
        }
        if t < self.t_acc {
            self.ramp(t)
        } else if t < self.t_total - self.t_acc {
            let (d_acc, _, _) = self.ramp(self.t_acc);
            (d_acc + self.v * (t - self.t_acc), self.v, 0.0)
        } else {
            let (s, v, a) = self.ramp(self.t_total - t);
            (self.dist - s, v, -a)
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Trajectory {
    /// A straight line; the nose turns by `turn` (signed) meanwhile.
    Line {
        from: Vector3<f64>,
        to: Vector3<f64>,
        profile: SCurve,
        yaw0: f64,
        turn: f64,
        yaw_profile: SCurve,
    },
    Circle {
        center: Vector3<f64>,
        radius: f64,
        phi0: f64,
        sign: f64,
        profile: SCurve,
    },
    Yaw {
        pos: Vector3<f64>,
        yaw0: f64,
        sign: f64,
        profile: SCurve,
    },
    Hold {
        pos: Vector3<f64>,
        yaw: f64,
        length_s: f64,
    },
}

impl Trajectory {
    fn duration(&self) -> f64 {
        match self {
            Trajectory::Line {
                profile,
                yaw_profile,
                ..
            } => profile.t_total.max(yaw_profile.t_total),
            Trajectory::Circle { profile, .. } | Trajectory::Yaw { profile, .. } => profile.t_total,
            Trajectory::Hold { length_s, .. } => *length_s,
        }
    }

    fn at(&self, t: f64) -> PosTarget {
        match *self {
            Trajectory::Line {
                from,
                to,
                profile,
                yaw0,
                turn,
                yaw_profile,
            } => {
                let (s, v, a) = profile.at(t);
                let d = to - from;
                let dir = if d.norm() > 1e-9 {
                    d / d.norm()
                } else {
                    Vector3::zeros()
                };
                let (ys, yv, _) = yaw_profile.at(t);
                PosTarget {
                    pos: from + dir * s,
                    vel: dir * v,
                    acc: dir * a,
                    yaw: wrap_pi(yaw0 + turn.signum() * ys),
                    yaw_rate: turn.signum() * yv,
                }
            }
            Trajectory::Circle {
                center,
                radius,
                phi0,
                sign,
                profile,
            } => {
                let (s, v, a) = profile.at(t);
                let phi = phi0 + sign * s / radius;
                let (w, wd) = (sign * v / radius, sign * a / radius);
                let (sp, cp) = phi.sin_cos();
                PosTarget {
                    pos: center + Vector3::new(radius * cp, radius * sp, 0.0),
                    vel: Vector3::new(-sp, cp, 0.0) * radius * w,
                    acc: Vector3::new(-sp, cp, 0.0) * radius * wd
                        - Vector3::new(cp, sp, 0.0) * radius * w * w,
                    // ArduPilot's circle points the nose at the centre.
                    yaw: wrap_pi(phi + std::f64::consts::PI),
                    yaw_rate: w,
                }
            }
            Trajectory::Yaw {
                pos,
                yaw0,
                sign,
                profile,
            } => {
                let (s, v, _) = profile.at(t);
                PosTarget {
                    yaw_rate: sign * v,
                    ..PosTarget::hold(pos, wrap_pi(yaw0 + sign * s))
                }
            }
            Trajectory::Hold { pos, yaw, .. } => PosTarget::hold(pos, yaw),
        }
    }

    fn end(&self) -> PosTarget {
        let mut e = self.at(self.duration() + 1.0);
        e.vel = Vector3::zeros();
        e.acc = Vector3::zeros();
        e.yaw_rate = 0.0;
        e
    }
}

#[derive(Debug, Clone)]
struct Active {
    kind: ManeuverKind,
    start_s: f64,
    trajectory: Trajectory,
    deadline_s: f64,
}

#[derive(Debug, Clone)]
pub struct MissionRunner {
    rng: StdRng,
    active: Option<Active>,
    /// End of the last maneuver: where the next one starts.
    last_end: Option<PosTarget>,
    stop_after_current: bool,
    events: Vec<WaypointEvent>,
}

impl MissionRunner {
    pub fn new(rng: StdRng) -> MissionRunner {
        MissionRunner {
            rng,
            active: None,
            last_end: None,
            stop_after_current: false,
            events: Vec::new(),
        }
    }

    pub fn events(&self) -> &[WaypointEvent] {
        &self.events
    }

    /// Begin (or resume) from where the vehicle is.
    pub fn start(&mut self, v: &VehicleView) {
        self.active = None;
        self.stop_after_current = false;
        self.last_end = Some(PosTarget::hold(v.pos, v.yaw));
        self.begin(
            v.t_s,
            ManeuverKind::Hover,
            Trajectory::Hold {
                pos: v.pos,
                yaw: v.yaw,
                length_s: 2.0,
            },
        );
    }

    /// A vertical climb from the ground to `alt` (AUTO take-off).
    pub fn takeoff(&mut self, v: &VehicleView, alt: f64, speed: f64) {
        let from = Vector3::new(v.pos.x, v.pos.y, 0.0);
        let to = Vector3::new(v.pos.x, v.pos.y, -alt);
        self.stop_after_current = true;
        self.begin(
            v.t_s,
            ManeuverKind::Takeoff,
            line(from, to, SCurve::new(alt, speed, ACCEL_Z), v.yaw, v.yaw),
        );
    }

    /// Finish the maneuver in progress, then hold (mode switch pending).
    pub fn wind_down(&mut self) {
        self.stop_after_current = true;
    }

    /// True when winding down and the last maneuver is done.
    pub fn stopped(&self) -> bool {
        self.stop_after_current && self.active.is_none()
    }

    /// Cut the maneuver in progress short.
    pub fn abort(&mut self, v: &VehicleView) {
        if let Some(a) = self.active.take() {
            self.record(&a, v, Outcome::Aborted);
        }
        self.stop_after_current = true;
    }

    /// The target for this tick; moves on to the next maneuver when the
    /// current one is reached (or has run out of time).
    pub fn target(&mut self, v: &VehicleView) -> PosTarget {
        if let Some(a) = self.active.clone() {
            let t = v.t_s - a.start_s;
            let end = a.trajectory.end();
            if t >= a.trajectory.duration() {
                if reached(&end, v) {
                    self.finish(&a, v, Outcome::Reached, end);
                } else if v.t_s > a.deadline_s {
                    self.finish(&a, v, Outcome::TimedOut, end);
                }
            }
        }
        if self.active.is_none() && !self.stop_after_current {
            self.plan_next(v);
        }
        match &self.active {
            Some(a) => a.trajectory.at(v.t_s - a.start_s),
            None => self
                .last_end
                .unwrap_or_else(|| PosTarget::hold(v.pos, v.yaw)),
        }
    }

    fn finish(&mut self, a: &Active, v: &VehicleView, outcome: Outcome, end: PosTarget) {
        self.record(a, v, outcome);
        self.last_end = Some(end);
        self.active = None;
    }

    fn record(&mut self, a: &Active, v: &VehicleView, outcome: Outcome) {
        let end = a.trajectory.end();
        self.events.push(WaypointEvent {
            index: self.events.len(),
            kind: a.kind,
            t_start_s: a.start_s,
            t_end_s: v.t_s,
            target: end.pos.into(),
            target_yaw: end.yaw,
            position: v.pos.into(),
            outcome,
        });
    }

    fn begin(&mut self, t: f64, kind: ManeuverKind, trajectory: Trajectory) {
        self.active = Some(Active {
            kind,
            start_s: t,
            deadline_s: t + 1.5 * trajectory.duration() + 20.0,
            trajectory,
        });
    }

    fn plan_next(&mut self, v: &VehicleView) {
        let start = self
            .last_end
            .unwrap_or_else(|| PosTarget::hold(v.pos, v.yaw));
        let (p, yaw) = (start.pos, start.yaw);
        let alt = -p.z;
        let r = &mut self.rng;
        let pick: f64 = r.random();
        let sign = |r: &mut StdRng| if r.random_bool(0.5) { 1.0 } else { -1.0 };
        let (kind, traj) = if pick < 0.3 {
            // A new point 10–50 m away, inside the area.
            let to = loop {
                let d = r.random_range(10.0..50.0);
                let c = r.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                let to = Vector3::new(p.x + d * c.cos(), p.y + d * c.sin(), p.z);
                if to.xy().norm() < AREA_M {
                    break to;
                }
            };
            // WP_YAW_BEHAVIOR: face the next waypoint.
            let course = (to.y - p.y).atan2(to.x - p.x);
            let profile = SCurve::new((to - p).norm(), r.random_range(2.0..7.0), ACCEL_XY);
            (ManeuverKind::Translation, line(p, to, profile, yaw, course))
        } else if pick < 0.45 {
            let angle = r.random_range(45f64..270.0).to_radians();
            let rate = r.random_range(20f64..60.0).to_radians();
            (
                ManeuverKind::Rotation,
                Trajectory::Yaw {
                    pos: p,
                    yaw0: yaw,
                    sign: sign(r),
                    profile: SCurve::new(angle, rate, YAW_ACCEL),
                },
            )
        } else if pick < 0.6 {
            let radius = r.random_range(5.0..20.0);
            let speed = r.random_range(2.0..5.0);
            let center = p + Vector3::new(radius * yaw.cos(), radius * yaw.sin(), 0.0);
            if center.xy().norm() + radius > AREA_M + 20.0 {
                return self.begin_hold(v.t_s, p, yaw);
            }
            let arc = r.random_range(0.5..1.5) * std::f64::consts::TAU * radius;
            (
                ManeuverKind::Circle,
                Trajectory::Circle {
                    center,
                    radius,
                    phi0: yaw + std::f64::consts::PI,
                    sign: sign(r),
                    profile: SCurve::new(arc, speed, (speed * speed / radius).min(ACCEL_XY)),
                },
            )
        } else if pick < 0.84 {
            let up = if alt + 3.0 > ALT_MAX {
                false
            } else if alt - 3.0 < ALT_MIN {
                true
            } else {
                pick < 0.72
            };
            let delta = r.random_range(3.0..15.0);
            let to_alt = if up {
                (alt + delta).min(ALT_MAX)
            } else {
                (alt - delta).max(ALT_MIN)
            };
            let to = Vector3::new(p.x, p.y, -to_alt);
            let speed = if up {
                r.random_range(1.0..2.5)
            } else {
                r.random_range(0.5..1.5)
            };
            (
                if up {
                    ManeuverKind::Ascent
                } else {
                    ManeuverKind::Descent
                },
                line(
                    p,
                    to,
                    SCurve::new((to_alt - alt).abs(), speed, ACCEL_Z),
                    yaw,
                    yaw,
                ),
            )
        } else {
            return self.begin_hold(v.t_s, p, yaw);
        };
        self.begin(v.t_s, kind, traj);
    }

    fn begin_hold(&mut self, t: f64, pos: Vector3<f64>, yaw: f64) {
        let length_s = self.rng.random_range(3.0..12.0);
        self.begin(
            t,
            ManeuverKind::Hover,
            Trajectory::Hold { pos, yaw, length_s },
        );
    }
}

/// A line from `from` to `to`, turning the nose from `yaw0` to `yaw1` at
/// the auto-yaw slew rate meanwhile.
fn line(from: Vector3<f64>, to: Vector3<f64>, profile: SCurve, yaw0: f64, yaw1: f64) -> Trajectory {
    let turn = wrap_pi(yaw1 - yaw0);
    Trajectory::Line {
        from,
        to,
        profile,
        yaw0,
        turn,
        yaw_profile: SCurve::new(turn.abs(), YAW_SLEW, YAW_ACCEL),
    }
}

fn reached(end: &PosTarget, v: &VehicleView) -> bool {
    let d = end.pos - v.pos;
    d.xy().norm() < REACH_XY_M
        && d.z.abs() < REACH_Z_M
        && v.vel.norm() < REACH_SPEED
        && wrap_pi(end.yaw - v.yaw).abs() < REACH_YAW
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn s_curve_covers_the_distance_smoothly() {
        for (d, v, a) in [(30.0, 5.0, 2.0), (2.0, 5.0, 2.0), (0.0, 1.0, 1.0)] {
            let p = SCurve::new(d, v, a);
            assert_eq!(p.at(p.t_total).0, d);
            let mut last = 0.0;
            let n = 1000;
            for i in 0..=n {
                let (s, sp, _) = p.at(p.t_total * i as f64 / n as f64);
                assert!(s >= last - 1e-12 && sp <= v + 1e-12);
                last = s;
            }
        }
    }
}
