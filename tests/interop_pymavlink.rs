//! Interop with pymavlink from PyPI, a MAVLink implementation nobody here
//! wrote: `tests/python/interop_peer.py` plays the vehicle and a ground
//! station on one TCP connection to `uavdiag run` (the real binary), decodes
//! every byte uavdiag sends with pymavlink's strict parser and checks the
//! messages, the answers to its health requests and the diagnosis.
//!
//! Python comes from $UAVDIAG_PYTHON (./test.sh sets it to its venv), else
//! `python3` if it has pymavlink; without pymavlink the test fails and says
//! to run ./test.sh.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::child::{end_interop, lines, python, wait};
use common::e2e::{write_model, TempDir};
use uavdiag::classes::FaultClass;

fn write_config(path: &Path, port: u16, model: &Path) {
    let text = format!(
        "[link]\nurl = \"tcpout:127.0.0.1:{port}\"\nsystem_id = \"auto\"\ncomponent_id = 195\n\
         reconnect_min_s = 0.05\nreconnect_max_s = 0.2\n\n\
         [model]\npath = \"{}\"\n\n[report]\nnamed_value_hz = 5.0\n",
        model.display()
    );
    std::fs::write(path, text).unwrap();
}

#[test]
fn pymavlink_decodes_everything_uavdiag_sends_and_gets_its_health() {
    let py = python();
    let dir = TempDir::new("interop");
    let model = dir.file("drift.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Drift));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/interop_peer.py");
    let mut peer = Command::new(&py)
        .arg(&script)
        .args([
            "--sysid",
            "42",
            "--compid",
            "195",
            "--expect-fault",
            "DRIFT c1",
        ])
        .args(["--expect-class", "3", "--timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = lines(peer.stdout.take().unwrap());
    let err = lines(peer.stderr.take().unwrap());
    let first = out
        .recv_timeout(Duration::from_secs(20))
        .expect("the peer prints its port");
    let port: u16 = first
        .strip_prefix("PORT ")
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("not a port line: {first}"));

    let cfg = dir.file("uavdiag.toml");
    write_config(&cfg, port, &model);
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let daemon_err = lines(daemon.stderr.take().unwrap());

    let status = wait(&mut peer, Duration::from_secs(70), "the pymavlink peer");
    let stdout: Vec<String> = out.try_iter().collect();
    let stderr: Vec<String> = err.try_iter().collect();

    let end = end_interop(
        status,
        &stdout,
        &stderr,
        &mut daemon,
        &daemon_err,
        Duration::from_secs(5),
    );
    let summary = end.summary;
    eprintln!("{summary:#}");
    assert_eq!(summary["errors"].as_array().unwrap().len(), 0);
    let n = |t: &str| summary["by_type"][t].as_u64().unwrap_or(0);
    assert!(n("HEARTBEAT") >= 4, "{summary}");
    assert!(
        n("NAMED_VALUE_INT") >= 20 && n("NAMED_VALUE_FLOAT") >= 20,
        "{summary}"
    );
    assert_eq!(n("ONBOARD_COMPUTER_STATUS"), 1, "{summary}");
    assert_eq!(n("COMMAND_ACK"), 4, "{summary}");
    let texts: Vec<&str> = summary["statustexts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    assert!(texts.contains(&"uavdiag: DRIFT c1 100%"), "{texts:?}");
    assert!(texts.iter().any(|t| t.contains("stale")), "{texts:?}");
}
