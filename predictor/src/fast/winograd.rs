//! Winograd minimal filtering F(m×m, r×r) (Lavin & Gray, "Fast Algorithms for Convolutional
//! Neural Networks", CVPR 2016) and its per-tile transforms.
//!
//! For an α×α input tile d and an r×r filter g (α = m + r − 1), the m×m outputs of the
//! correlation are `Y = Aᵀ[(G g Gᵀ) ⊙ (Bᵀ d B)]A`. The matrices come from Toom–Cook interpolation
//! on the points 0, 1, −1, 2, −2 (α = 6; α = 8 adds ½, −½) and ∞: `Aᵀ[i][a] = p_aⁱ`, Bᵀ row a =
//! the coefficients of Π_{l≠a}(x − p_l) (the ∞ row: of Π_l(x − p_l)), `G[a][k] = p_aᵏ / S_a` with
//! S_a = Π_{l≠a}(p_a − p_l); the ∞ entries pick the leading coefficient. Bᵀ depends on α only, so
//! every filter size on one α shares the input transform, and with these points Bᵀ and Aᵀ are
//! exact in f32. Summed over input channels, the element-wise product becomes α² small GEMMs.
//!
//! The tile kernels write the products with Bᵀ and Aᵀ out with shared sub-expressions and are
//! tested against the matrices derived here. Tiles are channel-last: the kernels work on vectors
//! of eight channels (one AVX2 register), compiled for the instruction set [`super::Isa`] picks.

use super::conv::Padded;
use super::isa::kernel;
use super::linalg::{SLOPE, strided_rows};

/// Finite interpolation points in the order they are used (α − 1 of them).
const POINTS: [f64; 7] = [0.0, 1.0, -1.0, 2.0, -2.0, 0.5, -0.5];

/// G (α rows of r) for an r×r filter on α×α tiles.
fn filter_matrix(alpha: usize, r: usize) -> Vec<Vec<f64>> {
    let p = &POINTS[..alpha - 1];
    let mut g: Vec<Vec<f64>> = p
        .iter()
        .enumerate()
        .map(|(a, &pa)| {
            let s: f64 = p
                .iter()
                .enumerate()
                .filter(|(l, _)| *l != a)
                .map(|(_, &pl)| pa - pl)
                .product();
            (0..r).map(|k| pa.powi(k as i32) / s).collect()
        })
        .collect();
    g.push((0..r).map(|k| f64::from(u8::from(k == r - 1))).collect());
    g
}

/// `G g Gᵀ` for each r×r filter (row-major) of `filters`, on α×α tiles: α² values per filter.
pub(super) fn transform_filters(alpha: usize, r: usize, filters: &[f32]) -> Vec<Vec<f64>> {
    let gm = filter_matrix(alpha, r);
    filters
        .chunks_exact(r * r)
        .map(|g| transform_filter(&gm, r, g))
        .collect()
}

/// `G g Gᵀ` of one r×r filter (row-major) for the filter transform `gm`.
fn transform_filter(gm: &[Vec<f64>], r: usize, g: &[f32]) -> Vec<f64> {
    let mut out = Vec::with_capacity(gm.len() * gm.len());
    for ga in gm {
        for gb in gm {
            let mut s = 0.0;
            for (k, gak) in ga.iter().enumerate() {
                for (l, gbl) in gb.iter().enumerate() {
                    s += gak * f64::from(g[k * r + l]) * gbl;
                }
            }
            out.push(s);
        }
    }
    out
}

/// L channels, one vector register when L = 8.
#[derive(Clone, Copy)]
struct V<const L: usize>([f32; L]);

impl<const L: usize> V<L> {
    #[inline(always)]
    fn load(s: &[f32]) -> Self {
        let mut v = [0.0f32; L];
        v.copy_from_slice(&s[..L]);
        Self(v)
    }

    #[inline(always)]
    fn leaky(mut self) -> Self {
        for v in &mut self.0 {
            if *v < 0.0 {
                *v *= SLOPE;
            }
        }
        self
    }

    #[inline(always)]
    fn store(self, d: &mut [f32]) {
        d[..L].copy_from_slice(&self.0);
    }

    /// `self · a + b`, fused where `FMA`.
    #[inline(always)]
    fn mul_add<const FMA: bool>(mut self, a: f32, b: Self) -> Self {
        for (x, y) in self.0.iter_mut().zip(b.0) {
            *x = if FMA { x.mul_add(a, y) } else { *x * a + y };
        }
        self
    }
}

