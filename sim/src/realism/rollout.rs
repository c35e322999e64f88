//! Behaviour models taking a logged pedestrian over from its history, with the rest of the log
//! replayed around it: the log itself (the ceiling), constant velocity (the floor), the
//! straight-leg walker of `agents::pedestrian`, and the headed walker of `agents::walker`.

use glam::DVec2;
use rand_chacha::ChaCha8Rng;

use super::features::DT_S;
use super::windows::{FUTURE_STEPS, Frames, Window};
use crate::agents::AgentGrid;
use crate::agents::pedestrian::{self, PedestrianBehaviour, Scratch};
use crate::agents::walker::{self, Gait, Intent, STANDING_MPS, Sway, WalkerParams, WalkerState};
use crate::geometry::wrap_angle;

/// A behaviour model the realism score rolls out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Model {
    /// The logged future, every rollout.
    Oracle,
    /// The logged velocity at the start, held.
    ConstantVelocity,
    /// The straight-leg walker: one leg along its logged direction of motion at its logged
    /// speed, avoiding other pedestrians and vehicle footprints (the model every scenario
    /// pedestrian walked with before the headed one).
    Legs,
    /// The headed walker with these parameters, heading on along its logged direction of motion.
    Headed(WalkerParams),
}

impl Model {
    /// Every model's name, in report order.
    pub const NAMES: [&'static str; 4] = ["headed", "legs", "cvm", "oracle"];

    /// Name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Oracle => "oracle",
            Self::ConstantVelocity => "cvm",
            Self::Legs => "legs",
            Self::Headed(_) => "headed",
        }
    }

    /// The model of `name` (the headed walker with `params`).
    pub fn parse(name: &str, params: WalkerParams) -> Option<Self> {
        match name {
            "oracle" => Some(Self::Oracle),
            "cvm" => Some(Self::ConstantVelocity),
            "legs" => Some(Self::Legs),
            "headed" => Some(Self::Headed(params)),
            _ => None,
        }
    }

    /// Whether every rollout of a window is the same (so one is enough).
    pub fn deterministic(self) -> bool {
        !matches!(self, Self::Headed(_))
    }

    /// One rollout of `w`: the [`FUTURE_STEPS`] (position, heading) after its start; a
    /// stochastic model draws from `rng`.
    pub fn rollout(self, w: &Window, frames: &Frames, rng: &mut ChaCha8Rng) -> Vec<(DVec2, f64)> {
        let (p0, h0) = w.history[w.history.len() - 1];
        match self {
            Self::Oracle => w.future.clone(),
            Self::ConstantVelocity => (1..=FUTURE_STEPS)
                .map(|k| (p0 + w.velocity_mps * (k as f64 * DT_S), h0))
                .collect(),
            Self::Legs => legs(w, frames, p0, h0),
            Self::Headed(params) => headed(w, frames, &params, rng),
        }
    }
}

/// The straight-leg walker from the window's start state, stepped among the logged agents.
fn legs(w: &Window, frames: &Frames, p0: DVec2, h0: f64) -> Vec<(DVec2, f64)> {
    let speed = w.velocity_mps.length();
    let waypoints = if speed < STANDING_MPS {
        vec![p0]
    } else {
        let reach = speed * FUTURE_STEPS as f64 * DT_S + 10.0;
        vec![p0, p0 + w.velocity_mps / speed * reach]
    };
    let mut b = PedestrianBehaviour::new(waypoints, speed.max(STANDING_MPS), None);
    let (mut p, mut v, mut h) = (p0, w.velocity_mps, h0);
    let mut grid = AgentGrid::default();
    let mut scratch = Scratch::default();
    let mut out = Vec::with_capacity(FUTURE_STEPS);
    for k in 0..FUTURE_STEPS {
        grid.clear();
        grid.extend(frames.at(w.start + k as i64).iter().copied());
        let now = k as f64 * DT_S;
        v = pedestrian::step(&mut b, w.id, p, v, &grid, None, now, DT_S, &mut scratch);
        p += v * DT_S;
        if v.length_squared() > 1e-4 {
            h = v.y.atan2(v.x);
        }
        out.push((p, h));
    }
    out
}

/// The headed walker taken over at the window's start: its logged position and speed, moving
/// along its logged direction of motion with its logged yaw rate, its preferred speed the
/// logged one when it walks (else drawn); heading on that way, pushed by the logged agents
/// around it. The reported heading keeps the logged offset between the body's heading and the
/// direction of motion (a tracker's box is seldom exactly aligned with the walk).
fn headed(
    w: &Window,
    frames: &Frames,
    params: &WalkerParams,
    rng: &mut ChaCha8Rng,
) -> Vec<(DVec2, f64)> {
    let n = w.history.len();
    let (p0, h0) = w.history[n - 1];
    let speed = w.velocity_mps.length();
    let walking = speed >= STANDING_MPS;
    let gait = if walking {
        Gait::Walking
    } else {
        Gait::Standing {
            until_s: params.draw_stand_s(rng),
        }
    };
    let direction = if walking {
        w.velocity_mps / speed
    } else {
        DVec2::from_angle(h0)
    };
    let offset = wrap_angle(h0 - direction.to_angle());
    let mut s = WalkerState {
        position: p0,
        heading_rad: direction.to_angle(),
        speed_mps: if walking { speed } else { 0.0 },
        accel_mps2: 0.0,
        yaw_rate_radps: wrap_angle(h0 - w.history[n - 3].1) / (2.0 * DT_S),
        preferred_mps: if walking {
            speed
        } else {
            params.draw_speed_mps(rng)
        },
        speed_noise_mps: 0.0,
        heading_noise_rad: 0.0,
        gait,
        sway: if walking {
            Sway::default()
        } else {
            Sway::moving_at(w.velocity_mps, params)
        },
    };
    let mut grid = AgentGrid::default();
    let mut near_cars = Vec::new();
    let mut out = Vec::with_capacity(FUTURE_STEPS);
    for k in 0..FUTURE_STEPS {
        grid.clear();
        grid.extend(frames.at(w.start + k as i64).iter().copied());
        pedestrian::vehicle_contacts(s.position, &grid, &mut near_cars);
        let push = pedestrian::closing_push(w.id, s.position, s.velocity(), &grid, &near_cars);
        let intent = Intent {
            direction,
            speed_cap_mps: f64::INFINITY,
            goal_m: f64::INFINITY,
            push_mps2: push,
        };
        walker::step(&mut s, params, &intent, k as f64 * DT_S, DT_S, rng);
        out.push((s.position, wrap_angle(s.heading_rad + offset)));
    }
    out
}
