//! ArduPilot DataFlash logs, binary `.bin`: self-describing records
//! `A3 95 <type> <payload>`, whose layout a FMT record (type 0x80, 89 bytes:
//! Type, Length, Name[4], Format[16], Columns[64]) gives beforehand.
//!
//! The reader yields every record as a [`DfMessage`] of decoded values
//! (format letters as in pymavlink's DFReader; c/C/e/E scaled ×0.01, L ×1e-7)
//! and every stretch it could not read as [`DfItem::Skipped`]: a corrupt or
//! truncated file is read up to where it breaks, resynchronising on the next
//! record header, with counts in [`DfStats`]. The text `.log` form lives in
//! `dataflash_text`; both feed `dataflash_extract` through [`DfSource`].

use std::collections::{BTreeMap, HashMap};
use std::io::{self, Read};

use super::read_ahead::ReadAhead;

pub const HEAD: [u8; 2] = [0xA3, 0x95];
pub const FMT_TYPE: u8 = 0x80;
const FMT_LEN: usize = 89;
const HEADER_LEN: usize = 3;
/// Longest record (its length is a byte) plus the next record's header.
const LOOKAHEAD: usize = 255 + HEAD.len();

/// A message type, as a FMT record declares it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DfFormat {
    pub type_id: u8,
    /// Whole record length, header included (binary logs).
    pub length: usize,
    pub name: String,
    pub format: String,
    pub columns: Vec<String>,
    /// False when a format letter is unknown or the letters do not add up to
    /// `length`: records can still be framed, not decoded.
    pub decodable: bool,
}

impl DfFormat {
    pub fn new(type_id: u8, length: usize, name: &str, format: &str, columns: &str) -> Self {
        let columns: Vec<String> = columns
            .split(',')
            .map(|c| c.trim().to_string())
            .filter(|c| !c.is_empty())
            .collect();
        let payload: Option<usize> = format.chars().map(letter_size).sum();
        let decodable =
            payload.is_some_and(|p| p + HEADER_LEN == length) && columns.len() == format.len();
        Self {
            type_id,
            length,
            name: name.to_string(),
            format: format.to_string(),
            columns,
            decodable,
        }
    }

    /// The FMT record's own format, known before any FMT is read.
    pub fn fmt() -> Self {
        Self::new(
            FMT_TYPE,
            FMT_LEN,
            "FMT",
            "BBnNZ",
            "Type,Length,Name,Format,Columns",
        )
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
}

/// Bytes a format letter takes in a binary record.
fn letter_size(c: char) -> Option<usize> {
    Some(match c {
        'b' | 'B' | 'M' => 1,
        'h' | 'H' | 'c' | 'C' => 2,
        'i' | 'I' | 'f' | 'e' | 'E' | 'L' | 'n' => 4,
        'd' | 'q' | 'Q' => 8,
        'N' => 16,
        'Z' | 'a' => 64,
        _ => return None,
    })
}

/// Letters whose value is text.
pub(crate) fn is_text_letter(c: char) -> bool {
    matches!(c, 'n' | 'N' | 'Z')
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum DfValue {
    Num(f64),
    Text(String),
    /// The `a` letter: 32 × i16.
    Array(Vec<i16>),
}

impl DfValue {
    pub fn num(&self) -> Option<f64> {
        match self {
            DfValue::Num(x) => Some(*x),
            _ => None,
        }
    }

    pub fn text(&self) -> Option<&str> {
        match self {
            DfValue::Text(s) => Some(s),
            _ => None,
        }
    }
}

/// One record; its meaning is in the format of `type_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct DfMessage {
    pub type_id: u8,
    /// Byte offset of the record in the file.
    pub offset: u64,
    /// One value per column (empty when the format is not decodable).
    pub values: Vec<DfValue>,
}

/// Why a stretch of the file yielded no message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// No record header, or a record of an undeclared type.
    Garbage,
    /// A FMT record that declares nothing usable.
    BadFormat,
    /// Text: a line that does not match its format.
    BadLine,
    /// The file ends inside a record.
    Truncated,
}

#[derive(Debug, Clone)]
pub enum DfItem {
    Message(DfMessage),
    Skipped {
        offset: u64,
        len: u64,
        reason: SkipReason,
    },
}

