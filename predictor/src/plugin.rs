//! The prediction plugin: every tick, one batched prediction over every pedestrian with at least
//! two observations, from *observed* histories and the map (causal features); pedestrians seen
//! once get a stationary prediction; vehicles get constant velocity. Writes each agent's
//! `Prediction` component in the Prediction phase.
//!
//! Plug in your own predictor by implementing [`TrajectoryPredictor`]:
//!
//! ```
//! use crossloop_predictor::PredictorError;
//! use crossloop_predictor::plugin::{Scene, TrajectoryPredictor};
//! use glam::DVec2;
//!
//! /// Predicts that every pedestrian walks on at 1.4 m/s toward +x.
//! struct Eastward;
//!
//! impl TrajectoryPredictor for Eastward {
//!     fn name(&self) -> &str {
//!         "eastward"
//!     }
//!     fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
//!         Ok(scene.pedestrians.iter().map(|&i| {
//!             let p = *scene.tracks[i].history.last().unwrap_or(&DVec2::ZERO);
//!             (1..=60).map(|k| p + DVec2::X * 0.14 * k as f64).collect()
//!         }).collect())
//!     }
//! }
//! // app.add_plugins(PredictorPlugin::new(Box::new(Eastward)));
//! ```

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use crossloop_sim::components::{
    AgentId, AgentKind, ObservedHistory, PREDICTION_STEPS, Prediction,
};
use crossloop_sim::fault::{Fault, RunFault};
use crossloop_sim::map::RoadMap;
use crossloop_sim::world::Clock;
use crossloop_sim::{SimTick, TickSystems};
use glam::DVec2;

use crate::fast::FastSnapshot;
use crate::features::social::{FocalTrack, Neighbour, keep_newest, social_matrix};
use crate::features::{AgentFrame, MapVectors, Selection};
use crate::model::SnapshotInput;
use crate::{PredictorError, cvm, decode};

/// One agent as observed this tick.
#[derive(Clone, Debug)]
pub struct ObservedTrack {
    /// Agent id.
    pub id: AgentId,
    /// Kind.
    pub kind: AgentKind,
    /// Observed positions, oldest first (≤ 10, world, m).
    pub history: Vec<DVec2>,
}

/// What a predictor sees: every observed agent and the map.
pub struct Scene<'a> {
    /// Current tick.
    pub tick: u64,
    /// Every observed agent (pedestrians, vehicles, the ego).
    pub tracks: &'a [ObservedTrack],
    /// Indices into `tracks` of the pedestrians to predict (each has ≥ 2 observations).
    pub pedestrians: &'a [usize],
    /// The map's Snapshot vectors.
    pub map: &'a MapVectors,
}

/// A pedestrian trajectory predictor usable in the loop.
pub trait TrajectoryPredictor: Send + Sync + 'static {
    /// Name used in reports.
    fn name(&self) -> &str;
    /// 60 future world positions (0.1 s apart) for each of `scene.pedestrians`, in order.
    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError>;
}

/// A shared predictor predicts as the one it shares.
impl<T: TrajectoryPredictor> TrajectoryPredictor for Arc<T> {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        (**self).predict(scene)
    }
}

/// Constant velocity from the last two observations.
pub struct CvmPredictor;

impl TrajectoryPredictor for CvmPredictor {
    fn name(&self) -> &str {
        "cvm"
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        Ok(scene
            .pedestrians
            .iter()
            .map(|&i| {
                let h = &scene.tracks[i].history;
                cvm::predict(h[h.len() - 2], h[h.len() - 1])
            })
            .collect())
    }
}

/// Snapshot on causal features, run with the fast CPU engine.
pub struct SnapshotPredictor {
    engine: Arc<FastSnapshot>,
    selection: Selection,
    /// Time spent building features and in the network, for profiling.
    timings: std::sync::Mutex<(Duration, Duration)>,
}

impl SnapshotPredictor {
    /// Wraps loaded weights; `selection` must match how the weights were trained.
    pub fn new(model: &crate::Snapshot, selection: Selection) -> Self {
        Self::with_engine(Arc::new(FastSnapshot::from_model(model)), selection)
    }

    /// Shares an engine already prepared (e.g. across the runs of a comparison).
    pub fn with_engine(engine: Arc<FastSnapshot>, selection: Selection) -> Self {
        Self {
            engine,
            selection,
            timings: Default::default(),
        }
    }

    /// (feature building, network) time accumulated so far.
    pub fn timings(&self) -> (Duration, Duration) {
        self.timings.lock().map(|t| *t).unwrap_or_default()
    }

