//! Every input that ever broke a fuzz target (`fuzz/regressions/<target>/`,
//! minimised) and a few edge inputs, run through the real entry points in
//! `uavdiag::fuzzing` with no fuzzer: a panic fails the test. The MAVLink
//! target also asserts that no NaN reaches a tick or a full window, so the
//! NaN-carrying stream below fails it if extraction ever lets one through.

use std::path::{Path, PathBuf};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, ATTITUDE_DATA, HEARTBEAT_DATA,
    RAW_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
};
use mavlink::{MavHeader, MavlinkVersion};
use uavdiag::fuzzing;
use uavdiag::logs::import::{series_from_messages, ImportConfig};

type Target = fn(&[u8]);

fn regressions(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target)
}

/// Runs `f` over every committed input of `target`; returns how many.
fn replay(target: &str, f: Target) -> usize {
    let dir = regressions(target);
    let entries = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e} (the folder must exist)", dir.display()));
    let mut n = 0;
    for e in entries {
        let path = e.unwrap().path();
        if path.file_name().unwrap().to_string_lossy().starts_with('.') {
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        eprintln!("{target}: {}", path.display());
        f(&bytes);
        n += 1;
    }
    n
}

/// Inputs every target must survive: nothing, one byte, cut headers.
fn edges(f: Target, starts: &[&[u8]]) {
    f(&[]);
    for b in [0x00u8, 0xff, 0xfd, 0xfe, 0xa3, b'F', b'['] {
        f(&[b]);
    }
    for s in starts {
        for cut in 0..=s.len() {
            f(&s[..cut]);
        }
    }
}

fn frame(seq: u8, msg: &MavMessage, version: MavlinkVersion) -> Vec<u8> {
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    let mut out = Vec::new();
    mavlink::write_versioned_msg(&mut out, version, header, msg).unwrap();
    out
}

/// An armed autopilot's HEARTBEAT, then 2 s of ATTITUDE, RAW_IMU and
/// SERVO_OUTPUT_RAW at 25 Hz, some readings NaN or infinite.
fn nan_stream() -> Vec<(MavHeader, MavMessage)> {
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
        ..HEARTBEAT_DATA::default()
    });
    let mut msgs = vec![heartbeat];
    for i in 0..50u32 {
        let ms = 1000 + 40 * i;
        let bad = |x: f32| match i % 7 {
            3 => f32::NAN,
            5 => f32::INFINITY,
            _ => x,
        };
        msgs.push(MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            roll: bad(0.01),
            pitch: 0.02,
            yaw: bad(1.0),
            rollspeed: bad(0.0),
            ..ATTITUDE_DATA::default()
        }));
        msgs.push(MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: u64::from(ms) * 1000,
            zacc: -1000,
            xgyro: 5,
            ..RAW_IMU_DATA::default()
        }));
        msgs.push(MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: ms * 1000,
            servo1_raw: 1500,
            servo2_raw: 1500,
            servo3_raw: 1500,
            servo4_raw: 1500,
            ..SERVO_OUTPUT_RAW_DATA::default()
        }));
    }
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    msgs.into_iter().map(|m| (header, m)).collect()
}

#[test]
fn the_nan_stream_makes_valid_ticks_so_the_check_is_not_vacuous() {
    let (_, report) = series_from_messages(nan_stream(), &ImportConfig::default()).unwrap();
    assert!(
        report.valid_ticks >= 10,
        "{} valid ticks",
        report.valid_ticks
    );
    assert!(report.resample.non_finite > 0 || !report.non_finite.is_empty());
}

#[test]
fn mavlink_pipeline_regressions_and_edges() {
    replay("mavlink_pipeline", fuzzing::mavlink_pipeline);
    let stream = nan_stream();
    for version in [MavlinkVersion::V1, MavlinkVersion::V2] {
        let bytes: Vec<u8> = stream
            .iter()
            .enumerate()
            .flat_map(|(i, (_, m))| frame(i as u8, m, version))
            .collect();
        fuzzing::mavlink_pipeline(&bytes);
        // Every cut of the first frames, and the stream cut at every 37th byte.
        edges(fuzzing::mavlink_pipeline, &[&bytes[..64]]);
        for cut in (0..bytes.len()).step_by(37) {
            fuzzing::mavlink_pipeline(&bytes[..cut]);
            fuzzing::mavlink_pipeline(&bytes[cut..]);
        }
    }
}

#[test]
fn tlog_regressions_and_edges() {
    replay("tlog", fuzzing::tlog);
    let mut tlog = Vec::new();
    for (i, (_, m)) in nan_stream().iter().enumerate() {
        tlog.extend_from_slice(&(1_700_000_000_000_000u64 + 40_000 * i as u64).to_be_bytes());
        tlog.extend(frame(i as u8, m, MavlinkVersion::V2));
    }
    fuzzing::tlog(&tlog);
    edges(fuzzing::tlog, &[&tlog[..80]]);
}

#[test]
fn dataflash_binary_regressions_and_edges() {
    replay("dataflash_binary", fuzzing::dataflash_binary);
    let fmt = uavdiag::logs::dataflash::encode_fmt(130, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw");
    let mut att = Vec::new();
    att.extend_from_slice(&1_000_000u64.to_le_bytes());
    att.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
    let rec = uavdiag::logs::dataflash::encode_record(130, &att);
    let log = [fmt.as_slice(), &rec, &rec].concat();
    edges(fuzzing::dataflash_binary, &[&log]);
}

#[test]
fn dataflash_text_regressions_and_edges() {
    replay("dataflash_text", fuzzing::dataflash_text);
    let log = b"FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n\
FMT, 9, 23, ATT, IccC, TimeMS,Roll,Pitch,Yaw\n\
ATT, 1000, nan, inf, -1e39\nATT, 1100, 1, 2, 3\n";
    edges(fuzzing::dataflash_text, &[log]);
}

#[test]
fn weights_regressions_and_edges() {
    replay("weights", fuzzing::weights);
    // Header lengths of nothing, too much and everything; a JSON header cut.
    let mut huge = u64::MAX.to_le_bytes().to_vec();
    huge.extend_from_slice(b"{}");
    fuzzing::weights(&huge);
    let header = br#"{"__metadata__":{"uavdiag":"{\"format_version\":1}"},"w":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]}}"#;
    let mut file = (header.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(header);
    file.extend_from_slice(&[0u8; 24]);
    edges(fuzzing::weights, &[&file]);
}

#[test]
fn config_regressions_and_edges() {
    replay("config", fuzzing::config);
    let text =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/uavdiag.toml")).unwrap();
    fuzzing::config(&text);
    edges(
        fuzzing::config,
        &[b"[link]\nurl = \"udpin:0.0.0.0:14550\"\n"],
    );
    fuzzing::config(&[0xff, 0xfe, b'[']);
}
