//! Strided matrix views, the one GEMM call, and the element-wise activation.

use super::isa::{Isa, kernel};

/// LeakyReLU slope of every layer.
pub(super) const SLOPE: f32 = 0.01;

/// A row-major matrix view with explicit strides.
#[derive(Clone, Copy)]
pub(super) struct Mat<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major `rows × cols` view whose rows start `rs` apart.
    pub(super) fn strided(data: &'a [f32], rows: usize, cols: usize, rs: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs,
            cs: 1,
        }
    }

    /// A dense row-major `rows × cols` view.
    pub(super) fn rm(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    fn fits(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.rs + (self.cols - 1) * self.cs < self.data.len()
    }
}

/// `c[m×n]` (row-major, rows `c_rs` apart) = a · b.
pub(super) fn matmul(c: &mut [f32], c_rs: usize, a: Mat<'_>, b: Mat<'_>) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert!(
        b.rows == k
            && a.fits()
            && b.fits()
            && c_rs >= n
            && (m == 0 || n == 0 || (m - 1) * c_rs + n <= c.len()),
        "matmul shapes"
    );
    if m == 0 || n == 0 {
        return;
    }
    #[allow(unsafe_code)]
    // SAFETY: every index the kernel touches, (i·rs + j·cs) for i < rows, j < cols, was checked
    // above to lie inside the slices; `c` is exclusively borrowed and does not alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            c_rs as isize,
            false,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// N slices of `s`, `len` long, starting at `start`, `start + stride`, … (bounds-checked once
/// each; a plain loop, so that it inlines into the kernels, where `array::from_fn` did not).
#[inline(always)]
pub(super) fn strided_rows<const N: usize>(
    s: &[f32],
    start: usize,
    stride: usize,
    len: usize,
) -> [&[f32]; N] {
    let mut rows = [&s[..0]; N];
    for (i, row) in rows.iter_mut().enumerate() {
        *row = &s[start + i * stride..][..len];
    }
    rows
}

/// LeakyReLU in place.
pub(super) fn leaky(x: &mut [f32]) {
    for v in x {
        // A select, not a conditional store, so that the loop vectorises.
        *v = if *v < 0.0 { *v * SLOPE } else { *v };
    }
}
/// L f32 lanes (one register: L = 8 on AVX2, 16 on AVX-512).
#[derive(Clone, Copy)]
struct F<const L: usize>([f32; L]);

impl<const L: usize> F<L> {
    #[inline(always)]
    fn load(s: &[f32]) -> Self {
        let mut v = [0.0f32; L];
        v.copy_from_slice(&s[..L]);
        Self(v)
    }

    /// `self + a · b`, fused where `FMA`.
    #[inline(always)]
    fn fma<const FMA: bool>(mut self, a: f32, b: Self) -> Self {
        for (acc, bv) in self.0.iter_mut().zip(b.0) {
            *acc = if FMA {
                a.mul_add(bv, *acc)
            } else {
                a * bv + *acc
            };
        }
        self
    }
}

/// Rows per register block (6 × 2 vectors = 12 accumulators).
const ROWS: usize = 6;

/// Rows `i0 .. i0 + R` of `c = a · b` (see [`small_gemm`]) for columns `j0 ..` in blocks of two
/// L-lane vectors, then one: R rows × 2L (or L) columns accumulate in registers over the whole k
/// loop. Returns the first column it left (n rounded down to a multiple of L).
#[inline(always)]
fn row_block<const R: usize, const L: usize, const FMA: bool>(
    c: &mut [f32],
    c_rs: usize,
    a: &[f32],
    a_rs: usize,
    b: &[f32],
    [i0, k, n]: [usize; 3],
    mut j0: usize,
) -> usize {
    let zero = F([0.0; L]);
    let ar: [&[f32]; R] = strided_rows(a, i0 * a_rs, a_rs, k);
    while j0 + 2 * L <= n {
        let mut acc = [[zero; 2]; R];
        for kk in 0..k {
            let b0 = F::<L>::load(&b[kk * n + j0..]);
            let b1 = F::<L>::load(&b[kk * n + j0 + L..]);
            for (acc_r, a_r) in acc.iter_mut().zip(&ar) {
                acc_r[0] = acc_r[0].fma::<FMA>(a_r[kk], b0);
                acc_r[1] = acc_r[1].fma::<FMA>(a_r[kk], b1);
            }
        }
        for (r, acc_r) in acc.iter().enumerate() {
            let dst = &mut c[(i0 + r) * c_rs + j0..][..2 * L];
            dst[..L].copy_from_slice(&acc_r[0].0);
            dst[L..].copy_from_slice(&acc_r[1].0);
        }
        j0 += 2 * L;
    }
    if j0 + L <= n {
        let mut acc = [zero; R];
        for kk in 0..k {
            let b0 = F::<L>::load(&b[kk * n + j0..]);
            for (acc_r, a_r) in acc.iter_mut().zip(&ar) {
                *acc_r = acc_r.fma::<FMA>(a_r[kk], b0);
            }
        }
        for (r, acc_r) in acc.iter().enumerate() {
            c[(i0 + r) * c_rs + j0..][..L].copy_from_slice(&acc_r.0);
        }
        j0 += L;
    }
    j0
}

