//! Fuzz targets: one function per parser of untrusted bytes, each running the
//! same code the daemon or the importer runs on them, synchronously and with
//! no file or socket. A target returns nothing: errors are the expected
//! answer to bad bytes and are dropped. A panic (or an abort, or a hang) is a
//! defect of the daemon. `fuzz/` drives these under AFL++;
//! `tests/fuzz_regressions.rs` replays every input that ever broke one.
//!
//! Where it is cheap, a target also checks the rule of issue 16 part 5: no
//! NaN or infinity reaches a sample the model is given.

use std::path::Path;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::MavlinkReader;

use crate::daemon::config::Config;
use crate::daemon::requests::StreamRequester;
use crate::daemon::telemetry_pipeline;
use crate::diagnosis::diagnostician::Diagnostician;
use crate::diagnosis::pacing::NamedValuePacer;
use crate::link::backoff::Backoff;
use crate::link::frame;
use crate::link::identity::{Identity, Origin};
use crate::logs::import::{self, ImportConfig, LogFormat};
use crate::model::weights;
use crate::series::FlightSeries;
use crate::telemetry::arming::heartbeat_armed;
use crate::variables::Sample;

/// The window the MAVLink target fills. The daemon's is 100 ticks (10 s of
/// telemetry, tens of kB of frames); a short one lets a fuzzer's small
/// inputs reach "window full, give it to the model" all the same.
const FUZZ_WINDOW: usize = 3;

/// A `.tlog`: the reader, then the whole import (the daemon's pipeline).
pub fn tlog(bytes: &[u8]) {
    import_log(bytes, LogFormat::Tlog);
}

/// A DataFlash `.bin`: the reader, extraction, resampling, the series.
pub fn dataflash_binary(bytes: &[u8]) {
    import_log(bytes, LogFormat::DataflashBin);
}

/// A DataFlash text `.log`, as [`dataflash_binary`].
pub fn dataflash_text(bytes: &[u8]) {
    import_log(bytes, LogFormat::DataflashText);
}

fn import_log(bytes: &[u8], format: LogFormat) {
    let cfg = ImportConfig::default();
    if let Ok((series, report)) = import::scan_bytes(bytes, format, "fuzz", &cfg) {
        assert_eq!(
            series.len(),
            report.ticks,
            "{format}: report and series disagree"
        );
        assert_eq!(
            series.len(),
            series.valid.len(),
            "{format}: one valid flag per tick"
        );
        check_series(&series);
        let _ = report.problems();
    }
}

/// Every tick of a series is finite: training and `diagnose` take windows
/// from it (the resampler promises finite samples, invalid ticks included).
fn check_series(series: &FlightSeries) {
    for (i, s) in series.samples.iter().enumerate() {
        check_sample(s, "imported tick", i);
    }
}

fn check_sample(s: &Sample, what: &str, i: usize) {
    assert!(
        s.iter().all(|v| v.is_finite()),
        "{what} {i} is not finite: {s:?}"
    );
}

/// Bytes as they arrive on the link: the mavlink crate's frame reader as the
/// daemon's transport sets it up (MAVLink 1 and 2, CRC checked, no signing
/// at this level), `MavMessage::parse` as in `link::supervisor`, our
/// identity's classification, then for the autopilot's messages the
/// daemon's pipeline (extraction, resampling) and diagnostician (window).
pub fn mavlink_pipeline(bytes: &[u8]) {
    let cfg = Config::default();
    let Ok(mut pipeline) = telemetry_pipeline(&cfg) else {
        unreachable!("the default config makes a pipeline")
    };
    let mut identity = Identity::new(&cfg.link);
    let mut diag = Diagnostician::new(FUZZ_WINDOW, cfg.decision.clone());
    let mut reader = MavlinkReader::new(bytes);
    let mut ticks = 0usize;
    let mut windows = 0usize;
    loop {
        let raw = match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => raw,
            // A frame the crate refused: counted as corrupt by the daemon.
            Err(MessageReadError::Parse(_)) => continue,
            // The end of the bytes (the only I/O error a slice gives).
            Err(MessageReadError::Io(_)) => break,
        };
        let header = frame::header(&raw);
        let Ok(msg) = frame::message(&raw) else {
            continue;
        };
        if identity.classify(&header, &msg).0 != Origin::Autopilot {
            continue;
        }
        if let MavMessage::HEARTBEAT(hb) = &msg {
            let _ = diag.set_armed(heartbeat_armed(hb));
        }
        pipeline.push(&header, &msg);
        while let Some(tick) = pipeline.poll() {
            check_sample(&tick.sample, "tick", ticks);
            ticks += 1;
            if diag.tick(&tick).infer.is_some() {
                for s in diag.window().iter() {
                    check_sample(s, "window sample of window", windows);
                }
                windows += 1;
            }
        }
    }
}

/// A weights file from bytes: the safetensors header, our metadata and
/// every tensor's checks, as `uavdiag run` loads the model.
pub fn weights(bytes: &[u8]) {
    let _ = weights::load_bytes(bytes, "fuzz");
}

/// A config file's text: parse and validate, then build what the daemon
/// builds from a valid config before it opens the link (a config that
/// validates must not panic later).
pub fn config(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    let Ok(cfg) = Config::parse(text, Path::new("fuzz.toml")) else {
        return;
    };
    let Ok(_) = telemetry_pipeline(&cfg) else {
        return;
    };
    let mut backoff = Backoff::from_config(&cfg.link);
    for _ in 0..70 {
        backoff.next_delay();
    }
    let _ = NamedValuePacer::new(cfg.report.named_value_hz, cfg.telemetry.rate_hz);
    let _ = StreamRequester::for_config(&cfg.telemetry);
    let _ = Identity::new(&cfg.link);
    let _ = Diagnostician::new(crate::telemetry::window::WINDOW_LEN, cfg.decision.clone());
    // The heartbeat timer's period, as `daemon::service` makes it.
    let _ = std::time::Duration::from_secs_f64(1.0 / cfg.report.heartbeat_hz);
}