impl<const L: usize> std::ops::Add for V<L> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        for l in 0..L {
            self.0[l] += o.0[l];
        }
        self
    }
}

impl<const L: usize> std::ops::Sub for V<L> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        for l in 0..L {
            self.0[l] -= o.0[l];
        }
        self
    }
}

impl<const L: usize> std::ops::Mul<V<L>> for f32 {
    type Output = V<L>;
    #[inline(always)]
    fn mul(self, mut v: V<L>) -> V<L> {
        for l in 0..L {
            v.0[l] *= self;
        }
        v
    }
}

/// One tile shape's transforms written out with shared sub-expressions (multiply-adds fused
/// where `FMA`); each equals the product with [`input_matrix`] / [`output_matrix`] (tested).
trait Kernel<const A: usize, const M: usize> {
    /// Bᵀ d for one column of the tile.
    fn input<const L: usize, const FMA: bool>(d: [V<L>; A]) -> [V<L>; A];
    /// Aᵀ p for one column of the tile.
    fn output<const L: usize, const FMA: bool>(p: [V<L>; A]) -> [V<L>; M];
}

/// α = 6, m = 4.
struct F6x4;
/// α = 6, m = 5.
struct F6x5;
/// α = 8, m = 4.
struct F8x4;
/// α = 8, m = 6.
struct F8x6;

#[inline(always)]
fn input6<const L: usize, const FMA: bool>(d: [V<L>; 6]) -> [V<L>; 6] {
    let [d0, d1, d2, d3, d4, d5] = d;
    let (s12, t12) = (d1 + d2, d1 - d2);
    let (s34, t34) = (d3 + d4, d4 - d3);
    let (t42, t31) = (d4 - d2, d3 - d1);
    [
        d0.mul_add::<FMA>(4.0, d2.mul_add::<FMA>(-5.0, d4)),
        s12.mul_add::<FMA>(-4.0, s34),
        t12.mul_add::<FMA>(4.0, t34),
        t31.mul_add::<FMA>(2.0, t42),
        t31.mul_add::<FMA>(-2.0, t42),
        d1.mul_add::<FMA>(4.0, d3.mul_add::<FMA>(-5.0, d5)),
    ]
}

impl Kernel<6, 4> for F6x4 {
    #[inline(always)]
    fn input<const L: usize, const FMA: bool>(d: [V<L>; 6]) -> [V<L>; 6] {
        input6::<L, FMA>(d)
    }

    #[inline(always)]
    fn output<const L: usize, const FMA: bool>(p: [V<L>; 6]) -> [V<L>; 4] {
        let [p0, p1, p2, p3, p4, p5] = p;
        let (s12, t12, s34, t34) = (p1 + p2, p1 - p2, p3 + p4, p3 - p4);
        [
            p0 + s12 + s34,
            t34.mul_add::<FMA>(2.0, t12),
            s34.mul_add::<FMA>(4.0, s12),
            t34.mul_add::<FMA>(8.0, t12 + p5),
        ]
    }
}

impl Kernel<6, 5> for F6x5 {
    #[inline(always)]
    fn input<const L: usize, const FMA: bool>(d: [V<L>; 6]) -> [V<L>; 6] {
        input6::<L, FMA>(d)
    }

    #[inline(always)]
    fn output<const L: usize, const FMA: bool>(p: [V<L>; 6]) -> [V<L>; 5] {
        let [p0, p1, p2, p3, p4, p5] = p;
        let (s12, t12, s34, t34) = (p1 + p2, p1 - p2, p3 + p4, p3 - p4);
        [
            p0 + s12 + s34,
            t34.mul_add::<FMA>(2.0, t12),
            s34.mul_add::<FMA>(4.0, s12),
            t34.mul_add::<FMA>(8.0, t12),
            s34.mul_add::<FMA>(16.0, s12 + p5),
        ]
    }
}

