//! Fast CPU inference of the same Snapshot network, for the closed loop and benchmarks.
//!
//! The burn model ([`crate::Snapshot`]) is the reference; this path reads its weights, folds each
//! BatchNorm into the preceding convolution, and runs the decoder as im2col + GEMM (the `gemm`
//! crate, which burn's flex backend also uses, with runtime SIMD dispatch) on per-sample buffers,
//! skipping the tensor graph's layout conversions. Parity with burn is tested to 1e-4 on the
//! golden cases. Samples are independent, so batches run in parallel on the rayon pool.

use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::Tensor;
use rayon::prelude::*;

use crate::error::PredictorError;
use crate::model::{
    ConvBlock, MAP_COLS, MAP_ROWS, OUT_STEPS, SOCIAL_COLS, SOCIAL_ROWS, Snapshot, SnapshotInput,
    SnapshotOutput, UpBlock,
};

const EMBED: usize = 64;
const HEADS: usize = 8;
const HEAD_DIM: usize = EMBED / HEADS;
const SLOPE: f32 = 0.01;
const EPS: f32 = 1e-5;

/// A row-major matrix view with explicit strides.
#[derive(Clone, Copy)]
struct Mat<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> Mat<'a> {
    fn rm(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    fn fits(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.rs + (self.cols - 1) * self.cs < self.data.len()
    }
}

/// `c[m×n]` (row-major) = a · b, or += when `accumulate`.
fn matmul(c: &mut [f32], a: Mat<'_>, b: Mat<'_>, accumulate: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert!(
        b.rows == k && a.fits() && b.fits() && c.len() >= m * n,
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
            n as isize,
            accumulate,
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

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

fn param<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    values(p.val())
}

/// Linear layer: weight [in, out] row-major, bias [out].
struct Lin {
    w: Vec<f32>,
    b: Vec<f32>,
    d_in: usize,
    d_out: usize,
}

impl Lin {
    fn from(l: &Linear) -> Self {
        let [d_in, d_out] = l.weight.val().dims();
        Self {
            w: param(&l.weight),
            b: l.bias
                .as_ref()
                .map(param)
                .unwrap_or_else(|| vec![0.0; d_out]),
            d_in,
            d_out,
        }
    }

    /// y[rows × out] = x[rows × in] · W + b.
    fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = vec![0.0; rows * self.d_out];
        matmul(
            &mut y,
            Mat::rm(x, rows, self.d_in),
            Mat::rm(&self.w, self.d_in, self.d_out),
            false,
        );
        for r in y.chunks_exact_mut(self.d_out) {
            for (v, b) in r.iter_mut().zip(&self.b) {
                *v += b;
            }
        }
        y
    }
}

struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

impl Norm {
    fn from(l: &burn::nn::LayerNorm) -> Self {
        Self {
            gamma: param(&l.gamma),
            beta: l
                .beta
                .as_ref()
                .map(param)
                .unwrap_or_else(|| vec![0.0; EMBED]),
        }
    }

    fn apply(&self, x: &mut [f32]) {
        for r in x.chunks_exact_mut(EMBED) {
            let mean = r.iter().sum::<f32>() / EMBED as f32;
            let var = r.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / EMBED as f32;
            let inv = 1.0 / (var + EPS).sqrt();
            for ((v, g), b) in r.iter_mut().zip(&self.gamma).zip(&self.beta) {
                *v = (*v - mean) * inv * g + b;
            }
        }
    }
}

fn leaky(x: &mut [f32]) {
    for v in x {
        if *v < 0.0 {
            *v *= SLOPE;
        }
    }
}

struct Block {
    q: Lin,
    k: Lin,
    v: Lin,
    o: Lin,
    ln1: Norm,
    ff0: Lin,
    ff2: Lin,
    ln2: Norm,
}

impl Block {
    fn from(b: &crate::model::TransformerBlock) -> Self {
        let m = &b.multihead_attention;
        Self {
            q: Lin::from(&m.query),
            k: Lin::from(&m.key),
            v: Lin::from(&m.value),
            o: Lin::from(&m.output),
            ln1: Norm::from(&b.layer_norm_1),
            ff0: Lin::from(&b.feed_forward_0),
            ff2: Lin::from(&b.feed_forward_2),
            ln2: Norm::from(&b.layer_norm_2),
        }
    }