#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DfStats {
    pub messages: u64,
    pub formats: u64,
    /// Stretches skipped, of any reason, and their bytes.
    pub skipped: u64,
    pub skipped_bytes: u64,
    pub garbage: u64,
    pub bad_formats: u64,
    pub bad_lines: u64,
    pub truncated: u64,
    /// Records of a format that cannot be decoded (framed and passed over).
    pub undecodable: u64,
    /// Numeric fields that were NaN or infinite, per message name.
    pub non_finite: BTreeMap<String, u64>,
}

impl DfStats {
    pub(crate) fn skip(&mut self, offset: u64, len: u64, reason: SkipReason) -> DfItem {
        self.skipped += 1;
        self.skipped_bytes += len;
        match reason {
            SkipReason::Garbage => self.garbage += 1,
            SkipReason::BadFormat => self.bad_formats += 1,
            SkipReason::BadLine => self.bad_lines += 1,
            SkipReason::Truncated => self.truncated += 1,
        }
        DfItem::Skipped {
            offset,
            len,
            reason,
        }
    }

    /// Count a decoded message and its non-finite numbers.
    pub(crate) fn message(&mut self, name: &str, values: &[DfValue]) {
        self.messages += 1;
        let bad = values
            .iter()
            .filter(|v| v.num().is_some_and(|x| !x.is_finite()))
            .count();
        if bad > 0 {
            *self.non_finite.entry(name.to_string()).or_default() += bad as u64;
        }
    }
}

/// Either form of DataFlash log, read item by item.
pub trait DfSource {
    /// The next item; `None` at the end; errors are I/O errors only.
    fn next_item(&mut self) -> io::Result<Option<DfItem>>;
    fn format(&self, type_id: u8) -> Option<&DfFormat>;
    fn stats(&self) -> &DfStats;
}

/// Formats by type id (and name, for text logs), FMT's own included from
/// the start.
#[derive(Debug, Clone)]
pub(crate) struct Formats {
    by_id: Vec<Option<DfFormat>>,
    by_name: HashMap<String, u8>,
}

impl Formats {
    pub(crate) fn new() -> Self {
        let mut by_id = vec![None; 256];
        by_id[FMT_TYPE as usize] = Some(DfFormat::fmt());
        Self {
            by_id,
            by_name: HashMap::from([("FMT".to_string(), FMT_TYPE)]),
        }
    }

    pub(crate) fn get(&self, type_id: u8) -> Option<&DfFormat> {
        self.by_id[type_id as usize].as_ref()
    }

    /// Declare (or redeclare) a type. FMT's own layout is fixed (the reader
    /// frames FMT records by it), so a FMT record about FMT changes nothing:
    /// Copter 3.1 declares it with four column names for its five letters,
    /// which taken as given would make every later FMT undecodable.
    pub(crate) fn set(&mut self, f: DfFormat) {
        let id = f.type_id;
        if id == FMT_TYPE {
            return;
        }
        if let Some(old) = self.by_id[id as usize].take() {
            self.by_name.remove(&old.name);
        }
        self.by_name.insert(f.name.clone(), id);
        self.by_id[id as usize] = Some(f);
    }

    pub(crate) fn by_name(&self, name: &str) -> Option<&DfFormat> {
        self.by_name.get(name).and_then(|&id| self.get(id))
    }
}

/// Reads a binary DataFlash log.
pub struct DataflashReader<R> {
    src: ReadAhead<R>,
    formats: Formats,
    stats: DfStats,
    /// The last item was a record: the next one is trusted to start here.
    in_sync: bool,
}

impl DataflashReader<io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path) -> io::Result<Self> {
        Ok(Self::new(io::BufReader::new(std::fs::File::open(path)?)))
    }
}

impl<R: Read> DataflashReader<R> {
    pub fn new(src: R) -> Self {
        Self {
            src: ReadAhead::new(src),
            formats: Formats::new(),
            stats: DfStats::default(),
            in_sync: true,
        }
    }

