//! `.tlog` files: each record is an 8-byte big-endian Unix time in
//! microseconds followed by one raw MAVLink packet (v1 `0xFE` or v2 `0xFD`).
//!
//! The records are framed here, not by the mavlink crate's `file:`
//! connection, because that drops the timestamps and hides corruption; the
//! crate still checks each packet's CRC and parses its payload. Recordings
//! made over a radio contain damaged packets and stray bytes: the reader
//! reports each damaged stretch as [`TlogItem::Corrupt`], counts it in
//! [`TlogStats`], resynchronises on the next verifiable record and goes on.
//! Every good record keeps its packet bytes and Unix time, so a replay can
//! re-send it with its original timing.

use std::io::{self, Read, Write};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{calculate_crc, MavHeader, MavlinkVersion, Message, MAV_STX, MAV_STX_V2};

use super::read_ahead::ReadAhead;

/// Length of the timestamp that precedes every packet.
const STAMP_LEN: usize = 8;
/// Largest MAVLink packet (v2, 255-byte payload, signed).
const MAX_PACKET: usize = 10 + 255 + 2 + 13;
/// The only MAVLink 2 incompatibility flag of the standard: the packet is signed.
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
/// While resynchronising, a candidate record must be this close in time to
/// the last good one (pymavlink's tlog reader uses three days the same way).
const RESYNC_WINDOW_US: u64 = 24 * 3600 * 1_000_000;

/// One good record.
#[derive(Debug, Clone)]
pub struct TlogRecord {
    /// Offset of the record (its timestamp) in the file.
    pub offset: u64,
    /// When the recorder received the packet, Unix microseconds.
    pub unix_us: u64,
    pub version: MavlinkVersion,
    pub header: MavHeader,
    pub message: MavMessage,
    /// The packet exactly as recorded, from its start byte to its CRC (and
    /// signature, if signed).
    pub raw: Vec<u8>,
}

/// What was wrong with a stretch of the file that yielded no record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum CorruptKind {
    /// A well-framed packet whose checksum does not match its message
    /// definition (damaged, or sent with another definition of that id).
    BadCrc { msg_id: u32 },
    /// A well-framed packet of a message id this dialect does not know.
    UnknownId { msg_id: u32 },
    /// Checksum right, payload not decodable (e.g. an enum value out of range).
    BadPayload { msg_id: u32 },
    /// A MAVLink 2 packet with incompatibility flags other than "signed".
    UnsupportedFlags { flags: u8 },
    /// Bytes that are no record, skipped up to the next verifiable one.
    Garbage,
    /// The file ends inside a record.
    Truncated,
}

#[derive(Debug, Clone)]
pub enum TlogItem {
    /// Boxed: a MAVLink message is large next to a corrupt stretch.
    Record(Box<TlogRecord>),
    Corrupt {
        offset: u64,
        len: u64,
        kind: CorruptKind,
    },
}

/// Counters of everything the reader met.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct TlogStats {
    pub records: u64,
    /// Stretches reported as [`TlogItem::Corrupt`], of any kind.
    pub corrupt: u64,
    /// Bytes inside those stretches.
    pub corrupt_bytes: u64,
    pub bad_crc: u64,
    pub unknown_id: u64,
    pub bad_payload: u64,
    pub unsupported_flags: u64,
    /// Resynchronisations over bytes that were no record.
    pub garbage: u64,
    pub truncated: u64,
}

impl TlogStats {
    fn count(&mut self, kind: CorruptKind, len: u64) {
        self.corrupt += 1;
        self.corrupt_bytes += len;
        match kind {
            CorruptKind::BadCrc { .. } => self.bad_crc += 1,
            CorruptKind::UnknownId { .. } => self.unknown_id += 1,
            CorruptKind::BadPayload { .. } => self.bad_payload += 1,
            CorruptKind::UnsupportedFlags { .. } => self.unsupported_flags += 1,
            CorruptKind::Garbage => self.garbage += 1,
            CorruptKind::Truncated => self.truncated += 1,
        }
    }
}

/// Reads records from a `.tlog` stream; an iterator of [`TlogItem`]s whose
/// only errors are I/O errors of the source.
pub struct TlogReader<R> {
    src: ReadAhead<R>,
    stats: TlogStats,
    last_unix_us: Option<u64>,
    failed: bool,
}

