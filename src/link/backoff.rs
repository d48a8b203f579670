//! The delay between attempts to (re)open a link: doubling from a minimum
//! to a maximum, back to the minimum once a connection is made.

use std::time::Duration;

use super::config::LinkConfig;

/// Exponential backoff between reconnection attempts.
#[derive(Debug, Clone)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    pub fn new(min: Duration, max: Duration) -> Backoff {
        let max = max.max(min);
        Backoff {
            min,
            max,
            next: min,
        }
    }

    pub fn from_config(cfg: &LinkConfig) -> Backoff {
        Backoff::new(
            Duration::from_secs_f64(cfg.reconnect_min_s),
            Duration::from_secs_f64(cfg.reconnect_max_s),
        )
    }

    /// The delay to wait now; the next one doubles, up to the maximum.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        // Saturating: a maximum near Duration's limit must not overflow.
        self.next = self.next.saturating_mul(2).min(self.max);
        d
    }

    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_maximum_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(500));
        let d: Vec<u128> = (0..5).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(d, vec![100, 200, 400, 500, 500]);
        b.reset();
        assert_eq!(b.next_delay().as_millis(), 100);
    }
}
