//! A flight series as CSV: one row per tick, header `t_s,valid,c1,...,az`.
//!
//! `t_s` is vehicle time in seconds, `valid` is 1 or 0 (`true`/`false` are
//! read too), then the 16 variables in node order, SI units. Numbers are
//! written in the shortest form that reads back to the same bits, so a write
//! and a read give back exactly the same series. An optional first line
//! `# {"rate_hz":10,"source":"..."}` keeps the tick rate and the source; a
//! file without it (from another tool) gets its rate from the `t_s` column.
//! Non-finite values are allowed only on invalid ticks.

use std::fmt::Write as _;
use std::io::{BufRead, Write};
use std::path::Path;

use anyhow::Context;

use crate::series::FlightSeries;
use crate::variables::{Sample, N_VARS, VARIABLES};

/// Columns before the variables.
const LEAD: [&str; 2] = ["t_s", "valid"];
const N_COLUMNS: usize = LEAD.len() + N_VARS;
/// How far (in ticks) a row's time may sit from its tick.
const TICK_TOLERANCE: f64 = 0.1;

/// The header line (without newline).
pub fn header() -> String {
    LEAD.iter()
        .copied()
        .chain(VARIABLES.iter().map(|v| v.name))
        .collect::<Vec<_>>()
        .join(",")
}

/// What is wrong with a CSV flight, and where (1-based line and column).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CsvError {
    #[error("line {line}, column {column} ({name}): {message}")]
    Field {
        line: usize,
        column: usize,
        name: String,
        message: String,
    },
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("{0}")]
    File(String),
    #[error("I/O: {0}")]
    Io(String),
}

#[derive(serde::Serialize, serde::Deserialize, Default)]
struct Meta {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rate_hz: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    source: Option<String>,
}

fn column_name(column: usize) -> &'static str {
    match column {
        1 => LEAD[0],
        2 => LEAD[1],
        c => VARIABLES[c - 3].name,
    }
}