#[inline(always)]
fn input8<const L: usize, const FMA: bool>(d: [V<L>; 8]) -> [V<L>; 8] {
    let [d0, d1, d2, d3, d4, d5, d6, d7] = d;
    let a1 = d3.mul_add::<FMA>(-4.25, d1 + d5);
    let a2 = d4.mul_add::<FMA>(-4.25, d2 + d6);
    let b1 = d1.mul_add::<FMA>(0.5, d3.mul_add::<FMA>(-2.5, d5 + d5));
    let b2 = d2.mul_add::<FMA>(0.25, d4.mul_add::<FMA>(-1.25, d6));
    let c1 = d5.mul_add::<FMA>(0.5, d3.mul_add::<FMA>(-2.5, d1 + d1));
    let c2 = d2.mul_add::<FMA>(4.0, d4.mul_add::<FMA>(-5.0, d6));
    [
        (d2 - d4).mul_add::<FMA>(5.25, d6 - d0),
        a2 + a1,
        a2 - a1,
        b2 + b1,
        b2 - b1,
        c2 + c1,
        c2 - c1,
        (d3 - d5).mul_add::<FMA>(5.25, d7 - d1),
    ]
}

impl Kernel<8, 4> for F8x4 {
    #[inline(always)]
    fn input<const L: usize, const FMA: bool>(d: [V<L>; 8]) -> [V<L>; 8] {
        input8::<L, FMA>(d)
    }

    #[inline(always)]
    fn output<const L: usize, const FMA: bool>(p: [V<L>; 8]) -> [V<L>; 4] {
        let [p0, p1, p2, p3, p4, p5, p6, p7] = p;
        let (s12, t12, s34, t34, s56, t56) = (p1 + p2, p1 - p2, p3 + p4, p3 - p4, p5 + p6, p5 - p6);
        [
            p0 + s12 + s34 + s56,
            t34.mul_add::<FMA>(2.0, t56.mul_add::<FMA>(0.5, t12)),
            s34.mul_add::<FMA>(4.0, s56.mul_add::<FMA>(0.25, s12)),
            t34.mul_add::<FMA>(8.0, t56.mul_add::<FMA>(0.125, t12 + p7)),
        ]
    }
}

impl Kernel<8, 6> for F8x6 {
    #[inline(always)]
    fn input<const L: usize, const FMA: bool>(d: [V<L>; 8]) -> [V<L>; 8] {
        input8::<L, FMA>(d)
    }

    #[inline(always)]
    fn output<const L: usize, const FMA: bool>(p: [V<L>; 8]) -> [V<L>; 6] {
        let [p0, p1, p2, p3, p4, p5, p6, p7] = p;
        let (s12, t12, s34, t34, s56, t56) = (p1 + p2, p1 - p2, p3 + p4, p3 - p4, p5 + p6, p5 - p6);
        [
            p0 + s12 + s34 + s56,
            t34.mul_add::<FMA>(2.0, t56.mul_add::<FMA>(0.5, t12)),
            s34.mul_add::<FMA>(4.0, s56.mul_add::<FMA>(0.25, s12)),
            t34.mul_add::<FMA>(8.0, t56.mul_add::<FMA>(0.125, t12)),
            s34.mul_add::<FMA>(16.0, s56.mul_add::<FMA>(0.0625, s12)),
            t34.mul_add::<FMA>(32.0, t56.mul_add::<FMA>(0.031_25, t12 + p7)),
        ]
    }
}

/// Geometry of one layer's tiling, channel-last throughout.
#[derive(Clone, Copy)]
pub(super) struct Tiling {
    /// Channels on the transformed side (input for [`input_tiles`], output for [`output_tiles`]).
    pub channels: usize,
    /// Tile rows and columns.
    pub tiles: (usize, usize),
}

/// `Bᵀ d B` of every tile of the padded image `img` ([rows][pw][c], tiles m apart) into `v`,
/// laid out [a][tile][b][c] so that position ξ = (a, b) is a GEMM operand with row stride α·c.
#[inline(always)]
fn input_kernel<
    K: Kernel<A, M>,
    const A: usize,
    const M: usize,
    const L: usize,
    const FMA: bool,
