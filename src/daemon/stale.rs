//! Telemetry freshness: each stream the diagnosis needs must have been seen
//! within the stale timeout, or the diagnosis is STALE with a reason naming
//! the missing stream ("no RAW_IMU").

/// Last arrival of each needed stream, on the caller's monotonic clock.
#[derive(Debug, Clone)]
pub struct Watchdog {
    timeout_s: f64,
    /// (message id, name, last seen); before the first arrival, the start time.
    streams: Vec<(u32, &'static str, f64)>,
    seen_any: Vec<bool>,
}

impl Watchdog {
    /// `needed` lists (message id, MAVLink name); the clock starts at `now_s`.
    pub fn new(timeout_s: f64, needed: &[(u32, &'static str)], now_s: f64) -> Watchdog {
        Watchdog {
            timeout_s,
            streams: needed.iter().map(|&(id, name)| (id, name, now_s)).collect(),
            seen_any: vec![false; needed.len()],
        }
    }

    pub fn seen(&mut self, message_id: u32, now_s: f64) {
        for (i, s) in self.streams.iter_mut().enumerate() {
            if s.0 == message_id {
                s.2 = now_s;
                self.seen_any[i] = true;
            }
        }
    }

    /// Restarts every stream's clock (after a reconnection: give it time).
    pub fn restart(&mut self, now_s: f64) {
        for s in &mut self.streams {
            s.2 = now_s;
        }
    }

    /// The reason to be stale, if any: "no telemetry" when every stream is
    /// late, else "no NAME" for the first late one.
    pub fn check(&self, now_s: f64) -> Option<String> {
        let late: Vec<&'static str> = self
            .streams
            .iter()
            .filter(|s| now_s - s.2 > self.timeout_s)
            .map(|s| s.1)
            .collect();
        match late.len() {
            0 => None,
            n if n == self.streams.len() && n > 1 => Some("no telemetry".to_string()),
            _ => Some(format!("no {}", late[0])),
        }
    }

    /// True once every needed stream has arrived at least once.
    pub fn all_seen(&self) -> bool {
        self.seen_any.iter().all(|&s| s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NEEDED: [(u32, &str); 3] = [(30, "ATTITUDE"), (27, "RAW_IMU"), (36, "SERVO_OUTPUT_RAW")];

    #[test]
    fn names_the_missing_stream() {
        let mut w = Watchdog::new(1.0, &NEEDED, 0.0);
        assert_eq!(w.check(0.5), None);
        assert_eq!(w.check(1.5).as_deref(), Some("no telemetry"));
        for t in [1.6, 1.7, 2.0] {
            w.seen(30, t);
            w.seen(36, t);
        }
        w.seen(27, 1.6);
        assert_eq!(w.check(2.0), None);
        assert!(w.all_seen());
        assert_eq!(w.check(2.7).as_deref(), Some("no RAW_IMU"));
        w.restart(3.0);
        assert_eq!(w.check(3.5), None);
    }
}
