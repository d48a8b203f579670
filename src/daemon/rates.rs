//! Received message rates per MAVLink message id, over a sliding window of
//! wall-clock time (what the operator wants to know: is the autopilot
//! streaming what we asked for?).

use std::collections::{BTreeMap, VecDeque};

/// Arrival times per message id within the last `window_s` seconds.
#[derive(Debug, Clone)]
pub struct RateMeter {
    window_s: f64,
    started_s: f64,
    arrivals: BTreeMap<u32, VecDeque<f64>>,
}

impl RateMeter {
    /// `now_s` is the caller's monotonic clock; `window_s` > 0.
    pub fn new(window_s: f64, now_s: f64) -> RateMeter {
        RateMeter {
            window_s: window_s.max(1e-3),
            started_s: now_s,
            arrivals: BTreeMap::new(),
        }
    }

    pub fn seen(&mut self, message_id: u32, now_s: f64) {
        let q = self.arrivals.entry(message_id).or_default();
        q.push_back(now_s);
        Self::expire(q, now_s - self.window_s);
    }

    fn expire(q: &mut VecDeque<f64>, before: f64) {
        while q.front().is_some_and(|&t| t <= before) {
            q.pop_front();
        }
    }

    /// Rate of one message id, Hz (0 when unseen). Before a full window has
    /// passed it is the count over the time since start.
    pub fn rate(&mut self, message_id: u32, now_s: f64) -> f32 {
        let span = (now_s - self.started_s).clamp(1e-3, self.window_s);
        match self.arrivals.get_mut(&message_id) {
            Some(q) => {
                Self::expire(q, now_s - self.window_s);
                (q.len() as f64 / span) as f32
            }
            None => 0.0,
        }
    }

    /// All rates seen so far (ids that stopped show 0).
    pub fn rates(&mut self, now_s: f64) -> BTreeMap<u32, f32> {
        let ids: Vec<u32> = self.arrivals.keys().copied().collect();
        ids.into_iter()
            .map(|id| (id, self.rate(id, now_s)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_over_the_window() {
        let mut m = RateMeter::new(2.0, 0.0);
        // 20 Hz of id 30 and 10 Hz of id 27 for 4 s.
        for i in 0..80 {
            let t = i as f64 * 0.05;
            m.seen(30, t);
            if i % 2 == 0 {
                m.seen(27, t);
            }
        }
        let r = m.rates(4.0);
        assert!((r[&30] - 20.0).abs() < 0.6, "{r:?}");
        assert!((r[&27] - 10.0).abs() < 0.6, "{r:?}");
        assert_eq!(m.rate(36, 4.0), 0.0);
        // Silence: the rate falls to zero once the window has passed.
        assert_eq!(m.rate(30, 7.0), 0.0);
    }

    #[test]
    fn early_rates_use_the_elapsed_time() {
        let mut m = RateMeter::new(5.0, 10.0);
        for i in 0..10 {
            m.seen(30, 10.0 + i as f64 * 0.1);
        }
        let r = m.rate(30, 11.0);
        assert!((r - 10.0).abs() < 0.5, "{r}");
    }
}
