//! The simulator's MAVLink: ArduPilot's units and field semantics, stream
//! rates and jitter, time order, IMU sampled at send time, the shared
//! stepping path of a live vehicle, and configuration errors.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, RAW_IMU_DATA,
};
use uavdiag::sim::airframe::GRAVITY;
use uavdiag::sim::{
    fly, Profile, SimConfig, SimError, SimFlight, Simulator, StreamRates, WindConfig,
};

fn cfg(seed: u64, profile: Profile, duration_s: f64) -> SimConfig {
    SimConfig {
        seed,
        duration_s,
        profile,
        ..Default::default()
    }
}

fn name(m: &MavMessage) -> &'static str {
    match m {
        MavMessage::ATTITUDE(_) => "ATTITUDE",
        MavMessage::SERVO_OUTPUT_RAW(_) => "SERVO_OUTPUT_RAW",
        MavMessage::RAW_IMU(_) => "RAW_IMU",
        MavMessage::SCALED_IMU(_) => "SCALED_IMU",
        MavMessage::HIGHRES_IMU(_) => "HIGHRES_IMU",
        MavMessage::HEARTBEAT(_) => "HEARTBEAT",
        MavMessage::SYSTEM_TIME(_) => "SYSTEM_TIME",
        _ => "other",
    }
}

fn times(f: &SimFlight, n: &str) -> Vec<f64> {
    f.messages
        .iter()
        .filter(|(_, m)| name(m) == n)
        .map(|(t, _)| *t)
        .collect()
}

#[test]
fn default_streams_come_at_their_rates_in_time_order_with_small_jitter() {
    let f = fly(cfg(1, Profile::Mixed, 60.0)).unwrap();
    assert!(
        f.messages.windows(2).all(|w| w[0].0 <= w[1].0),
        "time order"
    );
    assert!(f.messages.iter().all(|(_, m)| name(m) != "other"));
    assert!(
        times(&f, "HIGHRES_IMU").is_empty(),
        "HIGHRES_IMU is off by default"
    );
    for (n, hz) in [
        ("ATTITUDE", 25.0),
        ("SERVO_OUTPUT_RAW", 25.0),
        ("RAW_IMU", 25.0),
        ("SCALED_IMU", 25.0),
        ("HEARTBEAT", 1.0),
        ("SYSTEM_TIME", 1.0),
    ] {
        let t = times(&f, n);
        assert!(
            (t.len() as f64 - 60.0 * hz).abs() <= 1.0,
            "{n}: {} in 60 s",
            t.len()
        );
        let period = 1.0 / hz;
        let gaps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(
            gaps.iter().all(|g| (g - period).abs() < 0.011),
            "{n}: gap outside period ± 11 ms"
        );
        let jittered = gaps.iter().filter(|g| (*g - period).abs() > 1e-4).count();
        assert!(jittered > gaps.len() / 2, "{n}: send times carry jitter");
        assert!(t[0] >= f.start_s && *t.last().unwrap() <= f.end_s);
    }
}