    fn features(&self, scene: &Scene<'_>) -> (SnapshotInput, Vec<AgentFrame>) {
        let mut input = SnapshotInput::default();
        let mut frames = Vec::with_capacity(scene.pedestrians.len());
        for &i in scene.pedestrians {
            let t = &scene.tracks[i];
            let h = &t.history;
            let (prev, last) = (h[h.len() - 2], h[h.len() - 1]);
            let frame = AgentFrame::from_last_two(prev, last);
            let focal = FocalTrack {
                observed: h.clone(),
                risk_position: last,
                risk_velocity: (last - prev) / 0.1,
            };
            let neighbours: Vec<Neighbour> = scene
                .tracks
                .iter()
                .filter(|o| {
                    o.id != t.id && o.history.last().is_some_and(|p| p.distance(last) <= 20.0)
                })
                .map(|o| {
                    let newest = o.history[o.history.len() - 1];
                    let v = if o.history.len() >= 2 {
                        (newest - o.history[o.history.len() - 2]) / 0.1
                    } else {
                        DVec2::ZERO
                    };
                    Neighbour {
                        type_code: if o.kind == AgentKind::Pedestrian {
                            -0.6
                        } else {
                            0.6
                        },
                        positions_newest_first: o.history.iter().rev().copied().collect(),
                        reference_position: newest,
                        risk_velocity: v,
                    }
                })
                .collect();
            let mut social = social_matrix(&frame, &focal, &neighbours, self.selection);
            keep_newest(&mut social, h.len());
            input.push(&social, &scene.map.matrix(&frame));
            frames.push(frame);
        }
        (input, frames)
    }
}

impl TrajectoryPredictor for SnapshotPredictor {
    fn name(&self) -> &str {
        "snapshot"
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        let t0 = Instant::now();
        let (input, frames) = self.features(scene);
        let t1 = Instant::now();
        let out = self.engine.forward(&input)?;
        let preds = frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                decode::positions(out.sample(i))
                    .into_iter()
                    .map(|q| f.to_world(q))
                    .collect()
            })
            .collect();
        if let Ok(mut t) = self.timings.lock() {
            t.0 += t1 - t0;
            t.1 += t1.elapsed();
        }
        Ok(preds)
    }
}

/// The realised future from an earlier run with the same seed (an upper bound on prediction);
/// valid only where pedestrians do not react to the ego.
pub struct OraclePredictor {
    futures: crossloop_sim::record::Positions,
}

impl OraclePredictor {
    /// From the true positions of a first pass.
    pub fn from_log(log: &crossloop_sim::record::RunLog) -> Self {
        Self {
            futures: log.positions(),
        }
    }
}

impl TrajectoryPredictor for OraclePredictor {
    fn name(&self) -> &str {
        "oracle"
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        Ok(scene
            .pedestrians
            .iter()
            .map(|&i| {
                let t = &scene.tracks[i];
                let now = *t.history.last().unwrap_or(&DVec2::ZERO);
                match self.futures.get(&t.id) {
                    Some(track) => crossloop_sim::record::realised_future(
                        track,
                        scene.tick,
                        PREDICTION_STEPS,
                        now,
                    ),
                    None => vec![now; PREDICTION_STEPS],
                }
            })
            .collect())
    }
}

fn stationary(history: &[DVec2]) -> Vec<DVec2> {
    vec![*history.last().unwrap_or(&DVec2::ZERO); PREDICTION_STEPS]
}

pub use crossloop_sim::record::FALLBACK;

/// The predictor in the loop.
#[derive(Resource)]
pub struct ActivePredictor(pub Box<dyn TrajectoryPredictor>);

/// The names written into predictions, made once.
#[derive(Resource)]
pub struct PredictionNames {
    /// The active predictor's name.
    pub active: Arc<str>,
    /// Constant velocity (vehicles).
    pub cvm: Arc<str>,
    /// The single-observation fallback ([`FALLBACK`]).
    pub fallback: Arc<str>,
}

/// The map's Snapshot vectors, built once when the plugin starts.
#[derive(Resource)]
pub struct MapFeatures(pub MapVectors);

/// Adds a predictor to the Prediction phase.
pub struct PredictorPlugin {
    predictor: std::sync::Mutex<Option<Box<dyn TrajectoryPredictor>>>,
}

impl PredictorPlugin {
    /// A plugin running `predictor`.
    pub fn new(predictor: Box<dyn TrajectoryPredictor>) -> Self {
        Self {
            predictor: std::sync::Mutex::new(Some(predictor)),
        }
    }
}

