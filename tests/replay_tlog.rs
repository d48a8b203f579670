//! `replay` of a real ground-station recording (dronekit's flight.tlog: a
//! quad over a 3DR radio, ~1300 damaged stretches): every well-formed record
//! arrives, byte for byte and in order, the damaged ones are counted;
//! `--from/--until` cut it; a fault shows in the decoded fields.

mod common;

use std::collections::BTreeMap;

use common::vehicle::*;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::Message;
use tokio::io::AsyncReadExt;

use uavdiag::logs::tlog::{TlogItem, TlogReader, TlogRecord, TlogStats};
use uavdiag::variables::Var;
use uavdiag::vehicle::healthy_std;
use uavdiag::vehicle::link::VehicleLink;
use uavdiag::vehicle::replay::{replay, ReplayConfig};

fn read_log() -> (Vec<TlogRecord>, TlogStats) {
    let mut r = TlogReader::open(&real(DRONEKIT)).unwrap();
    let recs = r
        .by_ref()
        .filter_map(|i| match i.unwrap() {
            TlogItem::Record(r) => Some(*r),
            TlogItem::Corrupt { .. } => None,
        })
        .collect();
    (recs, r.stats().clone())
}

fn by_type<'a>(msgs: impl Iterator<Item = &'a MavMessage>) -> BTreeMap<&'static str, u64> {
    let mut m = BTreeMap::new();
    for x in msgs {
        *m.entry(x.message_name()).or_default() += 1;
    }
    m
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_good_record_arrives_byte_exact_and_the_damaged_are_counted() {
    let (recs, stats) = read_log();
    assert!(stats.corrupt > 1000, "{stats:?}");
    let link = VehicleLink::open("tcpin:127.0.0.1:0").await.unwrap();
    let addr = link.local_addr().unwrap();
    let span_s = (recs.last().unwrap().unix_us - recs[0].unix_us) as f64 * 1e-6;
    // The whole flight in about a second, paced.
    let speed = (span_s / 1.0).ceil();
    let cfg = ReplayConfig {
        speed,
        ..ReplayConfig::new(real(DRONEKIT))
    };
    let task = tokio::spawn(replay(cfg, link, std::future::pending()));
    let mut client = tokio::net::TcpStream::connect(addr).await.unwrap();
    let mut got = Vec::new();
    tokio::time::timeout(WAIT, client.read_to_end(&mut got))
        .await
        .expect("the replay closes the connection at the end")
        .unwrap();
    let summary = task.await.unwrap().unwrap();

    let want: Vec<u8> = recs.iter().flat_map(|r| r.raw.iter().copied()).collect();
    assert_eq!(got.len(), want.len());
    assert!(
        got == want,
        "the replayed bytes differ from the log's records"
    );
    let decoded = decode_all(&got);
    assert_eq!(decoded.len(), recs.len());
    assert_eq!(
        by_type(decoded.iter().map(|(_, m)| m)),
        by_type(recs.iter().map(|r| &r.message))
    );
    assert_eq!(summary.sent, recs.len() as u64);
    assert_eq!(
        summary.tlog.as_ref(),
        Some(&stats),
        "the replay counts the damage as the reader does"
    );
    assert_eq!(summary.faulted, 0);
    assert!(
        summary.wall_s > 0.5,
        "paced, not dumped: {} s",
        summary.wall_s
    );
    eprintln!(
        "{} records ({} corrupt stretches skipped) of {span_s:.0} s replayed at {speed}× in {:.2} s",
        summary.sent, stats.corrupt, summary.wall_s
    );
}

