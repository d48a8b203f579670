//! Physics checks of the simulator: hover balance and PWM, rigid-body
//! equations against an independent implementation, the accelerometer at
//! rest, the manual-flight roll-rate spread, determinism, waypoints, NaN.

use mavlink::dialects::ardupilotmega::MavMessage;
use uavdiag::sim::airframe::GRAVITY;
use uavdiag::sim::{fly, Outcome, Profile, SimConfig, SimFlight, TruthSample, WindConfig};

fn cfg(seed: u64, profile: Profile, duration_s: f64) -> SimConfig {
    SimConfig {
        seed,
        duration_s,
        profile,
        ..Default::default()
    }
}

/// Hovering from the start, no wind, truth at every step.
fn hover(seed: u64, duration_s: f64) -> SimFlight {
    fly(SimConfig {
        takeoff: false,
        landing: false,
        wind: WindConfig::calm(),
        truth_every: 1,
        ..cfg(seed, Profile::Hover, duration_s)
    })
    .unwrap()
}

fn flying(t: &TruthSample) -> bool {
    t.armed && !t.landed
}

#[test]
fn hover_thrust_balances_weight_and_pwm_matches_hover_throttle() {
    for seed in 0..3 {
        let f = hover(seed, 12.0);
        let af = &f.airframe;
        let weight = af.mass_kg * GRAVITY;
        let settled: Vec<&TruthSample> =
            f.truth.iter().filter(|t| t.t_s - f.start_s > 6.0).collect();
        assert!(settled.len() > 2000);
        let mut mean_thrust = 0.0;
        let mut mean_pwm = 0.0;
        for t in &settled {
            let total: f64 = t.motor_thrust.iter().sum();
            assert!(
                (total / weight - 1.0).abs() < 0.02,
                "seed {seed} t={:.3}: thrust {total:.3} N vs weight {weight:.3} N",
                t.t_s
            );
            mean_thrust += total / settled.len() as f64;
            mean_pwm += t.pwm.iter().map(|&p| p as f64).sum::<f64>() / 4.0 / settled.len() as f64;
        }
        assert!(
            (mean_thrust / weight - 1.0).abs() < 0.005,
            "seed {seed}: mean {mean_thrust} vs {weight}"
        );
        assert!(
            (1300.0..=1700.0).contains(&mean_pwm),
            "seed {seed}: hover PWM {mean_pwm}"
        );
        assert!(
            (mean_pwm - af.hover_pwm()).abs() < 10.0,
            "seed {seed}: hover PWM {mean_pwm:.1} vs {:.1} from MOT_THST_HOVER {:.3}",
            af.hover_pwm(),
            af.hover_throttle
        );
        // And it holds its point.
        let last = f.truth.last().unwrap();
        let first = &f.truth[0];
        let drift: f64 = (0..3)
            .map(|k| (last.pos[k] - first.pos[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(drift < 0.3, "seed {seed}: moved {drift} m while hovering");
    }
}

/// Motor positions (unit, FRD) and spins in ArduCopter's quad-X order,
/// written out here independently of the simulator.
const POS: [[f64; 2]; 4] = [[1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0]];
const CCW: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

#[test]
fn angular_acceleration_follows_euler_and_is_the_derivative_of_the_rates() {
    let f = fly(SimConfig {
        truth_every: 1,
        ..cfg(11, Profile::Manual, 60.0)
    })
    .unwrap();
    let af = &f.airframe;
    let dt = 1.0 / 400.0;
    let i = af.inertia;
    let lever = af.arm_m / 2f64.sqrt();
    let mut checked = 0;
    let mut max_rate = 0f64;
    for w in f.truth.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if !(flying(a) && flying(b)) {
            continue;
        }
        for k in 0..4 {
            let t = af.k_thrust * af.motor_scale[k] * a.motor_omega[k].powi(2);
            assert!(
                (t - a.motor_thrust[k]).abs() <= 1e-9 * (1.0 + t),
                "thrust ∝ Ω²"
            );
        }
        // Torques from the thrusts and drag torques (FRD: z down).
        let th = a.motor_thrust;
        let tx: f64 = (0..4).map(|k| -POS[k][1] * lever * th[k]).sum();
        let ty: f64 = (0..4).map(|k| POS[k][0] * lever * th[k]).sum();
        let tz: f64 = (0..4)
            .map(|k| CCW[k] * af.k_torque * af.motor_scale[k] * a.motor_omega[k].powi(2))
            .sum();
        let (p, q, r) = (a.rates[0], a.rates[1], a.rates[2]);
        let euler = [
            (tx - (i[2] - i[1]) * q * r) / i[0],
            (ty - (i[0] - i[2]) * p * r) / i[1],
            (tz - (i[1] - i[0]) * p * q) / i[2],
        ];
        for (k, e) in euler.iter().enumerate() {
            let tol = 1e-6 * (1.0 + e.abs());
            assert!(
                (a.ang_acc[k] - e).abs() < tol,
                "axis {k}: {} vs Euler {e}",
                a.ang_acc[k],
            );
            let deriv = (b.rates[k] - a.rates[k]) / dt;
            assert!(
                (deriv - a.ang_acc[k]).abs() < 1e-6 * (1.0 + deriv.abs()),
                "axis {k}: d/dt {deriv} vs {}",
                a.ang_acc[k]
            );
        }
        max_rate = max_rate.max(p.abs()).max(q.abs());
        checked += 1;
    }
    assert!(checked > 15_000, "{checked} airborne steps");
    assert!(
        max_rate > 0.3,
        "the flight did manoeuvre ({max_rate} rad/s)"
    );
}

fn raw_imu(f: &SimFlight) -> Vec<(f64, mavlink::dialects::ardupilotmega::RAW_IMU_DATA)> {
    f.messages
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::RAW_IMU(r) => Some((*t, r.clone())),
            _ => None,
        })
        .collect()
}

