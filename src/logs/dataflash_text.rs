//! ArduPilot DataFlash logs in text form (`.log`, as Mission Planner and old
//! LogAnalyzer tests store them): comma-separated lines, `FMT, type, length,
//! name, format, columns...` declaring each message, then `NAME, v1, v2, ...`.
//! Values are already in display units (no ×0.01 scaling as in `.bin`).
//!
//! Lines that match no declared format are skipped and counted, so a damaged
//! or truncated file is read up to where it breaks; a last line without its
//! newline is taken as cut short (its last number could be) and skipped.

use std::io::{self, BufRead};

use super::dataflash::{
    declared_format, is_text_letter, DfFormat, DfItem, DfMessage, DfSource, DfStats, DfValue,
    Formats, SkipReason,
};

pub struct DataflashTextReader<R> {
    src: R,
    formats: Formats,
    stats: DfStats,
    offset: u64,
    line: Vec<u8>,
}

impl DataflashTextReader<io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path) -> io::Result<Self> {
        Ok(Self::new(io::BufReader::new(std::fs::File::open(path)?)))
    }
}

impl<R: BufRead> DataflashTextReader<R> {
    pub fn new(src: R) -> Self {
        Self {
            src,
            formats: Formats::new(),
            stats: DfStats::default(),
            offset: 0,
            line: Vec::new(),
        }
    }

    /// Parse one non-empty line.
    fn parse_line(&mut self, line: &[u8], offset: u64, len: u64) -> DfItem {
        let Ok(text) = std::str::from_utf8(line) else {
            return self.stats.skip(offset, len, SkipReason::BadLine);
        };
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let name = fields[0];
        if name == "FMT" {
            return self.parse_fmt(&fields, offset, len);
        }
        let Some(format) = self.formats.by_name(name) else {
            return self.stats.skip(offset, len, SkipReason::BadLine);
        };
        let Some(values) = parse_values(&format.format, &fields[1..]) else {
            return self.stats.skip(offset, len, SkipReason::BadLine);
        };
        let type_id = format.type_id;
        self.stats.message(name, &values);
        DfItem::Message(DfMessage {
            type_id,
            offset,
            values,
        })
    }

    /// `FMT, type, length, name, format, col1, col2, ...` (the columns are
    /// comma-separated too).
    fn parse_fmt(&mut self, fields: &[&str], offset: u64, len: u64) -> DfItem {
        let declared = (fields.len() >= 5)
            .then(|| {
                let num = |s: &str| s.parse::<f64>().ok().map(DfValue::Num);
                let values = [
                    num(fields[1])?,
                    num(fields[2])?,
                    DfValue::Text(fields[3].to_string()),
                    DfValue::Text(fields[4].to_string()),
                    DfValue::Text(fields[5..].join(",")),
                ];
                Some(values)
            })
            .flatten();
        let Some(values) = declared else {
            return self.stats.skip(offset, len, SkipReason::BadFormat);
        };
        let Some(format) = declared_format(&values) else {
            return self.stats.skip(offset, len, SkipReason::BadFormat);
        };
        // Text logs give the binary length; it need not match the letters
        // here, so the format is decodable whenever its letters are known.
        let format = DfFormat {
            decodable: true,
            ..format
        };
        self.formats.set(format);
        self.stats.formats += 1;
        self.stats.message("FMT", &values);
        DfItem::Message(DfMessage {
            type_id: super::dataflash::FMT_TYPE,
            offset,
            values: values.to_vec(),
        })
    }
}

/// Values of a text line by format letters; text last fields may contain
/// commas, so extra fields join into a final text field.
fn parse_values(format: &str, fields: &[&str]) -> Option<Vec<DfValue>> {
    let letters: Vec<char> = format.chars().collect();
    let n = letters.len();
    if fields.len() < n || (fields.len() > n && !letters.last().is_some_and(|&c| is_text_letter(c)))
    {
        // An empty format may still show one empty field ("STRT, ").
        return (n == 0 && fields.iter().all(|f| f.is_empty())).then(Vec::new);
    }
    let mut values = Vec::with_capacity(n);
    for (i, &c) in letters.iter().enumerate() {
        let value = if is_text_letter(c) || c == 'a' {
            let text = if i + 1 == n {
                fields[i..].join(",")
            } else {
                fields[i].to_string()
            };
            DfValue::Text(text)
        } else if c == 'M' {
            // A flight mode: text logs write its name ("Stabilize").
            match fields[i].parse::<f64>() {
                Ok(x) => DfValue::Num(x),
                Err(_) => DfValue::Text(fields[i].to_string()),
            }
        } else {
            DfValue::Num(fields[i].parse::<f64>().ok()?)
        };
        values.push(value);
    }
    Some(values)
}