>(
    t: Tiling,
    img: &[f32],
    pw: usize,
    v: &mut [f32],
) {
    let c = t.channels;
    let (ty, tx) = t.tiles;
    let n_tiles = ty * tx;
    // Hoisted so the zero fill happens once per layer, not once per tile.
    let mut half = [[V([0.0f32; L]); A]; A];
    let mut d = [V([0.0f32; L]); A];
    for yy in 0..ty {
        for xx in 0..tx {
            let tile = yy * tx + xx;
            let origin = ((yy * M) * pw + xx * M) * c;
            // The tile's α rows, each bounds-checked once.
            let rows: [&[f32]; A] = strided_rows(img, origin, pw * c, A * c);
            for cb in (0..c).step_by(L) {
                for kx in 0..A {
                    for (dk, row) in d.iter_mut().zip(&rows) {
                        *dk = V::load(&row[kx * c + cb..]);
                    }
                    for (a, row) in K::input::<L, FMA>(d).into_iter().enumerate() {
                        half[a][kx] = row;
                    }
                }
                for (a, h) in half.iter().enumerate() {
                    let dst = &mut v[(a * n_tiles + tile) * A * c..][..A * c];
                    for (b, row) in K::input::<L, FMA>(*h).into_iter().enumerate() {
                        row.store(&mut dst[b * c + cb..]);
                    }
                }
            }
        }
    }
}

/// Where the tile outputs go: bias, LeakyReLU and placement in the channel-last output.
pub(super) struct Epilogue<'a> {
    /// Output channels per group; the correlation has `groups · cout` channels.
    pub cout: usize,
    /// Bias per output channel.
    pub bias: &'a [f32],
    /// Size of the correlation output; tile positions beyond it are padding.
    pub valid: (usize, usize),
    /// 1: group 0 at (u, v). 2: four groups, group g at (2u + g/2, 2v + g%2) (output phases).
    pub stride: usize,
    /// Rows and columns cut at the top left (transposed-convolution padding).
    pub crop: usize,
    /// Where the output image goes (its size and its place in the buffer).
    pub out: Padded,
}

/// `Aᵀ P A` of every tile of the GEMM products `prod` ([a][tile][b][c]), with bias and
/// LeakyReLU, written into `out` ([oy][ox][cout]) as `e` places it.
#[inline(always)]
fn output_kernel<
    'e,
    K: Kernel<A, M>,
    const A: usize,
    const M: usize,
    const L: usize,
    const FMA: bool,
>(
    t: Tiling,
    e: &Epilogue<'e>,
    prod: &[f32],
    out: &mut [f32],
) {
    let c = t.channels;
    let (ty, tx) = t.tiles;
    let n_tiles = ty * tx;
    let mut half = [[V([0.0f32; L]); A]; M];
    let mut p = [V([0.0f32; L]); A];
    for tile in 0..n_tiles {
        let (u0, v0) = ((tile / tx) * M, (tile % tx) * M);
        // The tile's products at each of the α rows of positions, each bounds-checked once.
        let rows: [&[f32]; A] = strided_rows(prod, tile * A * c, n_tiles * A * c, A * c);
        for cb in (0..c).step_by(L) {
            let (group, ch) = (cb / e.cout, cb % e.cout);
            let (gy, gx) = if e.stride == 1 {
                (0, 0)
            } else {
                (group / 2, group % 2)
            };
            let bias = V::<L>::load(&e.bias[ch..]);
            for b in 0..A {
                for (pa, row) in p.iter_mut().zip(&rows) {
                    *pa = V::load(&row[b * c + cb..]);
                }
                for (i, row) in K::output::<L, FMA>(p).into_iter().enumerate() {
                    half[i][b] = row;
                }
            }
            for (i, h) in half.iter().enumerate() {
                let u = u0 + i;
                let Some(oy) = (u * e.stride + gy).checked_sub(e.crop) else {
                    continue;
                };
                if u >= e.valid.0 || oy >= e.out.h {
                    continue;
                }
                for (j, row) in K::output::<L, FMA>(*h).into_iter().enumerate() {
                    let v = v0 + j;
                    let Some(ox) = (v * e.stride + gx).checked_sub(e.crop) else {
                        continue;
                    };
                    if v < e.valid.1 && ox < e.out.w {
                        (row + bias)
                            .leaky()
                            .store(&mut out[e.out.at(oy, ox) + ch..]);
                    }
                }
            }
        }
    }
}

/// The tile shapes the decoder uses: (α, m).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Shape {
    /// α = 6, m = 4: F(4×4, 3×3).
    A6M4,
    /// α = 6, m = 5: F(5×5, 2×2).
    A6M5,
    /// α = 8, m = 4: F(4×4, 5×5).
    A8M4,
    /// α = 8, m = 6: F(6×6, 3×3).
    A8M6,
}