    /// One sample: `query` [lq × 64], `kv` [lk × 64], `ignore[j]` masks key j.
    fn forward(
        &self,
        query: &[f32],
        lq: usize,
        kv: &[f32],
        lk: usize,
        ignore: &[bool],
    ) -> Vec<f32> {
        let q = self.q.forward(query, lq);
        let k = self.k.forward(kv, lk);
        let v = self.v.forward(kv, lk);
        let mut ctx = vec![0.0f32; lq * EMBED];
        let scale = 1.0 / (HEAD_DIM as f32).sqrt();
        let mut scores = vec![0.0f32; lk];
        for h in 0..HEADS {
            let off = h * HEAD_DIM;
            for i in 0..lq {
                let qi = &q[i * EMBED + off..i * EMBED + off + HEAD_DIM];
                let mut max = f32::NEG_INFINITY;
                for j in 0..lk {
                    scores[j] = if ignore[j] {
                        f32::NEG_INFINITY
                    } else {
                        let kj = &k[j * EMBED + off..j * EMBED + off + HEAD_DIM];
                        qi.iter().zip(kj).map(|(a, b)| a * b).sum::<f32>() * scale
                    };
                    max = max.max(scores[j]);
                }
                let mut sum = 0.0;
                for s in scores.iter_mut() {
                    *s = (*s - max).exp();
                    sum += *s;
                }
                let out = &mut ctx[i * EMBED + off..i * EMBED + off + HEAD_DIM];
                for (j, s) in scores.iter().enumerate() {
                    let w = s / sum;
                    if w != 0.0 {
                        for (o, vv) in out
                            .iter_mut()
                            .zip(&v[j * EMBED + off..j * EMBED + off + HEAD_DIM])
                        {
                            *o += w * vv;
                        }
                    }
                }
            }
        }
        let attn = self.o.forward(&ctx, lq);
        let mut x: Vec<f32> = query.iter().zip(&attn).map(|(a, b)| a + b).collect();
        self.ln1.apply(&mut x);
        let mut h = self.ff0.forward(&x, lq);
        leaky(&mut h);
        let ff = self.ff2.forward(&h, lq);
        let mut y: Vec<f32> = x.iter().zip(&ff).map(|(a, b)| a + b).collect();
        self.ln2.apply(&mut y);
        y
    }
}

struct Enc {
    pre: Lin,
    ln: Norm,
    block: Block,
    post: Lin,
}

impl Enc {
    fn from(e: &crate::model::Encoder) -> Self {
        Self {
            pre: Lin::from(&e.pre_transform),
            ln: Norm::from(&e.layer_norm),
            block: Block::from(&e.attention),
            post: Lin::from(&e.post_transform),
        }
    }

    fn embed(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = self.pre.forward(x, rows);
        leaky(&mut y);
        self.ln.apply(&mut y);
        y
    }

    fn post(&self, mut x: Vec<f32>, rows: usize) -> Vec<f32> {
        leaky(&mut x);
        self.post.forward(&x, rows)
    }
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

/// Conv2d (stride 1) + folded BatchNorm + LeakyReLU; weight [out, in·k·k].
struct Conv {
    w: Vec<f32>,
    b: Vec<f32>,
    cin: usize,
    cout: usize,
    k: usize,
    pad: usize,
}

impl Conv {
    fn from(c: &ConvBlock) -> Self {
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
        Self {
            w,
            b,
            cin,
            cout,
            k,
            pad,
        }
    }

    /// x [cin × h × w] → [cout × ho × wo].
    fn forward(
        &self,
        x: &[f32],
        h: usize,
        w: usize,
        cols: &mut Vec<f32>,
    ) -> (Vec<f32>, usize, usize) {
        let (k, p) = (self.k, self.pad);
        let (ho, wo) = (h + 2 * p - k + 1, w + 2 * p - k + 1);
        cols.clear();
        cols.resize(self.cin * k * k * ho * wo, 0.0);
        for ci in 0..self.cin {
            for ky in 0..k {
                for kx in 0..k {
                    let row = &mut cols[((ci * k + ky) * k + kx) * ho * wo..][..ho * wo];
                    for oy in 0..ho {
                        let iy = oy + ky;
                        if iy < p || iy - p >= h {
                            continue;
                        }
                        let src = &x[(ci * h + iy - p) * w..][..w];
                        let dst = &mut row[oy * wo..][..wo];
                        let lo = p.saturating_sub(kx);
                        let hi = wo.min((w + p).saturating_sub(kx));
                        if lo < hi {
                            dst[lo..hi].copy_from_slice(&src[lo + kx - p..hi + kx - p]);
                        }
                    }
                }
            }
        }
        let mut y = vec![0.0; self.cout * ho * wo];
        matmul(
            &mut y,
            Mat::rm(&self.w, self.cout, self.cin * k * k),
            Mat::rm(cols, self.cin * k * k, ho * wo),
            false,
        );
        for (co, plane) in y.chunks_exact_mut(ho * wo).enumerate() {
            let b = self.b[co];
            for v in plane {
                *v += b;
                if *v < 0.0 {
                    *v *= SLOPE;
                }
            }
        }
        (y, ho, wo)
    }
}

/// ConvTranspose2d (k4, stride 2) + folded BatchNorm + LeakyReLU; weight [in, out·k·k].
struct Up {
    w: Vec<f32>,
    b: Vec<f32>,
    cin: usize,
    cout: usize,
    pad: usize,
}

impl Up {
    fn from(u: &UpBlock) -> Self {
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
        Self {
            w,
            b,
            cin,
            cout,
            pad: u.conv.padding[0],
        }
    }

