//! The decoder layers, channel-last ([h][w][c]): stride-1 convolutions by Winograd tiles (or,
//! with fewer than eight output channels, directly) and stride-2 transposed convolutions as four
//! phase-stacked 2×2 correlations, each with its BatchNorm folded in and LeakyReLU applied.
//!
//! Each layer reads its input already zero-padded the way it needs ([`Padded`]) and writes its
//! output straight into the next layer's padded input, so no layer copies its input.

use burn::module::Param;
use burn::tensor::Tensor;

use super::direct::{Direct, direct};
use super::isa::Isa;
use super::linalg::{Mat, matmul_small};
use super::winograd::{Epilogue, Shape, Tiling, input_tiles, output_tiles, transform_filters};
use super::{param, values};
use crate::model::{ConvBlock, UpBlock};

/// Per-worker buffers reused across layers and samples.
#[derive(Default)]
pub(super) struct Scratch {
    v: Vec<f32>,
    prod: Vec<f32>,
}

/// A channel-last image as a layer reads or writes it: `h` × `w` × `c` values at row and
/// column `pad` of a `rows` × `cols` buffer whose other entries are zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Padded {
    /// Image rows.
    pub h: usize,
    /// Image columns.
    pub w: usize,
    /// Channels.
    pub c: usize,
    /// Zero rows and columns before the image.
    pub pad: usize,
    /// Buffer rows (image, padding and whatever the tiling reads beyond).
    pub rows: usize,
    /// Buffer columns.
    pub cols: usize,
}

impl Padded {
    /// An unpadded `h` × `w` × `c` image.
    pub(super) fn dense(h: usize, w: usize, c: usize) -> Self {
        Self {
            h,
            w,
            c,
            pad: 0,
            rows: h,
            cols: w,
        }
    }

    /// Values in the buffer.
    pub(super) fn len(&self) -> usize {
        self.rows * self.cols * self.c
    }

    /// Index of channel 0 of image pixel (y, x).
    pub(super) fn at(&self, y: usize, x: usize) -> usize {
        ((y + self.pad) * self.cols + x + self.pad) * self.c
    }
}

/// The first `n` elements of `buf`, grown (never shrunk) so that layers of different sizes do not
/// zero-fill it again.
fn grow(buf: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if buf.len() < n {
        buf.resize(n, 0.0);
    }
    &mut buf[..n]
}

/// BatchNorm (running statistics) as a per-channel scale and shift.
fn bn_fold(b: &burn::nn::BatchNorm) -> (Vec<f32>, Vec<f32>) {
    let (g, beta) = (param(&b.gamma), param(&b.beta));
    let (mean, var) = (
        values(b.running_mean.value()),
        values(b.running_var.value()),
    );
    let eps = b.epsilon as f32;
    let scale: Vec<f32> = g
        .iter()
        .zip(&var)
        .map(|(g, v)| g / (v + eps).sqrt())
        .collect();
    let shift = beta
        .iter()
        .zip(&mean)
        .zip(&scale)
        .map(|((b, m), s)| b - m * s)
        .collect();
    (scale, shift)
}

/// The convolution bias after a folded BatchNorm: b·scale + shift.
fn fold_bias(bias: Option<&Param<Tensor<1>>>, scale: &[f32], shift: &[f32]) -> Vec<f32> {
    let bias = bias.map(param).unwrap_or_else(|| vec![0.0; scale.len()]);
    bias.iter()
        .zip(scale)
        .zip(shift)
        .map(|((b, s), t)| b * s + t)
        .collect()
}

/// Output size of an r×r correlation of an `h` × `w` image zero-padded by `pad`.
fn correlated(h: usize, w: usize, r: usize, pad: usize) -> (usize, usize) {
    (h + 2 * pad + 1 - r, w + 2 * pad + 1 - r)
}

/// A stride-1 multi-channel correlation by Winograd tiles, before bias and activation.
struct Tiled {
    /// Transformed filters `U[ξ][ci][co]` for the α² tile positions ξ.
    u: Vec<f32>,
    cin: usize,
    cout: usize,
    r: usize,
    pad: usize,
    shape: Shape,
}

