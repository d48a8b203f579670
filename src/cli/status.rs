//! `uavdiag status`: ask a running uavdiag for its status over MAVLink and
//! print it.

use std::time::Duration;

use anyhow::{bail, Context};
use mavlink::dialects::ardupilotmega::MavResult;

use crate::daemon::status_client::{query, RequestSigning};
use crate::link::endpoint::check_url;
use crate::link::signing::load_key;

/// Arguments of `uavdiag status`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// Where uavdiag is reachable: udpout:HOST:PORT (uavdiag listening with
    /// udpin), tcpout:HOST:PORT, or any other connection string.
    #[arg(long, value_name = "CONN")]
    pub link: String,
    /// Seconds to wait for the replies.
    #[arg(long, default_value_t = 3.0, value_name = "S")]
    pub timeout: f64,
    /// uavdiag's system id (0: any).
    #[arg(long, default_value_t = 0, value_name = "ID")]
    pub target_system: u8,
    /// uavdiag's component id.
    #[arg(long, default_value_t = 191, value_name = "ID")]
    pub target_component: u8,
    /// Sign the request (MAVLink 2 signing) with the key in FILE: 64
    /// hexadecimal digits, the daemon's `link.signing.key_file`. A daemon
    /// with `accept_unsigned = false` answers only signed requests.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<std::path::PathBuf>,
    /// The link id in the request's signature (with --signing-key).
    #[arg(long, default_value_t = 0, value_name = "ID")]
    pub signing_link_id: u8,
}

/// `uavdiag status`.
pub fn run_cli(args: StatusArgs) -> anyhow::Result<()> {
    check_url(&args.link).map_err(|e| anyhow::anyhow!("--link: {e}"))?;
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 3600.0) {
        bail!(
            "--timeout: {} must be a number of seconds in 0..3600",
            args.timeout
        );
    }
    let signing = match &args.signing_key {
        Some(path) => Some(RequestSigning {
            key: load_key(path).map_err(|e| {
                // The key file's error names the daemon's key; here it is ours.
                anyhow::anyhow!(
                    "--signing-key: {}",
                    e.to_string().replacen("link.signing.key_file ", "", 1)
                )
            })?,
            link_id: args.signing_link_id,
        }),
        None => None,
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let report = rt.block_on(query(
        &args.link,
        Duration::from_secs_f64(args.timeout),
        (args.target_system, args.target_component),
        signing.as_ref(),
    ))?;
    print!("{}", report.render());
    match report.ack {
        Some(MavResult::MAV_RESULT_ACCEPTED) => {
            if !report.is_complete() {
                eprintln!(
                    "warning: the reply was incomplete after {} s (some values are missing)",
                    args.timeout
                );
            }
            Ok(())
        }
        Some(other) => bail!("the status request was refused: {other:?}"),
        None => unreachable!("query returns NoAnswer without an ack"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_are_named() {
        let args = StatusArgs {
            link: "udp:127.0.0.1:14550".into(),
            timeout: 1.0,
            target_system: 0,
            target_component: 191,
            signing_key: None,
            signing_link_id: 0,
        };
        let e = run_cli(args.clone()).unwrap_err().to_string();
        assert!(e.starts_with("--link: unknown scheme 'udp'"), "{e}");
        let e = run_cli(StatusArgs {
            link: "udpout:127.0.0.1:14550".into(),
            timeout: -1.0,
            ..args
        })
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("--timeout: -1"), "{e}");
        let missing = std::env::temp_dir().join("uavdiag-no-such-key");
        let e = run_cli(StatusArgs {
            link: "udpout:127.0.0.1:14550".into(),
            signing_key: Some(missing.clone()),
            ..args
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with(&format!(
                "--signing-key: {}: cannot read it",
                missing.display()
            )),
            "{e}"
        );
    }
}