impl<R: BufRead> DfSource for DataflashTextReader<R> {
    fn next_item(&mut self) -> io::Result<Option<DfItem>> {
        loop {
            self.line.clear();
            let len = self.src.read_until(b'\n', &mut self.line)? as u64;
            if len == 0 {
                return Ok(None);
            }
            let offset = self.offset;
            self.offset += len;
            if self.line.last() != Some(&b'\n') {
                // The file ends inside this line: its last value may be cut short.
                return Ok(Some(self.stats.skip(offset, len, SkipReason::Truncated)));
            }
            while self.line.last().is_some_and(|b| b.is_ascii_whitespace()) {
                self.line.pop();
            }
            if self.line.is_empty() {
                continue;
            }
            // Taken out for the parse, kept for its buffer.
            let line = std::mem::take(&mut self.line);
            let item = self.parse_line(&line, offset, len);
            self.line = line;
            return Ok(Some(item));
        }
    }

    fn format(&self, type_id: u8) -> Option<&DfFormat> {
        self.formats.get(type_id)
    }

    fn stats(&self) -> &DfStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "ArduCopter V3.1\n\
        \n\
        FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format\n\
        FMT, 131, 31, IMU, Iffffff, TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ\n\
        FMT, 132, 67, MSG, Z, Message\n\
        FMT, 10, 3, STRT, , \n\
        FMT, 3, 6, MODE, Mh, Mode,ThrCrs\n\
        MODE, Stabilize, 424\n\
        IMU, 95892, 0.0003300551, 3.118068E-05, NaN, 0.04847138, 0.4273195, -9.78664\n\
        MSG, hello, world\n\
        STRT, \n\
        IMU, 95910, 0.1, 0.2\n\
        IMU, 95930, -0.000161415, -6.018579E-05, -0.0009395918, 0.04602193, 0.4273452, -9.7762\n";

    #[test]
    fn reads_formats_values_and_counts_what_does_not_fit() {
        let mut r = DataflashTextReader::new(LOG.as_bytes());
        let mut msgs = Vec::new();
        let mut skipped = Vec::new();
        while let Some(item) = r.next_item().unwrap() {
            match item {
                DfItem::Message(m) => msgs.push(m),
                DfItem::Skipped { reason, .. } => skipped.push(reason),
            }
        }
        // The banner line and the short IMU line.
        assert_eq!(skipped, [SkipReason::BadLine, SkipReason::BadLine]);
        let imu: Vec<&DfMessage> = msgs.iter().filter(|m| m.type_id == 131).collect();
        assert_eq!(imu.len(), 2);
        assert_eq!(imu[0].values[0], DfValue::Num(95892.0));
        assert!(imu[0].values[3].num().unwrap().is_nan());
        assert_eq!(imu[1].values[6], DfValue::Num(-9.7762));
        let msg = msgs.iter().find(|m| m.type_id == 132).unwrap();
        assert_eq!(msg.values, [DfValue::Text("hello,world".into())]);
        assert!(msgs.iter().any(|m| m.type_id == 10 && m.values.is_empty()));
        let stats = r.stats();
        assert_eq!(stats.formats, 5);
        let mode = msgs.iter().find(|m| m.type_id == 3).unwrap();
        assert_eq!(mode.values[0], DfValue::Text("Stabilize".into()));
        assert_eq!(stats.non_finite.get("IMU"), Some(&1));
        assert_eq!(stats.bad_lines, 2);
        assert_eq!(r.format(131).unwrap().column("GyrZ"), Some(3));
    }

    #[test]
    fn a_last_line_cut_short_is_not_read_as_a_shorter_number() {
        let log = "FMT, 131, 11, IMU, If, TimeMS,GyrX\nIMU, 100, 0.5\nIMU, 120, 0.2";
        let cut = &log[..log.len() - 1]; // "IMU, 120, 0." would parse as 0
        let mut r = DataflashTextReader::new(cut.as_bytes());
        let mut items = Vec::new();
        while let Some(item) = r.next_item().unwrap() {
            items.push(item);
        }
        assert_eq!(items.len(), 3);
        assert!(matches!(
            items[2],
            DfItem::Skipped {
                reason: SkipReason::Truncated,
                len: 12,
                ..
            }
        ));
        assert_eq!(r.stats().truncated, 1);
    }
}
