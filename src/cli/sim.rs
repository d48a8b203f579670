//! `uavdiag sim`: fly one simulated flight and report it; optionally write
//! its telemetry as a .tlog (8-byte big-endian Unix µs + MAVLink 2 packet),
//! which any ground station or the telemetry reader can replay.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;

use crate::sim::{fly, Outcome, Profile, SimConfig, SimDomain};

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Random seed: airframe, wind, pilot, mission, noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Flight length (s), ground time included.
    #[arg(long, default_value_t = 300.0)]
    pub duration: f64,
    /// manual, mission, mixed or hover.
    #[arg(long, default_value = "mixed")]
    pub profile: Profile,
    /// Start hovering instead of on the ground.
    #[arg(long)]
    pub no_takeoff: bool,
    /// Fly to the end instead of landing.
    #[arg(long)]
    pub no_landing: bool,
    /// Sensor range: nominal, fitted (IMU noise of the real logs) or mixed.
    #[arg(long, default_value_t = SimDomain::Nominal)]
    pub domain: SimDomain,
    /// Write the messages to this .tlog.
    #[arg(long, conflicts_with = "to")]
    pub tlog: Option<PathBuf>,
    #[command(flatten)]
    pub live: crate::cli::sim_live::LiveArgs,
}

impl clap::ValueEnum for Profile {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            Profile::Manual,
            Profile::Mission,
            Profile::Mixed,
            Profile::Hover,
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        let name = match self {
            Profile::Manual => "manual",
            Profile::Mission => "mission",
            Profile::Mixed => "mixed",
            Profile::Hover => "hover",
        };
        Some(clap::builder::PossibleValue::new(name))
    }
}

pub fn run_cli(args: SimArgs) -> anyhow::Result<()> {
    let cfg = SimConfig {
        seed: args.seed,
        duration_s: args.duration,
        profile: args.profile,
        takeoff: !args.no_takeoff,
        landing: !args.no_landing,
        truth_every: 0,
        domain: args.domain,
        ..Default::default()
    };
    if args.live.to.is_some() {
        return crate::cli::sim_live::run_cli(cfg, args.live);
    }
    // clap's `requires = "to"` does not hold for these (a flattened group):
    // refuse them here rather than write a log without what was asked.
    let live_only = [
        ("--fault", !args.live.fault.is_empty()),
        ("--reboot-at", args.live.reboot_at.is_some()),
        ("--record", args.live.record.is_some()),
    ];
    if let Some((flag, _)) = live_only.iter().find(|(_, given)| *given) {
        anyhow::bail!(
            "{flag} needs --to (a live vehicle); a simulated log is written healthy: \
             fault it with `diagnose --fault` or `replay --fault`"
        );
    }
    let started = std::time::Instant::now();
    let flight = fly(cfg)?;
    let elapsed = started.elapsed();
    let af = &flight.airframe;
    println!(
        "{}: {:.0} s of flight in {:.3} s, {} messages (vehicle clock {:.3}–{:.3} s)",
        flight.source,
        flight.end_s - flight.start_s,
        elapsed.as_secs_f64(),
        flight.messages.len(),
        flight.start_s,
        flight.end_s
    );
    println!(
        "airframe: {:.2} kg, {:.0} mm, hover throttle {:.2} (PWM {:.0} µs), motor τ {:.0} ms",
        af.mass_kg,
        2000.0 * af.arm_m,
        af.hover_throttle,
        af.hover_pwm(),
        1000.0 * af.motor_tau_s
    );
    if !flight.events.is_empty() {
        let reached = flight
            .events
            .iter()
            .filter(|e| e.outcome == Outcome::Reached)
            .count();
        println!(
            "mission: {} maneuvers, {} reached",
            flight.events.len(),
            reached
        );
    }
    if let Some(path) = args.tlog {
        let file =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        for (seq, (t, msg)) in flight.messages.iter().enumerate() {
            let unix_us = flight.unix_at_boot_us + (t * 1e6).round() as u64;
            w.write_all(&unix_us.to_be_bytes())?;
            let header = mavlink::MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: seq as u8,
            };
            mavlink::write_v2_msg(&mut w, header, msg)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        w.flush()
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
