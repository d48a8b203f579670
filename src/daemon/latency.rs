//! Inference time: the last one and the 99th percentile over a recent window,
//! for the status reply (the speed targets themselves live in benchmarks).

use std::collections::VecDeque;
use std::time::Duration;

/// The most recent inference times.
#[derive(Debug, Clone)]
pub struct LatencyStats {
    recent_ms: VecDeque<f32>,
    capacity: usize,
}

impl Default for LatencyStats {
    fn default() -> Self {
        LatencyStats::new(1000)
    }
}

impl LatencyStats {
    /// Keeps the last `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> LatencyStats {
        let capacity = capacity.max(1);
        LatencyStats {
            recent_ms: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    pub fn record(&mut self, d: Duration) {
        if self.recent_ms.len() == self.capacity {
            self.recent_ms.pop_front();
        }
        self.recent_ms.push_back(d.as_secs_f32() * 1000.0);
    }

    pub fn last_ms(&self) -> Option<f32> {
        self.recent_ms.back().copied()
    }

    /// Nearest-rank 99th percentile of the kept samples.
    pub fn p99_ms(&self) -> Option<f32> {
        self.percentile_ms(0.99)
    }

    /// Nearest-rank median of the kept samples.
    pub fn median_ms(&self) -> Option<f32> {
        self.percentile_ms(0.5)
    }

    /// Nearest-rank `q` quantile (0 < q ≤ 1) of the kept samples.
    pub fn percentile_ms(&self, q: f64) -> Option<f32> {
        if self.recent_ms.is_empty() {
            return None;
        }
        let mut v: Vec<f32> = self.recent_ms.iter().copied().collect();
        v.sort_by(f32::total_cmp);
        let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
        Some(v[rank - 1])
    }

    pub fn len(&self) -> usize {
        self.recent_ms.len()
    }

    pub fn is_empty(&self) -> bool {
        self.recent_ms.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p99_is_the_nearest_rank_and_the_window_slides() {
        let mut s = LatencyStats::new(200);
        assert_eq!(s.p99_ms(), None);
        for i in 1..=100u64 {
            s.record(Duration::from_millis(i));
        }
        assert_eq!(s.last_ms(), Some(100.0));
        assert_eq!(s.p99_ms(), Some(99.0));
        assert_eq!(s.median_ms(), Some(50.0));
        // 200 more fast samples push the slow ones out.
        for _ in 0..200 {
            s.record(Duration::from_micros(500));
        }
        assert_eq!(s.len(), 200);
        assert_eq!(s.p99_ms(), Some(0.5));
    }
}
