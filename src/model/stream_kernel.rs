//! The one numeric kernel of the streaming runner: a small row-major matrix
//! product accumulated into its output, `out[r × c] += a[r × d] · b[d × c]`.
//!
//! Shapes per tick are tiny (c = 16 nodes, d ≤ 576, r ≤ 128), where the
//! `gemm` crate's general path allocates on every call (its packing flags);
//! this loop allocates nothing. The output is vectorised along `c` (16 lanes
//! held in registers for 4 rows at a time, so each `b` row is loaded once per
//! 4 rows of `a`), and compiled three times: AVX-512, AVX2 + FMA and
//! portable, one chosen at run time from what the CPU has.

/// Output lanes per register block: one AVX-512 register, two AVX2, four NEON.
const LANES: usize = 16;
/// Rows of `a` sharing each load of a `b` row.
const ROWS: usize = 4;

/// Which compiled variant of the kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// x86-64 with AVX-512F.
    Avx512,
    /// x86-64 with AVX2 and FMA.
    Avx2Fma,
    /// Baseline target features (NEON with fused multiply-add on aarch64).
    Portable,
}

impl Isa {
    /// The best variant this CPU runs.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2Fma;
            }
        }
        Isa::Portable
    }

    /// Every variant this CPU runs, best first.
    pub fn available() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2Fma, Isa::Portable]
            .into_iter()
            .filter(|i| i.is_supported())
            .collect()
    }

    pub fn is_supported(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            Isa::Portable => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2Fma => "avx2+fma",
            Isa::Portable => "portable",
        }
    }
}

/// `out[rows × cols] += a[rows × depth] · b[depth × cols]`, row-major.
/// `isa` must be supported by this CPU ([`Isa::is_supported`]); an
/// unsupported one runs the portable variant.
///
/// Panics if a slice is shorter than its shape: shapes are fixed when the
/// runner is built, never taken from input.
pub fn matmul_acc(
    isa: Isa,
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    rows: usize,
    depth: usize,
    cols: usize,
) {
    assert!(
        out.len() >= rows * cols && a.len() >= rows * depth && b.len() >= depth * cols,
        "matmul_acc: slices shorter than [{rows}×{depth}]·[{depth}×{cols}]"
    );
    let (out, a, b) = (
        &mut out[..rows * cols],
        &a[..rows * depth],
        &b[..depth * cols],
    );
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 if isa.is_supported() => {
            // SAFETY: the CPU has AVX-512F (checked just above).
            unsafe { matmul_avx512(out, a, b, rows, depth, cols) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2Fma if isa.is_supported() => {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            unsafe { matmul_avx2(out, a, b, rows, depth, cols) }
        }
        _ => body::<PORTABLE_FMA>(out, a, b, rows, depth, cols),
    }
}

/// Fused multiply-add is a single instruction in the baseline of aarch64
/// (the Raspberry Pi) but a slow library call on baseline x86-64.
const PORTABLE_FMA: bool = cfg!(any(target_arch = "aarch64", target_feature = "fma"));

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn matmul_avx512(out: &mut [f32], a: &[f32], b: &[f32], rows: usize, depth: usize, cols: usize) {
    body::<true>(out, a, b, rows, depth, cols)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn matmul_avx2(out: &mut [f32], a: &[f32], b: &[f32], rows: usize, depth: usize, cols: usize) {
    body::<true>(out, a, b, rows, depth, cols)
}

#[inline(always)]
fn madd<const FMA: bool>(acc: f32, w: f32, x: f32) -> f32 {
    if FMA {
        w.mul_add(x, acc)
    } else {
        acc + w * x
    }
}

#[inline(always)]
fn body<const FMA: bool>(
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    rows: usize,
    depth: usize,
    cols: usize,
) {
    let mut c0 = 0;
    while c0 + LANES <= cols {
        let mut r0 = 0;
        while r0 + ROWS <= rows {
            block::<FMA, ROWS>(out, a, b, r0, c0, depth, cols);
            r0 += ROWS;
        }
        while r0 < rows {
            block::<FMA, 1>(out, a, b, r0, c0, depth, cols);
            r0 += 1;
        }
        c0 += LANES;
    }
    // Columns left over (the class head's 6 logits): plain dot products.
    for r in 0..rows {
        let a_row = &a[r * depth..(r + 1) * depth];
        for c in c0..cols {
            let mut s = out[r * cols + c];
            for (j, &w) in a_row.iter().enumerate() {
                s = madd::<FMA>(s, w, b[j * cols + c]);
            }
            out[r * cols + c] = s;
        }
    }
}

/// `R` rows × `LANES` columns of the output, starting at (`r0`, `c0`).
#[inline(always)]
fn block<const FMA: bool, const R: usize>(
    out: &mut [f32],
    a: &[f32],
    b: &[f32],
    r0: usize,
    c0: usize,
    depth: usize,
    cols: usize,
) {
    let mut acc = [[0f32; LANES]; R];
    for (r, acc) in acc.iter_mut().enumerate() {
        acc.copy_from_slice(&out[(r0 + r) * cols + c0..][..LANES]);
    }
    let a_rows: [&[f32]; R] = std::array::from_fn(|r| &a[(r0 + r) * depth..][..depth]);
    for j in 0..depth {
        let x: &[f32; LANES] = b[j * cols + c0..][..LANES]
            .try_into()
            .expect("LANES elements");
        for r in 0..R {
            let w = a_rows[r][j];
            for l in 0..LANES {
                acc[r][l] = madd::<FMA>(acc[r][l], w, x[l]);
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        out[(r0 + r) * cols + c0..][..LANES].copy_from_slice(acc);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn naive(out: &mut [f32], a: &[f32], b: &[f32], rows: usize, depth: usize, cols: usize) {
        for r in 0..rows {
            for c in 0..cols {
                let mut s = out[r * cols + c] as f64;
                for j in 0..depth {
                    s += a[r * depth + j] as f64 * b[j * cols + c] as f64;
                }
                out[r * cols + c] = s as f32;
            }
        }
    }

    #[test]
    fn every_variant_is_the_matrix_product() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // Row counts with and without a remainder of 4, column counts with
        // and without a remainder of 16, depth 1 and odd.
        for &(rows, depth, cols) in &[
            (64, 288, 16),
            (7, 33, 16),
            (1, 256, 256),
            (1, 256, 6),
            (3, 1, 21),
            (128, 576, 16),
        ] {
            let a: Vec<f32> = (0..rows * depth)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let b: Vec<f32> = (0..depth * cols)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let init: Vec<f32> = (0..rows * cols)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let mut want = init.clone();
            naive(&mut want, &a, &b, rows, depth, cols);
            for isa in Isa::available() {
                let mut got = init.clone();
                matmul_acc(isa, &mut got, &a, &b, rows, depth, cols);
                let worst = got
                    .iter()
                    .zip(&want)
                    .map(|(g, w)| (g - w).abs())
                    .fold(0f32, f32::max);
                assert!(
                    worst < 1e-4 * (depth as f32).sqrt(),
                    "{isa:?} [{rows}×{depth}]·[{depth}×{cols}]: off by {worst}"
                );
            }
        }
    }

    #[test]
    fn detected_variant_is_supported() {
        assert!(Isa::detect().is_supported());
        assert_eq!(Isa::available()[0], Isa::detect());
    }
}
