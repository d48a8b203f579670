//! A seeded flight for an autopilot in GUIDED mode: a take-off height, a
//! wind, and legs of three kinds — hover, fly to a point (with or without a
//! heading), fly at a velocity while turning — until the airborne time is
//! used. One seed, one flight: recordings are reproducible up to the
//! autopilot's own timing.
//!
//! The ranges give the network what a user's flights hold: gentle position
//! moves, brisk velocity legs up to 8 m/s with yaw rates up to 0.8 rad/s,
//! climbs and descents, and still hovers; wind up to 6 m/s with turbulence.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Positions stay within this distance of home (m).
const RADIUS_M: f32 = 50.0;
/// Heights flown (m above home).
const UP_M: (f32, f32) = (5.0, 25.0);

/// One part of the flight.
#[derive(Debug, Clone, PartialEq)]
pub enum Leg {
    Hover {
        s: f64,
    },
    /// To north/east/up from home, facing `yaw` (rad) if given.
    Goto {
        north: f32,
        east: f32,
        up: f32,
        yaw: Option<f32>,
        s: f64,
    },
    /// North/east/up velocity (m/s) and a yaw rate (rad/s).
    Velocity {
        v: [f32; 3],
        yaw_rate: f32,
        s: f64,
    },
}

impl Leg {
    pub fn seconds(&self) -> f64 {
        match self {
            Leg::Hover { s } | Leg::Goto { s, .. } | Leg::Velocity { s, .. } => *s,
        }
    }
}

/// SITL's wind (`SIM_WIND_SPD`, `SIM_WIND_DIR`, `SIM_WIND_TURB`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wind {
    pub speed: f32,
    pub dir_deg: f32,
    pub turbulence: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FlightPlan {
    pub takeoff_m: f32,
    pub wind: Wind,
    pub legs: Vec<Leg>,
}

impl FlightPlan {
    /// The flight of `seed`, with legs for `airborne_s` seconds after the
    /// take-off.
    pub fn random(seed: u64, airborne_s: f64) -> FlightPlan {
        let mut rng = StdRng::seed_from_u64(seed);
        let takeoff_m = rng.random_range(UP_M.0..15.0);
        let wind = Wind {
            speed: rng.random_range(0.0..6.0),
            dir_deg: rng.random_range(0.0..360.0),
            turbulence: rng.random_range(0.0..2.0),
        };
        let mut legs = Vec::new();
        let mut total = 0.0;
        while total < airborne_s {
            let leg = match rng.random_range(0..10) {
                0..=1 => Leg::Hover {
                    s: rng.random_range(2.0..6.0),
                },
                2..=5 => {
                    let r = RADIUS_M * rng.random::<f32>().sqrt();
                    let a = rng.random_range(0.0..std::f32::consts::TAU);
                    Leg::Goto {
                        north: r * a.cos(),
                        east: r * a.sin(),
                        up: rng.random_range(UP_M.0..UP_M.1),
                        yaw: rng.random_bool(0.5).then(|| rng.random_range(-3.1..3.1)),
                        s: rng.random_range(5.0..12.0),
                    }
                }
                _ => {
                    let speed = rng.random_range(1.0..8.0);
                    let a = rng.random_range(0.0..std::f32::consts::TAU);
                    Leg::Velocity {
                        v: [
                            speed * a.cos(),
                            speed * a.sin(),
                            rng.random_range(-1.5..1.5),
                        ],
                        yaw_rate: rng.random_range(-0.8..0.8),
                        s: rng.random_range(2.0..6.0),
                    }
                }
            };
            total += leg.seconds();
            legs.push(leg);
        }
        FlightPlan {
            takeoff_m,
            wind,
            legs,
        }
    }

    pub fn airborne_s(&self) -> f64 {
        self.legs.iter().map(Leg::seconds).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_is_one_flight_and_fills_the_time_asked() {
        let a = FlightPlan::random(7, 120.0);
        assert_eq!(a, FlightPlan::random(7, 120.0));
        assert_ne!(a, FlightPlan::random(8, 120.0));
        let t = a.airborne_s();
        assert!((120.0..132.0).contains(&t), "{t}");
    }

    #[test]
    fn every_leg_stays_in_its_ranges() {
        for seed in 0..50 {
            let p = FlightPlan::random(seed, 200.0);
            assert!((UP_M.0..15.0).contains(&p.takeoff_m));
            for leg in &p.legs {
                match leg {
                    Leg::Goto {
                        north, east, up, ..
                    } => {
                        assert!(north.hypot(*east) <= RADIUS_M + 1e-3);
                        assert!((UP_M.0..UP_M.1).contains(up));
                    }
                    Leg::Velocity { v, yaw_rate, .. } => {
                        assert!(v[0].hypot(v[1]) < 8.0 + 1e-3 && yaw_rate.abs() < 0.8);
                    }
                    Leg::Hover { s } => assert!((2.0..6.0).contains(s)),
                }
            }
        }
    }
}
