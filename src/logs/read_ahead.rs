//! A read-ahead window over any byte source. The framing parsers (.tlog,
//! DataFlash .bin) look a few hundred bytes past where they stand, slide
//! forward byte by byte to resynchronise after corruption, and never need the
//! whole file in memory.

use std::io::{self, Read};

/// How much is asked of the source at a time.
const CHUNK: usize = 64 * 1024;

pub struct ReadAhead<R> {
    src: R,
    buf: Vec<u8>,
    /// Index in `buf` of the current position.
    start: usize,
    /// Offset in the source of `buf[start]`.
    offset: u64,
    eof: bool,
}

impl<R: Read> ReadAhead<R> {
    pub fn new(src: R) -> Self {
        Self {
            src,
            buf: Vec::with_capacity(CHUNK),
            start: 0,
            offset: 0,
            eof: false,
        }
    }

    /// Make at least `n` bytes available from the current position (fewer
    /// only at the end of the source); returns how many are available.
    pub fn fill(&mut self, n: usize) -> io::Result<usize> {
        while self.buf.len() - self.start < n && !self.eof {
            if self.start > 0 {
                self.buf.drain(..self.start);
                self.start = 0;
            }
            let have = self.buf.len();
            let want = (n - have).max(CHUNK);
            self.buf.resize(have + want, 0);
            let got = loop {
                match self.src.read(&mut self.buf[have..]) {
                    Ok(k) => break k,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => {
                        self.buf.truncate(have);
                        return Err(e);
                    }
                }
            };
            self.buf.truncate(have + got);
            if got == 0 {
                self.eof = true;
            }
        }
        Ok(self.buf.len() - self.start)
    }

    /// The bytes available from the current position (see [`Self::fill`]).
    pub fn bytes(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// Step past `n` available bytes.
    pub fn consume(&mut self, n: usize) {
        let n = n.min(self.buf.len() - self.start);
        self.start += n;
        self.offset += n as u64;
    }

    /// Offset in the source of the current position.
    pub fn offset(&self) -> u64 {
        self.offset
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A source that hands out at most 3 bytes per read, to exercise refills.
    struct Dribble<'a>(&'a [u8]);
    impl Read for Dribble<'_> {
        fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
            let k = self.0.len().min(out.len()).min(3);
            out[..k].copy_from_slice(&self.0[..k]);
            self.0 = &self.0[k..];
            Ok(k)
        }
    }

    #[test]
    fn fills_across_short_reads_and_tracks_the_offset() {
        let data: Vec<u8> = (0..200u8).collect();
        let mut r = ReadAhead::new(Dribble(&data));
        assert!(r.fill(10).unwrap() >= 10);
        assert_eq!(&r.bytes()[..10], &data[..10]);
        r.consume(7);
        assert_eq!(r.offset(), 7);
        assert!(r.fill(150).unwrap() >= 150);
        assert_eq!(r.bytes()[0], 7);
        assert_eq!(r.fill(1000).unwrap(), 193);
        r.consume(1000);
        assert_eq!(r.offset(), 200);
        assert_eq!(r.fill(1).unwrap(), 0);
    }
}
