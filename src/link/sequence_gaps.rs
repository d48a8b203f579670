//! Frames lost on the way, seen as gaps in a sender's sequence numbers
//! (the `mavlink` crate drops frames with a bad CRC silently).

/// Frames missing from one sender's sequence numbers.
#[derive(Debug, Clone, Default)]
pub struct SequenceGaps {
    last: Option<u8>,
}

impl SequenceGaps {
    /// Frames skipped before `seq` (0 for the first, a duplicate, or in order).
    pub fn observe(&mut self, seq: u8) -> u64 {
        let lost = match self.last {
            Some(last) if seq != last => u64::from(seq.wrapping_sub(last).wrapping_sub(1)),
            _ => 0,
        };
        self.last = Some(seq);
        lost
    }

    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_gaps_count_missing_frames_across_wraparound() {
        let mut g = SequenceGaps::default();
        assert_eq!(g.observe(250), 0);
        assert_eq!(g.observe(251), 0);
        assert_eq!(g.observe(254), 2);
        assert_eq!(g.observe(1), 2, "255 and 0 missing");
        assert_eq!(g.observe(1), 0, "duplicate");
        g.reset();
        assert_eq!(g.observe(100), 0);
    }
}
