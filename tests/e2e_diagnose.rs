//! `uavdiag diagnose`: the live daemon's logic offline. The same flight
//! diagnosed offline (from a .tlog) and live (over UDP) gives the same
//! announcements; on a real .tlog a model trained (tiny, in the test) to
//! know a dead motor output finds it where it is injected and nowhere when
//! it is not, with the streaming and the full-window engine alike; the
//! command runs on real DataFlash logs and draws its PNG; arming is read
//! from a real .tlog's HEARTBEATs; bad fault specs are refused with a clear
//! message.

mod common;

use std::time::Duration;

use common::cli::uavdiag;
use common::e2e::*;
use uavdiag::classes::FaultClass;
use uavdiag::cli::diagnose::{diagnose_ticks, tick_times, LogTick};
use uavdiag::diagnosis::report;
use uavdiag::faults::{self, FaultSpec};
use uavdiag::logs::import::{import_file, ImportConfig};
use uavdiag::model::Engine;
use uavdiag::model::{ModelConfig, Provenance, TemporalPadding};
use uavdiag::sim::{fly, Profile, SimConfig};
use uavdiag::telemetry::resample::Tick;
use uavdiag::training::dataset::{Dataset, Example, FlightCopy};
use uavdiag::training::train::{train, TrainConfig};
use uavdiag::variables::Var;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn offline_and_live_announce_the_same_diagnoses() {
    let dir = TempDir::new("agree");
    let model = dir.file("drift.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Drift));
    let flight = fly(SimConfig {
        seed: 31,
        duration_s: 50.0,
        profile: Profile::Hover,
        takeoff: true,
        landing: true,
        ..SimConfig::default()
    })
    .unwrap();

    // Offline, from a .tlog.
    let tlog = dir.file("flight.tlog");
    write_tlog(&tlog, &flight);
    let icfg = ImportConfig::default();
    let (series, rep) = import_file(&tlog, &icfg).unwrap();
    let times = tick_times(&series, &rep.segments);
    let armed = rep.armed.clone().expect("HEARTBEATs");
    let mut engine = Engine::load_full(&model).unwrap();
    let ticks = (0..series.len()).map(|i| LogTick {
        tick: Tick {
            t_s: times[i],
            sample: series.samples[i],
            valid: series.valid[i],
        },
        armed: armed[i],
    });
    let offline = diagnose_ticks(ticks, &mut engine, Default::default());
    let offline: Vec<(f64, String)> = offline.changes[1..]
        .iter()
        .map(|c| (c.t_s, format!("uavdiag: {}", report::change_text(c).1)))
        .collect();

    // Live, slowly enough that few inferences are skipped.
    let port = free_udp_port();
    let daemon = Daemon::start(config(format!("udpin:127.0.0.1:{port}"), &model));
    let vehicle = Vehicle::new(port).await;
    vehicle.fly(&flight.messages, 4.0, None).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let status = vehicle.query_status().await;
    daemon.stop().await.unwrap();
    let live: Vec<(f64, String)> = vehicle
        .statustexts()
        .into_iter()
        .map(|(t, _, s)| (t, s))
        .take(offline.len())
        .collect();
    eprintln!("offline {offline:?}\nlive    {live:?}\n{}", status.render());
    let texts = |v: &[(f64, String)]| v.iter().map(|x| x.1.clone()).collect::<Vec<_>>();
    assert_eq!(texts(&live), texts(&offline));
    assert!(
        offline.iter().any(|(_, t)| t == "uavdiag: DRIFT c1 100%"),
        "{offline:?}"
    );
    // Same ticks: the same times, but for the transport and the ticks
    // skipped live while the model was busy (each delays a raise by one).
    let skipped = status.ints["st_skipped"] as f64;
    for ((tl, text), (to, _)) in live.iter().zip(&offline) {
        let slack = 0.2 + 0.1 * skipped;
        assert!(
            (tl - to).abs() <= slack,
            "{text}: live at {tl:.2} s, offline at {to:.2} s ({skipped} skipped)"
        );
    }
}

#[test]
fn diagnose_runs_on_real_dataflash_logs_and_draws_the_timeline() {
    let dir = TempDir::new("df");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let png = dir.file("timeline.png");
    let bin = common::data::real("forum_log_0038_mechanical_failure_quad.bin");
    let (ok, out, err) = uavdiag(&[
        "diagnose",
        bin.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--fault",
        "roll_rate:bias@15+5",
    ]);
    assert!(ok, "{err}\n{out}");
    eprintln!("{out}");
    assert!(out.contains("DataFlash binary log (.bin)"), "{out}");
    assert!(
        out.contains("arming:   from the log (HEARTBEAT, or DataFlash EV/ARM records)"),
        "{out}"
    );
    assert!(out.contains("injected: roll_rate:bias@15+5"), "{out}");
    let lines: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("vehicle_s"))
        .collect();
    assert!(lines.len() >= 3, "{out}");
    assert!(lines[1].contains("warmup"), "the first state: {}", lines[1]);
    assert!(lines.iter().any(|l| l.contains(" healthy ")), "{out}");
    let img = image::open(&png).expect("a PNG");
    assert_eq!((img.width(), img.height()), uavdiag::plot::TIMELINE_SIZE);

    // The text log with NaN values: rejected, counted, diagnosed around.
    let log = common::data::real("loganalyzer_nan_ac311_quad.log");
    let (ok, out, err) = uavdiag(&[
        "diagnose",
        log.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ]);
    assert!(ok, "{err}\n{out}");
    assert!(out.contains("DataFlash text log"), "{out}");
}