/// Replays `cfg` to a UDP peer; returns the datagrams' bytes.
async fn replay_to_peer(
    cfg: ReplayConfig,
) -> (Vec<Vec<u8>>, uavdiag::vehicle::replay::ReplaySummary) {
    let mut peer = Peer::bind().await;
    let link = VehicleLink::open(&format!("udpout:127.0.0.1:{}", peer.port()))
        .await
        .unwrap();
    let summary = tokio::time::timeout(WAIT, replay(cfg, link, std::future::pending()))
        .await
        .unwrap()
        .unwrap();
    // Loopback delivers at once; give the peer's task a moment to read.
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    let mut out = Vec::new();
    while let Ok(d) = peer.rx.try_recv() {
        out.push(d.bytes);
    }
    (out, summary)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn from_until_cut_the_log_and_keep_its_timing() {
    let (recs, _) = read_log();
    let t0 = recs[0].unix_us;
    let rel = |r: &TlogRecord| (r.unix_us - t0) as f64 * 1e-6;
    let want: Vec<&TlogRecord> = recs
        .iter()
        .filter(|r| (300.0..310.0).contains(&rel(r)))
        .collect();
    assert!(want.len() > 400, "{}", want.len());
    let cfg = ReplayConfig {
        speed: 20.0,
        from_s: Some(300.0),
        until_s: Some(310.0),
        ..ReplayConfig::new(real(DRONEKIT))
    };
    let started = std::time::Instant::now();
    let (got, summary) = replay_to_peer(cfg).await;
    let took = started.elapsed().as_secs_f64();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g, &w.raw);
    }
    assert_eq!(summary.sent, want.len() as u64);
    // 10 s of log at 20×: half a second.
    assert!((0.45..3.0).contains(&took), "{took} s");
    assert!(summary.before_from > 10_000);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fault_shows_in_the_decoded_fields_and_nothing_else_changes() {
    let (recs, _) = read_log();
    let t0 = recs[0].unix_us;
    let rel = |r: &TlogRecord| (r.unix_us - t0) as f64 * 1e-6;
    let (from, until) = (400.0, 420.0);
    // Paced: unpaced (0) over UDP can overrun the receiver's socket buffer.
    let cfg = ReplayConfig {
        speed: 50.0,
        from_s: Some(from),
        until_s: Some(until),
        faults: vec![
            "roll_rate:bias@405+5".parse().unwrap(),
            "c1:damage@412+4".parse().unwrap(),
        ],
        ..ReplayConfig::new(real(DRONEKIT))
    };
    let std = healthy_std::of_log(&real(DRONEKIT), 10.0).unwrap();
    let bias_mrad = f64::from(std[Var::RollRate.index()]) * 1000.0;
    let (got, summary) = replay_to_peer(cfg).await;
    let want: Vec<&TlogRecord> = recs
        .iter()
        .filter(|r| (from..until).contains(&rel(r)))
        .collect();
    assert_eq!(got.len(), want.len());
    let mut faulted = 0;
    for (g, w) in got.iter().zip(&want) {
        let t = rel(w);
        let (h, m) = decode_all(g).into_iter().next().unwrap();
        assert_eq!(h, w.header, "the original header is kept");
        match (&w.message, &m) {
            (MavMessage::RAW_IMU(a), MavMessage::RAW_IMU(b)) if (405.0..410.0).contains(&t) => {
                let d = f64::from(b.xgyro) - f64::from(a.xgyro);
                assert!((d - bias_mrad).abs() <= 1.0, "{d} vs {bias_mrad}");
                assert_eq!((a.ygyro, a.zacc), (b.ygyro, b.zacc));
                faulted += 1;
            }
            (MavMessage::SERVO_OUTPUT_RAW(a), MavMessage::SERVO_OUTPUT_RAW(b))
                if (412.0..416.0).contains(&t) && a.port == 0 =>
            {
                assert_eq!(b.servo1_raw, 0);
                assert_eq!(a.servo2_raw, b.servo2_raw);
                faulted += 1;
            }
            _ => assert_eq!(g, &w.raw, "unfaulted records are re-sent as they were"),
        }
    }
    // ~2.8 Hz streams: about 14 and 11 faulted records.
    assert!(faulted > 15, "{faulted}");
    assert_eq!(summary.faulted, faulted);
}
