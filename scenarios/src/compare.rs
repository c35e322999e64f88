//! Paired predictor comparison: the same scenario and seeds with each predictor in the loop and
//! the prediction-aware planner, accuracy and safety side by side, and deltas against `none`.

use std::fmt::Write as _;
use std::sync::Arc;

use crossloop_predictor::PredictorError;
use crossloop_predictor::external::ExternalPredictor;
use crossloop_predictor::fast::FastSnapshot;
use crossloop_predictor::features::Selection;
use crossloop_predictor::plugin::{
    CvmPredictor, OraclePredictor, PredictorPlugin, SnapshotPredictor, TrajectoryPredictor,
};
use crossloop_sim::metrics::SafetyMetrics;
use crossloop_sim::metrics::accuracy::AccuracyMetrics;
use crossloop_sim::peer::PeerSpec;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::format::{PlannerName, Scenario, ScenarioError};
use crate::runner::PlannerChoice;
use crate::runner::{OracleCheck, RunOptions, RunOutput, RunReport, planner_for, run_with};
use crossloop_planner::PlannerKind;
use crossloop_planner::probe::PlanningProbe;
use crossloop_sim::components::{AgentId, AgentKind};
use crossloop_sim::record::{ReplayStarts, RunLog};
use glam::DVec2;
use std::collections::{BTreeMap, BTreeSet};

/// A predictor to put in the loop.
#[derive(Clone)]
pub enum PredictorChoice {
    /// No prediction: the planner sees current positions only.
    None,
    /// Constant velocity.
    Cvm,
    /// Snapshot with these weights (distance selection), prepared once for every run.
    Snapshot(Arc<FastSnapshot>),
    /// The realised future of the same seed: a first pass without prediction, re-run until the
    /// future it is given is the one its run realises.
    Oracle,
    /// A predictor in another process (`exec:…`), started once per run.
    External(Arc<PeerSpec>),
    /// A predictor of the user's, made by its factory.
    Custom(NamedPredictor),
}

/// Makes a fresh predictor for one run on the map named by the argument.
pub type MakePredictor =
    dyn Fn(&str) -> Result<Box<dyn TrajectoryPredictor>, PredictorError> + Send + Sync;

/// A predictor registered by name: a factory called once per run.
#[derive(Clone)]
pub struct NamedPredictor {
    /// The name it is chosen by (and reported under).
    pub name: Arc<str>,
    /// Makes one.
    pub make: Arc<MakePredictor>,
}

impl PredictorChoice {
    /// The Snapshot weights' identity, when this is Snapshot with named weights.
    pub fn weights(&self) -> Option<&crossloop_predictor::default_weights::WeightsId> {
        match self {
            PredictorChoice::Snapshot(engine) => engine.id(),
            _ => None,
        }
    }

    /// Report name.
    pub fn name(&self) -> std::borrow::Cow<'static, str> {
        match self {
            PredictorChoice::None => "none".into(),
            PredictorChoice::Cvm => "cvm".into(),
            PredictorChoice::Snapshot(_) => "snapshot".into(),
            PredictorChoice::Oracle => "oracle".into(),
            PredictorChoice::External(spec) => spec.label().into(),
            PredictorChoice::Custom(p) => p.name.to_string().into(),
        }
    }
}

/// One paired run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompareRun {
    /// Predictor name.
    pub predictor: String,
    /// Seed.
    pub seed: u64,
    /// The Snapshot weights (name + SHA-256), when Snapshot predicted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<crossloop_predictor::default_weights::WeightsId>,
    /// Closed-loop accuracy.
    pub accuracy: AccuracyMetrics,
    /// Safety, comfort and efficiency.
    pub safety: SafetyMetrics,
    /// The whole run report with its recording (`compare --record predictions`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub report: Option<Box<RunReport>>,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Scenario name.
    pub scenario: String,
    /// The planner of every run.
    #[serde(default)]
    pub planner: String,
    /// Runs in (predictor, seed) order.
    pub runs: Vec<CompareRun>,
}

/// Runs one scenario with `choice` in the loop and the prediction-aware planner.
pub fn run_with_predictor(
    scenario: &Scenario,
    seed: u64,
    choice: &PredictorChoice,
) -> Result<RunOutput, ScenarioError> {
    run_predicting(scenario, seed, None, choice)
}