    fn next_record(&mut self) -> io::Result<Option<DfItem>> {
        let avail = self.src.fill(LOOKAHEAD)?;
        if avail == 0 {
            return Ok(None);
        }
        let at_eof = avail < LOOKAHEAD;
        let offset = self.src.offset();
        let bytes = self.src.bytes();
        if let Some(len) = record_at(&self.formats, bytes, !self.in_sync) {
            self.in_sync = true;
            let item = decode(&mut self.formats, &mut self.stats, offset, &bytes[..len]);
            self.src.consume(len);
            return Ok(Some(item));
        }
        self.in_sync = false;
        // A declared record the file ends inside.
        if at_eof && record_len(&self.formats, bytes).is_some_and(|len| len > avail) {
            self.src.consume(avail);
            let item = self.stats.skip(offset, avail as u64, SkipReason::Truncated);
            return Ok(Some(item));
        }
        // Slide to the next record.
        let mut skipped = 0usize;
        loop {
            let avail = self.src.fill(LOOKAHEAD)?;
            let from = if skipped == 0 { 1 } else { 0 };
            let bytes = self.src.bytes();
            let found =
                (from..avail).find(|&q| record_at(&self.formats, &bytes[q..], true).is_some());
            match found {
                Some(q) => {
                    self.src.consume(q);
                    skipped += q;
                    break;
                }
                None if avail < LOOKAHEAD => {
                    self.src.consume(avail);
                    skipped += avail;
                    break;
                }
                None => {
                    let k = avail - LOOKAHEAD + 1;
                    self.src.consume(k);
                    skipped += k;
                }
            }
        }
        let item = self.stats.skip(offset, skipped as u64, SkipReason::Garbage);
        Ok(Some(item))
    }
}

/// Length of a record of a declared type starting at `bytes[0]`.
fn record_len(formats: &Formats, bytes: &[u8]) -> Option<usize> {
    if bytes.len() < HEADER_LEN || bytes[..2] != HEAD {
        return None;
    }
    formats.get(bytes[2]).map(|f| f.length)
}

/// A whole record starts at `bytes[0]`. With `check_next` (resynchronising)
/// the next record must also start right after it, unless the bytes end with
/// it: a stray `A3 95` in garbage rarely passes that.
fn record_at(formats: &Formats, bytes: &[u8], check_next: bool) -> Option<usize> {
    let len = record_len(formats, bytes)?;
    if len < HEADER_LEN || bytes.len() < len {
        return None;
    }
    if !check_next {
        return Some(len);
    }
    match bytes.get(len..len + 2) {
        Some(next) => (next == HEAD).then_some(len),
        // At the end of the file (or of a truncated header).
        None => Some(len),
    }
}

/// Decode one framed record (header included); a FMT record also declares
/// its format.
fn decode(formats: &mut Formats, stats: &mut DfStats, offset: u64, record: &[u8]) -> DfItem {
    let type_id = record[2];
    let payload = &record[HEADER_LEN..];
    let Some(format) = formats.get(type_id) else {
        return stats.skip(offset, record.len() as u64, SkipReason::Garbage);
    };
    let values = if format.decodable {
        decode_values(&format.format, payload)
    } else {
        stats.undecodable += 1;
        Vec::new()
    };
    let name = format.name.clone();
    if type_id == FMT_TYPE {
        match declared_format(&values) {
            Some(f) => {
                formats.set(f);
                stats.formats += 1;
            }
            None => return stats.skip(offset, record.len() as u64, SkipReason::BadFormat),
        }
    }
    stats.message(&name, &values);
    DfItem::Message(DfMessage {
        type_id,
        offset,
        values,
    })
}

impl<R: Read> DfSource for DataflashReader<R> {
    fn next_item(&mut self) -> io::Result<Option<DfItem>> {
        self.next_record()
    }

    fn format(&self, type_id: u8) -> Option<&DfFormat> {
        self.formats.get(type_id)
    }

    fn stats(&self) -> &DfStats {
        &self.stats
    }
}

/// The format a FMT record declares (its values: Type, Length, Name,
/// Format, Columns); `None` if it declares nothing usable.
pub(crate) fn declared_format(values: &[DfValue]) -> Option<DfFormat> {
    let type_id = values.first()?.num()?;
    let length = values.get(1)?.num()?;
    let name = values.get(2)?.text()?;
    let format = values.get(3)?.text()?;
    let columns = values.get(4).and_then(|v| v.text()).unwrap_or("");
    if name.is_empty() || !(0.0..=255.0).contains(&type_id) || !(3.0..=255.0).contains(&length) {
        return None;
    }
    Some(DfFormat::new(
        type_id as u8,
        length as usize,
        name,
        format,
        columns,
    ))
}

