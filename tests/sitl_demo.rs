//! `uavdiag demo --autopilot`: the demo with ArduPilot Copter SITL
//! (`../shared/sitl/arducopter` or $UAVDIAG_SITL) in place of the built-in
//! vehicle, on a short flight with one fault ArduPilot simulates itself (an
//! accelerometer bias, SIM_ACC1_BIAS_Z) and one the relay puts into the
//! telemetry fields (a dead gyro axis). The plumbing is asserted: SITL
//! flies, the daemon is heard through the relay and asks for its streams,
//! each fault goes in the way the table says, the score table is printed.
//! Whether the model diagnoses them is measured (`models/evaluate-sitl.sh`,
//! the card), not asserted here.

mod common;

use common::cli::uavdiag;

#[test]
fn the_demo_flies_sitl_and_injects_through_sim_parameters_and_fields() {
    let sitl = common::sitl::binary();
    let (ok, out, err) = uavdiag(&[
        "demo",
        "--autopilot",
        sitl.to_str().unwrap(),
        "--duration",
        "100",
        "--faults",
        "az:bias@40+15,roll_rate:damage@65+15",
    ]);
    assert!(ok, "demo --autopilot failed:\n{out}\n{err}");
    for want in [
        "daemon online: system 1 component 191",
        "daemon asks: SET_MESSAGE_INTERVAL RAW_IMU every 50 ms",
        "ArduPilot: Arming motors",
        ">>> injecting bias on az",
        ">>> injecting damage on roll_rate",
        "bias az: through ArduPilot's own IMU1 simulation, SIM_ACC1_BIAS_Z=",
        "damage roll_rate: through the telemetry fields (relay)",
        "uavdiag on system 1, component 191",
        "result: ",
    ] {
        assert!(out.contains(want), "no '{want}' in:\n{out}\n{err}");
    }
    // The dead axis really went into the frames the daemon got.
    let rewrote: u64 = out
        .split("the relay rewrote ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no relay count in:\n{out}"));
    // 15 s of RAW_IMU at 20 Hz of vehicle time, at least most of it.
    assert!(rewrote >= 200, "the relay rewrote {rewrote} frames\n{out}");
}

#[test]
fn the_demo_refuses_a_missing_autopilot_before_starting() {
    let (ok, _, err) = uavdiag(&["demo", "--autopilot", "/nonexistent/arducopter"]);
    assert!(!ok);
    assert!(
        err.contains("--autopilot")
            && err.contains("no ArduPilot SITL binary at /nonexistent/arducopter"),
        "{err}"
    );
}