/// Like [`run_with_predictor`], with an optional duration override (s).
pub fn run_predicting(
    scenario: &Scenario,
    seed: u64,
    duration_s: Option<f64>,
    choice: &PredictorChoice,
) -> Result<RunOutput, ScenarioError> {
    run_in_loop(scenario, seed, duration_s, choice, None)
}

/// The planner of a paired run: `planner`, else the one the scenario asks for (the
/// prediction-aware one when it names none).
pub fn loop_planner(scenario: &Scenario, planner: Option<&PlannerChoice>) -> PlannerKind {
    planner.map_or_else(
        || planner_for(scenario, PlannerName::Predictive),
        |p| p.for_scenario(scenario),
    )
}

/// Like [`run_predicting`], with `planner` driving the ego (see [`loop_planner`]).
pub fn run_in_loop(
    scenario: &Scenario,
    seed: u64,
    duration_s: Option<f64>,
    choice: &PredictorChoice,
    planner: Option<&PlannerChoice>,
) -> Result<RunOutput, ScenarioError> {
    let opts = RunOptions {
        seed: Some(seed),
        duration_s,
        planner: loop_planner(scenario, planner),
    };
    if !matches!(choice, PredictorChoice::None) && (scenario.dt_s - 0.1).abs() > 1e-9 {
        return Err(ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "dt_s".into(),
            message: "predictors work at 10 Hz: dt_s must be 0.1".into(),
        });
    }
    if matches!(choice, PredictorChoice::Oracle) {
        return run_oracle(scenario, &opts);
    }
    let predictor = predictor_of(choice, scenario)?;
    let mut out = run_with(scenario, &opts, |app| {
        if let Some(p) = predictor {
            app.add_plugins(PredictorPlugin::new(p));
        }
    })?;
    out.report.weights = choice.weights().cloned();
    Ok(out)
}

/// The predictor of `choice` for a run of `scenario` (`None`: no prediction; the oracle is made
/// by [`run_oracle`]); an external predictor's process is started here.
fn predictor_of(
    choice: &PredictorChoice,
    scenario: &Scenario,
) -> Result<Option<Box<dyn TrajectoryPredictor>>, ScenarioError> {
    Ok(match choice {
        PredictorChoice::None | PredictorChoice::Oracle => None,
        PredictorChoice::Cvm => Some(Box::new(CvmPredictor)),
        PredictorChoice::Snapshot(m) => Some(Box::new(SnapshotPredictor::with_engine(
            m.clone(),
            Selection::Distance,
        ))),
        PredictorChoice::External(spec) => {
            let peer = ExternalPredictor::start(spec, &crate::runner::map_name(scenario))
                .map_err(|e| scenario.invalid("predictor", e.to_string()))?;
            Some(Box::new(peer))
        }
        PredictorChoice::Custom(p) => Some(
            (p.make)(&crate::runner::map_name(scenario))
                .map_err(|e| scenario.invalid("predictor", e.to_string()))?,
        ),
    })
}

/// Most runs with the oracle in the loop before its future is taken as it is.
pub const ORACLE_PASSES: usize = 4;

/// Distance under which the oracle's future and its run agree (m).
const ORACLE_TOLERANCE_M: f64 = 1e-3;

/// The oracle: a first pass without prediction, then runs fed the future of the run before, with
/// the pedestrians' start triggers replayed from the first pass,
/// until a run realises the future it was given (reacting pedestrians change theirs when the ego
/// drives differently) or [`ORACLE_PASSES`] runs are done — then the run whose future was
/// nearest the one given; the report says which.
fn run_oracle(scenario: &Scenario, opts: &RunOptions) -> Result<RunOutput, ScenarioError> {
    let mut given = run_with(scenario, opts, |_| {})?.log;
    // Pedestrians start when they did in the first pass: a trigger that watches the ego would
    // otherwise fire later for an ego that slows down because it knows what comes.
    let starts = ReplayStarts::of(&given);
    let mut best: Option<(f64, RunOutput)> = None;
    for passes in 1..=ORACLE_PASSES {
        let oracle = OraclePredictor::from_log(&given);
        let mut out = run_with(scenario, opts, |app| {
            app.insert_resource(starts.clone());
            app.add_plugins(PredictorPlugin::new(Box::new(oracle)));
        })?;
        let max_deviation_m = pedestrian_deviation(&given, &out.log);
        let distance = max_deviation_m.unwrap_or(f64::INFINITY);
        let consistent = max_deviation_m.is_some_and(|d| d <= ORACLE_TOLERANCE_M);
        out.report.oracle = Some(OracleCheck {
            passes,
            max_deviation_m,
            consistent,
        });
        if consistent {
            return Ok(out);
        }
        given = out.log.clone();
        if best.as_ref().is_none_or(|(d, _)| distance < *d) {
            best = Some((distance, out));
        }
    }
    best.map(|(_, out)| out)
        .ok_or_else(|| ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "oracle".into(),
            message: "no oracle pass ran".into(),
        })
}

