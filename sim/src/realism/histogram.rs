//! The histogram estimate of the Waymo Open Sim Agents Challenge: a feature's values over all
//! rollouts of one agent, counted in fixed bins with a pseudocount in every bin, give the
//! probability of each logged value's bin.

use serde::Serialize;

/// Added to every bin's count before normalising (WOSAC's `histogram_estimate`), so that a
/// logged value in a bin no rollout reached has a small, finite probability.
pub const PSEUDOCOUNT: f64 = 0.1;

/// `count` equal bins over `[lo, hi]`; values outside fall into the end bins.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Bins {
    /// Lower edge of the first bin.
    pub lo: f64,
    /// Upper edge of the last bin.
    pub hi: f64,
    /// Number of bins.
    pub count: usize,
}

impl Bins {
    /// The bin of a finite value `v` (clipped into the end bins).
    pub fn index(&self, v: f64) -> usize {
        let t = (v - self.lo) / (self.hi - self.lo) * self.count as f64;
        (t.floor().max(0.0) as usize).min(self.count - 1)
    }

    /// Bin probabilities of the finite `samples`, with [`PSEUDOCOUNT`] in every bin.
    pub fn probabilities(&self, samples: impl IntoIterator<Item = f64>) -> Vec<f64> {
        let mut counts = vec![PSEUDOCOUNT; self.count];
        for v in samples.into_iter().filter(|v| v.is_finite()) {
            counts[self.index(v)] += 1.0;
        }
        let total: f64 = counts.iter().sum();
        counts.iter().map(|c| c / total).collect()
    }

    /// Mean log-probability of the finite `logged` values under the histogram of `samples`, with
    /// the number of values it averages; `None` when no logged value is finite.
    pub fn mean_log_probability(
        &self,
        samples: impl IntoIterator<Item = f64>,
        logged: impl IntoIterator<Item = f64>,
    ) -> Option<(f64, usize)> {
        let p = self.probabilities(samples);
        let (sum, n) = logged
            .into_iter()
            .filter(|v| v.is_finite())
            .fold((0.0, 0usize), |(s, n), v| {
                (s + p[self.index(v)].ln(), n + 1)
            });
        (n > 0).then(|| (sum / n as f64, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_fall_into_their_bins_and_outliers_into_the_end_bins() {
        let b = Bins {
            lo: 0.0,
            hi: 3.0,
            count: 15,
        };
        assert_eq!(b.index(0.0), 0);
        assert_eq!(b.index(0.19), 0);
        assert_eq!(b.index(0.2), 1);
        assert_eq!(b.index(2.99), 14);
        assert_eq!(b.index(3.0), 14);
        assert_eq!(b.index(-5.0), 0);
        assert_eq!(b.index(1e9), 14);
    }

    #[test]
    fn probabilities_and_log_likelihood_equal_the_hand_computed_ones() {
        // Four bins over [0, 4); samples 0.5, 0.6, 2.5 (and a NaN, ignored).
        let b = Bins {
            lo: 0.0,
            hi: 4.0,
            count: 4,
        };
        let samples = [0.5, 0.6, 2.5, f64::NAN];
        // Counts with the pseudocount: 2.1, 0.1, 1.1, 0.1 → total 3.4.
        let p = b.probabilities(samples);
        let want = [2.1 / 3.4, 0.1 / 3.4, 1.1 / 3.4, 0.1 / 3.4];
        for (a, w) in p.iter().zip(want) {
            assert!((a - w).abs() < 1e-12, "{p:?}");
        }
        // Logged 0.1 (bin 0) and 3.5 (bin 3): mean of ln(2.1/3.4) and ln(0.1/3.4).
        let (ll, n) = b
            .mean_log_probability(samples, [0.1, 3.5, f64::NAN])
            .expect("two finite values");
        let want = 0.5 * ((2.1f64 / 3.4).ln() + (0.1f64 / 3.4).ln());
        assert_eq!(n, 2);
        assert!((ll - want).abs() < 1e-12, "{ll} vs {want}");
        assert!(b.mean_log_probability(samples, [f64::NAN]).is_none());
        // No samples at all: every bin has the pseudocount alone, a uniform histogram.
        let (ll, _) = b.mean_log_probability([], [1.0]).expect("one value");
        assert!((ll - 0.25f64.ln()).abs() < 1e-12);
    }
}