/// Rows `i0 .. i0 + R` of `c = a · b`, all columns: 16-lane blocks where `WIDE`, then 8-lane.
#[inline(always)]
fn rows<const R: usize, const FMA: bool, const WIDE: bool>(
    c: &mut [f32],
    c_rs: usize,
    a: &[f32],
    a_rs: usize,
    b: &[f32],
    ikn: [usize; 3],
) {
    let j0 = if WIDE {
        row_block::<R, 16, FMA>(c, c_rs, a, a_rs, b, ikn, 0)
    } else {
        0
    };
    row_block::<R, 8, FMA>(c, c_rs, a, a_rs, b, ikn, j0);
}

kernel! {
    /// `c[m×n]` (rows `c_rs` apart) = a[m×k] (rows `a_rs` apart) · b[k×n] (dense) for n a
    /// multiple of 8, in register blocks of [`ROWS`] rows and a block of the remaining rows.
    /// For the small, many Winograd products this avoids the general GEMM's per-call setup.
    fn small_gemm(c: &mut [f32], c_rs: usize, a: &[f32], a_rs: usize, b: &[f32], mkn: [usize; 3]) {
    let [m, k, n] = mkn;
    let mut i0 = 0;
    while i0 + ROWS <= m {
        rows::<ROWS, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]);
        i0 += ROWS;
    }
    match m - i0 {
        1 => rows::<1, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]),
        2 => rows::<2, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]),
        3 => rows::<3, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]),
        4 => rows::<4, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]),
        5 => rows::<5, FMA, WIDE>(c, c_rs, a, a_rs, b, [i0, k, n]),
        _ => {}
    }
}
}

/// `c` = a · b for a row-major `a` (rows `a_rs` apart) and a dense `b`: the register-blocked
/// kernel when b's width is a multiple of 8, plain dot products when it is narrower than 8 (a
/// matrix–vector product costs less than a GEMM call's setup), else the general GEMM.
pub(super) fn matmul_small(isa: Isa, c: &mut [f32], c_rs: usize, a: Mat<'_>, b: Mat<'_>) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let dense_b = b.cs == 1 && b.rs == n;
    let simple = a.cs == 1 && dense_b && m > 0 && k > 0 && (n % 8 == 0 || n < 8);
    if !simple {
        matmul(c, c_rs, a, b);
        return;
    }
    assert!(
        b.rows == k && a.fits() && b.fits() && c_rs >= n && (m - 1) * c_rs + n <= c.len(),
        "matmul shapes"
    );
    if n % 8 == 0 {
        small_gemm(isa, c, c_rs, a.data, a.rs, b.data, [m, k, n]);
    } else {
        for i in 0..m {
            let row = &a.data[i * a.rs..][..k];
            for (j, out) in c[i * c_rs..][..n].iter_mut().enumerate() {
                *out = row
                    .iter()
                    .enumerate()
                    .map(|(l, v)| v * b.data[l * n + j])
                    .sum();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The register-blocked kernel equals the naive product on every instruction set this
    /// machine has, including row and column tails and strided rows of a and c.
    #[test]
    fn small_gemm_equals_naive_product() {
        for isa in Isa::available() {
            for (m, k, n) in [
                (1, 1, 8),
                (7, 3, 16),
                (13, 16, 24),
                (9, 32, 40),
                (36, 5, 128),
                (11, 7, 56),
                (25, 8, 1),
                (4, 3, 5),
                (3, 4, 12),
            ] {
                let (a_rs, c_rs) = (k + 3, n + 5);
                let a: Vec<f32> = (0..m * a_rs)
                    .map(|i| ((i * 7 % 13) as f32 - 6.0) / 5.0)
                    .collect();
                let b: Vec<f32> = (0..k * n)
                    .map(|i| ((i * 5 % 11) as f32 - 5.0) / 3.0)
                    .collect();
                let mut c = vec![f32::NAN; m * c_rs];
                matmul_small(
                    isa,
                    &mut c,
                    c_rs,
                    Mat::strided(&a, m, k, a_rs),
                    Mat::rm(&b, k, n),
                );
                for i in 0..m {
                    for j in 0..n {
                        let want: f32 = (0..k).map(|l| a[i * a_rs + l] * b[l * n + j]).sum();
                        let got = c[i * c_rs + j];
                        assert!(
                            (got - want).abs() < 1e-4,
                            "{isa:?} ({m},{k},{n}) [{i},{j}]: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}