impl Shape {
    /// The shape for an r×r filter (2, 3 or 5) and an out_h × out_w output: the one with the
    /// fewest transformed positions (tiles · α²), the smaller α on a tie.
    pub(super) fn choose(r: usize, out_h: usize, out_w: usize) -> Self {
        let fits = |s: &Self| {
            let (alpha, m) = s.dims();
            alpha + 1 - m == r
        };
        let cost = |s: &Self| {
            let (alpha, m) = s.dims();
            (out_h.div_ceil(m) * out_w.div_ceil(m) * alpha * alpha, alpha)
        };
        [Self::A6M4, Self::A6M5, Self::A8M4, Self::A8M6]
            .into_iter()
            .filter(fits)
            .min_by_key(cost)
            .unwrap_or_else(|| panic!("no Winograd tile shape for a {r}×{r} filter"))
    }

    /// (α, m).
    pub(super) fn dims(self) -> (usize, usize) {
        match self {
            Self::A6M4 => (6, 4),
            Self::A6M5 => (6, 5),
            Self::A8M4 => (8, 4),
            Self::A8M6 => (8, 6),
        }
    }
}

/// Channels per vector for `c` channels: 16 where `WIDE` (AVX-512) and they divide evenly,
/// else 8 where they do, else 1.
#[inline(always)]
fn lanes<const WIDE: bool>(c: usize) -> usize {
    if WIDE && c.is_multiple_of(16) {
        16
    } else if c.is_multiple_of(8) {
        8
    } else {
        1
    }
}

/// `kernel::<K, α, m, lanes, FMA>(args)` for the tile shape and lane count given: one arm per
/// shape (and its written-out kernel) and vector width.
macro_rules! by_shape {
    ($kernel:ident, $shape:expr, $lanes:expr, $args:tt) => {
        by_shape!(@arms $kernel, $shape, $lanes, $args,
            [A6M4 F6x4 6 4] [A6M5 F6x5 6 5] [A8M4 F8x4 8 4] [A8M6 F8x6 8 6])
    };
    (@arms $kernel:ident, $shape:expr, $lanes:expr, $args:tt,
        $([$s:ident $k:ident $a:literal $m:literal])*) => {
        match ($shape, $lanes) {
            $(
                (Shape::$s, 16) => $kernel::<$k, $a, $m, 16, FMA> $args,
                (Shape::$s, 8) => $kernel::<$k, $a, $m, 8, FMA> $args,
                (Shape::$s, _) => $kernel::<$k, $a, $m, 1, FMA> $args,
            )*
        }
    };
}

kernel! {
/// Input transform of every tile (see [`input_kernel`]); channels in vectors of [`lanes`].
pub(super) fn input_tiles(shape: Shape, t: Tiling, img: &[f32], pw: usize, v: &mut [f32]) {
    by_shape!(input_kernel, shape, lanes::<WIDE>(t.channels), (t, img, pw, v))
}
}

