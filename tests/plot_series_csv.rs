//! Flight CSV: exact round trip, foreign files without metadata, and errors
//! that name the line and the column.

mod common;

use common::plot::{flight, out_dir};
use proptest::prelude::*;
use uavdiag::logs::series_csv::{from_reader, header, read_csv, to_writer, write_csv, CsvError};
use uavdiag::series::FlightSeries;
use uavdiag::variables::N_VARS;

fn to_string(f: &FlightSeries) -> String {
    let mut buf = Vec::new();
    to_writer(f, &mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

/// Equal to the bit, NaN (allowed on invalid ticks) equal to NaN.
fn assert_same(a: &FlightSeries, b: &FlightSeries) {
    assert_eq!(a.rate_hz.to_bits(), b.rate_hz.to_bits(), "rate");
    assert_eq!(a.t0_s.to_bits(), b.t0_s.to_bits(), "t0");
    assert_eq!(a.valid, b.valid);
    assert_eq!(a.source, b.source);
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.samples.iter().zip(&b.samples).enumerate() {
        for k in 0..N_VARS {
            let same = x[k].to_bits() == y[k].to_bits() || (x[k].is_nan() && y[k].is_nan());
            assert!(same, "tick {i}, variable {k}: {} vs {}", x[k], y[k]);
        }
    }
}

#[test]
fn a_file_round_trip_is_exact() {
    let dir = out_dir("csv");
    let mut f = flight();
    // Values that decimal printing could get wrong, and NaN on a gap tick.
    f.samples[3][0] = 1e-30;
    f.samples[4][1] = -3.4028235e38;
    f.samples[5][2] = 0.1 + 0.2;
    f.samples[6][3] = -0.0;
    f.samples[205][7] = f32::NAN;
    f.t0_s = 1_234.567_891_234;
    f.source = "sim seed=7, \"quoted\"\nand a newline".into();
    let path = dir.join("flight.csv");
    write_csv(&f, &path).unwrap();
    let back = read_csv(&path).unwrap();
    assert_same(&f, &back);

    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().nth(1).unwrap(), header());
    assert_eq!(text.lines().count(), 2 + f.len());
}

#[test]
fn odd_rates_round_trip_too() {
    for rate in [50.0, 1.0 / 0.35, 2.8] {
        let mut f = flight();
        f.rate_hz = rate;
        let back = from_reader(to_string(&f).as_bytes(), "x").unwrap();
        assert_same(&f, &back);
    }
}

#[test]
fn a_file_without_metadata_gets_its_rate_from_the_times() {
    let f = flight();
    let text = to_string(&f);
    let foreign: String = text.lines().skip(1).map(|l| format!("{l}\r\n")).collect();
    let back = from_reader(foreign.as_bytes(), "other tool").unwrap();
    assert_eq!(back.rate_hz, 10.0);
    assert_eq!(back.t0_s, f.t0_s);
    assert_eq!(back.source, "other tool");
    assert_eq!(back.samples, f.samples);

    // Rounded times (3 decimals) still sit on the tick.
    let rounded: String = foreign
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l}\n")
            } else {
                let (t, rest) = l.split_once(',').unwrap();
                format!("{:.3},{rest}\n", t.parse::<f64>().unwrap())
            }
        })
        .collect();
    assert_eq!(from_reader(rounded.as_bytes(), "r").unwrap().rate_hz, 10.0);
}

