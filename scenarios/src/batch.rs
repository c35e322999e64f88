//! Batches: every variant × predictor × seed of a set of scenario files as numbered jobs, one
//! JSON record per job, shards, merging shard outputs, JUnit and the summary with the Euro NCAP
//! grids. A job's record depends only on the job, so a batch split into shards and merged gives
//! exactly the records of one run.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crossloop_sim::metrics::SafetyMetrics;
use serde::{Deserialize, Serialize};

use crate::compare::{PredictorChoice, run_in_loop, run_planning_aware};
use crate::format::{PredictorName, Scenario, ScenarioError};
use crate::ncap::{self, Band};
use crate::planning_aware::PlanningAware;
use crate::runner::OracleCheck;
use crate::runner::PlannerChoice;
use crate::verdict::{self, Check, NcapCell};

/// One run of a batch.
#[derive(Clone, Debug)]
pub struct Job {
    /// Position in the whole batch (0-based).
    pub index: usize,
    /// The scenario file, as found.
    pub file: String,
    /// The variant.
    pub scenario: std::sync::Arc<Scenario>,
    /// Predictor in the loop (a built-in, registered or `exec:` name).
    pub predictor: String,
    /// Seed.
    pub seed: u64,
}

impl Job {
    /// Stable identifier: file, variant, predictor and seed.
    pub fn id(&self) -> String {
        format!(
            "{}::{}::{}::{}",
            self.file,
            self.scenario.variant_name(),
            self.predictor,
            self.seed
        )
    }
}

/// Closed-loop accuracy in a record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccuracySummary {
    /// Predictions scored.
    pub predictions: usize,
    /// ADE (m).
    pub ade_m: Option<f64>,
    /// FDE (m).
    pub fde_m: Option<f64>,
}

/// The result of one job: one line of the JSONL output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BatchRecord {
    /// Job index in the whole batch.
    pub index: usize,
    /// Number of jobs in the whole batch.
    pub total: usize,
    /// Job id (file::variant::predictor::seed).
    pub id: String,
    /// Scenario file.
    pub file: String,
    /// Scenario name (the family).
    pub family: String,
    /// Swept values of the variant.
    pub variant: String,
    /// Predictor.
    pub predictor: String,
    /// The planner, when it replaced the scenario's (`--planner`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<String>,
    /// Seed.
    pub seed: u64,
    /// The Snapshot weights (name + SHA-256), when Snapshot predicted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<crossloop_predictor::default_weights::WeightsId>,
    /// Whether it ran and every assertion held.
    pub passed: bool,
    /// Why it could not run, if it could not.
    pub error: Option<String>,
    /// Assertions.
    pub checks: Vec<Check>,
    /// Euro NCAP cell, when scored.
    pub ncap: Option<NcapCell>,
    /// Safety metrics.
    pub safety: Option<SafetyMetrics>,
    /// Closed-loop accuracy.
    pub accuracy: Option<AccuracySummary>,
    /// What the ego's perception was and saw.
    #[serde(default)]
    pub perception: Option<PerceptionSummary>,
    /// With the oracle: whether its future was the one its run realised.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle: Option<OracleCheck>,
    /// When asked for: the planner's choices on predictions vs on the true futures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planning_aware: Option<PlanningAware>,
    /// A replayed log: what was in it and what the replay found.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplaySummary>,
    /// Why the job was left out (a replayed log below `--min-pedestrians`); not a failure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// A replayed log in a record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplaySummary {
    /// The log's scenario id.
    pub scenario_id: String,
    /// Pedestrian tracks within 20 m of the AV's path.
    pub pedestrians_near_route: usize,
    /// Logged tracks replayed (or handed over).
    pub tracks: usize,
    /// Collisions of the ego with agents being replayed (they cannot yield).
    pub ego_collisions_with_replayed: usize,
    /// Onsets of overlap between the logged boxes themselves.
    pub logged_overlaps: usize,
}