/// Decode a binary payload by its format letters (the format is decodable,
/// so the payload is exactly long enough).
fn decode_values(format: &str, mut p: &[u8]) -> Vec<DfValue> {
    let mut out = Vec::with_capacity(format.len());
    for c in format.chars() {
        let n = letter_size(c).unwrap_or(0);
        let (b, rest) = p.split_at(n);
        p = rest;
        let num = |x: f64| DfValue::Num(x);
        out.push(match c {
            'b' => num(b[0] as i8 as f64),
            'B' | 'M' => num(b[0] as f64),
            'h' => num(i16::from_le_bytes([b[0], b[1]]) as f64),
            'H' => num(u16::from_le_bytes([b[0], b[1]]) as f64),
            'c' => num(i16::from_le_bytes([b[0], b[1]]) as f64 * 0.01),
            'C' => num(u16::from_le_bytes([b[0], b[1]]) as f64 * 0.01),
            'i' => num(i32::from_le_bytes(le4(b)) as f64),
            'I' => num(u32::from_le_bytes(le4(b)) as f64),
            'e' => num(i32::from_le_bytes(le4(b)) as f64 * 0.01),
            'E' => num(u32::from_le_bytes(le4(b)) as f64 * 0.01),
            'L' => num(i32::from_le_bytes(le4(b)) as f64 * 1e-7),
            'f' => num(f32::from_le_bytes(le4(b)) as f64),
            'd' => num(f64::from_le_bytes(le8(b))),
            'q' => num(i64::from_le_bytes(le8(b)) as f64),
            'Q' => num(u64::from_le_bytes(le8(b)) as f64),
            'a' => DfValue::Array(
                b.chunks_exact(2)
                    .map(|x| i16::from_le_bytes([x[0], x[1]]))
                    .collect(),
            ),
            // n, N, Z: NUL-padded text.
            _ => {
                let end = b.iter().position(|&x| x == 0).unwrap_or(b.len());
                DfValue::Text(String::from_utf8_lossy(&b[..end]).into_owned())
            }
        });
    }
    out
}

fn le4(b: &[u8]) -> [u8; 4] {
    [b[0], b[1], b[2], b[3]]
}

fn le8(b: &[u8]) -> [u8; 8] {
    [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]
}

/// Write one binary record: what tests and tools need to make a log.
pub fn encode_record(type_id: u8, payload: &[u8]) -> Vec<u8> {
    let mut r = Vec::with_capacity(HEADER_LEN + payload.len());
    r.extend_from_slice(&HEAD);
    r.push(type_id);
    r.extend_from_slice(payload);
    r
}

