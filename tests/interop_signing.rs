//! MAVLink 2 signing against pymavlink's, both ways, on UDP loopback:
//! `uavdiag run` (the real binary) with `[link.signing]` and
//! `tests/python/signing_peer.py` as a stock (unsigned) vehicle and a ground
//! station that signs with pymavlink.
//!
//! Shown: the unsigned vehicle's HEARTBEAT is read; a signed request is
//! answered; an unsigned one, a replay of the first signed one (its bytes
//! sent again) and one signed with another key are not, and the daemon
//! counts them (its own `st_rf_*` in the next answer, `uavdiag status`) and
//! says so (log, STATUSTEXT); everything the daemon sends verifies in
//! pymavlink with the key and the configured link id. Then `uavdiag status
//! --signing-key` is answered and `uavdiag status` without it is not, and
//! at SIGTERM the timestamp file holds at least the newest timestamp the
//! daemon signed with.
//!
//! Python comes from $UAVDIAG_PYTHON (./test.sh sets it to its venv), else
//! `python3` if it has pymavlink.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::child::{end_interop, lines, python, wait};
use common::cli::uavdiag;
use common::e2e::{write_model, TempDir};
use common::net::free_udp_port;

const KEY_HEX: &str = "4d41564c696e6b207369676e696e67206b657920666f72207561766469616721";
const LINK_ID: u8 = 5;

fn write_config(path: &Path, port: u16, model: &Path, key: &Path, ts: &Path) {
    let text = format!(
        "[link]\nurl = \"udpin:127.0.0.1:{port}\"\nsystem_id = \"auto\"\ncomponent_id = 191\n\n\
         [link.signing]\nkey_file = \"{}\"\ntimestamp_file = \"{}\"\nlink_id = {LINK_ID}\n\n\
         [model]\npath = \"{}\"\n",
        key.display(),
        ts.display(),
        model.display()
    );
    std::fs::write(path, text).unwrap();
}

#[test]
fn signed_requests_are_answered_and_unsigned_replayed_or_forged_ones_refused() {
    let py = python();
    let dir = TempDir::new("signing");
    let model = dir.file("model.safetensors");
    write_model(&model, 10.0, None);
    let key = dir.file("signing.key");
    std::fs::write(&key, format!("{KEY_HEX}\n")).unwrap();
    let ts = dir.file("signing.timestamp");
    let port = free_udp_port();
    let cfg = dir.file("uavdiag.toml");
    write_config(&cfg, port, &model, &key, &ts);

    let mut daemon = Command::new(env!("CARGO_BIN_EXE_uavdiag"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let daemon_err = lines(daemon.stderr.take().unwrap());

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/signing_peer.py");
    let mut peer = Command::new(&py)
        .arg(&script)
        .args(["--port", &port.to_string(), "--key-hex", KEY_HEX])
        .args(["--link-id", &LINK_ID.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = lines(peer.stdout.take().unwrap());
    let err = lines(peer.stderr.take().unwrap());
    let status = wait(&mut peer, Duration::from_secs(60), "the pymavlink peer");
    let stdout: Vec<String> = out.try_iter().collect();
    let stderr: Vec<String> = err.try_iter().collect();

    // The status client, signed and not (the peer has stopped: udpin answers
    // whoever spoke last).
    let link = format!("udpout:127.0.0.1:{port}");
    let (signed_ok, signed_out, signed_err) = uavdiag(&[
        "status",
        "--link",
        &link,
        "--timeout",
        "5",
        "--signing-key",
        key.to_str().unwrap(),
    ]);
    let (plain_ok, _, plain_err) = uavdiag(&["status", "--link", &link, "--timeout", "2"]);

    let end = end_interop(
        status,
        &stdout,
        &stderr,
        &mut daemon,
        &daemon_err,
        Duration::from_secs(10),
    );
    let (s, log, context) = (end.summary, end.daemon_log, end.context);
    eprintln!("{s:#}");
    assert_eq!(s["signed_answered"], true, "{s}");
    assert_eq!(s["unsigned_answered"], false, "{s}");
    assert_eq!(s["replay_answered"], false, "{s}");
    assert_eq!(s["bad_signature_answered"], false, "{s}");
    assert_eq!(s["signed_again_answered"], true, "{s}");
    assert_eq!(s["errors"].as_array().unwrap().len(), 0, "{s}");
    assert!(s["daemon_messages"].as_u64().unwrap() >= 10, "{s}");
    // The daemon's own count of what it refused, as it answered the last request.
    let c = |k: &str| s["counters"][k].as_i64().unwrap_or(-1);
    assert_eq!(c("st_signing"), 2, "{s}");
    assert_eq!(c("st_rf_uns"), 1, "{s}");
    assert_eq!(c("st_rf_rep"), 1, "{s}");
    assert_eq!(c("st_rf_bad"), 1, "{s}");
    assert_eq!(c("st_rf_cmd"), 3, "{s}");
    assert!(c("st_sig_ok") >= 2, "{s}");
    assert!(
        c("st_uns_ok") >= 1,
        "the vehicle's unsigned HEARTBEATs: {s}"
    );
    // The first refusal is told at once; the next ones wait (rate limit).
    let texts: Vec<&str> = s["statustexts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.as_str())
        .collect();
    let refused: Vec<&&str> = texts.iter().filter(|t| t.contains("refused")).collect();
    assert_eq!(
        refused,
        [&"uavdiag: refused unsigned COMMAND_LONG 255/190"],
        "{texts:?}"
    );
    assert!(
        log.iter()
            .any(|l| l.contains("signing: refused unsigned COMMAND_LONG 255/190")),
        "{context}"
    );

    assert!(
        signed_ok,
        "uavdiag status --signing-key failed:\n{signed_err}\n{context}"
    );
    assert!(
        signed_out.contains("signing      on, outgoing signed; signed in "),
        "{signed_out}"
    );
    assert!(
        signed_out.contains("refused: unsigned 1, bad signature 1, replayed 1 (3 commands)"),
        "{signed_out}"
    );
    assert!(!plain_ok, "an unsigned status request was answered");
    assert!(plain_err.contains("no answer"), "{plain_err}");

    let stored: u64 = std::fs::read_to_string(&ts)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let newest = s["max_daemon_timestamp"].as_u64().unwrap();
    assert!(
        stored >= newest,
        "timestamp file {stored} is behind what the daemon signed with ({newest})"
    );
}