/// Replace field `column` (1-based) of line `line` (1-based) of `text`.
fn with_field(text: &str, line: usize, column: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                let mut f: Vec<&str> = l.split(',').collect();
                f[column - 1] = value;
                f.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn field_error(text: &str) -> (usize, usize, String, String) {
    match from_reader(text.as_bytes(), "bad").unwrap_err() {
        CsvError::Field {
            line,
            column,
            name,
            message,
        } => (line, column, name, message),
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn bad_fields_are_named_by_line_and_column() {
    let text = to_string(&flight());
    // Line 1 is the metadata, 2 the header, 3 the first tick.
    let (line, column, name, msg) = field_error(&with_field(&text, 7, 7, "abc"));
    assert_eq!((line, column, name.as_str()), (7, 7, "roll"));
    assert!(msg.contains("'abc' is not a number"), "{msg}");

    let (line, column, name, _) = field_error(&with_field(&text, 9, 2, "yes"));
    assert_eq!((line, column, name.as_str()), (9, 2, "valid"));

    let (line, column, _, msg) = field_error(&with_field(&text, 12, 18, "NaN"));
    assert_eq!((line, column), (12, 18));
    assert!(msg.contains("valid tick"), "{msg}");
    // ... but NaN on an invalid tick (tick 200 is in the gap) is kept.
    let gap_line = 3 + 200;
    assert!(from_reader(with_field(&text, gap_line, 18, "NaN").as_bytes(), "ok").is_ok());

    let (line, column, name, msg) = field_error(&with_field(&text, 20, 1, "999"));
    assert_eq!((line, column, name.as_str()), (20, 1, "t_s"));
    assert!(msg.contains("off the fixed 10 Hz tick"), "{msg}");

    let (line, column, _, msg) = field_error(&with_field(&text, 2, 5, "c9"));
    assert_eq!((line, column), (2, 5));
    assert!(msg.contains("expected 'c3'"), "{msg}");

    // The message says all of it, file included.
    let dir = out_dir("csv_errors");
    let path = dir.join("bad.csv");
    std::fs::write(&path, with_field(&text, 7, 7, "abc")).unwrap();
    let e = format!("{:#}", read_csv(&path).unwrap_err());
    assert!(
        e.contains("bad.csv") && e.contains("line 7, column 7 (roll)"),
        "{e}"
    );
}

#[test]
fn bad_lines_and_files_are_refused() {
    let text = to_string(&flight());
    let short: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 4 {
                "1,2,3\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    match from_reader(short.as_bytes(), "x").unwrap_err() {
        CsvError::Line { line, message } => {
            assert_eq!(line, 5);
            assert!(message.contains("3 fields, expected 18"), "{message}");
        }
        e => panic!("{e}"),
    }
    // A missing row is a gap that should have been a valid=0 row.
    let missing: String = text
        .lines()
        .enumerate()
        .filter(|(i, _)| *i != 50)
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    let (line, column, _, _) = field_error(&missing);
    assert_eq!((line, column), (51, 1));

    assert!(matches!(
        from_reader("".as_bytes(), "x"),
        Err(CsvError::File(_))
    ));
    let one_row: String = text
        .lines()
        .skip(1)
        .take(2)
        .map(|l| format!("{l}\n"))
        .collect();
    let e = from_reader(one_row.as_bytes(), "x").unwrap_err();
    assert!(e.to_string().contains("rate_hz"), "{e}");
    let e = from_reader("# {\"rate_hz\": \"ten\"}\n".as_bytes(), "x").unwrap_err();
    assert!(matches!(e, CsvError::Line { line: 1, .. }), "{e}");

    // A writer refuses what the reader would refuse.
    let mut f = flight();
    f.samples[0][3] = f32::INFINITY;
    assert!(to_writer(&f, Vec::new())
        .unwrap_err()
        .to_string()
        .contains("tick 0"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn any_finite_series_round_trips(
        rows in prop::collection::vec((any::<bool>(), prop::array::uniform16(-1e30f32..1e30)), 1..40),
        t0 in -1e6f64..1e6,
        rate in prop::sample::select(vec![1.0, 10.0, 25.0, 50.0, 400.0]),
    ) {
        let f = FlightSeries {
            rate_hz: rate,
            t0_s: t0,
            valid: rows.iter().map(|r| r.0).collect(),
            samples: rows.iter().map(|r| r.1).collect(),
            source: "prop".into(),
        };
        let back = from_reader(to_string(&f).as_bytes(), "x").unwrap();
        assert_same(&f, &back);
    }
}
