//! Direct correlation, for layers with too few output channels to fill the Winograd products'
//! vectors (the decoder's last, 8 → 1). In the channel-last input one filter row is r pixels ×
//! c channels side by side, so each output is r contiguous dot products; eight output pixels run
//! at once so that their sums are independent.

use super::conv::Padded;
use super::isa::kernel;
use super::linalg::SLOPE;

/// A stride-1 correlation computed directly, for layers with too few output channels to fill
/// the Winograd products' vectors.
pub(super) struct Direct {
    /// Filters `[cout][ky][kx][ci]`.
    w: Vec<f32>,
    cin: usize,
    cout: usize,
    r: usize,
    pad: usize,
}

impl Direct {
    /// From filters [cout][cin][r][r] and zero padding `pad`.
    pub(super) fn new(w: &[f32], cin: usize, cout: usize, r: usize, pad: usize) -> Self {
        let mut taps = vec![0.0f32; w.len()];
        for co in 0..cout {
            for ci in 0..cin {
                for ky in 0..r {
                    for kx in 0..r {
                        taps[((co * r + ky) * r + kx) * cin + ci] =
                            w[((co * cin + ci) * r + ky) * r + kx];
                    }
                }
            }
        }
        Self {
            w: taps,
            cin,
            cout,
            r,
            pad,
        }
    }

    /// Filter side.
    pub(super) fn r(&self) -> usize {
        self.r
    }

    /// Input channels.
    pub(super) fn cin(&self) -> usize {
        self.cin
    }

    /// Zero padding.
    pub(super) fn pad(&self) -> usize {
        self.pad
    }

    /// How it reads an `h` × `w` input.
    pub(super) fn input(&self, h: usize, w: usize) -> Padded {
        Padded {
            h,
            w,
            c: self.cin,
            pad: self.pad,
            rows: h + 2 * self.pad,
            cols: w + 2 * self.pad,
        }
    }
}

/// Eight values from the start of `s` (one vector register).
#[inline(always)]
fn load(s: &[f32]) -> [f32; 8] {
    let mut v = [0.0f32; 8];
    v.copy_from_slice(&s[..8]);
    v
}

/// Output pixels whose sums run side by side.
const PIXELS: usize = 8;

kernel! {
/// `y` (laid out as `yout`) = LeakyReLU(bias + x ⋆ d) for the padded input `x` (laid out as
/// `xin`).
pub(super) fn direct(
    x: &[f32],
    xin: Padded,
    d: &Direct,
    bias: &[f32],
    y: &mut [f32],
    yout: Padded,
) {
    let (w, r, cout) = (&d.w, d.r, d.cout);
    let run = r * xin.c;
    let lanes = run / 8 * 8;
    for oy in 0..yout.h {
        for ox0 in (0..yout.w).step_by(PIXELS) {
            let n = PIXELS.min(yout.w - ox0);
            for co in 0..cout {
                let mut acc = [[0.0f32; 8]; PIXELS];
                let mut tail = [0.0f32; PIXELS];
                for ky in 0..r {
                    let wr = &w[(co * r + ky) * run..][..run];
                    let start = ((oy + ky) * xin.cols + ox0) * xin.c;
                    // Pixels past the row's end repeat the last one; their sums are not stored.
                    let xr: [&[f32]; PIXELS] =
                        std::array::from_fn(|p| &x[start + p.min(n - 1) * xin.c..][..run]);
                    for k in (0..lanes).step_by(8) {
                        let wv = load(&wr[k..]);
                        for (acc_p, xp) in acc.iter_mut().zip(&xr) {
                            let xv = load(&xp[k..]);
                            for l in 0..8 {
                                acc_p[l] = if FMA {
                                    wv[l].mul_add(xv[l], acc_p[l])
                                } else {
                                    wv[l] * xv[l] + acc_p[l]
                                };
                            }
                        }
                    }
                    for (t, xp) in tail.iter_mut().zip(&xr) {
                        for (wl, xl) in wr[lanes..].iter().zip(&xp[lanes..]) {
                            *t += wl * xl;
                        }
                    }
                }
                for (p, (acc_p, t)) in acc.iter().zip(tail).enumerate().take(n) {
                    let s = acc_p.iter().sum::<f32>() + t + bias[co];
                    y[yout.at(oy, ox0 + p) + co] = if s < 0.0 { s * SLOPE } else { s };
                }
            }
        }
    }
}
}