/// Perception in a record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerceptionSummary {
    /// The sensor model (`perfect`, or what differs from it).
    pub sensor: String,
    /// Smallest ego distance to a pedestrian's conflict point when the pedestrian was first
    /// visible (m; the latest sighting), if any pedestrian was seen ahead of the ego.
    pub min_first_visible_m: Option<f64>,
}

impl BatchRecord {
    /// Report name of the variant.
    pub fn name(&self) -> String {
        if self.variant.is_empty() {
            self.family.clone()
        } else {
            format!("{}[{}]", self.family, self.variant)
        }
    }
}

/// Scenario files under `paths` (a folder: its `*.toml` files and AV2 `scenario_*.parquet`
/// logs, recursively), sorted; a `builtin:NAME` stays as it is (`builtin:prediction`: each of
/// the prediction library's).
pub fn collect_files(paths: &[PathBuf]) -> Result<Vec<String>, ScenarioError> {
    fn walk(dir: &Path, out: &mut Vec<String>) -> Result<(), ScenarioError> {
        let io = |source| {
            ScenarioError::File(crossloop_sim::SimError::Io {
                path: dir.to_path_buf(),
                source,
            })
        };
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io)?;
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|e| e == "toml")
                || crate::replay::is_av2_scenario(&p)
            {
                out.push(p.to_string_lossy().into_owned());
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in paths {
        let s = p.to_string_lossy();
        if s.starts_with("builtin:") {
            out.extend(crate::library::expand(&s));
        } else if !p.is_dir() {
            out.push(s.into_owned());
        } else {
            walk(p, &mut out)?;
        }
    }
    Ok(out)
}

/// Every job of `files` (loaded scenarios): variants × predictors × seeds, numbered in that
/// order; `predictors` and `seeds` override the files' own.
pub fn plan(
    files: &[(String, Scenario)],
    predictors: Option<&[String]>,
    seeds: Option<&[u64]>,
) -> Result<Vec<Job>, ScenarioError> {
    let mut jobs = Vec::new();
    for (file, scenario) in files {
        for variant in scenario.variants()? {
            let variant = std::sync::Arc::new(variant);
            let own = [variant
                .ego
                .as_ref()
                .and_then(|e| e.predictor)
                .unwrap_or(PredictorName::None)
                .as_str()
                .to_string()];
            let own_seeds = variant.seed_list();
            for p in predictors.unwrap_or(&own) {
                for seed in seeds.unwrap_or(&own_seeds) {
                    jobs.push(Job {
                        index: jobs.len(),
                        file: file.clone(),
                        scenario: variant.clone(),
                        predictor: p.clone(),
                        seed: *seed,
                    });
                }
            }
        }
    }
    if jobs.len() > crossloop_sim::limits::MAX_SEEDS as usize {
        return Err(ScenarioError::Invalid {
            path: "batch".into(),
            line_col: None,
            field: "jobs".into(),
            message: format!(
                "{} runs is over the limit of {}",
                jobs.len(),
                crossloop_sim::limits::MAX_SEEDS
            ),
        });
    }
    Ok(jobs)
}

/// Runs one job; a run that fails is a record with its error, not an abort.
pub fn run_job(job: &Job, total: usize, choice: &PredictorChoice) -> BatchRecord {
    run_job_with(job, total, choice, false, None)
}