#[test]
fn bad_arguments_are_named() {
    let dir = TempDir::new("badargs");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let bin = common::data::real("forum_log_0038_mechanical_failure_quad.bin");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "diagnose",
            bin.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        uavdiag(&a)
    };
    let (ok, _, err) = run(&["--fault", "roll_rate:drift@9999"]);
    assert!(!ok);
    assert!(err.contains("--fault roll_rate:drift@9999"), "{err}");
    assert!(err.contains("is not before the end of the series"), "{err}");
    let (ok, _, err) = run(&["--fault", "wobble"]);
    assert!(!ok);
    assert!(err.contains("expected VAR:KIND@SECONDS"), "{err}");
    let (ok, _, err) = run(&["--rate", "50"]);
    assert!(!ok);
    assert!(err.contains("was trained at 10 Hz"), "{err}");
    let (ok, _, err) = uavdiag(&[
        "diagnose",
        "/nonexistent.tlog",
        "--model",
        model.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("/nonexistent.tlog"), "{err}");
}

#[test]
fn arming_is_read_from_a_real_tlog() {
    let tlog = common::data::real("dronekit_flight_replay_2015-07-05_quad.tlog");
    let icfg = ImportConfig::default();
    let (_, rep) = import_file(&tlog, &icfg).unwrap();
    let armed = rep.armed.expect("the tlog has HEARTBEATs");
    let n = armed.len() as f64;
    let yes = armed.iter().filter(|a| **a == Some(true)).count() as f64;
    let no = armed.iter().filter(|a| **a == Some(false)).count() as f64;
    eprintln!("{n} ticks: {yes} armed, {no} disarmed");
    // The recording: 1050 s, of which 575 s armed.
    assert!((0.4..0.7).contains(&(yes / n)), "{yes} of {n} armed");
    assert!(no > 0.2 * n);
}

const DRONEKIT_TLOG: &str = "dronekit_flight_replay_2015-07-05_quad.tlog";

