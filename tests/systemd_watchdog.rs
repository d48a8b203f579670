//! The daemon speaks systemd's notify protocol as `Type=notify` with
//! `WatchdogSec=` expects: READY=1 once it serves, then WATCHDOG=1 at half
//! the timeout while its loop turns, and STOPPING=1 on SIGTERM. The socket
//! is a real unix datagram socket standing in for systemd's.

mod common;

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::e2e::*;
use uavdiag::classes::FaultClass;

#[test]
fn ready_then_watchdog_pings_then_stopping() {
    let dir = TempDir::new("notify");
    let model = dir.file("healthy.safetensors");
    write_model(&model, 10.0, Some(FaultClass::Healthy));
    let socket_path = dir.file("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let link = format!("udpin:127.0.0.1:{}", free_udp_port());
    // WATCHDOG_PID must be the daemon's own pid, as systemd sets it: the
    // shell's `exec` keeps its pid.
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("WATCHDOG_PID=$$ exec \"$0\" run --link \"$1\" --model \"$2\"")
        .arg(env!("CARGO_BIN_EXE_uavdiag"))
        .arg(&link)
        .arg(&model)
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "400000")
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let mut got: Vec<(Duration, String)> = Vec::new();
    let t0 = Instant::now();
    let mut buf = [0u8; 512];
    while t0.elapsed() < Duration::from_secs(3) {
        if let Ok(n) = socket.recv(&mut buf) {
            got.push((
                t0.elapsed(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
    }
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "no exit 5 s after SIGTERM");
        if let Ok(n) = socket.recv(&mut buf) {
            got.push((
                t0.elapsed(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
    }
    // What was left in the socket after the exit.
    socket.set_nonblocking(true).unwrap();
    while let Ok(n) = socket.recv(&mut buf) {
        got.push((
            t0.elapsed(),
            String::from_utf8_lossy(&buf[..n]).into_owned(),
        ));
    }
    let err = String::from_utf8_lossy(&child.wait_with_output().unwrap().stderr).into_owned();

    let first = got.first().map(|(_, m)| m.as_str()).unwrap_or("");
    assert!(
        first.contains("READY=1"),
        "first message {first:?} of {got:?}\n{err}"
    );
    let pings: Vec<Duration> = got
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    // 3 s at one ping per 200 ms: about 15; a loaded machine may delay some.
    assert!(pings.len() >= 8, "{} pings in 3 s: {got:?}", pings.len());
    let longest = pings.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(
        longest < Duration::from_millis(400),
        "a gap of {longest:?} between pings would trip a 400 ms watchdog"
    );
    assert!(
        got.last().is_some_and(|(_, m)| m.contains("STOPPING=1")),
        "last message of {got:?}"
    );
    assert!(err.contains("systemd watchdog on"), "{err}");
}