/// Like [`run_job`]; with `planning_aware`, the record gets the planning-aware error
/// ([`run_planning_aware`]); `planner` replaces the scenario's planner (see
/// [`crate::compare::loop_planner`]).
pub fn run_job_with(
    job: &Job,
    total: usize,
    choice: &PredictorChoice,
    planning_aware: bool,
    planner: Option<&PlannerChoice>,
) -> BatchRecord {
    let s = &job.scenario;
    let mut record = BatchRecord {
        index: job.index,
        total,
        id: job.id(),
        file: job.file.clone(),
        family: s.name.clone(),
        variant: s.variant.clone(),
        predictor: job.predictor.clone(),
        planner: planner.map(PlannerChoice::name),
        seed: job.seed,
        weights: choice.weights().cloned(),
        passed: false,
        error: None,
        checks: Vec::new(),
        ncap: None,
        safety: None,
        accuracy: None,
        perception: None,
        oracle: None,
        planning_aware: None,
        replay: None,
        skipped: None,
    };
    let out = if planning_aware {
        run_planning_aware(s, job.seed, None, choice, planner)
    } else {
        run_in_loop(s, job.seed, None, choice, planner)
    };
    match out {
        Ok(out) => {
            let cell = verdict::ncap_cell(s, &out.log);
            let checks = s
                .expect
                .as_ref()
                .map(|e| verdict::check(e, &out.report, cell.as_ref()))
                .unwrap_or_default();
            record.passed = checks.iter().all(|c| c.passed);
            record.checks = checks;
            record.ncap = cell;
            record.accuracy = Some(AccuracySummary {
                predictions: out.report.accuracy.predictions,
                ade_m: out.report.accuracy.ade,
                fde_m: out.report.accuracy.fde,
            });
            record.perception = Some(PerceptionSummary {
                sensor: out.report.perception.sensor.label(),
                min_first_visible_m: out
                    .report
                    .perception
                    .pedestrians
                    .iter()
                    .filter_map(|p| p.first_visible?.distance_m)
                    .filter(|d| *d > 0.0)
                    .min_by(f64::total_cmp),
            });
            record.oracle = out.report.oracle;
            record.replay = out.report.replay.as_ref().map(|r| ReplaySummary {
                scenario_id: r.scenario_id.clone(),
                pedestrians_near_route: r.pedestrians_near_route,
                tracks: r.tracks.iter().filter(|t| t.id.is_some()).count(),
                ego_collisions_with_replayed: r.ego_collisions_with_replayed,
                logged_overlaps: r.logged_overlaps.len(),
            });
            record.planning_aware = out.report.planning_aware.clone();
            record.safety = Some(out.report.safety);
        }
        Err(ScenarioError::Skipped { reason, .. }) => {
            record.passed = true;
            record.skipped = Some(reason);
        }
        Err(e) => record.error = Some(e.to_string()),
    }
    record
}

/// The records in index order, each index once; an error names a conflict or what is missing.
pub fn merge(records: Vec<BatchRecord>) -> Result<Vec<BatchRecord>, String> {
    let mut by_index: BTreeMap<usize, BatchRecord> = BTreeMap::new();
    let total = records.first().map_or(0, |r| r.total);
    for r in records {
        if r.total != total {
            return Err(format!(
                "job {} belongs to a batch of {} jobs, others to one of {total}",
                r.index, r.total
            ));
        }
        if let Some(old) = by_index.get(&r.index) {
            if *old != r {
                return Err(format!(
                    "job {} ({}) appears twice with different results",
                    r.index, r.id
                ));
            }
            continue;
        }
        by_index.insert(r.index, r);
    }
    let missing: Vec<usize> = (0..total).filter(|i| !by_index.contains_key(i)).collect();
    if !missing.is_empty() {
        let shown: Vec<String> = missing.iter().take(10).map(usize::to_string).collect();
        return Err(format!(
            "{} of {total} jobs are missing (first: {})",
            missing.len(),
            shown.join(", ")
        ));
    }
    Ok(by_index.into_values().collect())
}

/// The records as JSON lines.
pub fn to_jsonl(records: &[BatchRecord]) -> Result<String, serde_json::Error> {
    let mut out = String::new();
    for r in records {
        out.push_str(&serde_json::to_string(r)?);
        out.push('\n');
    }
    Ok(out)
}

