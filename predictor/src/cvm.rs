//! Constant-velocity model (CVM): the velocity between the last two observations, held for the
//! whole horizon.

use glam::DVec2;

/// 60 future positions at 0.1 s steps from the last two observed positions (same frame as the inputs).
pub fn predict(prev: DVec2, last: DVec2) -> Vec<DVec2> {
    let step = last - prev;
    (1..=60).map(|k| last + step * k as f64).collect()
}
