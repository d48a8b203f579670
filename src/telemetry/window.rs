//! The model's view: the last N samples (100 by default) in a ring buffer.
//! Pushing never allocates; a gap or a clock reset clears it, so a full
//! window always holds N consecutive valid ticks.

use super::resample::Tick;
use crate::variables::Sample;

/// The paper's window length.
pub const WINDOW_LEN: usize = 100;

#[derive(Debug, Clone)]
pub struct Window {
    ring: Box<[Sample]>,
    /// Index the next sample goes to.
    head: usize,
    fill: usize,
}

impl Default for Window {
    fn default() -> Self {
        Self::new(WINDOW_LEN)
    }
}

impl Window {
    /// A window of `len` samples (at least one).
    pub fn new(len: usize) -> Self {
        Self {
            ring: vec![[0f32; crate::variables::N_VARS]; len.max(1)].into_boxed_slice(),
            head: 0,
            fill: 0,
        }
    }

    pub fn capacity(&self) -> usize {
        self.ring.len()
    }

    pub fn push(&mut self, sample: Sample) {
        self.ring[self.head] = sample;
        self.head = (self.head + 1) % self.ring.len();
        self.fill = (self.fill + 1).min(self.ring.len());
    }

    /// Take a tick as the daemon sees it: a valid one is pushed, an invalid
    /// one (gap, restart) empties the window. Returns whether it is full.
    pub fn push_tick(&mut self, tick: &Tick) -> bool {
        if tick.valid {
            self.push(tick.sample);
        } else {
            self.clear();
        }
        self.is_full()
    }

    /// How many samples it holds.
    pub fn fill(&self) -> usize {
        self.fill
    }

    pub fn is_full(&self) -> bool {
        self.fill == self.ring.len()
    }

    pub fn clear(&mut self) {
        self.fill = 0;
    }

    /// The samples, oldest first.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &Sample> + '_ {
        let n = self.ring.len();
        let first = (self.head + n - self.fill) % n;
        (0..self.fill).map(move |i| &self.ring[(first + i) % n])
    }

    /// Replace the contents of `out` with the samples, oldest first (reuse
    /// `out` between calls and this does not allocate either).
    pub fn copy_into(&self, out: &mut Vec<Sample>) {
        out.clear();
        out.extend(self.iter());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::N_VARS;

    fn s(x: f32) -> Sample {
        [x; N_VARS]
    }

    fn firsts(w: &Window) -> Vec<f32> {
        w.iter().map(|x| x[0]).collect()
    }

    #[test]
    fn keeps_the_last_n_in_time_order() {
        let mut w = Window::new(4);
        assert!(!w.is_full());
        for i in 0..3 {
            w.push(s(i as f32));
        }
        assert_eq!(firsts(&w), [0.0, 1.0, 2.0]);
        assert_eq!(w.fill(), 3);
        for i in 3..10 {
            w.push(s(i as f32));
        }
        assert!(w.is_full());
        assert_eq!(firsts(&w), [6.0, 7.0, 8.0, 9.0]);
        let mut out = Vec::new();
        w.copy_into(&mut out);
        assert_eq!(out, vec![s(6.0), s(7.0), s(8.0), s(9.0)]);
    }

    #[test]
    fn an_invalid_tick_empties_it_and_filling_starts_over() {
        let mut w = Window::new(3);
        let tick = |x: f32, valid| Tick {
            t_s: x as f64,
            sample: s(x),
            valid,
        };
        for i in 0..5 {
            w.push_tick(&tick(i as f32, true));
        }
        assert!(w.is_full());
        assert!(!w.push_tick(&tick(5.0, false)));
        assert_eq!(w.fill(), 0);
        assert!(!w.push_tick(&tick(6.0, true)));
        assert!(!w.push_tick(&tick(7.0, true)));
        assert!(w.push_tick(&tick(8.0, true)));
        assert_eq!(firsts(&w), [6.0, 7.0, 8.0]);
    }

    #[test]
    fn copy_into_reuses_the_buffer() {
        let mut w = Window::default();
        assert_eq!(w.capacity(), WINDOW_LEN);
        let mut out = Vec::with_capacity(WINDOW_LEN);
        let ptr = out.as_ptr();
        for i in 0..250 {
            w.push(s(i as f32));
            w.copy_into(&mut out);
        }
        assert_eq!(out.as_ptr(), ptr);
        assert_eq!(out.len(), WINDOW_LEN);
        assert_eq!(out[0][0], 150.0);
        assert_eq!(out[99][0], 249.0);
    }
}
