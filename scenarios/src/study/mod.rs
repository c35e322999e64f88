//! Value-of-prediction studies: every variant run with each predictor on the same seeds, then per
//! family and overall each metric's mean, the paired difference to `none` and to `oracle` with a
//! bootstrap 95 % confidence interval, and the share of the none → oracle gap each predictor
//! closes. Pairs are (file, variant, seed); a metric a run does not have (no TTC, goal never
//! reached) leaves that pair out, and runs that never reach the goal are counted as their own
//! metric. The bootstrap draws from a fixed-seed generator, so a study is reproducible.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::batch::BatchRecord;

pub mod markdown;
pub mod plot;

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// Seed of the bootstrap's generator.
pub const BOOTSTRAP_SEED: u64 = 0x5eed;

/// A metric a study compares.
pub struct Metric {
    /// Name in tables.
    pub name: &'static str,
    /// Whether lower values are better.
    pub lower_is_better: bool,
    /// Its value in one run, if the run has it.
    pub value: fn(&BatchRecord) -> Option<f64>,
}

/// Every metric of a study, in table order.
pub const METRICS: [Metric; 19] = [
    Metric {
        name: "pedestrian collisions",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.ego_pedestrian_collisions as f64),
    },
    Metric {
        name: "impact speed m/s",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.impact_speed_mps.unwrap_or(0.0)),
    },
    Metric {
        name: "min distance m",
        lower_is_better: false,
        value: |r| r.safety.as_ref()?.min_distance_m,
    },
    Metric {
        name: "min TTC s",
        lower_is_better: false,
        value: |r| r.safety.as_ref()?.min_ttc_s,
    },
    Metric {
        name: "TET s",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.tet_s),
    },
    Metric {
        name: "PET s",
        lower_is_better: false,
        value: |r| r.safety.as_ref()?.pet_s,
    },
    Metric {
        name: "yield violations",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.yield_violations as f64),
    },
    Metric {
        name: "missed conflicts",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.missed_conflicts as f64),
    },
    Metric {
        name: "false-alarm brakes",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.false_alarm_brakes as f64),
    },
    Metric {
        name: "brake onset s",
        lower_is_better: true,
        value: |r| r.safety.as_ref()?.brake_onset_s,
    },
    Metric {
        name: "hard brakes",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.hard_brakes as f64),
    },
    Metric {
        name: "max decel m/s²",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.max_decel_mps2),
    },
    Metric {
        name: "max jerk m/s³",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.max_jerk_mps3),
    },
    Metric {
        name: "time to goal s",
        lower_is_better: true,
        value: |r| r.safety.as_ref()?.time_to_goal_s,
    },
    Metric {
        name: "goal not reached",
        lower_is_better: true,
        value: |r| {
            Some(f64::from(u8::from(
                r.safety.as_ref()?.time_to_goal_s.is_none(),
            )))
        },
    },
    Metric {
        name: "time stopped s",
        lower_is_better: true,
        value: |r| Some(r.safety.as_ref()?.time_stopped_s),
    },
    Metric {
        name: "ADE m",
        lower_is_better: true,
        value: |r| r.accuracy.as_ref()?.ade_m,
    },
    Metric {
        name: "planning-aware error m/s²",
        lower_is_better: true,
        value: |r| Some(r.planning_aware.as_ref()?.mean_abs_delta_mps2),
    },
    Metric {
        name: "decisions changed",
        lower_is_better: true,
        value: |r| {
            let p = r.planning_aware.as_ref()?;
            (p.ticks > 0).then(|| p.changed_ticks as f64 / p.ticks as f64)
        },
    },
];

/// A paired mean difference with its bootstrap 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Mean of the paired differences.
    pub mean: f64,
    /// 2.5th percentile of the bootstrap means.
    pub lo: f64,
    /// 97.5th percentile of the bootstrap means.
    pub hi: f64,
    /// Pairs.
    pub pairs: usize,
}

