//! A ring of the last `cap` columns of a stage, each `width` floats, whose
//! columns are always readable oldest-first as one contiguous slice: every
//! column is stored twice, at slot `i` and `i + cap`, so the last `cap` of
//! them start at the oldest slot and run on without wrapping. That slice is
//! the im2col matrix `[cap·C, N]` of a temporal convolution as it is.

#[derive(Debug, Clone)]
pub struct ColumnRing {
    width: usize,
    cap: usize,
    /// `2·cap·width`.
    data: Vec<f32>,
    /// The slot the next column goes to (= the oldest when full).
    next: usize,
    len: usize,
}

impl ColumnRing {
    pub fn new(cap: usize, width: usize) -> Self {
        assert!(cap > 0, "a ring holds at least one column");
        ColumnRing {
            width,
            cap,
            data: vec![0.0; 2 * cap * width],
            next: 0,
            len: 0,
        }
    }

    pub fn is_full(&self) -> bool {
        self.len == self.cap
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.cap
    }

    pub fn clear(&mut self) {
        self.next = 0;
        self.len = 0;
    }

    /// Appends a column written by `fill` (given `width` floats of garbage to
    /// overwrite), dropping the oldest when full.
    pub fn push_with(&mut self, fill: impl FnOnce(&mut [f32])) {
        let w = self.width;
        let at = self.next * w;
        fill(&mut self.data[at..at + w]);
        self.data.copy_within(at..at + w, at + self.cap * w);
        self.next = (self.next + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }

    pub fn push(&mut self, column: &[f32]) {
        self.push_with(|slot| slot.copy_from_slice(column));
    }

    /// The columns held, oldest first, contiguous: `len()·width` floats.
    pub fn columns(&self) -> &[f32] {
        let start = if self.is_full() { self.next } else { 0 };
        &self.data[start * self.width..(start + self.len) * self.width]
    }

    /// The `i`-th column held, 0 = oldest. Panics past `len()`.
    pub fn column(&self, i: usize) -> &[f32] {
        assert!(i < self.len, "column {i} of a ring holding {}", self.len);
        let start = if self.is_full() { self.next } else { 0 };
        let at = (start + i) * self.width;
        &self.data[at..at + self.width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_columns_oldest_first_and_contiguous() {
        let mut r = ColumnRing::new(3, 2);
        assert!(r.is_empty());
        r.push(&[1., 1.5]);
        r.push(&[2., 2.5]);
        assert_eq!(r.columns(), [1., 1.5, 2., 2.5]);
        assert!(!r.is_full());
        for t in 3..=10 {
            r.push(&[t as f32, t as f32 + 0.5]);
            let want: Vec<f32> = (t.max(3) - 2..=t)
                .flat_map(|s| [s as f32, s as f32 + 0.5])
                .collect();
            assert_eq!(r.columns(), want.as_slice(), "after {t}");
            assert_eq!(r.column(2), [t as f32, t as f32 + 0.5]);
            assert_eq!(r.column(0), &want[..2]);
        }
        r.clear();
        assert_eq!(r.len(), 0);
        r.push(&[9., 9.]);
        assert_eq!(r.columns(), [9., 9.]);
    }
}