/// Records read back from JSON lines; a last line cut short (an interrupted batch) is dropped.
pub fn from_jsonl(text: &str, path: &Path) -> Result<Vec<BatchRecord>, String> {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<BatchRecord>(line) {
            Ok(r) => out.push(r),
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {}
            Err(e) => return Err(format!("{}:{}: {e}", path.display(), i + 1)),
        }
    }
    Ok(out)
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\n' | '\t' | '\r') => {}
            c => out.push(c),
        }
    }
    out
}

/// JUnit XML: one test suite per scenario family, one test case per job.
pub fn junit(records: &[BatchRecord]) -> String {
    let mut families: BTreeMap<&str, Vec<&BatchRecord>> = BTreeMap::new();
    for r in records {
        families.entry(&r.family).or_default().push(r);
    }
    let count = |rs: &[&BatchRecord]| {
        let errors = rs.iter().filter(|r| r.error.is_some()).count();
        let failures = rs.iter().filter(|r| !r.passed && r.error.is_none()).count();
        let skipped = rs.iter().filter(|r| r.skipped.is_some()).count();
        (rs.len(), failures, errors, skipped)
    };
    let all: Vec<&BatchRecord> = records.iter().collect();
    let (n, f, e, k) = count(&all);
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<testsuites name=\"crossloop batch\" tests=\"{n}\" failures=\"{f}\" errors=\"{e}\" skipped=\"{k}\">"
    );
    for (family, rs) in &families {
        let (n, f, e, k) = count(rs);
        let _ = writeln!(
            x,
            "  <testsuite name=\"{}\" tests=\"{n}\" failures=\"{f}\" errors=\"{e}\" skipped=\"{k}\">",
            xml_escape(family)
        );
        for r in rs {
            let _ = write!(
                x,
                "    <testcase name=\"{}\" classname=\"{}\"",
                xml_escape(&format!("{} [{}, seed {}]", r.name(), r.predictor, r.seed)),
                xml_escape(&r.file)
            );
            if let Some(why) = &r.skipped {
                let _ = writeln!(
                    x,
                    ">\n      <skipped message=\"{}\"/>\n    </testcase>",
                    xml_escape(why)
                );
            } else if let Some(err) = &r.error {
                let _ = writeln!(
                    x,
                    ">\n      <error message=\"{}\"/>\n    </testcase>",
                    xml_escape(err)
                );
            } else if !r.passed {
                let failed: Vec<String> = r
                    .checks
                    .iter()
                    .filter(|c| !c.passed)
                    .map(|c| format!("{}: expected {}, got {}", c.name, c.limit, c.actual))
                    .collect();
                let _ = writeln!(
                    x,
                    ">\n      <failure message=\"{}\">{}</failure>\n    </testcase>",
                    xml_escape(failed.first().map_or("", String::as_str)),
                    xml_escape(&failed.join("\n"))
                );
            } else {
                x.push_str("/>\n");
            }
        }
        x.push_str("  </testsuite>\n");
    }
    x.push_str("</testsuites>\n");
    x
}

/// One summary row's tallies.
#[derive(Default)]
struct Row {
    runs: usize,
    skipped: usize,
    pass: usize,
    error: usize,
    ego_ped_collisions: usize,
    ade: Vec<f64>,
    seen_at: Vec<f64>,
}