impl Plugin for PredictorPlugin {
    fn build(&self, app: &mut App) {
        let Some(p) = self.predictor.lock().ok().and_then(|mut p| p.take()) else {
            return;
        };
        let vectors = app
            .world()
            .get_resource::<RoadMap>()
            .map(MapVectors::from_map);
        if let Some(v) = vectors {
            app.insert_resource(MapFeatures(v));
        }
        app.insert_resource(PredictionNames {
            active: p.name().into(),
            cvm: "cvm".into(),
            fallback: FALLBACK.into(),
        })
        .insert_resource(ActivePredictor(p))
        .add_systems(SimTick, predict.in_set(TickSystems::Prediction));
    }
}

/// Checks a predictor's answer: one trajectory of [`PREDICTION_STEPS`] finite points per
/// pedestrian asked for; the error names the first agent whose trajectory is unusable.
pub fn check_predictions(
    scene: &Scene<'_>,
    predicted: &[Vec<DVec2>],
) -> Result<(), (Option<AgentId>, String)> {
    if predicted.len() != scene.pedestrians.len() {
        return Err((
            None,
            format!(
                "returned {} trajectories for {} pedestrians",
                predicted.len(),
                scene.pedestrians.len()
            ),
        ));
    }
    for (&i, traj) in scene.pedestrians.iter().zip(predicted) {
        let id = scene.tracks[i].id;
        if traj.len() != PREDICTION_STEPS {
            return Err((
                Some(id),
                format!("returned {} points (needs {PREDICTION_STEPS})", traj.len()),
            ));
        }
        let ok = |p: &DVec2| {
            crossloop_sim::limits::coord_ok(p.x) && crossloop_sim::limits::coord_ok(p.y)
        };
        if let Some(k) = traj.iter().position(|p| !ok(p)) {
            let what = if traj[k].is_finite() {
                format!(
                    "is beyond the coordinate limit of ±{} m",
                    crossloop_sim::limits::MAX_COORD_M
                )
            } else {
                "is not finite".to_string()
            };
            return Err((Some(id), format!("point {} {what} ({})", k + 1, traj[k])));
        }
    }
    Ok(())
}

/// Writes this tick's predictions; a failed or malformed prediction is a fault of the run.
pub fn predict(
    clock: Res<Clock>,
    predictor: Res<ActivePredictor>,
    names: Res<PredictionNames>,
    map: Option<Res<MapFeatures>>,
    mut fault: ResMut<RunFault>,
    mut agents: Query<(&AgentId, &AgentKind, &ObservedHistory, &mut Prediction)>,
) {
    let Some(map) = map else { return };
    if fault.get().is_some() {
        return;
    }
    let mut tracks: Vec<ObservedTrack> = agents
        .iter()
        .filter(|(_, _, h, _)| !h.states().is_empty())
        .map(|(id, kind, h, _)| ObservedTrack {
            id: *id,
            kind: *kind,
            history: h.states().iter().map(|s| s.position).collect(),
        })
        .collect();
    tracks.sort_by_key(|t| t.id);
    let pedestrians: Vec<usize> = (0..tracks.len())
        .filter(|&i| tracks[i].kind == AgentKind::Pedestrian && tracks[i].history.len() >= 2)
        .collect();
    let scene = Scene {
        tick: clock.tick,
        tracks: &tracks,
        pedestrians: &pedestrians,
        map: &map.0,
    };
    let predicted = if pedestrians.is_empty() {
        Vec::new()
    } else {
        let checked = predictor
            .0
            .predict(&scene)
            .map_err(|e| (None, e.to_string()))
            .and_then(|p| check_predictions(&scene, &p).map(|()| p));
        match checked {
            Ok(p) => p,
            Err((agent, message)) => {
                fault.raise(Fault {
                    tick: clock.tick,
                    agent,
                    what: format!("predictor `{}`: {message}", predictor.0.name()),
                });
                return;
            }
        }
    };
    let mut by_id: BTreeMap<AgentId, Vec<DVec2>> = pedestrians
        .iter()
        .zip(predicted)
        .map(|(&i, p)| (tracks[i].id, p))
        .collect();
    for (id, kind, hist, mut pred) in &mut agents {
        let Some(h) = hist.latest() else {
            continue;
        };
        let pred = &mut *pred;
        pred.made_at_tick = clock.tick;
        match kind {
            AgentKind::Pedestrian => match by_id.remove(id) {
                Some(p) => {
                    pred.predictor = names.active.clone();
                    pred.positions = p;
                }
                None => {
                    pred.predictor = names.fallback.clone();
                    pred.positions = stationary(&[h.position]);
                }
            },
            AgentKind::Vehicle | AgentKind::Ego => {
                pred.predictor = names.cvm.clone();
                pred.positions.clear();
                pred.positions.extend(
                    (1..=PREDICTION_STEPS).map(|k| h.position + h.velocity_mps * 0.1 * k as f64),
                );
            }
        }
    }
}
