//! Perception: what the ego's sensors and tracker make of the world. Predictor and planner read
//! only the observed tracks it writes (`ObservedHistory`); metrics keep using the truth.
//!
//! Each tick, for every agent but the ego (in id order): visible? (range, field of view, line of
//! sight, `sight`), detected? (drop-outs and bursts), then the tracker (`tracker`: noise, bias,
//! start latency, coasting, α–β estimate). [`SensorModel::perfect`] — the default — sees every
//! agent exactly from its first tick. The ego knows its own state exactly.
//!
//! A swap-in perception replaces [`PerceptionPlugin`] with its own system in
//! `TickSystems::Perception` that writes `ObservedHistory`.

pub mod sight;
pub mod tracker;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use glam::DVec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::components::{
    AgentId, AgentKind, Ego, Footprint, ObservedHistory, ObservedState, Pose, Velocity,
};
use crate::record::{PerceptionTick, RunLog, Sighting};
use crate::world::{Clock, SimConfig, TickSystems};
use sight::{Occluders, Sensor};
use tracker::{Track, Truth};

/// How the ego's sensors and tracker turn true states into observed tracks (SI units).
#[derive(Resource, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    /// Detection range, sensor to an agent's centre (m; `None`: unlimited).
    pub range_m: Option<f64>,
    /// Horizontal field of view centred on the ego's heading (rad; ≥ 2π: all around).
    pub fov_rad: f64,
    /// Sensor position ahead of the ego's centre (m).
    pub mount_forward_m: f64,
    /// Whether vehicles, obstacles and static occluders block the line of sight.
    pub occlusion: bool,
    /// Outline points (of 8: corners and edge midpoints) that must be in sight to see an agent.
    pub min_visible_points: usize,
    /// Gaussian position noise per axis, one standard deviation (m).
    pub noise_sigma_m: f64,
    /// Gaussian heading noise, one standard deviation (rad).
    pub heading_sigma_rad: f64,
    /// Position bias along the agent's heading (m; negative: behind its centre).
    pub bias_along_heading_m: f64,
    /// Probability that a visible agent is missed in a tick.
    pub dropout_p: f64,
    /// Probability per tick that a burst of misses starts for a visible agent.
    pub burst_p: f64,
    /// Mean length of a burst (s).
    pub burst_mean_s: f64,
    /// Time of consecutive detections before a track exists (s; rounded to ticks).
    pub start_latency_s: f64,
    /// How long a track coasts after its last detection before it ends (s).
    pub keep_s: f64,
    /// α–β tracker position gain (1: publish the detection as it is).
    pub tracker_alpha: f64,
    /// α–β tracker velocity gain.
    pub tracker_beta: f64,
    /// Static occluders (buildings, walls, hedges): polygons in the world frame.
    pub occluders: Vec<Vec<DVec2>>,
}

impl SensorModel {
    /// Sees everything exactly, from the first tick, through anything.
    pub fn perfect() -> Self {
        Self {
            range_m: None,
            fov_rad: std::f64::consts::TAU,
            mount_forward_m: 1.0,
            occlusion: false,
            min_visible_points: 2,
            noise_sigma_m: 0.0,
            heading_sigma_rad: 0.0,
            bias_along_heading_m: 0.0,
            dropout_p: 0.0,
            burst_p: 0.0,
            burst_mean_s: 0.5,
            start_latency_s: 0.0,
            keep_s: 0.0,
            tracker_alpha: 0.5,
            tracker_beta: 0.1,
            occluders: Vec::new(),
        }
    }

    /// A car's sensor suite as a default for realistic runs: 80 m all around (roof lidar
    /// above the windscreen), occlusion, σ = 0.1 m, 2 % drop-outs, 0.2 s to start a track,
    /// tracks kept 0.5 s.
    pub fn realistic() -> Self {
        Self {
            range_m: Some(80.0),
            occlusion: true,
            noise_sigma_m: 0.1,
            heading_sigma_rad: 0.05,
            dropout_p: 0.02,
            start_latency_s: 0.2,
            keep_s: 0.5,
            ..Self::perfect()
        }
    }

    /// Whether the model is the perfect sensor (nothing to compute but copies).
    pub fn is_perfect(&self) -> bool {
        let p = Self::perfect();
        self.range_m == p.range_m
            && self.fov_rad >= p.fov_rad
            && !self.occlusion
            && self.noise_sigma_m == 0.0
            && self.heading_sigma_rad == 0.0
            && self.bias_along_heading_m == 0.0
            && self.dropout_p == 0.0
            && self.burst_p == 0.0
            && self.start_latency_s == 0.0
    }
}

impl SensorModel {
    /// A short label: `perfect`, or the settings that differ from the perfect sensor.
    pub fn label(&self) -> String {
        if self.is_perfect() {
            return "perfect".into();
        }
        let p = Self::perfect();
        let mut parts = Vec::new();
        if let Some(r) = self.range_m {
            parts.push(format!("range {r} m"));
        }
        if self.fov_rad < p.fov_rad {
            parts.push(format!("fov {:.0}°", self.fov_rad.to_degrees()));
        }
        if self.occlusion {
            parts.push("occlusion".into());
        }
        for (name, v, unit) in [
            ("σ", self.noise_sigma_m, " m"),
            ("heading σ", self.heading_sigma_rad.to_degrees(), "°"),
            ("bias", self.bias_along_heading_m, " m"),
            ("drop-out", self.dropout_p, ""),
            ("burst", self.burst_p, ""),
            ("latency", self.start_latency_s, " s"),
        ] {
            if v != 0.0 {
                parts.push(format!("{name} {}{unit}", (v * 1000.0).round() / 1000.0));
            }
        }
        parts.join(", ")
    }
}