/// The readable summary: pass/fail, ego–pedestrian collisions, mean ADE and mean first-sighting
/// distance per family, predictor and sensor, then each NCAP family's grid
/// (ego speed × impact position, a band letter per cell) and score.
pub fn summary(records: &[BatchRecord]) -> String {
    let mut t = String::new();
    let sensor = |r: &BatchRecord| {
        r.perception
            .as_ref()
            .map_or_else(|| "perfect".to_string(), |p| p.sensor.clone())
    };
    let mut rows: BTreeMap<(&str, &str, String), Row> = BTreeMap::new();
    for r in records {
        let family = crate::replay::family_group(&r.family);
        let e = rows.entry((family, &r.predictor, sensor(r))).or_default();
        e.runs += 1;
        if r.skipped.is_some() {
            e.skipped += 1;
        } else if r.passed {
            e.pass += 1;
        } else if r.error.is_some() {
            e.error += 1;
        }
        if let Some(s) = &r.safety {
            e.ego_ped_collisions += s.ego_pedestrian_collisions;
        }
        if let Some(a) = r.accuracy.as_ref().and_then(|a| a.ade_m) {
            e.ade.push(a);
        }
        if let Some(d) = r.perception.as_ref().and_then(|p| p.min_first_visible_m) {
            e.seen_at.push(d);
        }
    }
    let _ = writeln!(
        t,
        "{:<28} {:<10} {:>5} {:>5} {:>5} {:>5} {:>5} {:>9} {:>7} {:>8}  perception",
        "family",
        "predictor",
        "runs",
        "pass",
        "fail",
        "error",
        "skip",
        "ped hits",
        "ADE m",
        "seen at"
    );
    let mean = |v: &[f64]| {
        if v.is_empty() {
            "—".to_string()
        } else {
            format!("{:.2}", v.iter().sum::<f64>() / v.len() as f64)
        }
    };
    for ((family, predictor, sensor), row) in &rows {
        let _ = writeln!(
            t,
            "{family:<28} {predictor:<10} {:>5} {:>5} {:>5} {:>5} {:>5} {:>9} {:>7} {:>8}  {sensor}",
            row.runs,
            row.pass,
            row.runs - row.pass - row.error - row.skipped,
            row.error,
            row.skipped,
            row.ego_ped_collisions,
            mean(&row.ade),
            mean(&row.seen_at),
        );
    }
    let mut grids: BTreeMap<(String, &str, String), Vec<&BatchRecord>> = BTreeMap::new();
    for r in records {
        if let Some(c) = &r.ncap {
            grids
                .entry((c.protocol.clone(), &r.predictor, sensor(r)))
                .or_default()
                .push(r);
        }
    }
    for ((protocol, predictor, sensor), rs) in &grids {
        let cells: Vec<&NcapCell> = rs.iter().filter_map(|r| r.ncap.as_ref()).collect();
        let key = |v: f64| (v * 1000.0).round() as i64;
        let mut speeds: Vec<i64> = cells.iter().map(|c| key(c.test_speed_kmh)).collect();
        speeds.sort_unstable();
        speeds.dedup();
        let mut impacts: Vec<Option<i64>> = cells.iter().map(|c| c.impact_pct.map(key)).collect();
        impacts.sort_unstable();
        impacts.dedup();
        let bands: Vec<Band> = cells.iter().map(|c| c.band).collect();
        let points = cells.first().map_or(1.0, |c| c.available_points);
        let _ = writeln!(
            t,
            "\nEuro NCAP {protocol} ({predictor}, perception {sensor}): score {:.3} of {points} (G green, Y yellow, O orange, B brown, R red)",
            ncap::score(&bands, points)
        );
        let _ = write!(t, "  {:>10}", "km/h \\ %");
        for i in &impacts {
            let _ = write!(
                t,
                " {:>6}",
                i.map_or("—".into(), |v| format!("{}", v as f64 / 1000.0))
            );
        }
        t.push('\n');
        for s in &speeds {
            let _ = write!(t, "  {:>10}", *s as f64 / 1000.0);
            for i in &impacts {
                let here: Vec<char> = cells
                    .iter()
                    .filter(|c| key(c.test_speed_kmh) == *s && c.impact_pct.map(key) == *i)
                    .map(|c| c.band.letter())
                    .collect();
                let text: String = if here.is_empty() {
                    "·".into()
                } else {
                    here.into_iter().collect()
                };
                let _ = write!(t, " {text:>6}");
            }
            t.push('\n');
        }
    }
    t
}
