//! AV2 benchmark windows (the official pedestrian benchmark).
//!
//! Windows are 70 steps (10 observed + 60 future) with stride 5 over the span of pedestrian
//! tracks with ≥ 70 states; a window is used if some such track covers it, and a pedestrian is
//! scored in it if its track covers all 70 steps. Categories are re-derived per window: a
//! neighbour must be present at the window's last observed step (tracks ending earlier are the
//! official "track fragments" and are dropped); tracks starting inside the observation window
//! keep their states up to its end; the ego track `AV` counts as a vehicle.
//!
//! [`Mode::Official`] reproduces the official code's use of future data: a *scored* neighbour's
//! 20 m test uses its position at the window's last step; in `risk` ordering the focal's position
//! and velocity come from the window's last two steps, each neighbour's position from its last
//! window state and its velocity from its observed steps 9 → 10 (or its last two states when
//! shorter). [`Mode::Causal`] uses only observed data: p_T and (p_T − p_{T−1})/Δt for the focal,
//! each neighbour's newest observed position and its last observed velocity.

use glam::DVec2;

use super::frame::AgentFrame;
use super::social::{FocalTrack, Neighbour, type_code};
use crossloop_sim::tracks::av2::{ObjectType, Track, TrackLog, TrackState};

/// Observed steps.
pub const OBS_STEPS: usize = 10;
/// Future steps.
pub const FUTURE_STEPS: usize = 60;
/// Window length.
pub const WINDOW: usize = OBS_STEPS + FUTURE_STEPS;
/// Stride between window starts.
pub const STRIDE: usize = 5;

/// Which data the features may see.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Reproduce the official preprocessing (including its use of future positions).
    Official,
    /// Observed data only (what a closed loop can know).
    Causal,
}

/// One scored pedestrian in one window.
#[derive(Clone, Debug)]
pub struct WindowSample {
    /// Track id as in the parquet.
    pub track_id: String,
    /// First time step of the window.
    pub start_timestep: i64,
    /// The agent frame at the last observed step.
    pub frame: AgentFrame,
    /// Focal inputs.
    pub focal: FocalTrack,
    /// Candidate neighbours (before the 20 m test and ordering).
    pub neighbours: Vec<Neighbour>,
    /// The 60 future positions (world, m).
    pub ground_truth: Vec<DVec2>,
}

fn velocity(a: &TrackState, b: &TrackState) -> DVec2 {
    let dt = (b.timestep - a.timestep) as f64 / 10.0;
    (b.position - a.position) / dt
}

/// The window's states of `t` by official category, or `None` if dropped (absent, a fragment).
fn window_states(t: &Track, start: i64) -> Option<(bool, Vec<TrackState>)> {
    let obs_end = start + OBS_STEPS as i64 - 1;
    let end = start + WINDOW as i64 - 1;
    let (first, last) = (t.states.first()?.timestep, t.states.last()?.timestep);
    if last < start || first > obs_end || last < obs_end {
        return None;
    }
    let range = |a: i64, b: i64| {
        t.states
            .iter()
            .filter(|s| s.timestep >= a && s.timestep <= b)
            .copied()
            .collect::<Vec<_>>()
    };
    if first <= start {
        let scored = t.object_type == ObjectType::Pedestrian && last >= end && t.id != "AV";
        let full = if scored {
            range(start, end)
        } else {
            Vec::new()
        };
        // A track with missing time steps inside the window cannot be scored.
        Some(if full.len() == WINDOW {
            (true, full)
        } else {
            (false, range(start, obs_end))
        })
    } else {
        Some((false, range(first, obs_end)))
    }
    .filter(|(_, s)| !s.is_empty())
}

/// Every scored pedestrian of every benchmark window of `log`, in window then file order.
pub fn benchmark_samples(log: &TrackLog, mode: Mode) -> Vec<WindowSample> {
    let long: Vec<(i64, i64)> = log
        .tracks
        .iter()
        .filter(|t| t.object_type == ObjectType::Pedestrian && t.states.len() >= WINDOW)
        .filter_map(|t| Some((t.states.first()?.timestep, t.states.last()?.timestep + 1)))
        .collect();
    let Some(lo) = long.iter().map(|x| x.0).min() else {
        return Vec::new();
    };
    // Window starts on the stride grid from `lo`, only where a long track covers the window:
    // the work follows the data, not the span of time steps (sparse logs stay cheap).
    let stride = STRIDE as i64;
    let starts: std::collections::BTreeSet<i64> = long
        .iter()
        .flat_map(|&(a, b)| {
            let first = lo + (a - lo + stride - 1).div_euclid(stride) * stride;
            let last = b - WINDOW as i64;
            (0..)
                .map(move |k| first + k * stride)
                .take_while(move |&s| s <= last)
        })
        .collect();
    let mut out = Vec::new();
    for start in starts {
        let tracks: Vec<(&Track, bool, Vec<TrackState>)> = log
            .tracks
            .iter()
            .filter_map(|t| window_states(t, start).map(|(scored, s)| (t, scored, s)))
            .collect();
        for (focal, _, states) in tracks.iter().filter(|(_, scored, _)| *scored) {
            out.push(sample(focal, states, &tracks, start, mode));
        }
    }
    out
}

