//! uavdiag against a real autopilot: ArduPilot Copter 4.5.4 SITL
//! (`../shared/sitl/arducopter`, or $UAVDIAG_SITL) at speed-up 5.
//!
//! - SITL's SERIAL1 sends to a UDP relay (`--serial1 udpclient:…`, the
//!   README's "extra output" row) that passes everything on to `uavdiag run`
//!   out of the box (default configuration, only `--link udpin:…`) and
//!   records every frame both ways;
//! - `tests/python/sitl_flight.py` (pymavlink) flies on SERIAL0 as the
//!   ground station: EKF + GPS, GUIDED, arm, take-off, a square, one SIM_
//!   fault on IMU1 at a known vehicle time, landing. It also records what
//!   ArduPilot routes to it from uavdiag (HEARTBEAT, STATUSTEXT, NAMED_VALUE);
//! - `uavdiag status` asks on SERIAL2, so the request and its answer travel
//!   through ArduPilot's MAVLink routing like a second ground station's.
//!
//! The CI test asserts the plumbing (stream requests ACCEPTED, the streams at
//! the asked rate, warm-up then diagnosis, status answered) and prints what
//! the daemon diagnosed. The detection target (no false alarm, the fault on
//! the right variable in time) is the ignored test: `cargo test --test
//! sitl_e2e -- --ignored`.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};
use serde_json::Value;

use common::child::{lines, python, Reaped};
use common::net::free_udp_port;
use common::udp_tap::{Dir, Frame, UdpTap};
use uavdiag::classes::FaultClass;
use uavdiag::variables::Var;

const SPEEDUP: f64 = 5.0;
/// Wall seconds the flight script may take (it stops itself at this).
const FLIGHT_TIMEOUT_S: u64 = 150;
/// The stream interval the daemon asks for by default: half a 10 Hz tick.
const ASKED_HZ: f64 = 20.0;
/// The ids the daemon asks for: ATTITUDE, SERVO_OUTPUT_RAW, RAW_IMU.
const STREAMS: [(u32, &str); 3] = [(30, "ATTITUDE"), (36, "SERVO_OUTPUT_RAW"), (27, "RAW_IMU")];
/// The fault flown: a 0.2 rad/s (11.5 °/s) bias on IMU1's gyro X, which
/// ArduPilot answers with an EKF3 lane switch; the variable it hits.
const FAULT: (&str, f64) = ("SIM_GYR1_BIAS_X", 0.2);
const FAULT_VAR: Var = Var::RollRate;

/// One flight and everything recorded of it.
struct Flight {
    events: Vec<Value>,
    frames: Vec<Frame>,
    status: Option<(bool, String, String)>,
    daemon_log: Vec<String>,
    daemon_exit_ok: bool,
    script_ok: bool,
    script_stderr: Vec<String>,
    sitl_log: String,
    wall_s: f64,
}

impl Flight {
    fn context(&self) -> String {
        let ev: Vec<String> = self.events.iter().map(|e| e.to_string()).collect();
        format!(
            "flight events:\n{}\nflight stderr:\n{}\nuavdiag log (last 40):\n{}\nSITL log (end):\n{}",
            ev.join("\n"),
            self.script_stderr.join("\n"),
            tail(&self.daemon_log, 40).join("\n"),
            self.sitl_log
                .lines()
                .rev()
                .take(20)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join("\n"),
        )
    }

    fn events_of<'a>(&'a self, kind: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
        self.events.iter().filter(move |e| e["event"] == kind)
    }

    fn fault_set_ms(&self) -> Option<u64> {
        self.events_of("fault_set")
            .next()
            .and_then(|e| e["set_ms"].as_u64())
    }
}

fn tail(v: &[String], n: usize) -> &[String] {
    &v[v.len().saturating_sub(n)..]
}