#[test]
fn at_rest_the_accelerometer_reads_minus_g_and_pwm_is_minimum() {
    let f = fly(cfg(5, Profile::Mission, 20.0)).unwrap();
    // Before arming (at least 2 s of it).
    let t_arm = f.truth.iter().find(|t| t.armed).unwrap().t_s;
    assert!(t_arm - f.start_s >= 2.0);
    let rest: Vec<_> = raw_imu(&f)
        .into_iter()
        .filter(|(t, _)| *t < t_arm)
        .collect();
    assert!(rest.len() >= 40);
    for (t, r) in &rest {
        assert!(
            (r.zacc as f64 + 1000.0).abs() < 20.0,
            "t={t}: zacc {} mg",
            r.zacc
        );
        assert!(
            (r.xacc as f64).abs() < 20.0 && (r.yacc as f64).abs() < 20.0,
            "t={t}: {r:?}"
        );
        assert!(
            r.xgyro.abs() < 20 && r.ygyro.abs() < 20 && r.zgyro.abs() < 20,
            "t={t}: {r:?}"
        );
    }
    for (t, m) in &f.messages {
        match m {
            MavMessage::SERVO_OUTPUT_RAW(s) if *t < t_arm => {
                assert_eq!(
                    [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw],
                    [1000; 4]
                );
            }
            MavMessage::HEARTBEAT(h) if *t < t_arm => {
                assert_eq!(
                    h.system_status,
                    mavlink::dialects::ardupilotmega::MavState::MAV_STATE_STANDBY
                );
                assert!(!h.base_mode.contains(
                    mavlink::dialects::ardupilotmega::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                ));
            }
            _ => {}
        }
    }
}

fn std(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn manual_flight_roll_rate_spread_is_in_the_papers_range() {
    // Paper: 5.13 °/s over a manually flown quad's log.
    for seed in [0, 1] {
        let f = fly(cfg(seed, Profile::Manual, 240.0)).unwrap();
        let (t0, t1) = armed_span(&f);
        let p: Vec<f64> = raw_imu(&f)
            .into_iter()
            .filter(|(t, _)| *t > t0 && *t < t1)
            .map(|(_, r)| (r.xgyro as f64 * 1e-3).to_degrees())
            .collect();
        let s = std(&p);
        println!(
            "seed {seed}: manual roll-rate std {s:.2} °/s over {} RAW_IMU samples",
            p.len()
        );
        assert!(
            (3.0..15.0).contains(&s),
            "seed {seed}: roll-rate std {s:.2} °/s"
        );
    }
}

/// First and last armed HEARTBEAT times, as a log reader would see them.
fn armed_span(f: &SimFlight) -> (f64, f64) {
    let armed: Vec<f64> = f
        .messages
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::HEARTBEAT(h)
                if h.base_mode.contains(
                    mavlink::dialects::ardupilotmega::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
                ) =>
            {
                Some(*t)
            }
            _ => None,
        })
        .collect();
    (armed[0], *armed.last().unwrap())
}