#[test]
fn fields_carry_ardupilot_units_and_the_send_time() {
    let f = fly(SimConfig {
        rates: StreamRates {
            highres_imu_hz: 10.0,
            ..StreamRates::default()
        },
        truth_every: 1,
        ..cfg(2, Profile::Mission, 40.0)
    })
    .unwrap();
    let dt = 1.0 / 400.0;
    let truth_at = |t: f64| {
        let k = ((t - f.start_s) / dt).floor() as usize;
        &f.truth[k.min(f.truth.len() - 1)]
    };
    let mut n = [0usize; 4];
    for (t, m) in &f.messages {
        let ms = (t * 1e3).floor() as u32;
        let us = (t * 1e6).round() as u64;
        let tr = truth_at(*t);
        match m {
            MavMessage::ATTITUDE(a) => {
                assert_eq!(a.time_boot_ms, ms);
                assert!(a.yaw.abs() <= std::f32::consts::PI + 1e-6);
                // EKF angles: within a few degrees of the truth.
                assert!(
                    (a.roll as f64 - tr.euler[0]).abs() < 0.05,
                    "roll {} vs {}",
                    a.roll,
                    tr.euler[0]
                );
                assert!((a.rollspeed as f64 - tr.rates[0]).abs() < 0.2);
                n[0] += 1;
            }
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                assert_eq!(s.time_usec, us as u32);
                assert_eq!(s.port, 0);
                assert!([s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw]
                    .iter()
                    .all(|p| (1000..=2000).contains(p)));
                n[1] += 1;
            }
            MavMessage::RAW_IMU(r) => {
                assert_eq!(r.time_usec, us);
                // mrad/s and milli-g of the truth, plus noise, bias, vibration.
                assert!(
                    (r.xgyro as f64 - 1e3 * tr.rates[0]).abs() < 150.0,
                    "{r:?} vs {:?}",
                    tr.rates
                );
                let zacc = 1e3 * tr.specific_force[2] / GRAVITY;
                assert!((r.zacc as f64 - zacc).abs() < 400.0, "{r:?} vs {zacc}");
                n[2] += 1;
            }
            MavMessage::SCALED_IMU(s) => {
                assert_eq!(s.time_boot_ms, ms);
                n[3] += 1;
            }
            MavMessage::HIGHRES_IMU(h) => {
                assert_eq!(h.time_usec, us);
                // m/s² and rad/s.
                assert!((h.xgyro as f64 - tr.rates[0]).abs() < 0.15);
                assert!((h.zacc as f64 - tr.specific_force[2]).abs() < 4.0);
            }
            MavMessage::HEARTBEAT(h) => {
                assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
                assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
                assert!(h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
                let armed = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                assert_eq!(armed, tr.armed);
                let status = if armed {
                    MavState::MAV_STATE_ACTIVE
                } else {
                    MavState::MAV_STATE_STANDBY
                };
                assert_eq!(h.system_status, status);
                // AUTO (3) in a mission, LAND (9) at its end.
                assert!(
                    [3, 9].contains(&h.custom_mode),
                    "custom_mode {}",
                    h.custom_mode
                );
            }
            MavMessage::SYSTEM_TIME(s) => {
                assert_eq!(s.time_boot_ms, ms);
                assert!(s.time_unix_usec > 1_704_067_200_000_000);
            }
            _ => {}
        }
    }
    assert!(n.iter().all(|c| *c > 900), "{n:?}");
}

#[test]
fn the_imu_is_sampled_at_send_time_so_vibration_shows() {
    // Hovering in still air: what moves the accelerometer is the rotors'
    // vibration, sampled (aliased) at each send, not averaged away.
    let f = fly(SimConfig {
        takeoff: false,
        landing: false,
        wind: WindConfig::calm(),
        ..cfg(6, Profile::Hover, 30.0)
    })
    .unwrap();
    let raw: Vec<RAW_IMU_DATA> = f
        .messages
        .iter()
        .filter_map(|(t, m)| match m {
            MavMessage::RAW_IMU(r) if *t > f.start_s + 5.0 => Some(r.clone()),
            _ => None,
        })
        .collect();
    let xacc: Vec<f64> = raw.iter().map(|r| r.xacc as f64 * GRAVITY / 1e3).collect();
    let zacc: Vec<f64> = raw.iter().map(|r| r.zacc as f64).collect();
    let m = xacc.iter().sum::<f64>() / xacc.len() as f64;
    let sd = (xacc.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xacc.len() as f64).sqrt();
    let amp = f.airframe.vibration_accel;
    assert!(
        sd > 0.4 * amp && sd < 1.2 * amp + 0.1,
        "xacc std {sd} for vibration {amp}"
    );
    let mz = zacc.iter().sum::<f64>() / zacc.len() as f64;
    assert!((mz + 1000.0).abs() < 15.0, "hover zacc {mz} mg");
    // RAW_IMU and SCALED_IMU are separate samples of the same IMU.
    let scaled: Vec<i16> = f
        .messages
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::SCALED_IMU(s) => Some(s.xacc),
            _ => None,
        })
        .collect();
    let raw_x: Vec<i16> = f
        .messages
        .iter()
        .filter_map(|(_, m)| match m {
            MavMessage::RAW_IMU(r) => Some(r.xacc),
            _ => None,
        })
        .collect();
    assert_ne!(raw_x, scaled);
}