impl Tiled {
    /// From filters [cout][cin][r][r] and zero padding `pad`, tiled for an `out` × `out` output.
    fn new(w: &[f32], cin: usize, cout: usize, r: usize, pad: usize, out: usize) -> Self {
        let shape = Shape::choose(r, out, out);
        let (alpha, _) = shape.dims();
        let mut u = vec![0.0f32; alpha * alpha * cin * cout];
        for (f, tg) in transform_filters(alpha, r, w).into_iter().enumerate() {
            let (co, ci) = (f / cin, f % cin);
            for (xi, v) in tg.into_iter().enumerate() {
                u[(xi * cin + ci) * cout + co] = v as f32;
            }
        }
        Self {
            u,
            cin,
            cout,
            r,
            pad,
            shape,
        }
    }

    fn out_dims(&self, h: usize, w: usize) -> (usize, usize) {
        correlated(h, w, self.r, self.pad)
    }

    /// The padded input the tiles read for an `h` × `w` image.
    fn input(&self, h: usize, w: usize) -> Padded {
        let (alpha, m) = self.shape.dims();
        let (ho, wo) = self.out_dims(h, w);
        Padded {
            h,
            w,
            c: self.cin,
            pad: self.pad,
            rows: ho.div_ceil(m) * m + alpha - m,
            cols: wo.div_ceil(m) * m + alpha - m,
        }
    }

    /// Correlates the padded input `x` (laid out as `xin`) and writes `e`'s output into `y`.
    fn run(
        &self,
        isa: Isa,
        x: &[f32],
        xin: Padded,
        s: &mut Scratch,
        e: &Epilogue<'_>,
        y: &mut [f32],
    ) {
        let (alpha, m) = self.shape.dims();
        let (cin, cout) = (self.cin, self.cout);
        let (ho, wo) = self.out_dims(xin.h, xin.w);
        let tiles = (ho.div_ceil(m), wo.div_ceil(m));
        let n = tiles.0 * tiles.1;
        let v = grow(&mut s.v, alpha * alpha * n * cin);
        let input = Tiling {
            channels: cin,
            tiles,
        };
        input_tiles(isa, self.shape, input, &x[..xin.len()], xin.cols, v);
        let prod = grow(&mut s.prod, alpha * alpha * n * cout);
        for a in 0..alpha {
            for b in 0..alpha {
                let xi = a * alpha + b;
                matmul_small(
                    isa,
                    &mut prod[(a * n * alpha + b) * cout..],
                    alpha * cout,
                    Mat::strided(&v[(a * n * alpha + b) * cin..], n, cin, alpha * cin),
                    Mat::strided(&self.u[xi * cin * cout..][..cin * cout], cin, cout, cout),
                );
            }
        }
        let output = Tiling {
            channels: cout,
            tiles,
        };
        output_tiles(isa, self.shape, output, e, prod, y);
    }
}

/// How a layer correlates its input.
enum Correlation {
    Tiled(Tiled),
    Direct(Direct),
}

impl Correlation {
    fn out_dims(&self, h: usize, w: usize) -> (usize, usize) {
        match self {
            Self::Tiled(t) => t.out_dims(h, w),
            Self::Direct(d) => correlated(h, w, d.r(), d.pad()),
        }
    }
}

/// One decoder layer, channel-last ([h][w][cin] → [ho][wo][cout]): a correlation, then bias
/// (folded BatchNorm) and LeakyReLU, placed by the epilogue.
///
/// Conv2d (stride 1, square kernel) is the correlation itself: by Winograd tiles, or directly
/// where there are fewer than eight output channels. ConvTranspose2d (k4, stride 2):
/// output phase (ey, ex), the parity of (oy + pad, ox + pad), is a 2×2 correlation of the input
/// padded by one with the taps (ey + 2 − 2dy, ex + 2 − 2dx); the four phases are stacked as
/// output channels of one correlation and interleaved by the epilogue.
pub(super) struct Layer {
    corr: Correlation,
    b: Vec<f32>,
    cout: usize,
    /// 1: convolution; 2: transposed convolution (phases).
    stride: usize,
    /// Transposed-convolution padding, cut at the top left.
    crop: usize,
}

