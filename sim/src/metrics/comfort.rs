//! Ego comfort: largest deceleration and jerk.

use crate::record::RunLog;

/// (largest deceleration m/s² as a positive number, largest |jerk| m/s³) of the ego, from the
/// recorded accelerations (jerk = Δa/Δt between consecutive ticks).
pub fn ego_decel_and_jerk(log: &RunLog) -> (f64, f64) {
    let Some(ego) = log.ego() else {
        return (0.0, 0.0);
    };
    let accels: Vec<f64> = log
        .ticks
        .iter()
        .filter_map(|t| t.state(ego).map(|s| s.accel_mps2))
        .collect();
    let decel = accels.iter().fold(0.0f64, |m, a| m.max(-a));
    let jerk = accels
        .windows(2)
        .fold(0.0f64, |m, w| m.max(((w[1] - w[0]) / log.dt_s).abs()));
    (decel, jerk)
}

/// Deceleration beyond which a braking counts as hard (m/s²).
pub const HARD_BRAKE_MPS2: f64 = 4.0;

/// Number of braking episodes with acceleration below −`threshold` (entries into that regime).
pub fn hard_brakes(log: &RunLog, threshold: f64) -> usize {
    let Some(ego) = log.ego() else { return 0 };
    let mut count = 0;
    let mut braking = false;
    for t in &log.ticks {
        if let Some(s) = log.state(t.tick, ego) {
            let now = s.accel_mps2 < -threshold;
            count += usize::from(now && !braking);
            braking = now;
        }
    }
    count
}