impl Interval {
    /// Whether the interval excludes zero.
    pub fn excludes_zero(&self) -> bool {
        self.lo > 0.0 || self.hi < 0.0
    }
}

impl PredictorStats {
    /// The paired difference to `other`.
    pub fn vs(&self, other: &str) -> Option<&Interval> {
        self.versus.get(other)
    }
}

/// One predictor on one metric.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictorStats {
    /// Predictor.
    pub predictor: String,
    /// Mean over the runs that have the metric.
    pub mean: Option<f64>,
    /// Runs that have the metric.
    pub runs: usize,
    /// Runs that do not.
    pub missing: usize,
    /// Paired difference (this − other) to every other predictor of the study.
    pub versus: BTreeMap<String, Interval>,
    /// Share of the none → oracle gap closed: Δ(this − none) / Δ(oracle − none), where the
    /// oracle's interval excludes zero (otherwise there is no gap to close).
    pub value_of_prediction: Option<f64>,
}

/// One metric across predictors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricStats {
    /// Metric name.
    pub metric: String,
    /// Whether lower is better.
    pub lower_is_better: bool,
    /// Per predictor, in study order.
    pub predictors: Vec<PredictorStats>,
}

/// The statistics of one family (or of all runs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilyStudy {
    /// Family (scenario name), or `all`.
    pub family: String,
    /// Runs.
    pub runs: usize,
    /// Runs that failed to run.
    pub errors: usize,
    /// Oracle runs whose future was the one they realised, of all oracle runs.
    pub oracle_consistent: Option<(usize, usize)>,
    /// Per metric.
    pub metrics: Vec<MetricStats>,
}

/// A run of a study: its batch record and the ego's set speed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyRun {
    /// Ego speed of the variant (km/h).
    pub ego_speed_kmh: Option<f64>,
    /// The record.
    #[serde(flatten)]
    pub record: BatchRecord,
}

/// A whole study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// Predictors, in order.
    pub predictors: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Bootstrap resamples per interval.
    pub resamples: usize,
    /// Per family, sorted by name.
    pub families: Vec<FamilyStudy>,
    /// Every run pooled.
    pub overall: FamilyStudy,
    /// Every run.
    pub runs: Vec<StudyRun>,
}

/// The pairing key of a run.
type PairKey = (String, String, u64);

fn key(r: &BatchRecord) -> PairKey {
    (r.file.clone(), r.variant.clone(), r.seed)
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Mean of `diffs` and its percentile bootstrap 95 % interval.
pub fn bootstrap(diffs: &[f64], resamples: usize, seed: u64) -> Option<Interval> {
    let m = mean(diffs)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = diffs.len();
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| diffs[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (resamples - 1) as f64).round() as usize).min(resamples - 1)];
    Some(Interval {
        mean: m,
        lo: at(0.025),
        hi: at(0.975),
        pairs: n,
    })
}

/// Values of `metric` per pair key for `predictor`.
fn values(
    records: &[&BatchRecord],
    predictor: &str,
    metric: &Metric,
) -> (BTreeMap<PairKey, f64>, usize) {
    let mut out = BTreeMap::new();
    let mut missing = 0;
    for r in records.iter().filter(|r| r.predictor == predictor) {
        match (metric.value)(r) {
            Some(v) if v.is_finite() => {
                out.insert(key(r), v);
            }
            _ => missing += 1,
        }
    }
    (out, missing)
}

fn paired(a: &BTreeMap<PairKey, f64>, b: &BTreeMap<PairKey, f64>) -> Option<Interval> {
    let diffs: Vec<f64> = a.iter().filter_map(|(k, x)| Some(x - b.get(k)?)).collect();
    bootstrap(&diffs, RESAMPLES, BOOTSTRAP_SEED)
}

