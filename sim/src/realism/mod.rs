//! The realism score of a pedestrian behaviour model, in the manner of the Waymo Open Sim Agents
//! Challenge: the model takes logged pedestrians over from their history ([`windows`]), with the
//! rest of the log replayed around them, and draws rollouts ([`rollout`]); per feature
//! ([`features`]) a histogram of the rollouts scores the logged values ([`histogram`]), and a
//! weighted mean of the per-feature likelihoods is the meta score. docs/realism.md gives the
//! bins, the weights and the reading of the numbers.

pub mod features;
pub mod fit;
pub mod histogram;
pub mod population;
pub mod rollout;
pub mod windows;

use glam::DVec2;

use self::features::{Feature, series};
use self::rollout::Model;
use self::windows::{Frames, Window};
use crate::map::road_edge::RoadEdges;

/// Per feature, the likelihood of one window's logged future under a model's rollouts
/// (`exp` of the mean log-probability of its logged values); `None` where the feature has no
/// logged value (e.g. no other agent in the log).
pub type WindowScore = [Option<f64>; 7];

/// The feature series of a window's states (its logged history, then `future`).
fn window_series(
    w: &Window,
    future: &[(DVec2, f64)],
    frames: &Frames,
    edges: &RoadEdges,
) -> [Vec<f64>; 7] {
    let states: Vec<(DVec2, f64)> = w.history.iter().chain(future).copied().collect();
    let steps: Vec<&[crate::agents::GridEntry]> = (1..=future.len() as i64)
        .map(|k| frames.at(w.start + k))
        .collect();
    series(&states, w.id, &steps, edges)
}

/// Scores `rollouts` of window `w` (each [`windows::FUTURE_STEPS`] states after its start), each
/// counted `copies` times, against its logged future.
pub fn score_window(
    w: &Window,
    rollouts: &[Vec<(DVec2, f64)>],
    copies: usize,
    frames: &Frames,
    edges: &RoadEdges,
) -> WindowScore {
    let logged = window_series(w, &w.future, frames, edges);
    let drawn: Vec<[Vec<f64>; 7]> = rollouts
        .iter()
        .map(|r| window_series(w, r, frames, edges))
        .collect();
    std::array::from_fn(|f| {
        let samples = (0..copies).flat_map(|_| drawn.iter().flat_map(|s| s[f].iter().copied()));
        Feature::ALL[f]
            .bins()
            .mean_log_probability(samples, logged[f].iter().copied())
            .map(|(ll, _)| ll.exp())
    })
}

/// Scores `model` on window `w` with `n` rollouts drawn from a generator seeded with `seed` (a
/// deterministic model's one rollout counted `n` times, so every model's histogram holds as
/// many samples against the pseudocount).
pub fn score_model(
    model: Model,
    w: &Window,
    n: usize,
    seed: u64,
    frames: &Frames,
    edges: &RoadEdges,
) -> WindowScore {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (drawn, copies) = if model.deterministic() {
        (1, n)
    } else {
        (n, 1)
    };
    let rollouts: Vec<Vec<(DVec2, f64)>> = (0..drawn)
        .map(|_| model.rollout(w, frames, &mut rng))
        .collect();
    score_window(w, &rollouts, copies, frames, edges)
}

/// Per-feature likelihoods averaged over windows, and the weighted meta score.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Mean likelihood of each feature over the windows that have it (`None`: none has it).
    pub features: Vec<(Feature, Option<f64>)>,
    /// Σ weight × likelihood over the features that have a value, divided by their weights' sum.
    pub meta: Option<f64>,
}

/// Averages window scores.
pub fn summarise(scores: &[WindowScore]) -> Summary {
    let features: Vec<(Feature, Option<f64>)> = Feature::ALL
        .iter()
        .enumerate()
        .map(|(f, &feature)| {
            let values: Vec<f64> = scores.iter().filter_map(|s| s[f]).collect();
            let mean =
                (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64);
            (feature, mean)
        })
        .collect();
    let (sum, weights) = features
        .iter()
        .filter_map(|(f, v)| v.map(|v| (f.weight() * v, f.weight())))
        .fold((0.0, 0.0), |(s, w), (a, b)| (s + a, w + b));
    Summary {
        features,
        meta: (weights > 0.0).then(|| sum / weights),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_meta_score_weights_the_features_that_have_values() {
        let mut a: WindowScore = [Some(0.5); 7];
        a[4] = None;
        let mut b: WindowScore = [Some(1.0); 7];
        b[4] = None;
        let s = summarise(&[a, b]);
        assert_eq!(s.features[0], (Feature::Speed, Some(0.75)));
        assert_eq!(s.features[4], (Feature::NearestAgent, None));
        assert!((s.meta.expect("meta") - 0.75).abs() < 1e-12);
        assert_eq!(summarise(&[]).meta, None);
    }
}