fn sample(
    focal: &Track,
    states: &[TrackState],
    tracks: &[(&Track, bool, Vec<TrackState>)],
    start: i64,
    mode: Mode,
) -> WindowSample {
    let obs = &states[..OBS_STEPS];
    let frame = AgentFrame::from_last_two(obs[OBS_STEPS - 2].position, obs[OBS_STEPS - 1].position);
    let (risk_position, risk_velocity) = match mode {
        Mode::Official => (
            states[states.len() - 1].position,
            velocity(&states[states.len() - 2], &states[states.len() - 1]),
        ),
        Mode::Causal => (
            obs[OBS_STEPS - 1].position,
            velocity(&obs[OBS_STEPS - 2], &obs[OBS_STEPS - 1]),
        ),
    };
    let neighbours = tracks
        .iter()
        .filter(|(t, _, _)| t.id != focal.id)
        .filter_map(|(t, _, s)| {
            let code = type_code(t.object_type)?;
            let observed: Vec<&TrackState> = s.iter().take(OBS_STEPS).collect();
            let newest_obs = *observed.last()?;
            let (reference_position, risk_velocity) = match mode {
                Mode::Official => {
                    let v = if s.len() > 2 {
                        if s.len() > OBS_STEPS {
                            velocity(&s[OBS_STEPS - 2], &s[OBS_STEPS - 1])
                        } else {
                            velocity(&s[s.len() - 2], &s[s.len() - 1])
                        }
                    } else {
                        s[s.len() - 1].velocity_mps
                    };
                    (s[s.len() - 1].position, v)
                }
                Mode::Causal => {
                    let v = if observed.len() >= 2 {
                        velocity(observed[observed.len() - 2], newest_obs)
                    } else {
                        newest_obs.velocity_mps
                    };
                    (newest_obs.position, v)
                }
            };
            Some(Neighbour {
                type_code: code,
                positions_newest_first: observed.iter().rev().map(|s| s.position).collect(),
                reference_position,
                risk_velocity,
            })
        })
        .collect();
    WindowSample {
        track_id: focal.id.clone(),
        start_timestep: start,
        frame,
        focal: FocalTrack {
            observed: obs.iter().map(|s| s.position).collect(),
            risk_position,
            risk_velocity,
        },
        neighbours,
        ground_truth: states[OBS_STEPS..].iter().map(|s| s.position).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(id: &str, object_type: ObjectType, steps: impl Iterator<Item = i64>) -> Track {
        let states = steps
            .map(|t| TrackState {
                timestep: t,
                position: DVec2::new(t as f64 * 0.1, 0.0),
                heading_rad: 0.0,
                velocity_mps: DVec2::new(1.0, 0.0),
                observed: true,
            })
            .collect();
        Track {
            id: id.into(),
            object_type,
            category: 2,
            states,
        }
    }

    #[test]
    fn windows_score_only_complete_pedestrian_tracks() {
        let log = TrackLog {
            city: None,
            scenario_id: "s".into(),
            tracks: vec![
                track("walker", ObjectType::Pedestrian, 0..80),
                track(
                    "gappy",
                    ObjectType::Pedestrian,
                    (0..80).filter(|t| *t != 40),
                ),
                track("car", ObjectType::Vehicle, 0..80),
                track("fragment", ObjectType::Pedestrian, 0..5),
            ],
        };
        let samples = benchmark_samples(&log, Mode::Causal);
        // Window starts 0, 5, 10 (80 steps); only `walker` is complete (`gappy` misses step 40).
        let ids: Vec<(&str, i64)> = samples
            .iter()
            .map(|s| (s.track_id.as_str(), s.start_timestep))
            .collect();
        assert_eq!(ids, vec![("walker", 0), ("walker", 5), ("walker", 10)]);
        // The vehicle and the gappy pedestrian are neighbours; the fragment (gone before step 9) is not.
        assert_eq!(samples[0].neighbours.len(), 2);
        assert_eq!(samples[0].ground_truth.len(), FUTURE_STEPS);
    }

    #[test]
    fn sparse_time_steps_cost_what_the_data_holds() {
        // Two complete walkers 10¹² steps apart: windows only where the tracks are.
        let far = 1_000_000_000_000;
        let log = TrackLog {
            city: None,
            scenario_id: "s".into(),
            tracks: vec![
                track("early", ObjectType::Pedestrian, 0..70),
                track("late", ObjectType::Pedestrian, far..far + 70),
            ],
        };
        let ids: Vec<(String, i64)> = benchmark_samples(&log, Mode::Causal)
            .into_iter()
            .map(|s| (s.track_id, s.start_timestep))
            .collect();
        assert_eq!(ids, vec![("early".into(), 0), ("late".into(), far)]);
    }
}