impl TlogReader<io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path) -> io::Result<Self> {
        Ok(Self::new(io::BufReader::new(std::fs::File::open(path)?)))
    }
}

impl<R: Read> TlogReader<R> {
    pub fn new(src: R) -> Self {
        Self {
            src: ReadAhead::new(src),
            stats: TlogStats::default(),
            last_unix_us: None,
            failed: false,
        }
    }

    pub fn stats(&self) -> &TlogStats {
        &self.stats
    }

    fn next_item(&mut self) -> io::Result<Option<TlogItem>> {
        let avail = self.src.fill(STAMP_LEN + MAX_PACKET)?;
        if avail == 0 {
            return Ok(None);
        }
        let offset = self.src.offset();
        let bytes = self.src.bytes();
        let at_eof = avail < STAMP_LEN + MAX_PACKET;
        let (consumed, item) = match probe(bytes) {
            Probe::Good(len, parts) => {
                let (version, header, message) = parts;
                let unix_us = stamp(bytes);
                self.last_unix_us = Some(unix_us);
                self.stats.records += 1;
                let record = TlogRecord {
                    offset,
                    unix_us,
                    version,
                    header,
                    message,
                    raw: bytes[STAMP_LEN..len].to_vec(),
                };
                (len, TlogItem::Record(Box::new(record)))
            }
            // A packet that is framed right but cannot be used: skip just it,
            // provided the next record starts where it ends.
            Probe::Framed(len, kind) if next_is_record_start(bytes, len, at_eof) => {
                (len, self.corrupt(offset, len, kind))
            }
            // Anything else: skip to the next verifiable record in the window,
            // or past the window if there is none.
            _ => match resync(bytes, self.last_unix_us) {
                Some(skip) => (skip, self.corrupt(offset, skip, CorruptKind::Garbage)),
                None if at_eof => (avail, self.corrupt(offset, avail, CorruptKind::Truncated)),
                None => {
                    let skip = self.skip_garbage()?;
                    (0, self.corrupt(offset, skip, CorruptKind::Garbage))
                }
            },
        };
        self.src.consume(consumed);
        Ok(Some(item))
    }

    /// Slide over a long stretch of garbage until a verifiable record (or the
    /// end of the file); returns how many bytes were skipped.
    fn skip_garbage(&mut self) -> io::Result<usize> {
        let mut skipped = 0;
        loop {
            let avail = self.src.fill(STAMP_LEN + MAX_PACKET)?;
            let found = if skipped == 0 {
                // The first byte is known bad; start the search after it.
                resync(self.src.bytes(), self.last_unix_us)
            } else {
                candidate_at_or_after(self.src.bytes(), 0, self.last_unix_us)
            };
            match found {
                Some(k) => {
                    self.src.consume(k);
                    return Ok(skipped + k);
                }
                None if avail < STAMP_LEN + MAX_PACKET => {
                    self.src.consume(avail);
                    return Ok(skipped + avail);
                }
                None => {
                    // Keep the tail: a record may start in it.
                    let k = avail - (STAMP_LEN + MAX_PACKET) + 1;
                    self.src.consume(k);
                    skipped += k;
                }
            }
        }
    }