kernel! {
/// Output transform of every tile with bias and activation (see [`output_kernel`]).
pub(super) fn output_tiles(
    shape: Shape,
    t: Tiling,
    e: &Epilogue<'_>,
    prod: &[f32],
    out: &mut [f32],
) {
    by_shape!(output_kernel, shape, lanes::<WIDE>(e.cout), (t, e, prod, out))
}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bᵀ for α×α tiles (A = α).
    const fn input_matrix<const A: usize>() -> [[f32; A]; A] {
        let mut bt = [[0.0f32; A]; A];
        let mut a = 0;
        while a < A {
            let mut c = [0.0f64; A];
            c[0] = 1.0;
            let mut deg = 0;
            let mut l = 0;
            while l < A - 1 {
                if l != a {
                    let mut i = deg + 1;
                    while i > 0 {
                        c[i] = c[i - 1] - POINTS[l] * c[i];
                        i -= 1;
                    }
                    c[0] = -POINTS[l] * c[0];
                    deg += 1;
                }
                l += 1;
            }
            let mut k = 0;
            while k < A {
                bt[a][k] = c[k] as f32;
                k += 1;
            }
            a += 1;
        }
        bt
    }

    /// Aᵀ for α×α tiles and m×m outputs (A = α, M = m).
    const fn output_matrix<const A: usize, const M: usize>() -> [[f32; A]; M] {
        let mut at = [[0.0f32; A]; M];
        let mut a = 0;
        while a < A - 1 {
            let mut pow = 1.0f64;
            let mut i = 0;
            while i < M {
                at[i][a] = pow as f32;
                pow *= POINTS[a];
                i += 1;
            }
            a += 1;
        }
        at[M - 1][A - 1] = 1.0;
        at
    }

    #[test]
    fn input_transform_for_six_is_lavins_integer_matrix() {
        let lavin = [
            [4.0, 0.0, -5.0, 0.0, 1.0, 0.0],
            [0.0, -4.0, -4.0, 1.0, 1.0, 0.0],
            [0.0, 4.0, -4.0, -1.0, 1.0, 0.0],
            [0.0, -2.0, -1.0, 2.0, 1.0, 0.0],
            [0.0, 2.0, -1.0, -2.0, 1.0, 0.0],
            [0.0, 4.0, 0.0, -5.0, 0.0, 1.0],
        ];
        assert_eq!(input_matrix::<6>(), lavin);
    }

    /// One 1-D tile: Aᵀ[(G g) ⊙ (Bᵀ d)] equals the direct correlation.
    fn check<const A: usize, const M: usize>() {
        let r = A + 1 - M;
        let d: Vec<f64> = (0..A).map(|i| 0.3 + (i as f64 * 1.7).sin()).collect();
        let g: Vec<f64> = (0..r).map(|k| 0.5 - 0.37 * k as f64).collect();
        let gg: Vec<f64> = filter_matrix(A, r)
            .iter()
            .map(|row| row.iter().zip(&g).map(|(a, b)| a * b).sum())
            .collect();
        let bd: Vec<f64> = input_matrix::<A>()
            .iter()
            .map(|row| row.iter().zip(&d).map(|(a, b)| f64::from(*a) * b).sum())
            .collect();
        for (i, row) in output_matrix::<A, M>().iter().enumerate() {
            let y: f64 = (0..A).map(|j| f64::from(row[j]) * gg[j] * bd[j]).sum();
            let direct: f64 = (0..r).map(|k| g[k] * d[i + k]).sum();
            assert!(
                (y - direct).abs() < 1e-9,
                "α {A} m {M} output {i}: {y} vs {direct}"
            );
        }
    }

    /// A kernel's written-out transforms equal the products with the derived matrices.
    fn kernel_matches<K: Kernel<A, M>, const A: usize, const M: usize>() {
        let d: [V<1>; A] = std::array::from_fn(|i| V([0.7 - (i as f32 * 2.3).cos()]));
        let bt = input_matrix::<A>();
        let inputs = [K::input::<1, false>(d), K::input::<1, true>(d)];
        let outputs = [K::output::<1, false>(d), K::output::<1, true>(d)];
        for (fused, (input, output)) in inputs.into_iter().zip(outputs).enumerate() {
            for (row, got) in bt.iter().zip(input) {
                let want: f32 = row.iter().zip(&d).map(|(c, v)| c * v.0[0]).sum();
                assert!(
                    (got.0[0] - want).abs() < 1e-5,
                    "α {A} input (fused {fused}): {} vs {want}",
                    got.0[0]
                );
            }
            for (row, got) in output_matrix::<A, M>().iter().zip(output) {
                let want: f32 = row.iter().zip(&d).map(|(c, v)| c * v.0[0]).sum();
                assert!(
                    (got.0[0] - want).abs() < 1e-5,
                    "α {A} m {M} output (fused {fused}): {} vs {want}",
                    got.0[0]
                );
            }
        }
    }

    #[test]
    fn tile_shape_minimises_transformed_positions() {
        assert_eq!(Shape::choose(3, 36, 36), Shape::A8M6);
        assert_eq!(Shape::choose(3, 32, 32), Shape::A6M4);
        assert_eq!(Shape::choose(5, 32, 32), Shape::A8M4);
        assert_eq!(Shape::choose(2, 19, 19), Shape::A6M5);
    }

    #[test]
    fn written_out_kernels_equal_the_derived_matrices() {
        kernel_matches::<F6x4, 6, 4>();
        kernel_matches::<F6x5, 6, 5>();
        kernel_matches::<F8x4, 8, 4>();
        kernel_matches::<F8x6, 8, 6>();
    }

    #[test]
    fn one_dimensional_tiles_equal_direct_correlation() {
        check::<6, 4>();
        check::<6, 5>();
        check::<6, 6>();
        check::<6, 1>();
        check::<8, 4>();
        check::<8, 6>();
        check::<8, 2>();
    }
}
