//! `ParameterValueDistribution` → the concrete parameter sets (deterministic distributions:
//! sets, ranges, paired value sets; their Cartesian product, first distribution slowest).

use std::path::PathBuf;

use crossloop_sim::xml::{Node, XmlFile, child, children, elements};

use super::expr::number_text;
use super::{beside, file_err};
use crate::format::ScenarioError;

/// Most concrete scenarios one distribution may give (as a sweep's variants).
const MAX_SETS: usize = 10_000;

/// One concrete assignment of parameters.
pub type ParameterSet = Vec<(String, String)>;

/// The scenario file a distribution varies and its parameter sets.
pub(super) fn parameter_sets(
    f: XmlFile,
    dist: Node,
) -> Result<(PathBuf, Vec<ParameterSet>), ScenarioError> {
    let scenario = child(dist, "ScenarioFile")
        .ok_or_else(|| file_err(f.err(dist, "missing <ScenarioFile>")))?;
    let path = beside(f.path, f.attr(scenario, "filepath").map_err(file_err)?);
    if let Some(s) = child(dist, "Stochastic") {
        return Err(file_err(f.err(
            s,
            "stochastic distributions: not supported (deterministic ones are)",
        )));
    }
    let det = child(dist, "Deterministic")
        .ok_or_else(|| file_err(f.err(dist, "missing <Deterministic>")))?;
    let mut axes: Vec<Vec<ParameterSet>> = Vec::new();
    for d in elements(det) {
        axes.push(match d.tag_name().name() {
            "DeterministicSingleParameterDistribution" => single(f, d)?,
            "DeterministicMultiParameterDistribution" => multi(f, d)?,
            other => {
                return Err(file_err(f.err(d, format!("<{other}>: not supported"))));
            }
        });
    }
    let mut sets: Vec<ParameterSet> = vec![Vec::new()];
    for axis in &axes {
        if sets.len().saturating_mul(axis.len()) > MAX_SETS {
            return Err(file_err(
                f.err(det, format!("over {MAX_SETS} parameter sets")),
            ));
        }
        sets = sets
            .iter()
            .flat_map(|s| {
                axis.iter().map(move |a| {
                    let mut s = s.clone();
                    s.extend(a.iter().cloned());
                    s
                })
            })
            .collect();
    }
    Ok((path, sets))
}

fn single(f: XmlFile, d: Node) -> Result<Vec<ParameterSet>, ScenarioError> {
    let name = f.attr(d, "parameterName").map_err(file_err)?.to_string();
    let values: Vec<String> = if let Some(set) = child(d, "DistributionSet") {
        children(set, "Element")
            .map(|e| f.attr(e, "value").map(str::to_string).map_err(file_err))
            .collect::<Result<_, _>>()?
    } else if let Some(range) = child(d, "DistributionRange") {
        let step = f.f64(range, "stepWidth").map_err(file_err)?;
        let r = child(range, "Range").ok_or_else(|| file_err(f.err(range, "missing <Range>")))?;
        let (lo, hi) = (
            f.f64(r, "lowerLimit").map_err(file_err)?,
            f.f64(r, "upperLimit").map_err(file_err)?,
        );
        if step <= 0.0 || hi < lo || (hi - lo) / step > MAX_SETS as f64 {
            return Err(file_err(f.err(range, format!("range {lo}…{hi} step {step}: a positive step over a non-empty range of at most {MAX_SETS} values"))));
        }
        let n = ((hi - lo) / step + 1e-9).floor() as usize;
        (0..=n).map(|i| number_text(lo + step * i as f64)).collect()
    } else {
        return Err(file_err(
            f.err(d, "expected <DistributionSet> or <DistributionRange>"),
        ));
    };
    if values.is_empty() {
        return Err(file_err(f.err(d, format!("`{name}` has no value"))));
    }
    Ok(values
        .into_iter()
        .map(|v| vec![(name.clone(), v)])
        .collect())
}

fn multi(f: XmlFile, d: Node) -> Result<Vec<ParameterSet>, ScenarioError> {
    let sets = child(d, "ValueSetDistribution")
        .ok_or_else(|| file_err(f.err(d, "expected <ValueSetDistribution>")))?;
    let mut out = Vec::new();
    for set in children(sets, "ParameterValueSet") {
        let mut s = Vec::new();
        for a in children(set, "ParameterAssignment") {
            s.push((
                f.attr(a, "parameterRef").map_err(file_err)?.to_string(),
                f.attr(a, "value").map_err(file_err)?.to_string(),
            ));
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(file_err(f.err(sets, "no <ParameterValueSet>")));
    }
    Ok(out)
}