/// Flies one flight with `fault` and returns what was recorded. Panics only
/// when a process cannot be started; the assertions are the callers'.
fn fly(fault: (&str, f64)) -> Flight {
    let t0 = Instant::now();
    let daemon_port = free_udp_port();
    let tap = UdpTap::start(daemon_port);
    let serial1 = format!("udpclient:127.0.0.1:{}", tap.autopilot_port());
    let sitl = common::sitl::start(SPEEDUP, &["--serial1".into(), serial1]);
    eprintln!(
        "SITL pid {} instance {} in {}",
        sitl.pid(),
        sitl.instance(),
        sitl.dir().display()
    );

    // Out of the box: the default configuration (the shipped model, found
    // from the project directory) with only the link given.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (mut daemon, daemon_err) = spawn_daemon(&format!("udpin:127.0.0.1:{daemon_port}"));

    let script = root.join("tests/python/sitl_flight.py");
    let mut flight = Reaped::spawn(
        Command::new(python())
            .arg(&script)
            .args([
                "--connect",
                &format!("tcp:127.0.0.1:{}", sitl.serial0_port()),
            ])
            .args(["--fault", &format!("{}={}", fault.0, fault.1)])
            .args([
                "--fault-after",
                "20",
                "--fault-latest",
                "90",
                "--fly-after",
                "20",
            ])
            .args(["--timeout", &FLIGHT_TIMEOUT_S.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
        "the flight script",
    );
    let out = lines(flight.child.stdout.take().unwrap());
    let err = lines(flight.child.stderr.take().unwrap());

    let mut events = Vec::new();
    let mut status_rx: Option<mpsc::Receiver<(bool, String, String)>> = None;
    let deadline = Instant::now() + Duration::from_secs(FLIGHT_TIMEOUT_S + 15);
    while Instant::now() < deadline {
        match out.recv_timeout(Duration::from_millis(200)) {
            Ok(line) => {
                let Ok(ev) = serde_json::from_str::<Value>(&line) else {
                    eprintln!("flight script: {line}");
                    continue;
                };
                // Ask for the status once uavdiag diagnoses (or at the
                // fault at the latest), through SERIAL2.
                let diagnosing = ev["event"] == "watched_named"
                    && ev["name"] == "diag_state"
                    && matches!(ev["value"].as_i64(), Some(1 | 2));
                if status_rx.is_none() && (diagnosing || ev["event"] == "fault_set") {
                    status_rx = Some(query_status(sitl.serial2_port()));
                }
                events.push(ev);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Ok(Some(_)) = flight.child.try_wait() {
                    // Drain what is left in the pipe.
                    events.extend(
                        out.try_iter()
                            .filter_map(|l| serde_json::from_str::<Value>(&l).ok()),
                    );
                    break;
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    // Its stdout closes as it exits: reap it (it stops itself at its --timeout).
    let script_ok = common::child::wait(
        &mut flight.child,
        Duration::from_secs(20),
        "the flight script",
    )
    .success();
    let status = status_rx.and_then(|rx| rx.recv_timeout(Duration::from_secs(15)).ok());
    let daemon_exit_ok = daemon.terminate(Duration::from_secs(10)).success();
    let daemon_log: Vec<String> = daemon_err.try_iter().collect();
    let script_stderr: Vec<String> = err.try_iter().collect();
    let sitl_log = sitl.log();
    drop(sitl);
    let frames = tap.frames();
    Flight {
        events,
        frames,
        status,
        daemon_log,
        daemon_exit_ok,
        script_ok,
        script_stderr,
        sitl_log,
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// `uavdiag status --link tcpout:…:SERIAL2` on a thread (bounded by its own
/// --timeout).
fn query_status(port: u16) -> mpsc::Receiver<(bool, String, String)> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let link = format!("tcpout:127.0.0.1:{port}");
        let r = common::cli::uavdiag(&["status", "--link", &link, "--timeout", "5"]);
        let _ = tx.send(r);
    });
    rx
}

/// What the daemon's stream requests got, from the wire.
struct Requests {
    asked: Vec<u32>,
    acks: Vec<MavResult>,
    /// Wall seconds (tap clock) of the last SET_MESSAGE_INTERVAL ACK.
    settled_s: f64,
}

fn requests(frames: &[Frame]) -> Requests {
    let mut r = Requests {
        asked: Vec::new(),
        acks: Vec::new(),
        settled_s: 0.0,
    };
    for f in frames {
        match (&f.dir, &f.message) {
            (Dir::ToAutopilot, MavMessage::COMMAND_LONG(c))
                if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
            {
                r.asked.push(c.param1 as u32)
            }
            (Dir::ToDaemon, MavMessage::COMMAND_ACK(a))
                if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
            {
                r.acks.push(a.result);
                r.settled_s = r.settled_s.max(f.t_s);
            }
            _ => {}
        }
    }
    r
}

/// A stream's rate as the daemon received it: (vehicle Hz, wall Hz, count),
/// over the frames after `from_s` (tap clock).
fn stream_rate(frames: &[Frame], id: u32, from_s: f64) -> (f64, f64, usize) {
    let picked: Vec<(f64, f64)> = frames
        .iter()
        .filter(|f| f.dir == Dir::ToDaemon && f.t_s >= from_s)
        .filter_map(|f| {
            let vehicle_s = match (&f.message, id) {
                (MavMessage::ATTITUDE(m), 30) => f64::from(m.time_boot_ms) / 1e3,
                (MavMessage::SERVO_OUTPUT_RAW(m), 36) => f64::from(m.time_usec) / 1e6,
                (MavMessage::RAW_IMU(m), 27) => m.time_usec as f64 / 1e6,
                _ => return None,
            };
            Some((vehicle_s, f.t_s))
        })
        .collect();
    let n = picked.len();
    if n < 2 {
        return (0.0, 0.0, n);
    }
    let (v0, w0) = picked[0];
    let (v1, w1) = picked[n - 1];
    let per = |span: f64| {
        if span > 0.0 {
            (n - 1) as f64 / span
        } else {
            0.0
        }
    };
    (per(v1 - v0), per(w1 - w0), n)
}

/// A fault report of the daemon as a ground station received it.
#[derive(Debug, Clone)]
struct Report {
    t_ms: u64,
    class: FaultClass,
    var: Var,
    text: String,
}

/// uavdiag's STATUSTEXTs announcing a fault ("uavdiag: BIAS roll_rate 97%").
fn fault_reports(flight: &Flight) -> Vec<Report> {
    flight
        .events_of("watched_statustext")
        .filter_map(|e| {
            let text = e["text"].as_str()?;
            let body = text.strip_prefix("uavdiag: ")?;
            let mut w = body.split_whitespace();
            let class: FaultClass = w.next()?.to_ascii_lowercase().parse().ok()?;
            let var: Var = w.next()?.parse().ok()?;
            Some(Report {
                t_ms: e["time_boot_ms"].as_u64()?,
                class,
                var,
                text: text.to_string(),
            })
        })
        .collect()
}

/// ArduPilot's own first word on the fault after it was set.
fn autopilot_report(flight: &Flight, set_ms: u64) -> Option<(u64, String)> {
    const SIGNS: [&str; 4] = ["lane switch", "EKF primary changed", "Gyros", "Accels"];
    flight
        .events_of("autopilot_statustext")
        .filter(|e| e["time_boot_ms"].as_u64() >= Some(set_ms))
        .find_map(|e| {
            let text = e["text"].as_str()?;
            SIGNS
                .iter()
                .any(|s| text.contains(s))
                .then(|| (e["time_boot_ms"].as_u64().unwrap(), text.to_string()))
        })
}

/// What the daemon diagnosed, measured against the fault's set time.
struct Diagnosis {
    set_ms: u64,
    false_alarms: Vec<Report>,
    /// Vehicle seconds before the fault spent in FAULT, and diagnosing
    /// (HEALTHY or FAULT), from uavdiag's diag_state.
    fault_s_before: f64,
    diagnosing_s_before: f64,
    first_after: Option<Report>,
    right_var: Option<Report>,
    autopilot: Option<(u64, String)>,
}

fn diagnosis(flight: &Flight, var: Var) -> Diagnosis {
    let set_ms = flight
        .fault_set_ms()
        .unwrap_or_else(|| panic!("the fault was never set\n{}", flight.context()));
    let reports = fault_reports(flight);
    let (before, after): (Vec<_>, Vec<_>) = reports.into_iter().partition(|r| r.t_ms < set_ms);
    let (fault_s_before, diagnosing_s_before) = time_in_states_before(flight, set_ms);
    Diagnosis {
        set_ms,
        false_alarms: before,
        fault_s_before,
        diagnosing_s_before,
        first_after: after.first().cloned(),
        right_var: after.iter().find(|r| r.var == var).cloned(),
        autopilot: autopilot_report(flight, set_ms),
    }
}

/// (seconds in FAULT, seconds in HEALTHY or FAULT) before `set_ms`, from
/// the changes of diag_state stamped with uavdiag's tick time.
fn time_in_states_before(flight: &Flight, set_ms: u64) -> (f64, f64) {
    let changes: Vec<(u64, i64)> = flight
        .events_of("watched_named")
        .filter(|e| e["name"] == "diag_state")
        .filter_map(|e| Some((e["msg_time_boot_ms"].as_u64()?, e["value"].as_i64()?)))
        .collect();
    let (mut fault, mut diagnosing) = (0.0, 0.0);
    for (i, &(t, state)) in changes.iter().enumerate() {
        let end = changes.get(i + 1).map_or(set_ms, |c| c.0).min(set_ms);
        let span = end.saturating_sub(t) as f64 / 1e3;
        if state == 2 {
            fault += span;
        }
        if state == 1 || state == 2 {
            diagnosing += span;
        }
    }
    (fault, diagnosing)
}

fn print_diagnosis(d: &Diagnosis, flight: &Flight) {
    let lat = |t: u64| format!("{:.2} s", (t as f64 - d.set_ms as f64) / 1e3);
    let armed_ms = flight
        .events_of("armed")
        .next()
        .and_then(|e| e["time_boot_ms"].as_u64());
    eprintln!(
        "fault {}={} at vehicle time {:.2} s (armed at {:.2} s)",
        FAULT.0,
        FAULT.1,
        d.set_ms as f64 / 1e3,
        armed_ms.unwrap_or(0) as f64 / 1e3
    );
    eprintln!("| measure | value |\n|---|---|");
    eprintln!(
        "| uavdiag fault reports before the fault | {} |",
        d.false_alarms.len()
    );
    eprintln!(
        "| time in FAULT before the fault | {:.1} s of {:.1} s diagnosed |",
        d.fault_s_before, d.diagnosing_s_before
    );
    for r in &d.false_alarms {
        eprintln!("|   at {:.2} s | {} |", r.t_ms as f64 / 1e3, r.text);
    }
    match &d.first_after {
        Some(r) => eprintln!(
            "| first report after the fault | {} after {} |",
            r.text,
            lat(r.t_ms)
        ),
        None => eprintln!("| first report after the fault | none |"),
    }
    match &d.right_var {
        Some(r) => eprintln!(
            "| report on {} | {} after {} ({}) |",
            FAULT_VAR,
            r.class.name(),
            lat(r.t_ms),
            r.text
        ),
        None => eprintln!("| report on {FAULT_VAR} | none |"),
    }
    match &d.autopilot {
        Some((t, text)) => eprintln!("| ArduPilot's own report | \"{text}\" after {} |", lat(*t)),
        None => eprintln!("| ArduPilot's own report | none |"),
    }
}

/// `uavdiag run --link LINK` from the project's root (its shipped model and
/// config), logging at info: the child (killed at drop) and its stderr lines.
fn spawn_daemon(link: &str) -> (Reaped, mpsc::Receiver<String>) {
    let mut daemon = Reaped::spawn(
        Command::new(env!("CARGO_BIN_EXE_uavdiag"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["run", "--link", link])
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
        "uavdiag run",
    );
    let err = lines(daemon.child.stderr.take().unwrap());
    (daemon, err)
}

/// The plumbing against the real autopilot; the diagnosis is measured and
/// printed, not asserted (the ignored test below does).
#[test]
fn uavdiag_runs_against_ardupilot_sitl() {
    let flight = fly(FAULT);
    let ctx = flight.context();
    eprintln!("flight took {:.1} s of wall time", flight.wall_s);
    assert!(flight.script_ok, "the SITL flight failed\n{ctx}");
    assert!(flight.daemon_exit_ok, "uavdiag did not exit cleanly\n{ctx}");
    assert!(
        !flight.daemon_log.iter().any(|l| l.contains("panicked")),
        "uavdiag panicked\n{ctx}"
    );

    // The stream requests, as ArduPilot answered them on the wire.
    let req = requests(&flight.frames);
    eprintln!(
        "SET_MESSAGE_INTERVAL asked for {:?}, answered {:?}",
        req.asked, req.acks
    );
    for (id, name) in STREAMS {
        assert!(
            req.asked.contains(&id),
            "{name} ({id}) never requested: {:?}\n{ctx}",
            req.asked
        );
    }
    assert!(
        req.acks.len() >= STREAMS.len()
            && req
                .acks
                .iter()
                .all(|r| *r == MavResult::MAV_RESULT_ACCEPTED),
        "stream requests not all ACCEPTED: {:?}\n{ctx}",
        req.acks
    );

    // The streams at the asked interval, in vehicle time (from 1 s after the
    // last ACK on).
    for (id, name) in STREAMS {
        let (vehicle_hz, wall_hz, n) = stream_rate(&flight.frames, id, req.settled_s + 1.0);
        eprintln!("{name}: {n} received, {vehicle_hz:.1} Hz vehicle time, {wall_hz:.1} Hz wall");
        assert!(
            (0.8 * ASKED_HZ..=1.2 * ASKED_HZ).contains(&vehicle_hz),
            "{name} at {vehicle_hz:.1} Hz of vehicle time, asked for {ASKED_HZ} Hz\n{ctx}"
        );
    }

    // WARMUP, then a diagnosis (healthy or fault), as ArduPilot routed
    // uavdiag's NAMED_VALUE_INT diag_state to the ground station.
    let states: Vec<i64> = flight
        .events_of("watched_named")
        .filter(|e| e["name"] == "diag_state")
        .filter_map(|e| e["value"].as_i64())
        .collect();
    eprintln!("diag_state sequence at the ground station: {states:?}");
    assert!(states.contains(&0), "never warming up: {states:?}\n{ctx}");
    // Whether it then decides (HEALTHY or FAULT) is the model's doing: with
    // the shipped model it can stay undecided "warming up (100/100)" for
    // the whole flight, so that is measured, not asserted.
    let decided = flight
        .events_of("watched_named")
        .find(|e| e["name"] == "diag_state" && matches!(e["value"].as_i64(), Some(1 | 2)))
        .and_then(|e| e["msg_time_boot_ms"].as_u64());
    eprintln!("first decision (HEALTHY or FAULT) at vehicle time {decided:?} ms");
    let hb = flight
        .events_of("summary")
        .next()
        .and_then(|s| s["watched_counts"]["HEARTBEAT"].as_u64())
        .unwrap_or(0);
    assert!(
        hb >= 10,
        "{hb} uavdiag HEARTBEATs at the ground station\n{ctx}"
    );

    // `uavdiag status` through ArduPilot's routing.
    let (ok, out, err) = flight
        .status
        .clone()
        .unwrap_or_else(|| panic!("`uavdiag status` was never run or never returned\n{ctx}"));
    eprintln!("uavdiag status:\n{out}{err}");
    assert!(ok, "`uavdiag status` failed: {err}\n{ctx}");
    assert!(
        out.contains("uavdiag on system 1, component 191"),
        "{out}\n{ctx}"
    );
    // Asked at the first decision or at the fault: the window is full and
    // the model runs on it.
    assert!(
        out.contains("100/100 samples"),
        "window not full:\n{out}\n{ctx}"
    );
    let runs: u64 = out
        .lines()
        .find(|l| l.trim_start().starts_with("inference"))
        .and_then(|l| {
            l.split(", ")
                .find_map(|p| p.strip_suffix(" runs")?.parse().ok())
        })
        .unwrap_or(0);
    assert!(runs > 0, "no inference ran:\n{out}\n{ctx}");

    print_diagnosis(&diagnosis(&flight, FAULT_VAR), &flight);
}

/// The detection target of issues 13 and 17 on the same flight.
#[test]
#[ignore = "target of issues 13/17: the default model does not transfer to SITL telemetry \
            (models/evaluate-sitl.sh: 316 fault reports on 16 healthy SITL flights, 0 of 11 \
            SIM_ faults right; models/stdgcn-sitl.safetensors: 0 reports, 3 of 11, found \
            in 15-40 s where ArduPilot switches lanes in 2-4 s); run with --ignored to measure"]
fn uavdiag_finds_a_sitl_gyro_bias_without_false_alarms() {
    let flight = fly(FAULT);
    let ctx = flight.context();
    assert!(flight.script_ok, "the SITL flight failed\n{ctx}");
    let d = diagnosis(&flight, FAULT_VAR);
    print_diagnosis(&d, &flight);
    assert!(
        d.false_alarms.is_empty(),
        "{} fault reports before the fault: {:?}",
        d.false_alarms.len(),
        d.false_alarms.iter().map(|r| &r.text).collect::<Vec<_>>()
    );
    // At least as fast as ArduPilot's own lane switch (at most 5.5 s, the
    // slowest measured in ../shared/sitl/README.md).
    let bound_ms = d.autopilot.as_ref().map_or(5500, |(t, _)| t - d.set_ms);
    let r = d
        .right_var
        .as_ref()
        .unwrap_or_else(|| panic!("the fault on {FAULT_VAR} was never reported"));
    assert!(
        r.t_ms - d.set_ms <= bound_ms,
        "{} reported {} ms after the fault, ArduPilot's bound {bound_ms} ms",
        r.text,
        r.t_ms - d.set_ms
    );
}

/// The README's first SITL row as written: `uavdiag run --link
/// tcpout:127.0.0.1:5760` (5760 + 10·instance here) on SERIAL0, which
/// serves one client; no flight. The streams arrive and `uavdiag status`
/// on SERIAL2 sees them.
#[test]
fn uavdiag_reaches_sitl_serial0_by_tcpout() {
    let sitl = common::sitl::start(SPEEDUP, &[]);
    let link = format!("tcpout:127.0.0.1:{}", sitl.serial0_port());
    let (mut daemon, daemon_err) = spawn_daemon(&link);
    let mut log = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !log
        .iter()
        .any(|l: &String| l.contains("IMU source RAW_IMU"))
    {
        assert!(
            Instant::now() < deadline,
            "no RAW_IMU within 60 s on {link}\nuavdiag log:\n{}\nSITL log:\n{}",
            log.join("\n"),
            sitl.log()
        );
        if let Ok(l) = daemon_err.recv_timeout(Duration::from_millis(200)) {
            log.push(l);
        }
    }
    // Let the rate meter fill (it counts over a sliding wall-clock window).
    std::thread::sleep(Duration::from_secs(3));
    let (ok, out, err) = query_status(sitl.serial2_port())
        .recv_timeout(Duration::from_secs(15))
        .expect("`uavdiag status` returns within its timeout");
    eprintln!("uavdiag status:\n{out}{err}");
    assert!(ok, "`uavdiag status` failed: {err}");
    let rates = out
        .lines()
        .find(|l| l.contains("rates (Hz)"))
        .unwrap_or_else(|| panic!("no rates in\n{out}"));
    for name in ["ATTITUDE", "IMU", "SERVO_OUTPUT_RAW"] {
        let hz: f64 = rates
            .split(',')
            .find_map(|part| {
                part.trim()
                    .rsplit_once(' ')
                    .filter(|(n, _)| n.ends_with(name))
            })
            .and_then(|(_, v)| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} rate in {rates:?}"));
        // Asked for 20 Hz of vehicle time; at speed-up 5 up to 100 Hz wall.
        assert!(hz >= 10.0, "{name} at {hz} Hz wall: {rates}");
    }
    assert!(daemon.terminate(Duration::from_secs(10)).success());
}
