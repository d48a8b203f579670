//! `uavdiag demo` as the CLI runs it — the plan and daemon configuration of
//! `demo_cli::prepare`, the real `daemon::run` in-process on loopback UDP —
//! with a tiny model trained here in seconds (never models/stdgcn.safetensors).
//! It checks the plumbing: the daemon comes online, asks for its streams,
//! diagnoses, answers the status request, and the score table is printed.
//! Not accuracy: a model this small may well miss the fault, and the test
//! does not care which way it goes.

mod common;

use std::path::Path;

use common::tempdir::TempDir;
use uavdiag::cli::demo::{prepare, run_prepared, DemoArgs};
use uavdiag::model::{ModelConfig, Provenance, TemporalPadding};
use uavdiag::sim::{Profile, SimDomain};
use uavdiag::training::dataset::{Dataset, DatasetConfig};
use uavdiag::training::flights::{simulate_batch, SimBatch};
use uavdiag::training::train::{self, TrainConfig};
use uavdiag::vehicle::demo_score::Report;

/// A model of a few hundred weights, one epoch on two short hover flights:
/// what matters is that it is a real weights file the daemon loads.
fn train_tiny_model(path: &Path) {
    let flights = simulate_batch(
        &SimBatch {
            seeds: 100..102,
            duration_s: 60.0,
            profiles: vec![Profile::Mixed],
            rate_hz: 10.0,
            domain: SimDomain::Nominal,
        },
        false,
    )
    .unwrap();
    // Healthy windows only: a tiny model learns to say "healthy" with
    // confidence in a few steps, and a confident answer is what this test
    // needs to see reported (the plumbing, not the detector, is under test).
    let ds_cfg = DatasetConfig {
        faults_per_flight: 0,
        stride: 50,
        healthy_stride: 20,
        ..DatasetConfig::onboard()
    };
    let ds = Dataset::build(&flights, &ds_cfg).unwrap();
    let model_cfg = ModelConfig {
        channels: vec![4],
        head_channels: 4,
        kernel: 3,
        fc: 8,
        temporal_padding: TemporalPadding::Valid,
        ..ModelConfig::default()
    };
    let cfg = TrainConfig {
        epochs: 20,
        batch_size: 8,
        // Ten times the paper's rate: about 140 steps must do.
        learning_rate: 1e-2,
        patience: 0,
        progress: false,
        ..TrainConfig::default()
    };
    let trained = train::train(
        &ds,
        &ds.examples,
        &ds.examples,
        &model_cfg,
        &cfg,
        None,
        10.0,
        Provenance {
            data: "tiny test model (tests/demo_real_daemon.rs)".into(),
            ..Provenance::default()
        },
    )
    .unwrap();
    trained.save(path).unwrap();
}

fn args(model: &Path) -> DemoArgs {
    DemoArgs {
        model: model.to_path_buf(),
        seed: 3,
        faults: vec!["roll_rate:damage@35+10".parse().unwrap()],
        speed: Some(20.0),
        duration: 60.0,
        strict: false,
        autopilot: None,
        config: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_real_daemon_reports_on_the_link_and_the_demo_scores_it() {
    let dir = TempDir::new("real");
    let model = dir.0.join("tiny.safetensors");
    train_tiny_model(&model);
    let prepared = prepare(&args(&model)).unwrap();
    assert_eq!(prepared.plan.sim.duration_s, 60.0);
    // Window (10 s) + clearing (2 s) + slack.
    assert!((prepared.plan.memory_s - 15.0).abs() < 1e-9);

    let mut out = Vec::new();
    let report = tokio::time::timeout(common::vehicle::WAIT, run_prepared(&prepared, &mut out))
        .await
        .expect("the demo ends by itself")
        .expect("the system works");
    let text = String::from_utf8(out).unwrap();
    eprintln!("{text}");

    // The daemon came online on the link and asked for its streams.
    assert!(
        text.contains("daemon online: system 1 component 191"),
        "{text}"
    );
    assert!(
        text.contains("daemon asks: SET_MESSAGE_INTERVAL RAW_IMU every 50 ms"),
        "{text}"
    );
    assert!(text.contains("SET_MESSAGE_INTERVAL RAW_IMU 50000 µs: ACCEPTED"));
    // It armed with the vehicle, filled its window and diagnosed.
    let reports: Vec<&Report> = report.announcements.iter().map(|a| &a.report).collect();
    assert!(
        report
            .announcements
            .iter()
            .any(|a| a.text == "uavdiag: armed, warming up"),
        "{text}"
    );
    assert!(
        reports
            .iter()
            .any(|r| matches!(r, Report::Healthy | Report::Fault { .. })),
        "no diagnosis in {text}"
    );
    assert!(text.contains("] values   "), "NAMED_VALUEs shown: {text}");
    // The status request was answered: the inferences ran.
    let status = report.status.as_ref().unwrap().as_ref().unwrap();
    let runs = status.ints["st_infer"];
    // 60 s of flight, at most ~40 of it armed with a full window, at 10 Hz.
    assert!(runs > 50, "{runs} inferences");
    assert!(text.contains("the daemon's status after the flight"));
    assert!(text.contains(" runs, "), "{text}");
    // The score table, whatever the tiny model made of the fault.
    assert_eq!(report.score.outcomes.len(), 1);
    assert!(text.contains(" #  injected"));
    assert!(text.contains("damage roll_rate"));
    assert!(text.contains("result: "));
    assert!(report.wall_s < 20.0, "60 s at 20×: {:.1} s", report.wall_s);
}

#[test]
fn a_missing_model_says_how_to_train_one() {
    let e = prepare(&args(Path::new("/nonexistent/stdgcn.safetensors"))).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("/nonexistent/stdgcn.safetensors does not exist"),
        "{e}"
    );
    assert!(e.contains("cargo run --release -- train --out"), "{e}");
}

#[test]
fn bad_arguments_are_named() {
    let model = Path::new("/nonexistent/m.safetensors");
    let mut a = args(model);
    a.speed = Some(0.0);
    assert!(format!("{:#}", prepare(&a).unwrap_err()).contains("--speed 0"));
    let mut a = args(model);
    a.duration = 5.0;
    assert!(format!("{:#}", prepare(&a).unwrap_err()).contains("--duration 5"));
}

#[test]
fn the_demo_command_exits_with_the_training_hint_without_a_model() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args(["demo", "--model", "/nonexistent/stdgcn.safetensors"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("uavdiag train") || err.contains("-- train"),
        "{err}"
    );
    assert!(err.contains("does not exist"), "{err}");
}
