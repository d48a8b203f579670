//! The two engines give the same diagnoses: the daemon's per-tick logic
//! (live extraction, resampler, Diagnostician) over a simulated flight with
//! everything that clears the window — a telemetry gap, NaN fields, an
//! autopilot reboot (its clock going back), a stale link, disarming — once
//! with the full-window engine and once with the streaming one, on the same
//! valid-padding model with random weights. Every inference agrees to 1e-5
//! and the streaming runner starts over exactly when the window was cleared.
//! Then the daemon itself picks the streaming engine for such a model
//! (`model.engine = "auto"`), announces with it, and refuses `"streaming"`
//! for a same-padding model naming it.

mod common;

use std::time::Duration;

use common::e2e::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::MavHeader;
use uavdiag::classes::FaultClass;
use uavdiag::daemon::config::{DecisionConfig, EngineChoice};
use uavdiag::diagnosis::decide::StateChange;
use uavdiag::diagnosis::Diagnostician;
use uavdiag::model::Engine;
use uavdiag::model::{save, ModelConfig, TemporalPadding};
use uavdiag::sim::{fly, Profile, SimConfig};
use uavdiag::telemetry::arming::heartbeat_armed;
use uavdiag::telemetry::extract::ExtractConfig;
use uavdiag::telemetry::pipeline::Pipeline;
use uavdiag::telemetry::resample::ResampleConfig;

fn valid_cfg() -> ModelConfig {
    ModelConfig {
        temporal_padding: TemporalPadding::Valid,
        ..ModelConfig::default()
    }
}

/// One flight with every reason to clear the window, as (header, message):
/// takeoff (disarmed first), a 3 s hole, ATTITUDE NaN for 1 s, landing
/// (disarmed), then a reboot (a second flight on a clock that starts again
/// near zero).
fn troubled_flight() -> Vec<(MavHeader, MavMessage)> {
    let first = fly(SimConfig {
        seed: 8,
        duration_s: 90.0,
        profile: Profile::Mixed,
        takeoff: true,
        landing: true,
        truth_every: 0,
        boot_offset_s: Some(30.0),
        ..SimConfig::default()
    })
    .unwrap();
    let second = fly(SimConfig {
        seed: 9,
        duration_s: 45.0,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        truth_every: 0,
        boot_offset_s: Some(2.0),
        ..SimConfig::default()
    })
    .unwrap();
    let t0 = first.start_s;
    let mut out = Vec::new();
    for (t, msg) in &first.messages {
        let rel = t - t0;
        if (30.0..33.0).contains(&rel) {
            continue; // the hole
        }
        let mut msg = msg.clone();
        if let MavMessage::ATTITUDE(a) = &mut msg {
            if (50.0..51.0).contains(&rel) {
                a.roll = f32::NAN;
            }
        }
        out.push(msg);
    }
    out.extend(second.messages.iter().map(|(_, m)| m.clone()));
    out.into_iter()
        .enumerate()
        .map(|(i, m)| (ap_header(i as u8), m))
        .collect()
}

struct Run {
    changes: Vec<StateChange>,
    probs: Vec<(u64, u64, Vec<f32>)>,
}

/// The daemon's per-tick logic over `msgs`, offline. The link goes stale
/// for ticks `stale` (as the watchdog would say).
fn run(msgs: &[(MavHeader, MavMessage)], engine: &mut Engine, stale: std::ops::Range<u64>) -> Run {
    let mut pipeline = Pipeline::new(ExtractConfig::default(), ResampleConfig::default()).unwrap();
    let mut d = Diagnostician::new(engine.window(), DecisionConfig::default());
    let mut out = Run {
        changes: Vec::new(),
        probs: Vec::new(),
    };
    let mut window = Vec::new();
    let mut ticks = 0u64;
    for (h, m) in msgs {
        if let MavMessage::HEARTBEAT(hb) = m {
            out.changes.extend(d.set_armed(heartbeat_armed(hb)));
        }
        pipeline.push(h, m);
        while let Some(tick) = pipeline.poll() {
            ticks += 1;
            if ticks == stale.start {
                out.changes.extend(d.set_stale(Some("no RAW_IMU".into())));
            }
            if ticks == stale.end {
                out.changes.extend(d.set_stale(None));
            }
            let step = d.tick(&tick);
            out.changes.extend(step.change);
            if let Some(req) = step.infer {
                let input = d.engine_input(&req, &mut window);
                let inf = engine.infer(&input).unwrap();
                let mut p = inf.class_probs.to_vec();
                p.extend_from_slice(&inf.var_probs);
                out.probs.push((req.run, req.index, p));
                out.changes.extend(d.inference(&req, &inf));
            }
        }
    }
    let s = d.stats();
    eprintln!(
        "{} ticks, {} invalid, {} window restarts, {} inferences",
        s.ticks,
        s.invalid_ticks,
        s.window_restarts,
        out.probs.len()
    );
    assert!(s.invalid_ticks > 0 && s.window_restarts >= 4, "{s:?}");
    out
}

