//! Planning-aware prediction error: per tick, how far the planner's choice on the predictions is
//! from its choice on the true futures (cf. Ivanovic & Pavone's planning-aware metrics: open-loop
//! accuracy does not track what the planner does with it), and the worst ticks tied to the safety
//! events that followed them.

use crossloop_planner::probe::ProbeChoice;
use crossloop_sim::metrics::comfort::HARD_BRAKE_MPS2;
use crossloop_sim::record::RunLog;
use serde::{Deserialize, Serialize};

/// Choices further apart than this count as a changed decision (m/s²).
pub const CHANGED_MPS2: f64 = 0.1;
/// How long after a tick a safety event counts as following it (s).
pub const FOLLOW_S: f64 = 3.0;
/// Worst ticks kept.
const WORST: usize = 3;

/// The planning-aware error of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanningAware {
    /// Ticks the planner chose on.
    pub ticks: usize,
    /// Ticks whose two choices differ by more than [`CHANGED_MPS2`].
    pub changed_ticks: usize,
    /// Mean |choice on predictions − choice on truth| (m/s²).
    pub mean_abs_delta_mps2: f64,
    /// Largest |difference| (m/s²).
    pub max_abs_delta_mps2: f64,
    /// The worst ticks, largest difference first, each with the safety event that followed.
    pub worst: Vec<WorstChoice>,
}

/// One of the worst ticks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorstChoice {
    /// Tick.
    pub tick: u64,
    /// Chosen on the predictions (m/s²).
    pub predicted_mps2: f64,
    /// Chosen on the true futures (m/s²).
    pub true_mps2: f64,
    /// The first ego collision or hard brake within [`FOLLOW_S`] after it, if any.
    pub followed_by: Option<String>,
}

/// The first ego collision or hard-brake onset in `(tick, tick + FOLLOW_S]`.
fn following_event(log: &RunLog, tick: u64) -> Option<String> {
    let until = tick + (FOLLOW_S / log.dt_s).round() as u64;
    let collision = log
        .collisions
        .iter()
        .filter(|c| c.ego_involved && c.tick > tick && c.tick <= until)
        .map(|c| {
            (
                c.tick,
                format!(
                    "collision with {:?} at tick {} ({:.1} m/s)",
                    if c.a_kind == crossloop_sim::components::AgentKind::Ego {
                        c.b_kind
                    } else {
                        c.a_kind
                    },
                    c.tick,
                    c.relative_speed_mps
                ),
            )
        })
        .next();
    let ego = log.ego()?;
    let mut braking = false;
    let mut brake = None;
    for t in log.ticks.iter().filter(|t| t.tick <= until) {
        let now = t
            .state(ego)
            .is_some_and(|s| s.accel_mps2 < -HARD_BRAKE_MPS2);
        if now && !braking && t.tick > tick {
            brake = Some((t.tick, format!("hard brake from tick {}", t.tick)));
            break;
        }
        braking = now;
    }
    [collision, brake]
        .into_iter()
        .flatten()
        .min_by_key(|(t, _)| *t)
        .map(|(_, e)| e)
}

/// The summary of a run's probed choices.
pub fn summarise(choices: &[ProbeChoice], log: &RunLog) -> PlanningAware {
    let delta = |c: &ProbeChoice| (c.predicted_mps2 - c.true_mps2).abs();
    let n = choices.len();
    let mut order: Vec<&ProbeChoice> = choices.iter().filter(|c| delta(c) > CHANGED_MPS2).collect();
    order.sort_by(|a, b| delta(b).total_cmp(&delta(a)).then(a.tick.cmp(&b.tick)));
    PlanningAware {
        ticks: n,
        changed_ticks: order.len(),
        mean_abs_delta_mps2: if n == 0 {
            0.0
        } else {
            choices.iter().map(delta).sum::<f64>() / n as f64
        },
        max_abs_delta_mps2: choices.iter().map(delta).fold(0.0, f64::max),
        worst: order
            .into_iter()
            .take(WORST)
            .map(|c| WorstChoice {
                tick: c.tick,
                predicted_mps2: c.predicted_mps2,
                true_mps2: c.true_mps2,
                followed_by: following_event(log, c.tick),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_counts_changed_ticks_and_orders_the_worst() {
        let c = |tick, p, t| ProbeChoice {
            tick,
            predicted_mps2: p,
            true_mps2: t,
        };
        // |Δ| = 0, 0.05, 2, 5: two changed, mean 7.05 / 4, worst tick 3 then 2.
        let choices = [
            c(0, 0.0, 0.0),
            c(1, 1.0, 1.05),
            c(2, -3.0, -1.0),
            c(3, 0.0, -5.0),
        ];
        let s = summarise(&choices, &RunLog::default());
        assert_eq!((s.ticks, s.changed_ticks), (4, 2));
        assert!((s.mean_abs_delta_mps2 - 7.05 / 4.0).abs() < 1e-12);
        assert_eq!(s.max_abs_delta_mps2, 5.0);
        assert_eq!(
            s.worst.iter().map(|w| w.tick).collect::<Vec<_>>(),
            vec![3, 2]
        );
        assert_eq!(s.worst[0].followed_by, None);
    }
}