impl Layer {
    /// A convolution from weights [cout][cin][r][r] (BatchNorm already folded) and bias [cout],
    /// tiled for `size` × `size` inputs where it has eight output channels or more.
    fn conv(
        w: &[f32],
        b: Vec<f32>,
        cin: usize,
        cout: usize,
        r: usize,
        pad: usize,
        size: usize,
    ) -> Self {
        if cout < 8 {
            Self::with(
                Correlation::Direct(Direct::new(w, cin, cout, r, pad)),
                b,
                cout,
            )
        } else {
            Self::conv_tiled(w, b, cin, cout, r, pad, size)
        }
    }

    /// A convolution by Winograd tiles whatever its channels.
    fn conv_tiled(
        w: &[f32],
        b: Vec<f32>,
        cin: usize,
        cout: usize,
        r: usize,
        pad: usize,
        size: usize,
    ) -> Self {
        let tiled = Tiled::new(w, cin, cout, r, pad, size + 2 * pad + 1 - r);
        Self::with(Correlation::Tiled(tiled), b, cout)
    }

    fn with(corr: Correlation, b: Vec<f32>, cout: usize) -> Self {
        Self {
            corr,
            b,
            cout,
            stride: 1,
            crop: 0,
        }
    }

    /// A transposed convolution (k4, stride 2) from weights [cin][cout][4][4] (BatchNorm already
    /// folded) and bias [cout], tiled for `size` × `size` inputs.
    fn transposed(
        w: &[f32],
        b: Vec<f32>,
        cin: usize,
        cout: usize,
        pad: usize,
        size: usize,
    ) -> Self {
        let mut stacked = vec![0.0f32; 4 * cout * cin * 4];
        for phase in 0..4 {
            let (ey, ex) = (phase / 2, phase % 2);
            for co in 0..cout {
                for ci in 0..cin {
                    for dy in 0..2 {
                        for dx in 0..2 {
                            let (ky, kx) = (ey + 2 * (1 - dy), ex + 2 * (1 - dx));
                            stacked[(((phase * cout + co) * cin + ci) * 2 + dy) * 2 + dx] =
                                w[((ci * cout + co) * 4 + ky) * 4 + kx];
                        }
                    }
                }
            }
        }
        Self {
            corr: Correlation::Tiled(Tiled::new(&stacked, cin, 4 * cout, 2, 1, size + 1)),
            b,
            cout,
            stride: 2,
            crop: pad,
        }
    }

    /// Reads a burn convolution block and folds its BatchNorm, tiled for `size` × `size` inputs.
    pub(super) fn from_conv(c: &ConvBlock, size: usize) -> Self {
        let [cout, cin, k, _] = c.conv.weight.val().dims();
        let pad = match c.conv.padding {
            burn::nn::PaddingConfig2d::Explicit(p, ..) => p,
            _ => 0,
        };
        let (scale, shift) = bn_fold(&c.norm);
        let mut w = param(&c.conv.weight);
        for (co, row) in w.chunks_exact_mut(cin * k * k).enumerate() {
            row.iter_mut().for_each(|v| *v *= scale[co]);
        }
        let b = fold_bias(c.conv.bias.as_ref(), &scale, &shift);
        Self::conv(&w, b, cin, cout, k, pad, size)
    }

    /// Reads a burn transposed-convolution block and folds its BatchNorm, tiled for `size` ×
    /// `size` inputs.
    pub(super) fn from_up(u: &UpBlock, size: usize) -> Self {
        let [cin, cout, k, _] = u.conv.weight.val().dims();
        debug_assert_eq!(k, 4);
        let (scale, shift) = bn_fold(&u.norm);
        let mut w = param(&u.conv.weight);
        for row in w.chunks_exact_mut(cout * 16) {
            for (co, taps) in row.chunks_exact_mut(16).enumerate() {
                taps.iter_mut().for_each(|v| *v *= scale[co]);
            }
        }
        let b = fold_bias(u.conv.bias.as_ref(), &scale, &shift);
        Self::transposed(&w, b, cin, cout, u.conv.padding[0], size)
    }