/// Largest distance between the same pedestrian's positions at the same tick in two runs (m);
/// `None` when a pedestrian is present at a tick in one run only.
fn pedestrian_deviation(a: &RunLog, b: &RunLog) -> Option<f64> {
    let peds: BTreeSet<AgentId> = a
        .agents
        .iter()
        .chain(&b.agents)
        .filter(|i| i.kind == AgentKind::Pedestrian)
        .map(|i| i.id)
        .collect();
    let positions = |log: &RunLog| -> BTreeMap<(u64, AgentId), DVec2> {
        log.ticks
            .iter()
            .flat_map(|t| {
                t.states
                    .iter()
                    .filter(|s| peds.contains(&s.id))
                    .map(move |s| ((t.tick, s.id), s.position))
            })
            .collect()
    };
    let (pa, pb) = (positions(a), positions(b));
    let keys: BTreeSet<&(u64, AgentId)> = pa.keys().chain(pb.keys()).collect();
    keys.into_iter()
        .map(|k| Some(pa.get(k)?.distance(*pb.get(k)?)))
        .try_fold(0.0, |m: f64, d| Some(m.max(d?)))
}

/// Like [`run_predicting`], with the planning-aware error: the run is made twice, the second time
/// with a [`PlanningProbe`] holding the first run's realised positions, so that each tick the
/// planner also chooses on the true futures (without acting on it). The oracle has none (its
/// prediction is the truth). An error if the probe changed the run.
pub fn run_planning_aware(
    scenario: &Scenario,
    seed: u64,
    duration_s: Option<f64>,
    choice: &PredictorChoice,
    planner: Option<&PlannerChoice>,
) -> Result<RunOutput, ScenarioError> {
    let first = run_in_loop(scenario, seed, duration_s, choice, planner)?;
    if matches!(choice, PredictorChoice::Oracle) {
        return Ok(first);
    }
    let probe = PlanningProbe::from_log(&first.log);
    let opts = RunOptions {
        seed: Some(seed),
        duration_s,
        planner: loop_planner(scenario, planner),
    };
    let predictor = predictor_of(choice, scenario)?;
    let second = run_with(scenario, &opts, |app| {
        app.insert_resource(probe);
        if let Some(p) = predictor {
            app.add_plugins(PredictorPlugin::new(p));
        }
    })?;
    if second.log.ticks != first.log.ticks {
        return Err(ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "planning_aware".into(),
            message: "the planning probe changed the run".into(),
        });
    }
    Ok(second)
}

/// Runs every (predictor, seed) pair on `jobs` threads; the result does not depend on `jobs`.
pub fn compare(
    scenario: &Scenario,
    choices: &[PredictorChoice],
    seeds: &[u64],
    jobs: usize,
) -> Result<Comparison, ScenarioError> {
    compare_planned(scenario, choices, seeds, jobs, None)
}

/// Like [`compare`], with `planner` driving the ego in every run (see [`loop_planner`]).
pub fn compare_planned(
    scenario: &Scenario,
    choices: &[PredictorChoice],
    seeds: &[u64],
    jobs: usize,
    planner: Option<&PlannerChoice>,
) -> Result<Comparison, ScenarioError> {
    compare_recorded(scenario, choices, seeds, jobs, planner, false)
}