#[test]
fn message_rates_do_not_change_the_flight() {
    let a = fly(SimConfig {
        truth_every: 40,
        ..cfg(9, Profile::Manual, 30.0)
    })
    .unwrap();
    let b = fly(SimConfig {
        truth_every: 40,
        rates: StreamRates {
            attitude_hz: 50.0,
            raw_imu_hz: 10.0,
            jitter_ms: 0.0,
            ..StreamRates::default()
        },
        ..cfg(9, Profile::Manual, 30.0)
    })
    .unwrap();
    assert!(
        a.truth == b.truth,
        "the flight changed with the message rates"
    );
    assert_eq!(times(&b, "ATTITUDE").len(), 1500);
    assert_eq!(times(&b, "RAW_IMU").len(), 300);
}

#[test]
fn a_live_vehicle_stepping_in_slices_sends_what_fly_sends() {
    let c = cfg(4, Profile::Mixed, 20.0);
    let whole = fly(c.clone()).unwrap();
    let mut sim = Simulator::new(c).unwrap();
    let mut got = Vec::new();
    let mut until = sim.time_s();
    while until < whole.end_s - 1e-9 {
        // 20 ms slices, as a real-time loop would.
        until = (until + 0.02).min(whole.end_s);
        sim.run(until, &mut |t, m| got.push((t, m))).unwrap();
    }
    assert!((sim.time_s() - whole.end_s).abs() < 1e-9);
    assert!(
        got == whole.messages,
        "stepping in slices sent other messages"
    );
}

#[test]
fn bad_configurations_are_refused_with_the_field_named() {
    let bad = |c: SimConfig, what: &str| {
        let err = Simulator::new(c).err().expect("refused");
        assert!(matches!(err, SimError::Config(_) | SimError::Airframe(_)));
        assert!(err.to_string().contains(what), "'{err}' lacks '{what}'");
    };
    bad(
        SimConfig {
            duration_s: 0.0,
            ..Default::default()
        },
        "duration_s",
    );
    bad(
        SimConfig {
            duration_s: f64::NAN,
            ..Default::default()
        },
        "duration_s",
    );
    bad(
        SimConfig {
            physics_hz: 100.0,
            ..Default::default()
        },
        "physics_hz",
    );
    bad(
        SimConfig {
            boot_offset_s: Some(-1.0),
            ..Default::default()
        },
        "boot_offset_s",
    );
    bad(
        SimConfig {
            rates: StreamRates {
                raw_imu_hz: -5.0,
                ..Default::default()
            },
            ..Default::default()
        },
        "RawImu",
    );
    bad(
        SimConfig {
            rates: StreamRates {
                jitter_ms: 50.0,
                ..Default::default()
            },
            ..Default::default()
        },
        "jitter_ms",
    );
    bad(
        SimConfig {
            wind: WindConfig {
                turbulence_tau_s: 0.0,
                ..Default::default()
            },
            ..Default::default()
        },
        "wind",
    );
    let mut af = fly(cfg(0, Profile::Hover, 0.1)).unwrap().airframe;
    af.mass_kg = -1.0;
    bad(
        SimConfig {
            airframe: uavdiag::sim::AirframeSpec::Given(Box::new(af)),
            ..Default::default()
        },
        "mass_kg",
    );
    assert!("acro"
        .parse::<Profile>()
        .unwrap_err()
        .to_string()
        .contains("acro"));
}

/// `sim --tlog` writes a healthy flight: the live-only options that would
/// change it are refused, naming what to use instead, and nothing is written.
#[test]
fn live_only_options_are_refused_without_a_live_link() {
    let dir = std::env::temp_dir().join(format!("uavdiag-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("x.tlog");
    let out = out.to_str().unwrap();
    for extra in [
        &["--fault", "roll_rate:damage@30+10"][..],
        &["--reboot-at", "20"],
        &["--record", "/tmp/r.tlog"],
    ] {
        let args = [&["sim", "--duration", "40", "--tlog", out][..], extra].concat();
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_uavdiag"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{extra:?} accepted");
        assert!(
            stderr.contains(extra[0]) && stderr.contains("--to"),
            "{stderr}"
        );
        assert!(
            !std::path::Path::new(out).exists(),
            "{extra:?}: a log was written"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