    fn out_dims(&self, h: usize, w: usize) -> (usize, usize) {
        let (qh, qw) = self.corr.out_dims(h, w);
        (
            self.stride * qh - 2 * self.crop,
            self.stride * qw - 2 * self.crop,
        )
    }

    /// Output side for a `size` × `size` input.
    pub(super) fn out_size(&self, size: usize) -> usize {
        self.out_dims(size, size).0
    }

    /// What this layer is and how it runs (e.g. `conv 32→16 5×5, Winograd F(4×4, 5×5)`), and
    /// the multiply-add FLOP it executes for an `h` × `w` input (products only for the tiled
    /// ones; their transforms come on top).
    pub(super) fn stage(&self, h: usize, w: usize) -> (String, f64) {
        let what = if self.stride == 2 {
            format!("convT {}→{} 4×4/2", self.cin(), self.cout)
        } else {
            let r = match &self.corr {
                Correlation::Tiled(t) => t.r,
                Correlation::Direct(d) => d.r(),
            };
            format!("conv {}→{} {r}×{r}", self.cin(), self.cout)
        };
        let (qh, qw) = self.corr.out_dims(h, w);
        match &self.corr {
            Correlation::Tiled(t) => {
                let (alpha, m) = t.shape.dims();
                let tiles = qh.div_ceil(m) * qw.div_ceil(m);
                let flop = 2.0 * (tiles * alpha * alpha * t.cin * t.cout) as f64;
                (
                    format!("{what}, Winograd F({m}×{m}, {r}×{r})", r = t.r),
                    flop,
                )
            }
            Correlation::Direct(d) => {
                let flop = 2.0 * (qh * qw * d.r() * d.r() * d.cin() * self.cout) as f64;
                (format!("{what}, direct"), flop)
            }
        }
    }

    fn cin(&self) -> usize {
        match &self.corr {
            Correlation::Tiled(t) => t.cin,
            Correlation::Direct(d) => d.cin(),
        }
    }

    /// How this layer reads an `h` × `w` input.
    pub(super) fn input(&self, h: usize, w: usize) -> Padded {
        match &self.corr {
            Correlation::Tiled(t) => t.input(h, w),
            Correlation::Direct(d) => d.input(h, w),
        }
    }

    /// `x` (laid out as `xin`, which must be [`Self::input`]) → `y`, laid out as `yout`: its
    /// image must be this layer's output, and only the image is written (every value of it, so
    /// stale values do not survive and the zeros around it stay).
    pub(super) fn run(
        &self,
        isa: Isa,
        x: &[f32],
        xin: Padded,
        s: &mut Scratch,
        y: &mut [f32],
        yout: Padded,
    ) {
        debug_assert_eq!(xin, self.input(xin.h, xin.w));
        debug_assert_eq!((yout.h, yout.w, yout.c), {
            let (ho, wo) = self.out_dims(xin.h, xin.w);
            (ho, wo, self.cout)
        });
        let y = &mut y[..yout.len()];
        match &self.corr {
            Correlation::Tiled(t) => {
                let e = Epilogue {
                    cout: self.cout,
                    bias: &self.b,
                    valid: t.out_dims(xin.h, xin.w),
                    stride: self.stride,
                    crop: self.crop,
                    out: yout,
                };
                t.run(isa, x, xin, s, &e, y);
            }
            Correlation::Direct(d) => {
                direct(isa, &x[..xin.len()], xin, d, &self.b, y, yout);
            }
        }
    }