#[test]
fn same_seed_same_flight_and_different_seeds_different_airframes() {
    let a = fly(cfg(42, Profile::Mixed, 15.0)).unwrap();
    let b = fly(cfg(42, Profile::Mixed, 15.0)).unwrap();
    assert!(a.messages == b.messages, "same seed, different messages");
    assert!(a.truth == b.truth, "same seed, different truth");
    assert_eq!(a.airframe, b.airframe);
    let c = fly(cfg(43, Profile::Mixed, 15.0)).unwrap();
    assert!(a.messages != c.messages, "different seeds, same messages");

    let mut masses = Vec::new();
    for seed in 0..10 {
        let f = fly(cfg(seed, Profile::Mission, 1.0)).unwrap();
        let af = f.airframe;
        assert!((0.5..=2.5).contains(&af.mass_kg) && (0.125..=0.325).contains(&af.arm_m));
        assert!((0.3..=0.6).contains(&af.hover_throttle));
        assert!(
            !masses.contains(&af.mass_kg),
            "seed {seed} repeats an airframe"
        );
        masses.push(af.mass_kg);
    }
}

#[test]
fn mission_reaches_its_waypoints() {
    for seed in [3, 8] {
        let f = fly(cfg(seed, Profile::Mission, 240.0)).unwrap();
        let flown: Vec<_> = f
            .events
            .iter()
            .filter(|e| e.outcome != Outcome::Aborted)
            .collect();
        assert!(
            flown.len() >= 10,
            "seed {seed}: only {} maneuvers",
            flown.len()
        );
        for e in &flown {
            assert_eq!(e.outcome, Outcome::Reached, "seed {seed}: {e:?}");
            let d: f64 = (0..3)
                .map(|k| (e.position[k] - e.target[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d < 1.3, "seed {seed}: ended {d:.2} m from {e:?}");
        }
        // At most the one cut short by the landing.
        assert!(f.events.len() - flown.len() <= 1);
        let kinds: std::collections::HashSet<_> = flown.iter().map(|e| e.kind).collect();
        assert!(kinds.len() >= 4, "seed {seed}: kinds {kinds:?}");
        // Landed and disarmed at the end, PWM at minimum.
        let last = f.truth.last().unwrap();
        assert!(
            last.landed && !last.armed && last.pwm == [1000; 4],
            "{last:?}"
        );
    }
}

#[test]
fn no_nan_ever_even_in_strong_wind() {
    for (seed, profile) in [
        (1, Profile::Mixed),
        (2, Profile::Manual),
        (4, Profile::Mission),
    ] {
        let f = fly(SimConfig {
            wind: WindConfig {
                mean_speed_max: 8.0,
                turbulence_std: 2.0,
                gusts_per_min: 6.0,
                gust_peak: 6.0,
                ..WindConfig::default()
            },
            ..cfg(seed, profile, 120.0)
        })
        .unwrap();
        for t in &f.truth {
            let all = [
                &t.pos[..],
                &t.vel,
                &t.acc,
                &t.euler,
                &t.rates,
                &t.ang_acc,
                &t.specific_force,
                &t.motor_omega,
                &t.motor_thrust,
                &t.torque,
                &t.wind,
            ];
            assert!(all.iter().all(|v| v.iter().all(|x| x.is_finite())), "{t:?}");
        }
        for (time, m) in &f.messages {
            assert!(time.is_finite());
            let floats: Vec<f32> = match m {
                MavMessage::ATTITUDE(a) => vec![
                    a.roll,
                    a.pitch,
                    a.yaw,
                    a.rollspeed,
                    a.pitchspeed,
                    a.yawspeed,
                ],
                MavMessage::HIGHRES_IMU(h) => {
                    vec![h.xacc, h.yacc, h.zacc, h.xgyro, h.ygyro, h.zgyro]
                }
                _ => vec![],
            };
            assert!(floats.iter().all(|x| x.is_finite()), "{m:?}");
        }
        // Strong wind, still flown: never tumbled past 60°.
        let worst = f
            .truth
            .iter()
            .map(|t| t.euler[0].abs().max(t.euler[1].abs()))
            .fold(0.0, f64::max);
        assert!(worst < 60f64.to_radians(), "seed {seed}: tilt {worst} rad");
    }
}