/// Write `series` as CSV to `w`.
pub fn to_writer(series: &FlightSeries, mut w: impl Write) -> Result<(), CsvError> {
    if !(series.rate_hz.is_finite() && series.rate_hz > 0.0 && series.t0_s.is_finite()) {
        return Err(CsvError::File(format!(
            "flight '{}' has rate {} Hz and t0 {} s: both must be finite, the rate positive",
            series.source, series.rate_hz, series.t0_s
        )));
    }
    if series.valid.len() != series.samples.len() {
        return Err(CsvError::File(format!(
            "flight '{}' has {} samples but {} validity flags",
            series.source,
            series.samples.len(),
            series.valid.len()
        )));
    }
    let meta = Meta {
        rate_hz: Some(series.rate_hz),
        source: (!series.source.is_empty()).then(|| series.source.clone()),
    };
    let meta = serde_json::to_string(&meta).map_err(|e| CsvError::Io(e.to_string()))?;
    let io = |e: std::io::Error| CsvError::Io(e.to_string());
    writeln!(w, "# {meta}").map_err(io)?;
    writeln!(w, "{}", header()).map_err(io)?;
    let mut line = String::new();
    for (i, (s, ok)) in series.samples.iter().zip(&series.valid).enumerate() {
        if *ok {
            if let Some(k) = s.iter().position(|v| !v.is_finite()) {
                return Err(CsvError::File(format!(
                    "flight '{}', tick {i}: {} = {} on a valid tick",
                    series.source, VARIABLES[k].name, s[k]
                )));
            }
        }
        line.clear();
        // Writing to a String cannot fail.
        let _ = write!(line, "{},{}", series.time_of(i), u8::from(*ok));
        for v in s {
            let _ = write!(line, ",{v}");
        }
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Read a CSV flight from `r`; `source` names it when the file does not.
pub fn from_reader(r: impl BufRead, source: &str) -> Result<FlightSeries, CsvError> {
    let mut meta = Meta::default();
    let mut header_seen = false;
    let mut times: Vec<(usize, f64)> = Vec::new();
    let mut samples: Vec<Sample> = Vec::new();
    let mut valid = Vec::new();

    for (idx, line) in r.lines().enumerate() {
        let n = idx + 1;
        let line = line.map_err(|e| CsvError::Io(format!("line {n}: {e}")))?;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(comment) = line.strip_prefix('#') {
            let comment = comment.trim();
            if !header_seen && comment.starts_with('{') {
                meta = serde_json::from_str(comment).map_err(|e| CsvError::Line {
                    line: n,
                    message: format!("bad metadata {comment}: {e}"),
                })?;
            }
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !header_seen {
            check_header(n, &fields)?;
            header_seen = true;
            continue;
        }
        if fields.len() != N_COLUMNS {
            return Err(CsvError::Line {
                line: n,
                message: format!(
                    "{} fields, expected {N_COLUMNS} ({})",
                    fields.len(),
                    header()
                ),
            });
        }
        let field_err = |column: usize, message: String| CsvError::Field {
            line: n,
            column,
            name: column_name(column).to_string(),
            message,
        };
        let t: f64 = fields[0]
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| field_err(1, format!("'{}' is not a finite time", fields[0])))?;
        let ok = match fields[1] {
            "1" | "true" => true,
            "0" | "false" => false,
            other => return Err(field_err(2, format!("'{other}' is not 1 or 0"))),
        };
        let mut s = [0f32; N_VARS];
        for (k, slot) in s.iter_mut().enumerate() {
            let column = k + 3;
            let f = fields[column - 1];
            let v: f32 = f
                .parse()
                .map_err(|_| field_err(column, format!("'{f}' is not a number")))?;
            if ok && !v.is_finite() {
                return Err(field_err(
                    column,
                    format!("{v} on a valid tick (mark the tick valid=0, or repair it)"),
                ));
            }
            *slot = v;
        }
        times.push((n, t));
        samples.push(s);
        valid.push(ok);
    }
    if !header_seen {
        return Err(CsvError::File(format!(
            "no header: expected a line '{}'",
            header()
        )));
    }
    let rate_hz = match meta.rate_hz {
        Some(r) if r.is_finite() && r > 0.0 => r,
        Some(r) => {
            return Err(CsvError::File(format!(
                "metadata rate_hz {r} is not positive"
            )))
        }
        None => infer_rate(&times)?,
    };
    check_ticks(&times, rate_hz)?;
    Ok(FlightSeries {
        rate_hz,
        t0_s: times.first().map_or(0.0, |&(_, t)| t),
        samples,
        valid,
        source: meta.source.unwrap_or_else(|| source.to_string()),
    })
}

fn check_header(line: usize, fields: &[&str]) -> Result<(), CsvError> {
    for (i, f) in fields.iter().enumerate().take(N_COLUMNS) {
        let want = column_name(i + 1);
        if *f != want {
            return Err(CsvError::Field {
                line,
                column: i + 1,
                name: want.to_string(),
                message: format!(
                    "header says '{f}', expected '{want}' (header: {})",
                    header()
                ),
            });
        }
    }
    if fields.len() != N_COLUMNS {
        return Err(CsvError::Line {
            line,
            message: format!(
                "header has {} columns, expected {N_COLUMNS}: {}",
                fields.len(),
                header()
            ),
        });
    }
    Ok(())
}

/// The tick rate from the span of the time column, snapped to a micro-hertz
/// so that 10 Hz reads as exactly 10 despite decimal rounding of the times.
fn infer_rate(times: &[(usize, f64)]) -> Result<f64, CsvError> {
    let (Some(&(_, first)), Some(&(last_line, last))) = (times.first(), times.last()) else {
        return Err(CsvError::File(
            "no rows, and no '# {\"rate_hz\": ...}' line to give the tick rate".into(),
        ));
    };
    if times.len() < 2 {
        return Err(CsvError::File(
            "one row cannot give the tick rate: add a first line '# {\"rate_hz\": ...}'".into(),
        ));
    }
    if last <= first {
        return Err(CsvError::Field {
            line: last_line,
            column: 1,
            name: "t_s".into(),
            message: format!("last time {last} s is not after the first ({first} s)"),
        });
    }
    let rate = (times.len() - 1) as f64 / (last - first);
    let snapped = (rate * 1e6).round() / 1e6;
    Ok(if (snapped - rate).abs() <= rate * 1e-9 {
        snapped
    } else {
        rate
    })
}

fn check_ticks(times: &[(usize, f64)], rate_hz: f64) -> Result<(), CsvError> {
    let Some(&(_, t0)) = times.first() else {
        return Ok(());
    };
    for (i, &(line, t)) in times.iter().enumerate() {
        let expected = t0 + i as f64 / rate_hz;
        if ((t - expected) * rate_hz).abs() > TICK_TOLERANCE {
            return Err(CsvError::Field {
                line,
                column: 1,
                name: "t_s".into(),
                message: format!(
                    "{t} s is off the fixed {rate_hz} Hz tick (row {} should be at {expected} s); \
                     a gap must be rows with valid=0, not missing rows",
                    i + 1
                ),
            });
        }
    }
    Ok(())
}

/// Write `series` to the file `path`.
pub fn write_csv(series: &FlightSeries, path: impl AsRef<Path>) -> anyhow::Result<()> {
    let path = path.as_ref();
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    to_writer(series, std::io::BufWriter::new(f))
        .with_context(|| format!("writing {}", path.display()))
}

/// Read a flight from the file `path` (its path is the source unless the
/// file names one).
pub fn read_csv(path: impl AsRef<Path>) -> anyhow::Result<FlightSeries> {
    let path = path.as_ref();
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    from_reader(std::io::BufReader::new(f), &path.display().to_string())
        .with_context(|| format!("reading {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_names_every_column_in_node_order() {
        let h = header();
        assert!(h.starts_with("t_s,valid,c1,c2,c3,c4,roll,"), "{h}");
        assert!(h.ends_with(",ax,ay,az"), "{h}");
        assert_eq!(h.split(',').count(), N_COLUMNS);
    }

    #[test]
    fn rate_is_inferred_and_snapped() {
        let times: Vec<(usize, f64)> = (0..50).map(|i| (i + 3, 1234.5 + i as f64 * 0.1)).collect();
        assert_eq!(infer_rate(&times).unwrap(), 10.0);
        assert!(infer_rate(&times[..1]).is_err());
    }
}