    /// The unpadded x [h][w][cin] laid out as this layer reads it.
    #[cfg(test)]
    fn padded_input(&self, x: &[f32], (h, w): (usize, usize)) -> (Padded, Vec<f32>) {
        let xin = self.input(h, w);
        let mut padded = vec![0.0f32; xin.len()];
        let c = xin.c;
        for iy in 0..h {
            padded[xin.at(iy, 0)..][..w * c].copy_from_slice(&x[iy * w * c..][..w * c]);
        }
        (xin, padded)
    }

    /// x [h][w][cin] → y [ho][wo][cout], both unpadded; returns (ho, wo).
    #[cfg(test)]
    fn forward(
        &self,
        isa: Isa,
        x: &[f32],
        (h, w): (usize, usize),
        s: &mut Scratch,
        y: &mut Vec<f32>,
    ) -> (usize, usize) {
        let (xin, padded) = self.padded_input(x, (h, w));
        let (ho, wo) = self.out_dims(h, w);
        let yout = Padded::dense(ho, wo, self.cout);
        if y.len() < yout.len() {
            y.resize(yout.len(), 0.0);
        }
        self.run(isa, &padded, xin, s, y, yout);
        (ho, wo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaky(v: f32) -> f32 {
        if v < 0.0 { v * 0.01 } else { v }
    }

    /// Deterministic pseudo-random values in [-1, 1).
    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(12_345);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// Both ways of computing a convolution (Winograd tiles and the direct kernel, which
    /// `Layer::conv` picks below eight output channels) equal the definition.
    #[test]
    fn winograd_and_direct_conv_equal_the_definition() {
        type Build = fn(&[f32], Vec<f32>, usize, usize, usize, usize, usize) -> Layer;
        let builds: [(&str, Build); 2] = [("chosen", Layer::conv), ("tiled", Layer::conv_tiled)];
        for isa in Isa::available() {
            for ((cin, cout, r, pad, h, w), (way, build)) in [
                (3, 4, 3, 1, 18, 18),
                (5, 2, 5, 0, 36, 36),
                (2, 3, 3, 0, 7, 9),
                (4, 1, 5, 2, 5, 6),
                (16, 8, 3, 1, 12, 12),
                (8, 1, 3, 0, 32, 32),
                (8, 3, 3, 1, 11, 13),
                // Channel counts that AVX-512 runs sixteen to a vector.
                (16, 16, 3, 1, 18, 18),
                (32, 16, 5, 0, 12, 12),
                (32, 16, 3, 1, 12, 12),
                (16, 32, 3, 1, 8, 10),
            ]
            .into_iter()
            .flat_map(|case| builds.map(|b| (case, b)))
            {
                // Wide layers get smaller weights, so that their sums (and f32 rounding) stay
                // the size of the narrow layers'.
                let scale = if cin >= 16 { 0.25 } else { 1.0 };
                let wt: Vec<f32> = values(cout * cin * r * r, 1)
                    .iter()
                    .map(|v| v * scale)
                    .collect();
                let b = values(cout, 2);
                let x = values(cin * h * w, 3);
                let conv = build(&wt, b.clone(), cin, cout, r, pad, h);
                // Stale values must not survive: every output is written.
                let mut y = vec![f32::NAN; 40_000];
                let (ho, wo) = conv.forward(isa, &x, (h, w), &mut Scratch::default(), &mut y);
                assert_eq!((ho, wo), (h + 2 * pad + 1 - r, w + 2 * pad + 1 - r));
                {
                    for co in 0..cout {
                        for oy in 0..ho {
                            for ox in 0..wo {
                                let mut acc = b[co];
                                for ci in 0..cin {
                                    for ky in 0..r {
                                        for kx in 0..r {
                                            let (iy, ix) = (oy + ky, ox + kx);
                                            if iy >= pad
                                                && ix >= pad
                                                && iy - pad < h
                                                && ix - pad < w
                                            {
                                                acc += wt[((co * cin + ci) * r + ky) * r + kx]
                                                    * x[((iy - pad) * w + ix - pad) * cin + ci];
                                            }
                                        }
                                    }
                                }
                                let got = y[(oy * wo + ox) * cout + co];
                                assert!(
                                    (got - leaky(acc)).abs() < 1e-4,
                                    "{isa:?} {way} r {r} ({co},{oy},{ox}): {got} vs {}",
                                    leaky(acc)
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// A layer writing into a padded buffer (the next layer's input) writes its image there,
    /// exactly as into a dense one, and leaves every other value untouched.
    #[test]
    fn layers_write_their_image_into_a_padded_buffer_and_nothing_else() {
        let isa = Isa::detect();
        let tiled = Layer::conv_tiled(&values(16 * 8 * 9, 7), values(16, 8), 8, 16, 3, 1, 12);
        let direct = Layer::conv(&values(3 * 8 * 9, 9), values(3, 10), 8, 3, 3, 1, 12);
        let up = Layer::transposed(&values(8 * 8 * 16, 11), values(8, 12), 8, 8, 1, 12);
        for layer in [tiled, direct, up] {
            let x = values(8 * 12 * 12, 13);
            let mut dense = Vec::new();
            let mut s = Scratch::default();
            let (ho, wo) = layer.forward(isa, &x, (12, 12), &mut s, &mut dense);
            let c = dense.len() / (ho * wo);
            let yout = Padded {
                h: ho,
                w: wo,
                c,
                pad: 2,
                rows: ho + 5,
                cols: wo + 3,
            };
            let mut y = vec![0.5f32; yout.len()];
            let (xin, padded) = layer.padded_input(&x, (12, 12));
            layer.run(isa, &padded, xin, &mut s, &mut y, yout);
            for row in 0..yout.rows {
                for col in 0..yout.cols {
                    let inside = (2..2 + ho).contains(&row) && (2..2 + wo).contains(&col);
                    for ch in 0..c {
                        let got = y[(row * yout.cols + col) * c + ch];
                        let want = if inside {
                            dense[((row - 2) * wo + col - 2) * c + ch]
                        } else {
                            0.5
                        };
                        assert_eq!(got.to_bits(), want.to_bits(), "({row},{col},{ch})");
                    }
                }
            }
        }
    }

    #[test]
    fn phase_transposed_conv_equals_scatter_definition() {
        for isa in Isa::available() {
            for (cin, cout, pad, h, w) in [
                (2, 3, 0, 8, 8),
                (3, 2, 1, 5, 7),
                (8, 8, 1, 6, 6),
                (16, 16, 1, 5, 5),
            ] {
                let wt = values(cin * cout * 16, 4);
                let b = values(cout, 5);
                let x = values(cin * h * w, 6);
                let up = Layer::transposed(&wt, b.clone(), cin, cout, pad, h);
                // Stale values must not survive: every output is written.
                let mut y = vec![f32::NAN; 40_000];
                let (ho, wo) = up.forward(isa, &x, (h, w), &mut Scratch::default(), &mut y);
                assert_eq!(
                    (ho, wo),
                    ((h - 1) * 2 + 4 - 2 * pad, (w - 1) * 2 + 4 - 2 * pad)
                );
                {
                    let mut want = vec![0.0f32; cout * ho * wo];
                    for ci in 0..cin {
                        for co in 0..cout {
                            for iy in 0..h {
                                for ix in 0..w {
                                    for ky in 0..4 {
                                        for kx in 0..4 {
                                            let (qy, qx) = (2 * iy + ky, 2 * ix + kx);
                                            if qy >= pad
                                                && qx >= pad
                                                && qy - pad < ho
                                                && qx - pad < wo
                                            {
                                                want[((qy - pad) * wo + qx - pad) * cout + co] += x
                                                    [(iy * w + ix) * cin + ci]
                                                    * wt[((ci * cout + co) * 4 + ky) * 4 + kx];
                                            }
                                        }
                                    }
                                }
                            }
                        }
                    }
                    for (i, (got, acc)) in y.iter().zip(&want).enumerate() {
                        let expect = leaky(acc + b[i % cout]);
                        assert!(
                            (got - expect).abs() < 1e-4,
                            "{isa:?} {i}: {got} vs {expect}"
                        );
                    }
                }
            }
        }
    }
}
