//! Starting and stopping the daemon: a model that does not fit the
//! configuration, or no model at all, is refused at start with an error that
//! names both sides (and `uavdiag run` exits non-zero); SIGTERM stops the
//! binary cleanly.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::e2e::*;
use uavdiag::classes::FaultClass;

async fn start_error(cfg: uavdiag::daemon::config::Config) -> String {
    let r = tokio::time::timeout(
        Duration::from_secs(10),
        uavdiag::daemon::run(cfg, std::future::pending()),
    )
    .await
    .expect("a refused start returns at once");
    format!("{:#}", r.expect_err("the daemon must refuse to start"))
}

#[tokio::test]
async fn a_model_for_another_rate_is_refused_naming_both_rates() {
    let dir = TempDir::new("rate");
    let model = dir.file("m50.safetensors");
    write_model(&model, 50.0, None);
    let cfg = config(format!("udpin:127.0.0.1:{}", free_udp_port()), &model);
    let e = start_error(cfg).await;
    assert!(
        e.contains("was trained at 50 Hz, but telemetry.rate_hz is 10 Hz"),
        "{e}"
    );
    assert!(e.contains(&model.display().to_string()), "{e}");
    // The same model at 50 Hz ticks is fine (it starts; stop it at once).
    let mut cfg = config(format!("udpin:127.0.0.1:{}", free_udp_port()), &model);
    cfg.telemetry.rate_hz = 50.0;
    let d = Daemon::start(cfg);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(!d.is_finished(), "a matching model starts");
    d.stop().await.unwrap();
}

#[tokio::test]
async fn a_missing_or_corrupt_model_file_is_a_clear_error() {
    let dir = TempDir::new("missing");
    let missing = dir.file("none.safetensors");
    let e = start_error(config("udpin:127.0.0.1:0".into(), &missing)).await;
    assert!(
        e.starts_with(&format!(
            "model.path {}: cannot read weights file",
            missing.display()
        )),
        "{e}"
    );
    let corrupt = dir.file("corrupt.safetensors");
    std::fs::write(&corrupt, b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\": 1").unwrap();
    let e = start_error(config("udpin:127.0.0.1:0".into(), &corrupt)).await;
    assert!(e.contains("is not a valid safetensors file"), "{e}");
    // A config nobody validated is checked too.
    let mut cfg = config("udpin:127.0.0.1:0".into(), &missing);
    cfg.decision.alarm_threshold = 1.5;
    let e = start_error(cfg).await;
    assert_eq!(e, "decision.alarm_threshold: 1.5 is outside 0..1");
}

#[test]
fn uavdiag_run_exits_non_zero_without_its_model() {
    let out = Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args([
            "run",
            "--link",
            "udpin:127.0.0.1:0",
            "--model",
            "/nonexistent/stdgcn.safetensors",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("error: model.path /nonexistent/stdgcn.safetensors: cannot read weights file"),
        "{err}"
    );
}

#[test]
fn uavdiag_run_stops_cleanly_on_sigterm() {
    let dir = TempDir::new("sigterm");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let link = format!("udpin:127.0.0.1:{}", free_udp_port());
    let mut child = Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args(["run", "--link", &link, "--model"])
        .arg(&model)
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    assert!(child.try_wait().unwrap().is_none(), "it keeps running");
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "no exit 5 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(status.success(), "exit {status:?}: {err}");
    assert!(err.contains("SIGTERM: stopping"), "{err}");
}
