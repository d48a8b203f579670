//! `uavdiag plot`: draw a flight CSV as PNG.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::logs::series_csv::read_csv;
use crate::plot::{plot_flight, ShadedSpan};
use crate::variables::Var;

/// Draw a flight CSV (header t_s,valid,c1,...,az) as a PNG of its 16
/// variables, with injected faults shaded.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// The flight, as CSV (e.g. written by the simulator).
    pub flight: PathBuf,
    /// Shade a fault: VAR:START+DUR[:LABEL], seconds on the CSV's t_s clock;
    /// VAR may be `all`. Repeat for several.
    #[arg(long = "fault", value_name = "VAR:START+DUR", value_parser = parse_fault)]
    pub faults: Vec<ShadedSpan>,
    /// The same flight without the fault, drawn under the faulted panels.
    #[arg(long, value_name = "TRUTH.csv")]
    pub truth: Option<PathBuf>,
    /// Output PNG [default: the flight's path with .png].
    #[arg(short, long, value_name = "OUT.png")]
    pub output: Option<PathBuf>,
}

/// Parse `VAR:START+DUR[:LABEL]`, e.g. `roll_rate:12.5+5:bias`.
pub fn parse_fault(s: &str) -> Result<ShadedSpan, String> {
    let usage = || format!("'{s}': expected VAR:START+DUR[:LABEL], e.g. roll_rate:12.5+5:bias");
    let mut parts = s.splitn(3, ':');
    let (Some(var), Some(when)) = (parts.next(), parts.next()) else {
        return Err(usage());
    };
    let label = parts.next().unwrap_or("fault").to_string();
    let var = match var.trim() {
        "all" => None,
        v => Some(v.parse::<Var>().map_err(|e| format!("'{s}': {e}"))?),
    };
    let (start, dur) = when.split_once('+').ok_or_else(usage)?;
    let num = |x: &str, what: &str| -> Result<f64, String> {
        x.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("'{s}': {what} '{x}' is not a number of seconds"))
    };
    let (start_s, dur) = (num(start, "start")?, num(dur, "duration")?);
    if dur < 0.0 {
        return Err(format!("'{s}': duration {dur} s is negative"));
    }
    Ok(ShadedSpan {
        var,
        start_s,
        end_s: start_s + dur,
        label,
    })
}

pub fn run_cli(args: PlotArgs) -> Result<()> {
    let out = args
        .output
        .clone()
        .unwrap_or_else(|| args.flight.with_extension("png"));
    if out == args.flight || Some(&out) == args.truth.as_ref() {
        bail!("output {} would overwrite an input", out.display());
    }
    let flight = read_csv(&args.flight)?;
    let truth = args.truth.as_ref().map(read_csv).transpose()?;
    plot_flight(&flight, &args.faults, truth.as_ref(), &out)?;
    println!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse_or_say_what_is_wrong() {
        let f = parse_fault("roll_rate:12.5+5").unwrap();
        assert_eq!(f.var, Some(Var::RollRate));
        assert_eq!((f.start_s, f.end_s), (12.5, 17.5));
        assert_eq!(f.label, "fault");
        let f = parse_fault("all:0+1:lock everything").unwrap();
        assert_eq!((f.var, f.label.as_str()), (None, "lock everything"));
        assert!(parse_fault("gyro:1+2")
            .unwrap_err()
            .contains("unknown variable"));
        assert!(parse_fault("roll:1").unwrap_err().contains("VAR:START+DUR"));
        assert!(parse_fault("roll:1+x").unwrap_err().contains("duration"));
        assert!(parse_fault("roll:1+-2").unwrap_err().contains("negative"));
    }
}