#[test]
fn streaming_and_full_window_give_the_same_diagnoses_through_every_reset() {
    let dir = TempDir::new("engines");
    let path = dir.file("valid.safetensors");
    let (vm, d) = common::model::random_model(&valid_cfg(), 21);
    save(&vm, d.meta(), &path).unwrap();

    let mut full = Engine::load(&path, EngineChoice::Full).unwrap();
    let mut streaming = Engine::load(&path, EngineChoice::Auto).unwrap();
    assert_eq!(
        streaming.name(),
        "streaming",
        "auto streams a valid-padding model"
    );
    let msgs = troubled_flight();
    // 15 s into the second flight (the first makes about 900 ticks).
    let stale = 1050..1080;
    let a = run(&msgs, &mut full, stale.clone());
    let b = run(&msgs, &mut streaming, stale);

    assert_eq!(a.probs.len(), b.probs.len());
    assert!(a.probs.len() > 150, "{} inferences", a.probs.len());
    let mut worst = 0f32;
    for ((ra, ia, pa), (rb, ib, pb)) in a.probs.iter().zip(&b.probs) {
        assert_eq!((ra, ia), (rb, ib));
        for (x, y) in pa.iter().zip(pb) {
            worst = worst.max((x - y).abs());
        }
    }
    eprintln!("largest probability difference: {worst:e}");
    assert!(worst <= 1e-5, "the engines differ by {worst}");
    assert_eq!(a.changes, b.changes, "the same announcements");

    // The runner started over once per run that reached a full window, and
    // otherwise took one sample per tick.
    let mut runs: Vec<u64> = a.probs.iter().map(|p| p.0).collect();
    runs.dedup();
    let Engine::Streaming(s) = &streaming else {
        unreachable!()
    };
    eprintln!("{} runs with inferences, {} primes", runs.len(), s.primes());
    assert!(runs.len() >= 4, "gap, NaN, stale, reboot: {runs:?}");
    assert_eq!(s.primes(), runs.len() as u64);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_daemon_streams_a_valid_padding_model_and_refuses_to_stream_a_same_padding_one() {
    let dir = TempDir::new("engines-live");
    let valid = dir.file("valid-drift.safetensors");
    write_model_with(&valid, 10.0, Some(FaultClass::Drift), valid_cfg());
    let flight = fly(SimConfig {
        seed: 4,
        duration_s: 30.0,
        profile: Profile::Hover,
        takeoff: false,
        landing: false,
        ..SimConfig::default()
    })
    .unwrap();
    let port = free_udp_port();
    let cfg = config(format!("udpin:127.0.0.1:{port}"), &valid);
    assert_eq!(cfg.model.engine, EngineChoice::Auto);
    let daemon = Daemon::start(cfg);
    let vehicle = Vehicle::new(port).await;
    vehicle.fly(&flight.messages, 4.0, None).await;
    let fault = vehicle
        .wait_for(0, Duration::from_secs(5), |h| {
            h.statustext()
                .filter(|(_, t)| t == "uavdiag: DRIFT c1 100%")
        })
        .await;
    let status = vehicle.query_status().await;
    daemon.stop().await.unwrap();
    eprintln!("{}", status.render());
    assert!(fault.is_some(), "{:?}", vehicle.statustexts());
    assert!(
        status.ints["st_infer"] > 50,
        "inferences: {}",
        status.render()
    );
    assert_eq!(status.ints["st_inf_err"], 0);
    // What `daemon::run` chose for this configuration.
    let cfg = config(format!("udpin:127.0.0.1:{port}"), &valid);
    assert_eq!(
        Engine::for_config(&cfg.model, cfg.telemetry.rate_hz, None)
            .unwrap()
            .name(),
        "streaming"
    );

    let same = dir.file("same.safetensors");
    write_model(&same, 10.0, Some(FaultClass::Drift));
    let mut cfg = config("udpin:127.0.0.1:9".into(), &same);
    cfg.model.engine = EngineChoice::Streaming;
    let e = Engine::for_config(&cfg.model, cfg.telemetry.rate_hz, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.engine = \"streaming\""), "{e}");
    assert!(e.contains(&same.display().to_string()), "{e}");
    assert!(e.contains("valid temporal padding"), "{e}");
}
