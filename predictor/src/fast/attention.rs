//! The two encoders: linear layers, layer norms and the transformer block (masked multi-head
//! attention, feed-forward). The linear layers run on every sample's rows at once; attention
//! runs per sample.

use burn::nn::Linear;

use super::isa::{Isa, kernel};
use super::linalg::{Mat, leaky, matmul, matmul_small};
use super::param;

const EMBED: usize = 64;
const HEADS: usize = 8;
const HEAD_DIM: usize = EMBED / HEADS;
const EPS: f32 = 1e-5;

/// Linear layer: weight [in, out] row-major, bias [out].
pub(super) struct Lin {
    w: Vec<f32>,
    b: Vec<f32>,
    d_in: usize,
    d_out: usize,
}

impl Lin {
    /// Reads a burn linear layer.
    pub(super) fn from(l: &Linear) -> Self {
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

    /// Two layers on the same input as one: outputs side by side ([a | b]).
    fn concat(a: Self, b: Self) -> Self {
        debug_assert_eq!(a.d_in, b.d_in);
        let w =
            a.w.chunks_exact(a.d_out)
                .zip(b.w.chunks_exact(b.d_out))
                .flat_map(|(ra, rb)| ra.iter().chain(rb).copied())
                .collect();
        Self {
            w,
            b: a.b.into_iter().chain(b.b).collect(),
            d_in: a.d_in,
            d_out: a.d_out + b.d_out,
        }
    }

    /// y[rows × out] = x[rows × in] · W + b.
    pub(super) fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = vec![0.0; rows * self.d_out];
        matmul(
            &mut y,
            self.d_out,
            Mat::rm(x, rows, self.d_in),
            Mat::rm(&self.w, self.d_in, self.d_out),
        );
        for r in y.chunks_exact_mut(self.d_out) {
            for (v, b) in r.iter_mut().zip(&self.b) {
                *v += b;
            }
        }
        y
    }
}

/// LayerNorm over the 64-dim embedding.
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

    fn apply(&self, isa: Isa, x: &mut [f32]) {
        layer_norm(isa, x, &self.gamma, &self.beta);
    }
}

/// Transformer block: attention, residual + norm, feed-forward, residual + norm.
pub(super) struct Block {
    q: Lin,
    /// Key and value projections side by side: one GEMM, rows [k | v].
    kv: Lin,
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
            kv: Lin::concat(Lin::from(&m.key), Lin::from(&m.value)),
            o: Lin::from(&m.output),
            ln1: Norm::from(&b.layer_norm_1),
            ff0: Lin::from(&b.feed_forward_0),
            ff2: Lin::from(&b.feed_forward_2),
            ln2: Norm::from(&b.layer_norm_2),
        }
    }

    /// Samples side by side: `query` [samples · lq × 64], `kv` [samples · lk × 64], `ignore`
    /// [samples · lk] masks keys; each sample's queries attend to its own keys only.
    pub(super) fn forward(
        &self,
        isa: Isa,
        query: &[f32],
        lq: usize,
        kv: &[f32],
        lk: usize,
        ignore: &[bool],
    ) -> Vec<f32> {
        let samples = ignore.len() / lk;
        debug_assert_eq!(ignore.len(), samples * lk);
        let q = self.q.forward(query, samples * lq);
        let kv = self.kv.forward(kv, samples * lk);
        let mut ctx = vec![0.0f32; samples * lq * EMBED];
        for (((q, kv), ignore), ctx) in q
            .chunks_exact(lq * EMBED)
            .zip(kv.chunks_exact(lk * 2 * EMBED))
            .zip(ignore.chunks_exact(lk))
            .zip(ctx.chunks_exact_mut(lq * EMBED))
        {
            attend(isa, q, kv, ignore, ctx);
        }
        let attn = self.o.forward(&ctx, samples * lq);
        let mut x: Vec<f32> = query.iter().zip(&attn).map(|(a, b)| a + b).collect();
        self.ln1.apply(isa, &mut x);
        let mut h = self.ff0.forward(&x, samples * lq);
        leaky(&mut h);
        let ff = self.ff2.forward(&h, samples * lq);
        let mut y: Vec<f32> = x.iter().zip(&ff).map(|(a, b)| a + b).collect();
        self.ln2.apply(isa, &mut y);
        y
    }
}

/// An encoder: embedding, one transformer block, output projection.
pub(super) struct Enc {
    pre: Lin,
    ln: Norm,
    pub(super) block: Block,
    post: Lin,
}

impl Enc {
    /// Reads a burn encoder.
    pub(super) fn from(e: &crate::model::Encoder) -> Self {
        Self {
            pre: Lin::from(&e.pre_transform),
            ln: Norm::from(&e.layer_norm),
            block: Block::from(&e.attention),
            post: Lin::from(&e.post_transform),
        }
    }

    /// Linear + LeakyReLU + LayerNorm.
    pub(super) fn embed(&self, isa: Isa, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = self.pre.forward(x, rows);
        leaky(&mut y);
        self.ln.apply(isa, &mut y);
        y
    }

    /// LeakyReLU + output projection.
    pub(super) fn post(&self, mut x: Vec<f32>, rows: usize) -> Vec<f32> {
        leaky(&mut x);
        self.post.forward(&x, rows)
    }
}

/// `exp(x)` for x ≤ 0 (Cephes `expf`: Cody–Waite reduction by ln 2 and a degree-6 polynomial,
/// within 2 ulp), written so that loops over it vectorise.
#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding 1.5·2²³ rounds to an integer held in the low mantissa bits (no float → int cast).
    const ROUND: f32 = 12_582_912.0;
    let x = x.max(-87.0);
    let z = x * std::f32::consts::LOG2_E + ROUND;
    let n = z - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    let exponent = z.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127);
    e * f32::from_bits(exponent << 23)
}

