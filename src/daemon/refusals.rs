//! Telling operators what `[link.signing]` refused, without a flood: the
//! first refusal at once, then at most one notice every [`NOTICE_EVERY_S`]
//! with how many were refused since the last one and the latest of them
//! (`uavdiag: refused x6: replay COMMAND_LONG 255/190`: one STATUSTEXT).
//!
//! Refused commands, bad signatures and replays are told; unsigned telemetry
//! that is not let in (an autopilot without a key streaming messages the
//! diagnosis does not read) is only counted: it is no one's mistake.

use crate::link::Refusal;

/// Seconds between two notices at most.
pub const NOTICE_EVERY_S: f64 = 10.0;

/// One refused frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    pub reason: Refusal,
    pub name: &'static str,
    pub command: bool,
    pub from: (u32, u8),
}

impl Refused {
    /// Worth an operator's attention.
    pub fn is_notable(&self) -> bool {
        self.command || self.reason != Refusal::Unsigned
    }

    fn text(&self) -> String {
        format!(
            "{} {} {}/{}",
            self.reason.short(),
            self.name,
            self.from.0,
            self.from.1
        )
    }
}

/// Rate-limits the notices.
#[derive(Debug, Default)]
pub struct RefusalNotices {
    /// When the last notice was given (daemon seconds).
    last_at: Option<f64>,
    /// Notable refusals since the last notice, and the latest.
    pending: u64,
    latest: Option<Refused>,
}

impl RefusalNotices {
    /// Takes a refusal; the notice's text when one is due now.
    pub fn refused(&mut self, r: Refused, now: f64) -> Option<String> {
        if !r.is_notable() {
            return None;
        }
        self.pending += 1;
        self.latest = Some(r);
        self.due(now)
    }

    /// The notice for refusals held back, when its time has come (call
    /// periodically).
    pub fn due(&mut self, now: f64) -> Option<String> {
        if self.pending == 0 || self.last_at.is_some_and(|t| now - t < NOTICE_EVERY_S) {
            return None;
        }
        let latest = self.latest.take()?;
        let n = std::mem::take(&mut self.pending);
        self.last_at = Some(now);
        Some(if n == 1 {
            format!("refused {}", latest.text())
        } else {
            format!("refused x{n}: {}", latest.text())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(reason: Refusal) -> Refused {
        Refused {
            reason,
            name: "COMMAND_LONG",
            command: true,
            from: (255, 190),
        }
    }

    #[test]
    fn the_first_is_told_then_one_notice_per_period_with_the_count() {
        let mut n = RefusalNotices::default();
        assert_eq!(
            n.refused(cmd(Refusal::Unsigned), 0.0).as_deref(),
            Some("refused unsigned COMMAND_LONG 255/190")
        );
        for i in 1..=5 {
            assert_eq!(n.refused(cmd(Refusal::Unsigned), f64::from(i)), None);
        }
        assert_eq!(n.refused(cmd(Refusal::Replay), 6.0), None);
        assert_eq!(n.due(9.9), None);
        let text = n.due(10.0).unwrap();
        assert_eq!(text, "refused x6: replay COMMAND_LONG 255/190");
        // With the prefix it fits one STATUSTEXT (50 characters).
        assert!(format!("uavdiag: {text}").len() <= 50);
        assert_eq!(n.due(30.0), None, "nothing pending");
        assert!(n.refused(cmd(Refusal::BadSignature), 30.0).is_some());
    }

    #[test]
    fn unsigned_telemetry_is_counted_not_told() {
        let mut n = RefusalNotices::default();
        let gps = Refused {
            reason: Refusal::Unsigned,
            name: "GPS_RAW_INT",
            command: false,
            from: (1, 1),
        };
        assert_eq!(n.refused(gps.clone(), 0.0), None);
        assert_eq!(n.due(100.0), None);
        let forged = Refused {
            reason: Refusal::BadSignature,
            ..gps
        };
        assert_eq!(
            n.refused(forged, 100.0).as_deref(),
            Some("refused bad sig GPS_RAW_INT 1/1")
        );
    }
}