impl Default for SensorModel {
    fn default() -> Self {
        Self::perfect()
    }
}

/// Perception's own random stream (seeded from the run's seed), so that noise draws never
/// change the traffic's.
#[derive(Resource, Debug)]
pub struct PerceptionRng(pub ChaCha8Rng);

/// Adds the perception phase with a sensor model.
#[derive(Default)]
pub struct PerceptionPlugin {
    /// The sensor model.
    pub model: SensorModel,
}

impl Plugin for PerceptionPlugin {
    fn build(&self, app: &mut App) {
        let seed = app
            .world()
            .get_resource::<SimConfig>()
            .map_or(0, |c| c.seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        app.insert_resource(self.model.clone())
            .insert_resource(PerceptionRng(rng))
            .add_systems(
                crate::world::SimTick,
                observe.in_set(TickSystems::Perception),
            );
    }
}

/// Agents perception looks at.
type Targets<'a> = (
    Entity,
    &'a AgentId,
    &'a AgentKind,
    &'a Pose,
    &'a Velocity,
    &'a Footprint,
    &'a mut ObservedHistory,
    &'a mut Track,
);

/// What the perfect sensor needs: the true state and the history it copies it into.
type Copies<'a> = (&'a Pose, &'a Velocity, &'a mut ObservedHistory);

/// Writes this tick's observed tracks and records what was visible, detected and tracked.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn observe(
    clock: Res<Clock>,
    config: Res<SimConfig>,
    model: Res<SensorModel>,
    mut rng: ResMut<PerceptionRng>,
    mut log: ResMut<RunLog>,
    mut ego: Query<(&Pose, &Velocity, &mut ObservedHistory), With<Ego>>,
    mut queries: ParamSet<(
        Query<Targets<'_>, Without<Ego>>,
        Query<Copies<'_>, Without<Ego>>,
    )>,
) {
    let mut sensor = None;
    for (pose, vel, mut hist) in &mut ego {
        hist.push(ObservedState::exact(clock.tick, pose, vel));
        sensor = Some(Sensor {
            origin: pose.position + DVec2::from_angle(pose.heading_rad) * model.mount_forward_m,
            heading_rad: pose.heading_rad,
        });
    }
    let mut sightings = Vec::new();
    let all_seen = model.is_perfect();
    if all_seen {
        // A narrow query: the copy is all the perfect sensor does, on every agent every tick.
        for (pose, vel, mut hist) in &mut queries.p1() {
            hist.push(ObservedState::exact(clock.tick, pose, vel));
        }
    } else {
        let mut agents = queries.p0();
        let occluders = match sensor {
            Some(s) if model.occlusion => {
                let reach = model.range_m.unwrap_or(f64::INFINITY) + 15.0;
                let boxes = agents
                    .iter()
                    .filter(|(_, _, k, p, ..)| {
                        **k == AgentKind::Vehicle
                            && p.position.distance_squared(s.origin) <= reach * reach
                    })
                    .map(|(_, id, _, p, _, f, ..)| (*id, p.position, p.heading_rad, *f));
                Some(Occluders::new(s.origin, boxes, &model.occluders))
            }
            _ => None,
        };
        // Id order, so that the random draws do not depend on storage order.
        let mut order: Vec<(AgentId, Entity)> = agents.iter().map(|(e, id, ..)| (*id, e)).collect();
        order.sort_unstable_by_key(|(id, _)| *id);
        let enough = model.min_visible_points.clamp(1, 8);
        let dt = clock.dt_s;
        for (_, entity) in order {
            let Ok((_, id, _, pose, vel, fp, mut hist, mut track)) = agents.get_mut(entity) else {
                continue;
            };
            let visible = sensor.is_none_or(|s| {
                sight::in_view(
                    &s,
                    pose.position,
                    model.range_m.unwrap_or(f64::INFINITY),
                    model.fov_rad,
                ) && occluders.as_ref().is_none_or(|o| {
                    o.points_in_sight(*id, pose.position, pose.heading_rad, fp, enough) >= enough
                })
            });
            let detected = visible && !tracker::dropped(&model, &mut track, dt, &mut rng.0);
            let truth = Truth {
                position: pose.position,
                heading_rad: pose.heading_rad,
                velocity_mps: vel.linear_mps,
            };
            let tracked = tracker::update(
                &model, &mut track, &mut hist, clock.tick, dt, truth, detected, &mut rng.0,
            );
            if config.record {
                sightings.push(Sighting {
                    id: *id,
                    visible,
                    detected,
                    tracked,
                });
            }
        }
    }
    if config.record {
        sightings.sort_unstable_by_key(|s| s.id);
        log.perception.push(PerceptionTick {
            tick: clock.tick,
            all_seen,
            sightings,
        });
    }
}