    fn corrupt(&mut self, offset: u64, len: usize, kind: CorruptKind) -> TlogItem {
        self.stats.count(kind, len as u64);
        TlogItem::Corrupt {
            offset,
            len: len as u64,
            kind,
        }
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = io::Result<TlogItem>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.next_item() {
            Ok(item) => item.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}

type Parts = (MavlinkVersion, MavHeader, MavMessage);

// Lives only for one look at the bytes; boxing would cost an allocation.
#[allow(clippy::large_enum_variant)]
enum Probe {
    /// A verified record of this many bytes (timestamp included).
    Good(usize, Parts),
    /// A packet of plausible framing and this many bytes that cannot be used.
    Framed(usize, CorruptKind),
    /// No packet starts after the timestamp.
    NotAFrame,
    /// The bytes end inside what would be the record.
    Truncated,
}

/// Do the bytes start with a verifiable record (recognising a .tlog)?
pub(crate) fn starts_with_record(bytes: &[u8]) -> bool {
    matches!(probe(bytes), Probe::Good(..))
}

fn stamp(bytes: &[u8]) -> u64 {
    let mut b = [0u8; STAMP_LEN];
    b.copy_from_slice(&bytes[..STAMP_LEN]);
    u64::from_be_bytes(b)
}

/// Look at the record that would start at `bytes[0]`.
fn probe(bytes: &[u8]) -> Probe {
    let Some(packet) = bytes.get(STAMP_LEN..) else {
        return Probe::Truncated;
    };
    match packet_len(packet) {
        None => Probe::Truncated,
        Some(None) => Probe::NotAFrame,
        Some(Some(len)) if packet.len() < len => Probe::Truncated,
        Some(Some(len)) => match decode_packet(&packet[..len]) {
            Ok(parts) => Probe::Good(STAMP_LEN + len, parts),
            Err(kind) => Probe::Framed(STAMP_LEN + len, kind),
        },
    }
}

/// Length of the packet starting at `packet[0]`, from its header: `None` if
/// the header is not all there, `Some(None)` if no packet starts there.
fn packet_len(packet: &[u8]) -> Option<Option<usize>> {
    match *packet.first()? {
        MAV_STX => Some(Some(1 + 5 + *packet.get(1)? as usize + 2)),
        MAV_STX_V2 => {
            let payload = *packet.get(1)? as usize;
            let signed = *packet.get(2)? & IFLAG_SIGNED != 0;
            let signature = if signed { SIGNATURE_LEN } else { 0 };
            Some(Some(1 + 9 + payload + 2 + signature))
        }
        _ => Some(None),
    }
}

/// Check the CRC of one whole packet and parse it.
fn decode_packet(packet: &[u8]) -> Result<Parts, CorruptKind> {
    let payload_len = packet[1] as usize;
    let (version, header, msg_id, payload_at) = if packet[0] == MAV_STX {
        let header = MavHeader {
            sequence: packet[2],
            system_id: packet[3] as u32,
            component_id: packet[4],
        };
        (MavlinkVersion::V1, header, packet[5] as u32, 6)
    } else {
        let flags = packet[2];
        if flags & !IFLAG_SIGNED != 0 {
            return Err(CorruptKind::UnsupportedFlags { flags });
        }
        let header = MavHeader {
            sequence: packet[4],
            system_id: packet[5] as u32,
            component_id: packet[6],
        };
        let id = u32::from_le_bytes([packet[7], packet[8], packet[9], 0]);
        (MavlinkVersion::V2, header, id, 10)
    };
    let crc_at = payload_at + payload_len;
    let crc = u16::from_le_bytes([packet[crc_at], packet[crc_at + 1]]);
    if calculate_crc(&packet[1..crc_at], MavMessage::extra_crc(msg_id)) != crc {
        return Err(if MavMessage::default_message_from_id(msg_id).is_some() {
            CorruptKind::BadCrc { msg_id }
        } else {
            CorruptKind::UnknownId { msg_id }
        });
    }
    match MavMessage::parse(version, msg_id, &packet[payload_at..crc_at]) {
        Ok(message) => Ok((version, header, message)),
        Err(mavlink::error::ParserError::UnknownMessage { .. }) => {
            Err(CorruptKind::UnknownId { msg_id })
        }
        Err(_) => Err(CorruptKind::BadPayload { msg_id }),
    }
}

/// Does a record plausibly start `len` bytes in (a timestamp close to this
/// record's and a start byte), or do the bytes end exactly there?
fn next_is_record_start(bytes: &[u8], len: usize, at_eof: bool) -> bool {
    match bytes.get(len..len + STAMP_LEN + 1) {
        Some(next) => {
            matches!(next[STAMP_LEN], MAV_STX | MAV_STX_V2)
                && stamp(next).abs_diff(stamp(bytes)) <= RESYNC_WINDOW_US
        }
        None => at_eof && bytes.len() <= len,
    }
}

/// The first offset after 0 at which a verifiable record starts.
fn resync(bytes: &[u8], last_unix_us: Option<u64>) -> Option<usize> {
    candidate_at_or_after(bytes, 1, last_unix_us)
}

fn candidate_at_or_after(bytes: &[u8], from: usize, last_unix_us: Option<u64>) -> Option<usize> {
    let last_start = bytes.len().checked_sub(STAMP_LEN + 1)?;
    (from..=last_start).find(|&q| {
        matches!(bytes[q + STAMP_LEN], MAV_STX | MAV_STX_V2)
            && last_unix_us.is_none_or(|t| stamp(&bytes[q..]).abs_diff(t) <= RESYNC_WINDOW_US)
            && matches!(probe(&bytes[q..]), Probe::Good(..))
    })
}

/// Writes `.tlog` records (the simulator records its flights with it).
pub struct TlogWriter<W: Write> {
    out: W,
    packet: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum TlogWriteError {
    #[error("writing the tlog: {0}")]
    Io(#[from] io::Error),
    #[error("cannot encode {msg} from system {system_id} as MAVLink {version:?}: {why}")]
    Encode {
        msg: &'static str,
        system_id: u32,
        version: MavlinkVersion,
        why: String,
    },
}

impl<W: Write> TlogWriter<W> {
    pub fn new(out: W) -> Self {
        Self {
            out,
            packet: Vec::with_capacity(MAX_PACKET),
        }
    }

    /// Encode `message` and append it with its receive time.
    pub fn write(
        &mut self,
        unix_us: u64,
        version: MavlinkVersion,
        header: MavHeader,
        message: &MavMessage,
    ) -> Result<(), TlogWriteError> {
        let refuse = |why: &str| TlogWriteError::Encode {
            msg: message.message_name(),
            system_id: header.system_id,
            version,
            why: why.to_string(),
        };
        // The crate asserts (panics) on these; refuse them instead.
        if header.system_id > u8::MAX as u32 {
            return Err(refuse("system id above 255"));
        }
        if version == MavlinkVersion::V1 && message.message_id() > u8::MAX as u32 {
            return Err(refuse("message id above 255 needs MAVLink 2"));
        }
        self.packet.clear();
        mavlink::write_versioned_msg(&mut self.packet, version, header, message)
            .map_err(|e| refuse(&e.to_string()))?;
        self.out.write_all(&unix_us.to_be_bytes())?;
        self.out.write_all(&self.packet)?;
        Ok(())
    }

    /// Append a packet as it was received (replay, recording a link).
    pub fn write_raw(&mut self, unix_us: u64, packet: &[u8]) -> io::Result<()> {
        self.out.write_all(&unix_us.to_be_bytes())?;
        self.out.write_all(packet)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};

    const T0: u64 = 1_436_056_003_484_195;

    fn attitude(ms: u32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: ms,
            roll: 0.1,
            ..Default::default()
        })
    }

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    /// Ten records alternating v1 and v2, 100 ms apart.
    fn sample_log() -> Vec<u8> {
        let mut w = TlogWriter::new(Vec::new());
        for i in 0..10u8 {
            let version = if i % 2 == 0 {
                MavlinkVersion::V1
            } else {
                MavlinkVersion::V2
            };
            let msg = if i == 4 {
                MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
            } else {
                attitude(1000 + 100 * i as u32)
            };
            w.write(T0 + 100_000 * i as u64, version, header(i), &msg)
                .unwrap();
        }
        w.into_inner()
    }

    fn read_all(bytes: &[u8]) -> (Vec<TlogItem>, TlogStats) {
        let mut r = TlogReader::new(bytes);
        let items: Vec<_> = r.by_ref().map(|i| i.unwrap()).collect();
        (items, r.stats().clone())
    }

    fn records(items: &[TlogItem]) -> Vec<&TlogRecord> {
        items
            .iter()
            .filter_map(|i| match i {
                TlogItem::Record(r) => Some(&**r),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn round_trips_v1_and_v2_records_with_their_times_and_bytes() {
        let log = sample_log();
        let (items, stats) = read_all(&log);
        let recs = records(&items);
        assert_eq!(recs.len(), 10);
        assert_eq!(stats.corrupt, 0);
        for (i, r) in recs.iter().enumerate() {
            assert_eq!(r.unix_us, T0 + 100_000 * i as u64);
            assert_eq!(r.header.sequence, i as u8);
            let v = if i % 2 == 0 { MAV_STX } else { MAV_STX_V2 };
            assert_eq!(r.raw[0], v);
            // The raw bytes are exactly the packet in the file.
            let at = r.offset as usize + STAMP_LEN;
            assert_eq!(&log[at..at + r.raw.len()], &r.raw[..]);
        }
        assert!(matches!(recs[4].message, MavMessage::HEARTBEAT(_)));
        match &recs[3].message {
            MavMessage::ATTITUDE(a) => assert_eq!(a.time_boot_ms, 1300),
            m => panic!("expected ATTITUDE, got {m:?}"),
        }
    }

    #[test]
    fn resynchronises_over_injected_garbage_and_counts_it() {
        let log = sample_log();
        let (items, _) = read_all(&log);
        let offsets: Vec<usize> = records(&items).iter().map(|r| r.offset as usize).collect();
        // Garbage (with fake start bytes in it) between records 2 and 3, and
        // a damaged byte inside record 6's payload.
        let garbage: Vec<u8> = (0..300u32)
            .map(|i| if i % 37 == 0 { MAV_STX } else { (i * 7) as u8 })
            .collect();
        let mut bad = log[..offsets[3]].to_vec();
        bad.extend_from_slice(&garbage);
        let damaged_at = bad.len() + (offsets[6] - offsets[3]) + STAMP_LEN + 8;
        bad.extend_from_slice(&log[offsets[3]..]);
        bad[damaged_at] ^= 0x55;

        let (items, stats) = read_all(&bad);
        let seqs: Vec<u8> = records(&items).iter().map(|r| r.header.sequence).collect();
        assert_eq!(seqs, [0, 1, 2, 3, 4, 5, 7, 8, 9]);
        assert_eq!(stats.records, 9);
        assert_eq!(stats.garbage, 1, "{stats:?}");
        assert_eq!(stats.bad_crc, 1, "{stats:?}");
        assert_eq!(stats.corrupt, 2);
        let corrupt: Vec<_> = items
            .iter()
            .filter_map(|i| match i {
                TlogItem::Corrupt { offset, len, kind } => Some((*offset, *len, *kind)),
                _ => None,
            })
            .collect();
        assert_eq!(corrupt[0], (offsets[3] as u64, 300, CorruptKind::Garbage));
        assert_eq!(corrupt[1].2, CorruptKind::BadCrc { msg_id: 30 });
        assert_eq!(stats.corrupt_bytes, 300 + corrupt[1].1);
    }

    #[test]
    fn a_truncated_last_record_is_counted_not_fatal() {
        let log = sample_log();
        let cut = &log[..log.len() - 5];
        let (items, stats) = read_all(cut);
        assert_eq!(records(&items).len(), 9);
        assert_eq!(stats.truncated, 1);
        assert!(matches!(
            items.last(),
            Some(TlogItem::Corrupt {
                kind: CorruptKind::Truncated,
                ..
            })
        ));
    }

    #[test]
    fn long_garbage_beyond_the_read_window_is_skipped_in_one_stretch() {
        let log = sample_log();
        let mut bad: Vec<u8> = (0..100_000u32).map(|i| (i * 31 + 7) as u8).collect();
        bad.extend_from_slice(&log);
        let (items, stats) = read_all(&bad);
        assert_eq!(records(&items).len(), 10);
        assert_eq!(stats.garbage, 1);
        assert_eq!(stats.corrupt_bytes, 100_000);
    }

    #[test]
    fn unknown_message_ids_are_skipped_as_whole_packets() {
        let log = sample_log();
        // A v1 packet of an id the dialect does not define.
        let id = (0..=255u8)
            .find(|&id| MavMessage::default_message_from_id(id as u32).is_none())
            .unwrap();
        let mut pkt = vec![MAV_STX, 2, 0, 1, 1, id, 9, 9];
        let crc = calculate_crc(&pkt[1..], 0);
        pkt.extend_from_slice(&crc.to_le_bytes());
        let mut bad = (T0 - 1).to_be_bytes().to_vec();
        bad.extend_from_slice(&pkt);
        bad.extend_from_slice(&log);
        let (items, stats) = read_all(&bad);
        assert_eq!(records(&items).len(), 10);
        assert_eq!(stats.unknown_id, 1, "{stats:?}");
        assert_eq!(stats.corrupt_bytes, (STAMP_LEN + pkt.len()) as u64);
    }

    #[test]
    fn the_writer_refuses_what_mavlink_1_cannot_carry() {
        let mut w = TlogWriter::new(Vec::new());
        let big = MavHeader {
            system_id: 300,
            ..header(0)
        };
        assert!(w.write(T0, MavlinkVersion::V2, big, &attitude(1)).is_err());
        assert!(w.into_inner().is_empty());
    }
}