/// The statistics of `records` (one family or all) named `family`.
pub fn family_study(family: &str, records: &[&BatchRecord], predictors: &[String]) -> FamilyStudy {
    let metrics = METRICS
        .iter()
        .map(|m| {
            let per: Vec<(BTreeMap<PairKey, f64>, usize)> =
                predictors.iter().map(|p| values(records, p, m)).collect();
            let find = |name: &str| predictors.iter().position(|p| p == name);
            let (none, oracle) = (find("none"), find("oracle"));
            let gap = match (none, oracle) {
                (Some(n), Some(o)) => paired(&per[o].0, &per[n].0),
                _ => None,
            };
            MetricStats {
                metric: m.name.into(),
                lower_is_better: m.lower_is_better,
                predictors: predictors
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let (vals, missing) = &per[i];
                        let xs: Vec<f64> = vals.values().copied().collect();
                        let versus: BTreeMap<String, Interval> = predictors
                            .iter()
                            .enumerate()
                            .filter(|(j, _)| *j != i)
                            .filter_map(|(j, q)| Some((q.clone(), paired(vals, &per[j].0)?)))
                            .collect();
                        let value_of_prediction = match (versus.get("none"), gap) {
                            (Some(d), Some(g)) if g.excludes_zero() => Some(d.mean / g.mean),
                            _ => None,
                        };
                        PredictorStats {
                            predictor: p.clone(),
                            mean: mean(&xs),
                            runs: xs.len(),
                            missing: *missing,
                            versus,
                            value_of_prediction,
                        }
                    })
                    .collect(),
            }
        })
        .collect();
    let oracle: Vec<&&BatchRecord> = records.iter().filter(|r| r.predictor == "oracle").collect();
    FamilyStudy {
        family: family.into(),
        runs: records.len(),
        errors: records.iter().filter(|r| r.error.is_some()).count(),
        oracle_consistent: (!oracle.is_empty()).then(|| {
            (
                oracle
                    .iter()
                    .filter(|r| r.oracle.is_some_and(|o| o.consistent))
                    .count(),
                oracle.len(),
            )
        }),
        metrics,
    }
}

/// The study of `runs` with `predictors` (in that order) over `seeds`.
pub fn analyse(runs: Vec<StudyRun>, predictors: &[String], seeds: &[u64]) -> Study {
    let mut by_family: BTreeMap<&str, Vec<&BatchRecord>> = BTreeMap::new();
    for r in &runs {
        by_family
            .entry(crate::replay::family_group(&r.record.family))
            .or_default()
            .push(&r.record);
    }
    let families = by_family
        .iter()
        .map(|(f, rs)| family_study(f, rs, predictors))
        .collect();
    let all: Vec<&BatchRecord> = runs.iter().map(|r| &r.record).collect();
    let overall = family_study("all", &all, predictors);
    Study {
        predictors: predictors.to_vec(),
        seeds: seeds.to_vec(),
        resamples: RESAMPLES,
        families,
        overall,
        runs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bootstrap_of_a_constant_difference_is_that_constant() {
        let i = bootstrap(&[0.5; 20], 500, 1).unwrap_or_else(|| panic!("no interval"));
        assert_eq!((i.mean, i.lo, i.hi, i.pairs), (0.5, 0.5, 0.5, 20));
        assert!(i.excludes_zero());
    }

    #[test]
    fn bootstrap_interval_covers_the_mean_and_straddles_zero_for_symmetric_noise() {
        let d: Vec<f64> = (0..40)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let i = bootstrap(&d, 2000, 7).unwrap_or_else(|| panic!("no interval"));
        assert_eq!(i.mean, 0.0);
        assert!(i.lo < 0.0 && i.hi > 0.0 && !i.excludes_zero(), "{i:?}");
        // Standard error of the mean of ±1 over 40 pairs: 1/√40 ≈ 0.158; 95 % ≈ ±0.31.
        assert!(
            (i.hi - 0.31).abs() < 0.08 && (i.lo + 0.31).abs() < 0.08,
            "{i:?}"
        );
        assert_eq!(bootstrap(&d, 2000, 7), Some(i), "same seed, same interval");
        assert_eq!(bootstrap(&[], 2000, 7), None);
    }
}