/// A tiny valid-padding model trained in seconds on the real .tlog: its
/// windows as they are (healthy) and with motor output 1 dead (damage: 0 µs)
/// from the start. In-sample on purpose: the test is of the command, the
/// injection and the engines, not of the model's generalisation.
fn tiny_damage_model(path: &std::path::Path) {
    // One candle thread: faster than two for a model this small.
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let tlog = common::data::real(DRONEKIT_TLOG);
    let icfg = ImportConfig::default();
    let (series, rep) = import_file(&tlog, &icfg).unwrap();
    let armed = rep.armed.clone().unwrap();
    let mut damaged = series.clone();
    faults::inject(
        &mut damaged,
        &FaultSpec::new(Var::C1, FaultClass::Damage, 0.0),
    )
    .unwrap();
    let window = 100;
    let mut ds = Dataset {
        window,
        flights: vec![series.source.clone()],
        copies: vec![
            FlightCopy {
                flight: 0,
                series: series.clone(),
                fault: None,
            },
            FlightCopy {
                flight: 0,
                series: damaged,
                fault: Some(FaultSpec::new(Var::C1, FaultClass::Damage, 0.0)),
            },
        ],
        examples: Vec::new(),
    };
    // Armed, valid windows only: disarmed stretches are never diagnosed.
    let usable = |s: usize| (s..s + window).all(|i| series.valid[i] && armed[i] == Some(true));
    // More healthy windows than faulty ones: a false alarm costs more.
    let healthy = (0, FaultClass::Healthy, None, 20);
    let damaged = (1, FaultClass::Damage, Some(Var::C1), 30);
    for (copy, class, var, stride) in [healthy, damaged] {
        for start in (0..series.len() - window)
            .step_by(stride)
            .filter(|s| usable(*s))
        {
            ds.examples.push(Example {
                copy,
                start,
                class,
                var,
            });
        }
    }
    assert!(ds.examples.len() > 100, "{} windows", ds.examples.len());
    let model_cfg = ModelConfig {
        channels: vec![4, 4],
        head_channels: 4,
        kernel: 3,
        fc: 16,
        temporal_padding: TemporalPadding::Valid,
        ..ModelConfig::default()
    };
    let cfg = TrainConfig {
        epochs: 8,
        batch_size: 8,
        learning_rate: 1e-2,
        patience: 0,
        progress: false,
        seed: 3,
        ..TrainConfig::default()
    };
    let t0 = std::time::Instant::now();
    let trained = train(
        &ds,
        &ds.examples,
        &[],
        &model_cfg,
        &cfg,
        None,
        series.rate_hz,
        Provenance {
            data: format!("{DRONEKIT_TLOG}: healthy and c1 damage windows (e2e test)"),
            ..Provenance::default()
        },
    )
    .unwrap();
    eprintln!(
        "trained on {} windows in {:.1} s: {:?}",
        ds.examples.len(),
        t0.elapsed().as_secs_f64(),
        trained.history.last()
    );
    trained.save(path).unwrap();
}

