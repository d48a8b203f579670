//! Counters shared by a link's tasks and read by its owner at any time.

use std::sync::atomic::{AtomicU64, Ordering};

/// One event count, updated without a lock.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    pub fn inc(&self) {
        self.add(1);
    }

    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// What the supervisor itself counts, whoever uses the link.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Frames decoded.
    pub received: Counter,
    /// Frames with a good CRC that did not decode (unknown enum value…).
    pub corrupt_frames: Counter,
    /// Handed to the transport.
    pub sent: Counter,
    /// Not sent: the transport knows no peer yet (`udpin` before the first packet).
    pub dropped_no_peer: Counter,
    /// Not sent: the link was down (connecting, reconnecting, closing).
    pub dropped_link_down: Counter,
    /// Writes that failed or blocked too long.
    pub send_errors: Counter,
    /// Successful connections (the first included).
    pub connects: Counter,
    /// Connections after the first.
    pub reconnects: Counter,
}