    fn forward(
        &self,
        x: &[f32],
        h: usize,
        w: usize,
        cols: &mut Vec<f32>,
    ) -> (Vec<f32>, usize, usize) {
        let (k, s, p) = (4usize, 2usize, self.pad);
        let (ho, wo) = ((h - 1) * s + k - 2 * p, (w - 1) * s + k - 2 * p);
        cols.clear();
        cols.resize(self.cout * k * k * h * w, 0.0);
        // cols[(co,ky,kx), (iy,ix)] = Σ_ci W[ci, (co,ky,kx)] · x[ci, (iy,ix)]
        matmul(
            cols,
            Mat::rm(&self.w, self.cin, self.cout * k * k).t(),
            Mat::rm(x, self.cin, h * w),
            false,
        );
        let mut y = vec![0.0; self.cout * ho * wo];
        for co in 0..self.cout {
            let out = &mut y[co * ho * wo..][..ho * wo];
            for ky in 0..k {
                for kx in 0..k {
                    let src = &cols[((co * k + ky) * k + kx) * h * w..][..h * w];
                    for iy in 0..h {
                        let oy = iy * s + ky;
                        if oy < p || oy - p >= ho {
                            continue;
                        }
                        for ix in 0..w {
                            let ox = ix * s + kx;
                            if ox >= p && ox - p < wo {
                                out[(oy - p) * wo + ox - p] += src[iy * w + ix];
                            }
                        }
                    }
                }
            }
            let b = self.b[co];
            for v in out.iter_mut() {
                *v += b;
                if *v < 0.0 {
                    *v *= SLOPE;
                }
            }
        }
        (y, ho, wo)
    }
}

/// The fast inference engine.
pub struct FastSnapshot {
    social: Enc,
    map: Enc,
    up0: Up,
    convs_a: [Conv; 2],
    up3: Up,
    convs_b: [Conv; 4],
    post: Lin,
}

impl FastSnapshot {
    /// Reads the weights of a loaded burn model.
    pub fn from_model(m: &Snapshot) -> Self {
        let d = &m.scenario_decoder;
        Self {
            social: Enc::from(&m.scenario_encoder),
            map: Enc::from(&m.map_encoder),
            up0: Up::from(&d.up0),
            convs_a: [Conv::from(&d.conv1), Conv::from(&d.conv2)],
            up3: Up::from(&d.up3),
            convs_b: [
                Conv::from(&d.conv4),
                Conv::from(&d.conv5),
                Conv::from(&d.conv6),
                Conv::from(&d.conv7),
            ],
            post: Lin::from(&m.decoder_post),
        }
    }

    fn sample(&self, social: &[f32], map: &[f32], out: &mut [f32]) {
        let s_ignore: Vec<bool> = social
            .chunks_exact(SOCIAL_COLS)
            .map(|r| r[0] == 0.0)
            .collect();
        let m_ignore: Vec<bool> = map
            .chunks_exact(MAP_COLS)
            .enumerate()
            .map(|(i, r)| i != 0 && r[0] == 0.0)
            .collect();
        let s_embed = self.social.embed(social, SOCIAL_ROWS);
        let scen = self.social.post(
            self.social
                .block
                .forward(&s_embed, SOCIAL_ROWS, &s_embed, SOCIAL_ROWS, &s_ignore),
            SOCIAL_ROWS,
        );
        let m_embed = self.map.embed(map, MAP_ROWS);
        let mapm = self.map.post(
            self.map
                .block
                .forward(&s_embed, SOCIAL_ROWS, &m_embed, MAP_ROWS, &m_ignore),
            SOCIAL_ROWS,
        );
        let mut x: Vec<f32> = mapm.iter().chain(&scen).copied().collect();
        let (mut h, mut w) = (8, 8);
        let mut cols = Vec::new();
        (x, h, w) = self.up0.forward(&x, h, w, &mut cols);
        for c in &self.convs_a {
            (x, h, w) = c.forward(&x, h, w, &mut cols);
        }
        (x, h, w) = self.up3.forward(&x, h, w, &mut cols);
        for c in &self.convs_b {
            (x, h, w) = c.forward(&x, h, w, &mut cols);
        }
        debug_assert_eq!((h, w), (OUT_STEPS, OUT_STEPS));
        let y = self.post.forward(&x, h);
        for (o, pair) in out.chunks_exact_mut(2).zip(y.chunks_exact(2)) {
            o[0] = pair[0].tanh();
            o[1] = pair[1].max(0.0);
        }
    }

    /// Runs the network on a batch (samples in parallel on the current rayon pool).
    pub fn forward(&self, input: &SnapshotInput) -> Result<SnapshotOutput, PredictorError> {
        let n = input.validate()?;
        let mut raw = vec![0.0f32; n * OUT_STEPS * 2];
        raw.par_chunks_mut(OUT_STEPS * 2)
            .zip(input.social.par_chunks(SOCIAL_ROWS * SOCIAL_COLS))
            .zip(input.map.par_chunks(MAP_ROWS * MAP_COLS))
            .for_each(|((out, s), m)| self.sample(s, m, out));
        Ok(SnapshotOutput { raw })
    }
}