/// Like [`compare_planned`]; with `record`, every run keeps its report and
/// [`Recording`](crate::recording::Recording) (the replay viewer's data).
pub fn compare_recorded(
    scenario: &Scenario,
    choices: &[PredictorChoice],
    seeds: &[u64],
    jobs: usize,
    planner: Option<&PlannerChoice>,
    record: bool,
) -> Result<Comparison, ScenarioError> {
    let pairs: Vec<(&PredictorChoice, u64)> = choices
        .iter()
        .flat_map(|c| seeds.iter().map(move |s| (c, *s)))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "jobs".into(),
            message: e.to_string(),
        })?;
    let runs: Result<Vec<CompareRun>, ScenarioError> = pool.install(|| {
        pairs
            .par_iter()
            .map(|(c, seed)| {
                let mut out = run_in_loop(scenario, *seed, None, c, planner)?;
                if record {
                    out.report.recording =
                        Some(Box::new(crate::recording::Recording::of(&out.log)));
                }
                Ok(CompareRun {
                    predictor: c.name().into(),
                    seed: *seed,
                    weights: c.weights().cloned(),
                    accuracy: out.report.accuracy.clone(),
                    safety: out.report.safety.clone(),
                    report: record.then(|| Box::new(out.report)),
                })
            })
            .collect()
    });
    Ok(Comparison {
        scenario: scenario.name.clone(),
        planner: loop_planner(scenario, planner).name(),
        runs: runs?,
    })
}

fn mean(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let xs: Vec<f64> = v.flatten().collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), |v| format!("{v:.3}"))
}

/// Side-by-side means per predictor, with paired deltas against `none`. A mean is over the runs
/// that have the value (a run that never reaches its goal has no time to goal); `no goal` is the
/// share of runs that never reached it, so a mean time to goal is never read without it.
pub fn table(cmp: &Comparison) -> String {
    let mut names: Vec<&str> = Vec::new();
    for r in &cmp.runs {
        if !names.contains(&r.predictor.as_str()) {
            names.push(&r.predictor);
        }
    }
    type Col = (&'static str, fn(&CompareRun) -> Option<f64>);
    let cols: [Col; 13] = [
        ("ADE m", |r| r.accuracy.ade),
        ("FDE m", |r| r.accuracy.fde),
        ("miss", |r| r.accuracy.miss_rate),
        ("coll", |r| Some(r.safety.ego_collisions as f64)),
        ("impact m/s", |r| {
            Some(r.safety.impact_speed_mps.unwrap_or(0.0))
        }),
        ("min dist m", |r| r.safety.min_distance_m),
        ("min TTC s", |r| r.safety.min_ttc_s),
        ("TET s", |r| Some(r.safety.tet_s)),
        ("PET s", |r| r.safety.pet_s),
        ("yield viol", |r| Some(r.safety.yield_violations as f64)),
        ("max decel", |r| Some(r.safety.max_decel_mps2)),
        ("goal s", |r| r.safety.time_to_goal_s),
        ("no goal", |r| {
            Some(f64::from(u8::from(r.safety.time_to_goal_s.is_none())))
        }),
    ];
    let mut t = String::new();
    let w = names
        .iter()
        .map(|n| n.chars().count())
        .max()
        .unwrap_or(0)
        .max(10);
    let _ = write!(t, "{:<w$}", "predictor");
    for (h, _) in &cols {
        let _ = write!(t, " {h:>10}");
    }
    t.push('\n');
    let base: Vec<_> = cmp.runs.iter().filter(|r| r.predictor == "none").collect();
    for n in &names {
        let runs: Vec<_> = cmp.runs.iter().filter(|r| r.predictor == *n).collect();
        let _ = write!(t, "{n:<w$}");
        for (_, f) in &cols {
            let _ = write!(t, " {:>10}", cell(mean(runs.iter().map(|r| f(r)))));
        }
        t.push('\n');
        if *n != "none" && !base.is_empty() {
            let _ = write!(t, "{:<w$}", "  Δ none");
            for (_, f) in &cols {
                let d = mean(runs.iter().map(|r| {
                    let b = base.iter().find(|b| b.seed == r.seed)?;
                    Some(f(r)? - f(b)?)
                }));
                let _ = write!(
                    t,
                    " {:>10}",
                    d.map_or_else(|| "—".into(), |v| format!("{v:+.3}"))
                );
            }
            t.push('\n');
        }
    }
    t
}
