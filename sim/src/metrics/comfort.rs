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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::test_logs::scripted;

    #[test]
    fn decel_jerk_and_hard_brakes_from_a_scripted_profile() {
        // Accelerations 0, −2, −5, −5, 0, −6, 1 m/s² at 10 Hz.
        let accels = [0.0, -2.0, -5.0, -5.0, 0.0, -6.0, 1.0];
        let ego: Vec<(f64, f64, f64)> = accels
            .iter()
            .enumerate()
            .map(|(t, &a)| (t as f64, 10.0, a))
            .collect();
        let log = scripted(&ego, &[]);
        let (decel, jerk) = ego_decel_and_jerk(&log);
        assert_eq!(decel, 6.0);
        // Largest |Δa|/Δt: (1 − (−6)) / 0.1 = 70 m/s³.
        assert!((jerk - 70.0).abs() < 1e-9, "{jerk}");
        // Below −4 m/s² at ticks 2–3 and 5: two episodes.
        assert_eq!(hard_brakes(&log, HARD_BRAKE_MPS2), 2);
        assert_eq!(hard_brakes(&log, 5.5), 1);
    }
}
