//! The status client: ask a running uavdiag for its status the way a ground
//! station would (system 255, component 190, MAV_CMD_REQUEST_MESSAGE for
//! ONBOARD_COMPUTER_STATUS), collect the reply burst and print it as a table.
//! With a key (`--signing-key`), the request is signed by the `mavlink`
//! crate (MAVLink 2 signing); replies with a bad signature are then dropped
//! by the crate, unsigned ones still read.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, COMMAND_LONG_DATA, ONBOARD_COMPUTER_STATUS_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion, MessageData, SigningConfig};
use tokio::time::Instant;

use crate::diagnosis::status::StatusReport;

/// Our identity as a ground station: system 255, MAV_COMP_ID_MISSIONPLANNER.
pub const GCS_IDS: (u8, u8) = (255, 190);
/// Resend the request this often until it is acknowledged (UDP may lose it).
pub const RESEND_EVERY: Duration = Duration::from_millis(500);

/// Why a query failed.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    #[error("cannot open {url}: {source}")]
    Open { url: String, source: std::io::Error },
    #[error("{url}: connection lost: {reason}")]
    Lost { url: String, reason: String },
    #[error(
        "no answer from component {component} on {url} within {timeout_s} s{heard} \
         (is uavdiag running, and does it see this link?)"
    )]
    NoAnswer {
        url: String,
        component: u8,
        timeout_s: f64,
        heard: &'static str,
    },
}

/// The request a ground station sends for ONBOARD_COMPUTER_STATUS
/// (MAV_CMD_REQUEST_MESSAGE), to `target` (system 0 = any).
pub fn status_request(target: (u8, u8), confirmation: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: target.0,
        target_component: target.1,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        confirmation,
        param1: ONBOARD_COMPUTER_STATUS_DATA::ID as f32,
        ..Default::default()
    })
}

/// How the request is signed: the key and our link id in the signature.
#[derive(Clone)]
pub struct RequestSigning {
    pub key: [u8; 32],
    pub link_id: u8,
}

impl std::fmt::Debug for RequestSigning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RequestSigning {{ link_id: {} }}", self.link_id)
    }
}

/// Sends the request to `target` (system 0 = any) over `url`, signed with
/// `signing` if given, and gathers the replies until the burst is complete,
/// refused, or `timeout` passes.
pub async fn query(
    url: &str,
    timeout: Duration,
    target: (u8, u8),
    signing: Option<&RequestSigning>,
) -> Result<StatusReport, QueryError> {
    let deadline = Instant::now() + timeout;
    let open = tokio::time::timeout_at(deadline, mavlink::connect_async::<MavMessage>(url));
    let mut conn = match open.await {
        Ok(Ok(c)) => c,
        Ok(Err(source)) => {
            return Err(QueryError::Open {
                url: url.to_string(),
                source,
            })
        }
        Err(_) => {
            return Err(QueryError::Open {
                url: url.to_string(),
                source: std::io::Error::new(std::io::ErrorKind::TimedOut, "timed out"),
            })
        }
    };
    conn.set_protocol_version(MavlinkVersion::V2);
    conn.set_allow_recv_any_version(true);
    if let Some(s) = signing {
        // Signed request (timestamp: the clock, as the crate keeps it);
        // replies: signed ones checked, unsigned ones accepted.
        conn.setup_signing(Some(SigningConfig::new(s.key, s.link_id, true, true)));
    }
    let header = MavHeader {
        system_id: u32::from(GCS_IDS.0),
        component_id: GCS_IDS.1,
        sequence: 0,
    };

    let mut report = StatusReport::default();
    let mut heard_anything = false;
    let mut next_send = Instant::now();
    let mut confirmation = 0u8;
    loop {
        let refused = report
            .ack
            .is_some_and(|a| a != MavResult::MAV_RESULT_ACCEPTED);
        if report.is_complete() || refused {
            break;
        }
        let now = Instant::now();
        if now >= deadline {
            break;
        }
        if report.ack.is_none() && now >= next_send {
            // A failed send is retried on the next round; the deadline bounds it.
            let _ = conn
                .send(&header, &status_request(target, confirmation))
                .await;
            confirmation = confirmation.saturating_add(1);
            next_send = now + RESEND_EVERY;
        }
        let wake = if report.ack.is_none() {
            next_send.min(deadline)
        } else {
            deadline
        };
        match tokio::time::timeout_at(wake, conn.recv()).await {
            Err(_) => continue,
            Ok(Err(MessageReadError::Parse(_))) => continue,
            Ok(Err(MessageReadError::Io(e))) => {
                return Err(QueryError::Lost {
                    url: url.to_string(),
                    reason: e.to_string(),
                })
            }
            Ok(Ok((h, msg))) => {
                let Ok(sys) = u8::try_from(h.system_id) else {
                    continue;
                };
                let from_target = h.component_id == target.1
                    && (target.0 == 0 || sys == target.0)
                    && report.from.is_none_or(|f| f == (sys, h.component_id));
                if from_target && report.absorb(&msg) {
                    heard_anything = true;
                    report.from = Some((sys, h.component_id));
                }
            }
        }
    }
    if report.ack.is_none() {
        return Err(QueryError::NoAnswer {
            url: url.to_string(),
            component: target.1,
            timeout_s: timeout.as_secs_f64(),
            heard: if heard_anything {
                " (its HEARTBEATs arrive, but the request is not answered)"
            } else {
                ""
            },
        });
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_is_what_a_gcs_sends() {
        let MavMessage::COMMAND_LONG(c) = status_request((0, 191), 2) else {
            unreachable!()
        };
        assert_eq!(c.command, MavCmd::MAV_CMD_REQUEST_MESSAGE);
        assert_eq!(c.param1, 390.0);
        assert_eq!(
            (c.target_system, c.target_component, c.confirmation),
            (0, 191, 2)
        );
    }
}
