//! The two encoders: linear layers, layer norms and the transformer block (masked multi-head
//! attention, feed-forward), per sample.

use burn::nn::Linear;

use super::linalg::{Mat, leaky, matmul};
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

/// Transformer block: attention, residual + norm, feed-forward, residual + norm.
pub(super) struct Block {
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
    pub(super) fn forward(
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
    pub(super) fn embed(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = self.pre.forward(x, rows);
        leaky(&mut y);
        self.ln.apply(&mut y);
        y
    }

    /// LeakyReLU + output projection.
    pub(super) fn post(&self, mut x: Vec<f32>, rows: usize) -> Vec<f32> {
        leaky(&mut x);
        self.post.forward(&x, rows)
    }
}
