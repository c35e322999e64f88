//! Planning-aware prediction error: the planner's choice on the predictions next to the choice
//! it would make on the true futures, tick by tick.

use bevy_ecs::resource::Resource;
use crossloop_sim::components::{AgentId, PREDICTION_STEPS};
use glam::DVec2;

/// Planning-aware prediction error: with this resource present (the realised positions of an
/// identical earlier run), the planner also chooses its profile on the true futures each tick —
/// without acting on it — and records both choices.
#[derive(Resource, Clone, Debug, Default)]
pub struct PlanningProbe {
    /// True positions per agent and tick, from the earlier run.
    pub truth: crossloop_sim::record::Positions,
    /// Per tick: the profile's first acceleration chosen on the predictions, and on the truth.
    pub choices: Vec<ProbeChoice>,
}

/// One tick's two choices.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProbeChoice {
    /// Tick.
    pub tick: u64,
    /// First acceleration of the profile chosen on the predictions (m/s²).
    pub predicted_mps2: f64,
    /// First acceleration of the profile chosen on the true futures (m/s²).
    pub true_mps2: f64,
}

impl PlanningProbe {
    /// The probe for a run identical to the one `log` recorded.
    pub fn from_log(log: &crossloop_sim::record::RunLog) -> Self {
        Self {
            truth: log.positions(),
            choices: Vec::new(),
        }
    }

    /// The true future of `id` seen at `tick`, steps 1…60.
    pub fn future(&self, id: AgentId, tick: u64) -> Option<Vec<DVec2>> {
        let track = self.truth.get(&id)?;
        let from = *track.range(..tick).next_back()?.1;
        Some(crossloop_sim::record::realised_future(
            track,
            tick,
            PREDICTION_STEPS,
            from,
        ))
    }
}