fn diagnose_json(args: &[&str], json: &std::path::Path) -> (String, serde_json::Value) {
    let mut a = args.to_vec();
    a.extend_from_slice(&["--json", json.to_str().unwrap()]);
    let (ok, out, err) = uavdiag(&a);
    assert!(ok, "{err}\n{out}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    (out, v)
}

fn faults_in(v: &serde_json::Value) -> Vec<(f64, String, String)> {
    v["changes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["state"] == "fault")
        .map(|c| {
            (
                c["log_s"].as_f64().unwrap(),
                c["class"].as_str().unwrap().to_string(),
                c["variable"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn a_fault_injected_into_a_real_tlog_is_found_there_and_only_there() {
    let dir = TempDir::new("inject");
    let model = dir.file("tiny.safetensors");
    tiny_damage_model(&model);
    let tlog = common::data::real(DRONEKIT_TLOG);
    let base = [
        "diagnose",
        tlog.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ];

    // Without a fault: the armed stretches are healthy, no fault report.
    let (out, clean) = diagnose_json(&base, &dir.file("clean.json"));
    eprintln!("{out}");
    assert!(
        out.contains("(streaming, 100 samples)"),
        "auto picks streaming: {out}"
    );
    assert!(out.contains("disarmed stretches are idle"), "{out}");
    assert_eq!(faults_in(&clean), vec![], "{out}");
    assert_eq!(clean["fault_reports"], 0);
    assert!(
        clean["seconds_in"]["healthy"].as_f64().unwrap() > 150.0,
        "{clean}"
    );
    assert!(
        clean["seconds_in"]["idle"].as_f64().unwrap() > 300.0,
        "{clean}"
    );

    // Motor output 1 dead from 660 s (log time) for 15 s, in the longest
    // healthy stretch.
    let png = dir.file("timeline.png");
    let mut with = base.to_vec();
    with.extend_from_slice(&[
        "--fault",
        "c1:damage@660+15",
        "--png",
        png.to_str().unwrap(),
    ]);
    let (out, faulty) = diagnose_json(&with, &dir.file("faulty.json"));
    eprintln!("{out}");
    let found = faults_in(&faulty);
    assert!(!found.is_empty(), "no fault reported\n{out}");
    // The class is the model's main head and is always right; which
    // variable the tiny model's second head blames may change while the
    // fault lasts (each change is a new report), so it is not judged here.
    for (t, class, _) in &found {
        assert_eq!(class, "damage", "{out}");
        assert!((660.0..685.5).contains(t), "a report at {t} s: {out}");
    }
    let t = &found[0].0;
    // Raised after the onset, within a window (10 s) plus the debounce (0.5 s).
    assert!((660.0..670.5).contains(t), "raised at {t} s: {out}");
    // Cleared after the fault's end, within a window plus the hysteresis
    // (20 ticks); the stretch is healthy from 655.1 s to a gap at 692.4 s.
    let after: Vec<f64> = faulty["changes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["state"] == "healthy" && c["log_s"].as_f64().unwrap() > *t)
        .map(|c| c["log_s"].as_f64().unwrap())
        .collect();
    assert!(
        after.first().is_some_and(|a| (675.0..687.0).contains(a)),
        "healthy again at {after:?}: {out}"
    );
    assert!(
        out.contains(&format!("{} fault report(s)", found.len())),
        "{out}"
    );
    assert!(image::open(&png).is_ok());

    // The full-window engine tells the same story, to the tick.
    let mut full = with.clone();
    full.extend_from_slice(&["--engine", "full"]);
    let (out, by_full) = diagnose_json(&full, &dir.file("full.json"));
    assert!(out.contains("(full window, 100 samples)"), "{out}");
    assert_eq!(
        by_full["changes"].as_array().unwrap().len(),
        faulty["changes"].as_array().unwrap().len()
    );
    for (a, b) in by_full["changes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(faulty["changes"].as_array().unwrap())
    {
        assert_eq!(a["state"], b["state"]);
        assert_eq!(a["vehicle_s"], b["vehicle_s"]);
        if let (Some(x), Some(y)) = (a["confidence"].as_f64(), b["confidence"].as_f64()) {
            assert!((x - y).abs() < 1e-5, "{a} vs {b}");
        }
    }
}

/// `run` and `diagnose` read one config file the same way: on a .tlog whose
/// autopilot is component 2 (`link.autopilot_component = 2`) with a
/// non-default `telemetry.max_gap_s`, the daemon's pipeline and per-tick
/// logic (driven here message by message, the model answering at once as an
/// idle inference thread does) and `uavdiag diagnose --config` make the same
/// ticks and the same changes of diagnosis at the same ticks.
#[test]
fn run_and_diagnose_map_one_config_to_the_same_diagnoses_tick_by_tick() {
    use mavlink::dialects::ardupilotmega::MavMessage;
    use mavlink::{MavHeader, MavlinkVersion};
    use uavdiag::daemon::telemetry_pipeline;
    use uavdiag::diagnosis::Diagnostician;
    use uavdiag::logs::tlog::TlogWriter;
    use uavdiag::telemetry::arming::heartbeat_armed;

    let dir = TempDir::new("one-config");
    let flight = fly(SimConfig {
        seed: 33,
        duration_s: 40.0,
        profile: Profile::Hover,
        takeoff: true,
        landing: true,
        ..SimConfig::default()
    })
    .unwrap();
    let header = |seq: usize| MavHeader {
        system_id: 1,
        component_id: 2,
        sequence: seq as u8,
    };
    let tlog = dir.file("component2.tlog");
    let mut w = TlogWriter::new(std::io::BufWriter::new(
        std::fs::File::create(&tlog).unwrap(),
    ));
    for (seq, (t, msg)) in flight.messages.iter().enumerate() {
        let unix_us = flight.unix_at_boot_us + (t * 1e6).round() as u64;
        w.write(unix_us, MavlinkVersion::V2, header(seq), msg)
            .unwrap();
    }
    w.flush().unwrap();
    drop(w);
    // The old offline mapping (component 1, the default) finds nothing here.
    assert!(import_file(&tlog, &ImportConfig::default()).is_err());

    let mut cfg = config("udpin:127.0.0.1:14550".into(), &trained_model());
    cfg.link.autopilot_component = 2;
    cfg.telemetry.max_gap_s = 0.3;
    let toml_path = dir.file("uavdiag.toml");
    std::fs::write(&toml_path, toml::to_string(&cfg).unwrap()).unwrap();

    // Live: the daemon's pipeline for `cfg`, HEARTBEAT → arming, every tick
    // through the Diagnostician.
    let mut pipeline = telemetry_pipeline(&cfg).unwrap();
    let mut engine = Engine::for_config(&cfg.model, cfg.telemetry.rate_hz, None).unwrap();
    let mut d = Diagnostician::new(engine.window(), cfg.decision.clone());
    let mut live = vec![(0usize, d.state().clone())];
    let mut ticks = 0usize;
    let mut window = Vec::new();
    for (seq, (_, msg)) in flight.messages.iter().enumerate() {
        if let MavMessage::HEARTBEAT(hb) = msg {
            live.extend(d.set_armed(heartbeat_armed(hb)).map(|c| (ticks, c.to)));
        }
        pipeline.push(&header(seq), msg);
        while let Some(tick) = pipeline.poll() {
            let step = d.tick(&tick);
            live.extend(step.change.map(|c| (ticks, c.to)));
            if let Some(req) = step.infer {
                let input = d.engine_input(&req, &mut window);
                let inf = engine.infer(&input).unwrap();
                live.extend(d.inference(&req, &inf).map(|c| (ticks, c.to)));
            }
            ticks += 1;
        }
    }

    // Offline: the command with the same file.
    let json = dir.file("timeline.json");
    let (ok, out, err) = uavdiag(&[
        "diagnose",
        tlog.to_str().unwrap(),
        "--config",
        toml_path.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}\n{out}");
    let offline: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(offline["ticks"].as_u64(), Some(ticks as u64), "{out}");
    let changes = offline["changes"].as_array().unwrap();
    // A diagnosis as the JSON names it: state, class, variable.
    type Key = (String, Option<String>, Option<String>);
    let key = |state: &uavdiag::diagnosis::decide::State| -> Key {
        use uavdiag::diagnosis::decide::State;
        match state {
            State::Fault { class, var, .. } => (
                "fault".into(),
                Some(class.name().into()),
                Some(var.name().into()),
            ),
            State::Healthy => ("healthy".into(), Some("healthy".into()), None),
            other => (other.name().into(), None, None),
        }
    };
    let offline_keys: Vec<(usize, Key)> = changes
        .iter()
        .map(|c| {
            let s = |k: &str| c[k].as_str().map(str::to_string);
            (
                c["tick"].as_u64().unwrap() as usize,
                (s("state").unwrap(), s("class"), s("variable")),
            )
        })
        .collect();
    let live_keys: Vec<_> = live.iter().map(|(t, s)| (*t, key(s))).collect();
    eprintln!("{ticks} ticks; live {live_keys:?}\noffline {offline_keys:?}");
    assert!(
        live_keys.iter().any(|(_, k)| k.0 == "idle") && live_keys.len() >= 4,
        "the flight should go through warmup, healthy and idle: {live_keys:?}"
    );
    assert_eq!(live_keys, offline_keys);
}