/// A reduction in eight interleaved lanes (so that it vectorises), then across them.
#[inline(always)]
fn lanes(x: &[f32], init: f32, f: impl Fn(f32, f32) -> f32 + Copy) -> f32 {
    let mut acc = [init; 8];
    let chunks = x.chunks_exact(8);
    let tail = chunks.remainder().iter().fold(init, |a, &b| f(a, b));
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a = f(*a, v);
        }
    }
    acc.iter().fold(tail, |a, &b| f(a, b))
}

kernel! {
/// LayerNorm of every 64-wide row of `x` (biased variance, ε = 1e-5).
fn layer_norm(x: &mut [f32], gamma: &[f32], beta: &[f32]) {
    for r in x.chunks_exact_mut(EMBED) {
        let mean = lanes(r, 0.0, |a, b| a + b) / EMBED as f32;
        let mut sq = [0.0f32; EMBED];
        for (s, v) in sq.iter_mut().zip(r.iter()) {
            *s = (v - mean) * (v - mean);
        }
        let var = lanes(&sq, 0.0, |a, b| a + b) / EMBED as f32;
        let inv = 1.0 / (var + EPS).sqrt();
        for ((v, g), b) in r.iter_mut().zip(gamma).zip(beta) {
            *v = (*v - mean) * inv * g + b;
        }
    }
}
}

/// Masked scaled dot-product attention over all heads: `ctx` [lq × 64] from `q` [lq × 64] and
/// `kv` [lk × (64 keys | 64 values)]; key j takes no weight where `ignore[j]`.
fn attend(isa: Isa, q: &[f32], kv: &[f32], ignore: &[bool], ctx: &mut [f32]) {
    let (lq, lk) = (q.len() / EMBED, ignore.len());
    // Keys transposed ([dim][key]), pre-scaled and padded to whole vectors, so that each head's
    // scores of all queries are one register-blocked product.
    let lkp = lk.next_multiple_of(8);
    let scale = 1.0 / (HEAD_DIM as f32).sqrt();
    let mut kt = vec![0.0f32; EMBED * lkp];
    for (j, row) in kv.chunks_exact(2 * EMBED).enumerate() {
        for (d, kd) in row[..EMBED].iter().enumerate() {
            kt[d * lkp + j] = kd * scale;
        }
    }
    // Scores [head][query][key].
    let mut scores = vec![0.0f32; HEADS * lq * lkp];
    for (h, s) in scores.chunks_exact_mut(lq * lkp).enumerate() {
        matmul_small(
            isa,
            s,
            lkp,
            Mat::strided(&q[h * HEAD_DIM..], lq, HEAD_DIM, EMBED),
            Mat::rm(&kt[h * HEAD_DIM * lkp..][..HEAD_DIM * lkp], HEAD_DIM, lkp),
        );
    }
    softmax_values(isa, &mut scores, kv, ignore, ctx);
}

kernel! {
/// `ctx` from the scores [head][query][key (padded to whole vectors)]: masked softmax over the
/// keys, then the values weighted by it, all eight heads of a query at once.
fn softmax_values(scores: &mut [f32], kv: &[f32], ignore: &[bool], ctx: &mut [f32]) {
    let (lq, lk) = (ctx.len() / EMBED, ignore.len());
    let lkp = scores.len() / (HEADS * lq);
    let (mut keep, mut off) = (vec![0.0f32; lkp], vec![f32::NEG_INFINITY; lkp]);
    for ((k, o), &ig) in keep.iter_mut().zip(&mut off).zip(ignore) {
        if !ig {
            (*k, *o) = (1.0, 0.0);
        }
    }
    for s in scores.chunks_exact_mut(lkp) {
        for (s, o) in s.iter_mut().zip(&off) {
            *s += o;
        }
        let max = lanes(s, f32::NEG_INFINITY, f32::max);
        for (s, k) in s.iter_mut().zip(&keep) {
            *s = exp_nonpositive(*s - max) * k;
        }
        let inv = 1.0 / lanes(s, 0.0, |a, b| a + b);
        for s in s.iter_mut() {
            *s *= inv;
        }
    }
    for (qi, out) in ctx.chunks_exact_mut(EMBED).enumerate() {
        // Each key's 64 values scaled by its eight heads' weights: eight independent sums.
        let mut acc = [[0.0f32; HEAD_DIM]; HEADS];
        for (j, vj) in kv.chunks_exact(2 * EMBED).take(lk).enumerate() {
            for (h, (acc_h, v_h)) in acc
                .iter_mut()
                .zip(vj[EMBED..].chunks_exact(HEAD_DIM))
                .enumerate()
            {
                let w = scores[(h * lq + qi) * lkp + j];
                for (o, vv) in acc_h.iter_mut().zip(v_h) {
                    *o += w * vv;
                }
            }
        }
        for (o, a) in out.chunks_exact_mut(HEAD_DIM).zip(&acc) {
            o.copy_from_slice(a);
        }
    }
}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectorisable_exp_is_within_two_ulp_of_libm() {
        let mut x = 0.0f32;
        while x > -87.0 {
            let (got, want) = (exp_nonpositive(x), x.exp());
            assert!(
                ((got - want) / want).abs() < 2.5e-7,
                "exp({x}) = {got}, libm {want}"
            );
            x -= 0.013;
        }
    }
}