/// The FMT record declaring `format` (columns joined by commas).
pub fn encode_fmt(type_id: u8, name: &str, format: &str, columns: &str) -> Vec<u8> {
    let payload: usize = format.chars().filter_map(letter_size).sum();
    let mut p = vec![type_id, (payload + HEADER_LEN) as u8];
    for (text, width) in [(name, 4), (format, 16), (columns, 64)] {
        let mut field = text.as_bytes().to_vec();
        field.resize(width, 0);
        p.extend_from_slice(&field);
    }
    encode_record(FMT_TYPE, &p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small log: FMT for ATT (QccC) then `n` ATT records 100 ms apart.
    fn small_log(n: usize) -> (Vec<u8>, Vec<usize>) {
        let mut log = encode_fmt(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        log.extend(encode_fmt(1, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw"));
        let mut starts = Vec::new();
        for i in 0..n {
            let mut p = Vec::new();
            p.extend_from_slice(&(1_000_000u64 + 100_000 * i as u64).to_le_bytes());
            p.extend_from_slice(&(-150i16).to_le_bytes());
            p.extend_from_slice(&(250i16).to_le_bytes());
            p.extend_from_slice(&(35_999u16).to_le_bytes());
            starts.push(log.len());
            log.extend(encode_record(1, &p));
        }
        (log, starts)
    }

    fn read(bytes: &[u8]) -> (Vec<DfItem>, DfStats) {
        let mut r = DataflashReader::new(bytes);
        let mut items = Vec::new();
        while let Some(item) = r.next_item().unwrap() {
            items.push(item);
        }
        (items, r.stats().clone())
    }

    fn atts(items: &[DfItem]) -> Vec<Vec<f64>> {
        items
            .iter()
            .filter_map(|i| match i {
                DfItem::Message(m) if m.type_id == 1 => {
                    Some(m.values.iter().filter_map(|v| v.num()).collect())
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn decodes_scaled_letters_after_their_fmt() {
        let (log, _) = small_log(3);
        let (items, stats) = read(&log);
        let a = atts(&items);
        assert_eq!(a.len(), 3);
        assert_eq!(a[1][0], 1_100_000.0);
        assert!((a[1][1] + 1.5).abs() < 1e-12);
        assert!((a[1][2] - 2.5).abs() < 1e-12);
        assert!((a[1][3] - 359.99).abs() < 1e-9);
        assert_eq!(stats.formats, 2);
        assert_eq!(stats.messages, 5);
        assert_eq!(stats.skipped, 0);
    }

    #[test]
    fn a_truncated_file_is_read_up_to_the_break() {
        let (log, starts) = small_log(10);
        // Cut in the middle of the 8th ATT record.
        let cut = &log[..starts[7] + 5];
        let (items, stats) = read(cut);
        assert_eq!(atts(&items).len(), 7);
        assert_eq!(stats.truncated, 1);
        assert_eq!(stats.skipped_bytes, 5);
        assert!(matches!(
            items.last(),
            Some(DfItem::Skipped {
                reason: SkipReason::Truncated,
                len: 5,
                ..
            })
        ));
    }

    #[test]
    fn corrupt_bytes_are_skipped_to_the_next_record() {
        let (log, starts) = small_log(10);
        let mut bad = log.clone();
        // Overwrite the header of record 3 and part of its payload; put a
        // stray header inside record 5's payload.
        for b in &mut bad[starts[3]..starts[3] + 6] {
            *b = 0x55;
        }
        bad[starts[5] + 4] = 0xA3;
        bad[starts[5] + 5] = 0x95;
        bad[starts[5] + 6] = 1;
        let (items, stats) = read(&bad);
        let a = atts(&items);
        // Record 3 is lost, record 2 before it is not; record 5 survives
        // (its damaged bytes are payload).
        assert_eq!(a.len(), 9);
        assert_eq!(stats.garbage, 1);
        assert_eq!(stats.skipped_bytes, (starts[4] - starts[3]) as u64);
        let times: Vec<f64> = a.iter().map(|v| v[0]).collect();
        assert!(!times.contains(&1_300_000.0));
        assert!(times.contains(&1_400_000.0));
    }

    #[test]
    fn a_fmt_about_fmt_with_too_few_columns_changes_nothing() {
        // Copter 3.1 (joeydouglas_..._noRCOU.bin) declares FMT with four
        // column names for its five letters; the declarations after it must
        // still be read.
        let mut log = encode_fmt(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format");
        log.extend(encode_fmt(
            1,
            "ATT",
            "IccccCC",
            "TimeMS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw",
        ));
        let mut p = 95_000u32.to_le_bytes().to_vec();
        for v in [100i16, 150, -200, -250, 0, 0] {
            p.extend_from_slice(&v.to_le_bytes());
        }
        log.extend(encode_record(1, &p));
        let mut r = DataflashReader::new(&log[..]);
        let mut items = Vec::new();
        while let Some(item) = r.next_item().unwrap() {
            items.push(item);
        }
        let stats = r.stats();
        assert_eq!((stats.formats, stats.skipped, stats.undecodable), (2, 0, 0));
        assert_eq!(r.format(FMT_TYPE), Some(&DfFormat::fmt()));
        let att = r.format(1).unwrap();
        assert!(att.decodable);
        assert_eq!(att.column("Roll"), Some(2));
        let a = atts(&items);
        assert_eq!(a, [vec![95_000.0, 1.0, 1.5, -2.0, -2.5, 0.0, 0.0]]);
    }

    #[test]
    fn an_undeclared_type_is_skipped_and_counted() {
        let (log, starts) = small_log(4);
        let mut bad = log[..starts[2]].to_vec();
        bad.extend(encode_record(77, &[1, 2, 3, 4]));
        bad.extend_from_slice(&log[starts[2]..]);
        let (items, stats) = read(&bad);
        assert_eq!(atts(&items).len(), 4);
        assert_eq!(stats.garbage, 1);
        assert_eq!(stats.skipped_bytes, 7);
    }
}
