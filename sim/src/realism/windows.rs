//! Log-seeded windows: every logged pedestrian with 1.1 s of history and 6 s of future at a
//! start step (every 1 s), and the log's agents as the behaviours see them at every step.

use glam::DVec2;

use crate::agents::GridEntry;
use crate::components::AgentId;
use crate::tracks::av2::{ObjectType, TrackLog};

/// Logged states up to and including the start step (1.1 s at 10 Hz).
pub const HISTORY_STEPS: usize = 11;
/// Steps rolled out after the start (6 s).
pub const FUTURE_STEPS: usize = 60;
/// Start steps are the multiples of this many steps (1 s).
pub const START_EVERY_STEPS: i64 = 10;

/// The agent id track `index` of a log has in the windows' frames.
pub fn agent_id(index: usize) -> AgentId {
    AgentId(u32::try_from(index + 1).unwrap_or(u32::MAX))
}

/// Every agent of a log at every step from its first to its last.
#[derive(Clone, Debug)]
pub struct Frames {
    first: i64,
    steps: Vec<Vec<GridEntry>>,
}

impl Frames {
    /// The log's tracks step by step, each with the footprint and kind its type is given.
    pub fn of(log: &TrackLog) -> Self {
        let Some((first, last)) = log.steps() else {
            return Self {
                first: 0,
                steps: Vec::new(),
            };
        };
        let mut steps = vec![Vec::new(); (last - first + 1) as usize];
        for (i, t) in log.tracks.iter().enumerate() {
            for s in &t.states {
                steps[(s.timestep - first) as usize].push(GridEntry {
                    id: agent_id(i),
                    kind: t.object_type.agent_kind(),
                    position: s.position,
                    heading_rad: s.heading_rad,
                    velocity_mps: s.velocity_mps,
                    footprint: t.object_type.footprint(),
                });
            }
        }
        Self { first, steps }
    }

    /// The agents logged at step `t` (none outside the log).
    pub fn at(&self, t: i64) -> &[GridEntry] {
        usize::try_from(t - self.first)
            .ok()
            .and_then(|i| self.steps.get(i))
            .map_or(&[], Vec::as_slice)
    }
}

/// One logged pedestrian taken over at step `start`.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Index of the track in the log.
    pub track: usize,
    /// Its agent id in the frames.
    pub id: AgentId,
    /// The log's track id.
    pub track_id: String,
    /// The start step (its last observed state).
    pub start: i64,
    /// Logged (position, heading) from `start − 10` to `start`.
    pub history: Vec<(DVec2, f64)>,
    /// The logged velocity at `start` (m/s).
    pub velocity_mps: DVec2,
    /// Logged (position, heading) from `start + 1` to `start + 60`.
    pub future: Vec<(DVec2, f64)>,
}

/// Every window of the log: each pedestrian track, each start step (a multiple of 10) with
/// [`HISTORY_STEPS`] states up to it and [`FUTURE_STEPS`] after it, none missing.
pub fn windows(log: &TrackLog) -> Vec<Window> {
    let mut out = Vec::new();
    for (i, t) in log.tracks.iter().enumerate() {
        if t.object_type != ObjectType::Pedestrian {
            continue;
        }
        let (Some(a), Some(b)) = (t.states.first(), t.states.last()) else {
            continue;
        };
        let lo = a.timestep + HISTORY_STEPS as i64 - 1;
        let hi = b.timestep - FUTURE_STEPS as i64;
        let mut start = lo.div_euclid(START_EVERY_STEPS) * START_EVERY_STEPS;
        if start < lo {
            start += START_EVERY_STEPS;
        }
        while start <= hi {
            let span = (start - HISTORY_STEPS as i64 + 1)..=(start + FUTURE_STEPS as i64);
            let states: Option<Vec<_>> = span.map(|k| t.at(k)).collect();
            if let Some(states) = states {
                let pose = |s: &&crate::tracks::av2::TrackState| (s.position, s.heading_rad);
                out.push(Window {
                    track: i,
                    id: agent_id(i),
                    track_id: t.id.clone(),
                    start,
                    history: states[..HISTORY_STEPS].iter().map(pose).collect(),
                    velocity_mps: states[HISTORY_STEPS - 1].velocity_mps,
                    future: states[HISTORY_STEPS..].iter().map(pose).collect(),
                });
            }
            start += START_EVERY_STEPS;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracks::av2::{Track, TrackState};

    fn track(id: &str, object_type: ObjectType, steps: std::ops::Range<i64>) -> Track {
        Track {
            id: id.into(),
            object_type,
            category: 0,
            states: steps
                .map(|k| TrackState {
                    timestep: k,
                    position: DVec2::new(k as f64 * 0.1, 0.0),
                    heading_rad: 0.0,
                    velocity_mps: DVec2::new(1.0, 0.0),
                    observed: true,
                })
                .collect(),
        }
    }

    #[test]
    fn windows_start_every_second_with_full_history_and_future() {
        let log = TrackLog {
            scenario_id: "s".into(),
            city: None,
            tracks: vec![
                track("car", ObjectType::Vehicle, 0..110),
                // Steps 3…92: starts need ≥ 13 and ≤ 32, on a multiple of 10: 20 and 30.
                track("p", ObjectType::Pedestrian, 3..93),
                // Too short for any window.
                track("q", ObjectType::Pedestrian, 0..70),
            ],
        };
        let w = windows(&log);
        assert_eq!(w.iter().map(|w| w.start).collect::<Vec<_>>(), [20, 30]);
        assert!(w.iter().all(|w| w.track_id == "p" && w.track == 1));
        assert_eq!(w[0].history.len(), HISTORY_STEPS);
        assert_eq!(w[0].future.len(), FUTURE_STEPS);
        assert!((w[0].history[10].0.x - 2.0).abs() < 1e-12);
        assert!((w[0].future[0].0.x - 2.1).abs() < 1e-12);
        let frames = Frames::of(&log);
        assert_eq!(frames.at(50).len(), 3);
        assert_eq!(frames.at(100).len(), 1);
        assert!(frames.at(500).is_empty() && frames.at(-1).is_empty());
    }
}
