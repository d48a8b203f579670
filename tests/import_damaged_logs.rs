//! The real logs, damaged on purpose: cut short, with garbage injected, with
//! a byte flipped. The readers must read up to the damage, count it, pick up
//! again after it, and lose nothing else.

mod common;

use mavlink::Message;

use uavdiag::logs::dataflash::{DataflashReader, DfItem, DfMessage, DfSource, SkipReason};
use uavdiag::logs::dataflash_text::DataflashTextReader;
use uavdiag::logs::import::{import_file, ImportConfig};
use uavdiag::logs::tlog::{CorruptKind, TlogItem, TlogReader, TlogRecord};

fn real(name: &str) -> Vec<u8> {
    std::fs::read(common::data::real(name)).unwrap()
}

/// Deterministic bytes that look a little like both formats.
fn garbage(n: usize, seed: u32) -> Vec<u8> {
    let mut x = seed;
    (0..n)
        .map(|i| {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            match i % 50 {
                0 => 0xFE,
                1 => 0xA3,
                2 => 0x95,
                _ => (x >> 24) as u8,
            }
        })
        .collect()
}

fn df_items(reader: &mut dyn DfSource) -> (Vec<DfMessage>, Vec<(u64, u64, SkipReason)>) {
    let (mut msgs, mut skips) = (Vec::new(), Vec::new());
    while let Some(item) = reader.next_item().unwrap() {
        match item {
            DfItem::Message(m) => msgs.push(m),
            DfItem::Skipped {
                offset,
                len,
                reason,
            } => skips.push((offset, len, reason)),
        }
    }
    (msgs, skips)
}

/// Equal messages, NaN values included (the text log has some).
fn same(a: &[DfMessage], b: &[DfMessage]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| format!("{x:?}") == format!("{y:?}"))
}

fn tlog_records(bytes: &[u8]) -> (Vec<TlogRecord>, Vec<CorruptKind>) {
    let (mut recs, mut bad) = (Vec::new(), Vec::new());
    for item in TlogReader::new(bytes) {
        match item.unwrap() {
            TlogItem::Record(r) => recs.push(*r),
            TlogItem::Corrupt { kind, .. } => bad.push(kind),
        }
    }
    (recs, bad)
}

#[test]
fn a_bin_cut_short_is_read_up_to_the_cut() {
    let log = real("forum_log_0038_mechanical_failure_quad.bin");
    let (all, _) = df_items(&mut DataflashReader::new(&log[..]));
    // Cut 10 bytes into the record in the middle of the file.
    let middle = &all[all.len() / 2];
    let cut = middle.offset as usize + 10;
    let (msgs, skips) = df_items(&mut DataflashReader::new(&log[..cut]));
    assert_eq!(msgs.len(), all.len() / 2);
    assert!(
        same(&msgs, &all[..all.len() / 2]),
        "the messages before the cut differ"
    );
    assert_eq!(skips, [(middle.offset, 10, SkipReason::Truncated)]);
}

#[test]
fn garbage_inside_a_bin_costs_only_itself() {
    let log = real("forum_log_0038_mechanical_failure_quad.bin");
    let (all, _) = df_items(&mut DataflashReader::new(&log[..]));
    let at = all[3000].offset as usize;
    let mut bad = log[..at].to_vec();
    bad.extend(garbage(5000, 7));
    bad.extend_from_slice(&log[at..]);
    let (msgs, skips) = df_items(&mut DataflashReader::new(&bad[..]));
    assert_eq!(skips, [(at as u64, 5000, SkipReason::Garbage)]);
    assert_eq!(msgs.len(), all.len());
    for (got, want) in msgs.iter().zip(&all) {
        assert_eq!((got.type_id, &got.values), (want.type_id, &want.values));
    }
}

#[test]
fn a_damaged_header_in_a_bin_loses_that_record_only() {
    let log = real("forum_log_0038_mechanical_failure_quad.bin");
    let (all, _) = df_items(&mut DataflashReader::new(&log[..]));
    let victim = &all[5000];
    let mut bad = log.clone();
    bad[victim.offset as usize] = 0x00;
    let (msgs, skips) = df_items(&mut DataflashReader::new(&bad[..]));
    assert_eq!(msgs.len(), all.len() - 1);
    assert_eq!(skips.len(), 1);
    assert_eq!(
        (skips[0].0, skips[0].2),
        (victim.offset, SkipReason::Garbage)
    );
    assert_eq!(skips[0].1, all[5001].offset - victim.offset);
}

#[test]
fn a_text_log_cut_mid_line_drops_only_that_line() {
    let log = real("loganalyzer_nan_ac311_quad.log");
    let (all, _) = df_items(&mut DataflashTextReader::new(&log[..]));
    // A line from the middle that is longer than the cut.
    let k = (all.len() / 2..all.len() - 1)
        .find(|&k| all[k + 1].offset - all[k].offset > 20)
        .unwrap();
    let cut = all[k].offset as usize + 12;
    let (msgs, skips) = df_items(&mut DataflashTextReader::new(&log[..cut]));
    assert_eq!(msgs.len(), k);
    assert!(same(&msgs, &all[..k]), "the messages before the cut differ");
    assert_eq!(
        skips.last(),
        Some(&(all[k].offset, 12, SkipReason::Truncated))
    );
}

#[test]
fn a_tlog_with_garbage_and_a_damaged_packet_gives_the_same_series() {
    let log = real("dronekit_flight_replay_2015-07-05_quad.tlog");
    let (all, bad_before) = tlog_records(&log);
    // Garbage between two records, and a flipped payload byte in a HEARTBEAT
    // (a message the series does not use) further on.
    let at = all[20_000].offset as usize;
    let hb = all[30_000..]
        .iter()
        .find(|r| r.message.message_name() == "HEARTBEAT")
        .unwrap();
    let flip = hb.offset as usize + 8 + 8;
    let mut bad = log[..at].to_vec();
    bad.extend(garbage(3000, 11));
    bad.extend_from_slice(&log[at..]);
    bad[flip + 3000] ^= 0x40;

    let (recs, corrupt) = tlog_records(&bad);
    assert_eq!(recs.len(), all.len() - 1);
    assert_eq!(corrupt.len(), bad_before.len() + 2);
    assert!(corrupt.contains(&CorruptKind::Garbage));
    assert_eq!(
        corrupt
            .iter()
            .filter(|k| matches!(k, CorruptKind::BadCrc { msg_id: 0 }))
            .count(),
        1
    );

    let dir = std::env::temp_dir();
    let path = dir.join(format!("uavdiag-damaged-{}.tlog", std::process::id()));
    std::fs::write(&path, &bad).unwrap();
    let damaged = import_file(&path, &ImportConfig::default());
    std::fs::write(&path, &log).unwrap();
    let intact = import_file(&path, &ImportConfig::default());
    std::fs::remove_file(&path).unwrap();
    let ((s1, r1), (s2, _)) = (damaged.unwrap(), intact.unwrap());
    assert_eq!(s1.samples, s2.samples);
    assert_eq!(s1.valid, s2.valid);
    assert_eq!(r1.tlog.unwrap().garbage, 1);
}
