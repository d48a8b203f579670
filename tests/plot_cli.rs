//! `uavdiag plot FLIGHT.csv --fault VAR:START+DUR -o OUT.png`.

mod common;

use std::process::Command;

use common::plot::{flight, out_dir, with_bias, Png};
use uavdiag::logs::series_csv::write_csv;
use uavdiag::plot::FLIGHT_SIZE;
use uavdiag::variables::Var;

fn uavdiag() -> Command {
    Command::new(env!("CARGO_BIN_EXE_uavdiag"))
}

#[test]
fn plot_draws_a_csv_flight() {
    let dir = out_dir("cli");
    let healthy = flight();
    let (csv, truth) = (dir.join("faulty.csv"), dir.join("healthy.csv"));
    write_csv(&with_bias(&healthy, Var::RollRate, 300..400), &csv).unwrap();
    write_csv(&healthy, &truth).unwrap();
    let out = dir.join("out.png");
    let run = uavdiag()
        .arg("plot")
        .arg(&csv)
        .args([
            "--fault",
            "roll_rate:150+10:bias +std",
            "--fault",
            "all:140+1.5:gap",
        ])
        .arg("--truth")
        .arg(&truth)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let png = Png::read(&out);
    assert_eq!((png.width, png.height), FLIGHT_SIZE);

    // Without -o the PNG goes next to the CSV.
    let run = uavdiag().arg("plot").arg(&csv).output().unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(dir.join("faulty.png").exists());
}

#[test]
fn plot_reports_bad_input_and_fails() {
    let dir = out_dir("cli_errors");
    let csv = dir.join("bad.csv");
    std::fs::write(&csv, "t_s,valid,c1\n0,1,1500\n").unwrap();
    let run = uavdiag().arg("plot").arg(&csv).output().unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("bad.csv") && err.contains("line 1"), "{err}");

    write_csv(&flight(), &csv).unwrap();
    let run = uavdiag()
        .arg("plot")
        .arg(&csv)
        .args(["--fault", "gyro:1+2"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("unknown variable 'gyro'"));

    let run = uavdiag()
        .arg("plot")
        .arg(&csv)
        .arg("-o")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("overwrite"));
    assert!(csv.exists() && std::fs::read_to_string(&csv).unwrap().contains("t_s,valid"));
}
