//! Open-loop evaluation metrics.

use glam::DVec2;

/// Average and final displacement error (m) of `pred` against `truth` (same length).
pub fn ade_fde(pred: &[DVec2], truth: &[DVec2]) -> (f64, f64) {
    let n = pred.len().min(truth.len());
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let ade = pred.iter().zip(truth).map(|(p, t)| p.distance(*t)).sum::<f64>() / n as f64;
    (ade, pred[n - 1].distance(truth[n - 1]))
}
