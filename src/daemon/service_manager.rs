//! systemd's service protocol (`Type=notify`, `WatchdogSec=`): READY=1 once
//! the daemon serves, WATCHDOG=1 from the serve loop itself, so a loop that
//! stops turning stops the pings and systemd restarts the service. Outside
//! systemd (no `NOTIFY_SOCKET`) every call does nothing.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;
use tracing::{debug, info};

#[derive(Debug)]
pub struct ServiceManager {
    /// Half the watchdog timeout systemd asked for (its advice), if any.
    ping_every: Option<Duration>,
    last_ping: Option<Instant>,
}

impl ServiceManager {
    /// Reads `WATCHDOG_USEC` / `WATCHDOG_PID` as systemd sets them.
    pub fn from_env() -> Self {
        let mut usec = 0;
        let ping_every = sd_notify::watchdog_enabled(false, &mut usec)
            .then(|| Duration::from_micros(usec) / 2)
            .filter(|d| !d.is_zero());
        if let Some(d) = ping_every {
            info!("systemd watchdog on: pinging every {d:?}");
        }
        ServiceManager {
            ping_every,
            last_ping: None,
        }
    }

    pub fn ready(&self) {
        send(&[NotifyState::Ready, NotifyState::Status("diagnosing")]);
    }

    pub fn stopping(&self) {
        send(&[NotifyState::Stopping]);
    }

    /// Called from the serve loop: pings when half the timeout has passed.
    pub fn alive(&mut self, now: Instant) {
        let Some(every) = self.ping_every else {
            return;
        };
        if self
            .last_ping
            .is_none_or(|t| now.duration_since(t) >= every)
        {
            send(&[NotifyState::Watchdog]);
            self.last_ping = Some(now);
        }
    }
}

fn send(states: &[NotifyState]) {
    // No socket (not under systemd) is Ok; a failing socket is worth a line,
    // not a stop: the watchdog will say the rest.
    if let Err(e) = sd_notify::notify(false, states) {
        debug!("systemd notification failed: {e}");
    }
}
