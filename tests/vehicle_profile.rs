//! Vehicle profiles (`uavdiag calibrate`, `--vehicle`): a vehicle whose
//! telemetry sits at other levels than the simulator's is seen by the model,
//! through its profile, exactly as the simulator's would be, by the batch
//! forward and the streaming runner alike; `calibrate` measures a real log
//! and writes a profile `diagnose` takes; bad profiles are refused naming
//! the file and the variable.

mod common;

use common::cli::uavdiag;
use common::model::{flight, random_model};
use common::tempdir::TempDir;
use uavdiag::model::vehicle_profile::{MapKind, Stats, VarProfile, VehicleProfile};
use uavdiag::model::{ModelConfig, StreamingStdgcn, TemporalPadding};
use uavdiag::variables::{Sample, Var};

/// Offsets of the test vehicle from the simulator, per variable.
fn offset(v: Var) -> f32 {
    match v {
        Var::C1 | Var::C2 => 140.0,
        Var::C3 | Var::C4 => 90.0,
        Var::Roll => 0.03,
        Var::PitchRate => 0.01,
        Var::Ax => -0.4,
        Var::Az => 0.25,
        _ => 0.0,
    }
}

fn profile() -> VehicleProfile {
    let variables = Var::ALL
        .iter()
        .map(|&v| {
            let reference = Stats {
                level: if v.is_motor() { 1500.0 } else { 0.1 },
                spread: 1.0,
            };
            let vehicle = Stats {
                level: reference.level + f64::from(offset(v)),
                spread: 1.0,
            };
            let map = MapKind::for_var(v);
            (
                v.name().to_string(),
                VarProfile {
                    map,
                    vehicle,
                    reference,
                },
            )
        })
        .collect();
    VehicleProfile {
        source: "test vehicle".into(),
        reference: "test".into(),
        variables,
    }
}

/// The same flight on the test vehicle: every mapped variable moved by its
/// offset; a dead output (exactly 0) stays dead.
fn on_vehicle(samples: &[Sample]) -> Vec<Sample> {
    samples
        .iter()
        .map(|s| {
            let mut x = *s;
            for v in Var::ALL {
                if x[v.index()] != 0.0 && MapKind::for_var(v) != MapKind::None {
                    x[v.index()] += offset(v);
                }
            }
            x
        })
        .collect()
}

const DEAD_FROM: usize = 115;

#[test]
fn through_its_profile_a_vehicle_looks_like_the_simulator() {
    let cfg = ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        stuck_zero: true,
        node_bias: true,
        ..Default::default()
    };
    let (_vm, plain) = random_model(&cfg, 31);
    let (_vm2, seeing) = random_model(&cfg, 31);
    let seeing = seeing.with_profile(&profile()).unwrap();
    let mut sim = flight(plain.window() + 40, 131);
    // c4 dies part-way: the zero indicator must fire on both.
    for s in &mut sim[DEAD_FROM..] {
        s[Var::C4.index()] = 0.0;
    }
    let real = on_vehicle(&sim);
    let w = plain.window();
    let mut stream = StreamingStdgcn::new(&seeing).unwrap();
    let mut worst = 0f32;
    let mut moved = 0f32;
    let mut last = None;
    for (i, s) in real.iter().enumerate() {
        let got = stream.push(s).unwrap();
        if i + 1 < w {
            continue;
        }
        let want = plain.infer(&sim[i + 1 - w..=i]).unwrap();
        let batch = seeing.infer(&real[i + 1 - w..=i]).unwrap();
        let got = got.unwrap();
        // A dead c4 is 0 on both, but 0 sits 90 µs further below this
        // vehicle's hover than below the simulator's: from there on only
        // the streaming runner and the batch forward must agree.
        let pairs = if i < DEAD_FROM {
            vec![(&batch, &want), (&got, &want)]
        } else {
            vec![(&got, &batch)]
        };
        for (a, b) in pairs {
            for (x, y) in a.class_probs.iter().zip(&b.class_probs) {
                worst = worst.max((x - y).abs());
            }
        }
        if let Some(prev) = last.replace(want.class_probs) {
            for (x, y) in prev.iter().zip(&want.class_probs) {
                moved = moved.max((x - y).abs());
            }
        }
    }
    assert!(worst < 1e-4, "the profile's view differs by {worst}");
    assert!(
        moved > 1e-3,
        "outputs never moved ({moved}): a test that cannot fail"
    );
    // Without the profile the vehicle does look different.
    let off = plain.infer(&real[real.len() - w..]).unwrap();
    let on = plain.infer(&sim[sim.len() - w..]).unwrap();
    let d = off
        .class_probs
        .iter()
        .zip(&on.class_probs)
        .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(d > 1e-3, "the offsets changed nothing ({d})");
}

#[test]
fn calibrate_writes_a_profile_diagnose_takes() {
    let dir = TempDir::new("calibrate");
    let log = common::data::real("erlerobot_pxf_218_loiter_auto_rtl_quad.bin");
    let log = log.to_str().unwrap();
    let out = dir.file("pxf.toml");
    let out_s = out.to_str().unwrap();
    let (ok, stdout, stderr) = uavdiag(&["calibrate", log, "--out", out_s]);
    assert!(ok, "{stdout}\n{stderr}");
    let p = VehicleProfile::load(&out).unwrap();
    // The PXF quad hovers far above the simulator's motors.
    let c1 = &p.variables["c1"];
    assert!(c1.vehicle.level > c1.reference.level + 50.0, "{c1:?}");
    assert!(stdout.contains("wrote"), "{stdout}");
    assert!(p.source.contains("pxf_218"), "{}", p.source);

    let (ok, stdout, stderr) = uavdiag(&["diagnose", log, "--vehicle", out_s]);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stdout.contains("fault report"), "{stdout}");

    // A profile with an implausible trim is refused naming the file and roll.
    let mut bad = p.clone();
    bad.variables.get_mut("roll").unwrap().vehicle.level = 0.6;
    let bad_path = dir.file("bad.toml");
    std::fs::write(&bad_path, bad.to_toml()).unwrap();
    let (ok, _, stderr) = uavdiag(&["diagnose", log, "--vehicle", bad_path.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("roll"),
        "{stderr}"
    );
    let (ok, _, stderr) = uavdiag(&["diagnose", log, "--vehicle", "/nonexistent/v.toml"]);
    assert!(!ok);
    assert!(stderr.contains("/nonexistent/v.toml"), "{stderr}");
}

#[test]
fn calibrate_refuses_too_little_flight() {
    let dir = TempDir::new("calibrate-short");
    let log = common::data::real("forum_log_0038_mechanical_failure_quad.bin");
    let out = dir.file("v.toml");
    let (ok, _, stderr) = uavdiag(&[
        "calibrate",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(stderr.contains("at least 600"), "{stderr}");
    assert!(!out.exists(), "nothing is written");
}
