//! ASAM OpenSCENARIO XML (`.xosc`) in: the subset the Euro NCAP pedestrian files use, converted
//! to the crossloop scenario format (docs/openscenario.md has the mapping and what is refused).
//!
//! A scenario file becomes one [`Scenario`]; a `ParameterValueDistribution` file becomes the
//! scenario it names with one variant per parameter set (paired sets included), each converted
//! on its own (positions and triggers depend on the parameters). Everything is checked before
//! anything runs; what lies outside the subset is an error naming file, line and element.

mod catalog;
mod expr;
mod import;
mod variation;

use std::path::{Path, PathBuf};

use crossloop_sim::SimError;
use crossloop_sim::xml::{self, XmlFile, child};

use crate::format::{Scenario, ScenarioError};
pub use expr::Scope;
pub use import::Converted;

/// Whether `path` names an OpenSCENARIO file (`.xosc`).
pub fn is_openscenario(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xosc"))
}

/// Every concrete scenario of `path` converted to crossloop TOML (one for a scenario file; one
/// per parameter set for a parameter distribution).
pub fn convert(path: &Path) -> Result<Vec<Converted>, ScenarioError> {
    let text = read(path)?;
    let doc = xml::parse(&text, path).map_err(ScenarioError::File)?;
    let f = XmlFile { path, doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "OpenSCENARIO" {
        return Err(file_err(f.err(
            root,
            "not an OpenSCENARIO file (the root is not <OpenSCENARIO>)",
        )));
    }
    let mut roads = import::Roads::new();
    if let Some(dist) = child(root, "ParameterValueDistribution") {
        let (scenario, sets) = variation::parameter_sets(f, dist)?;
        let scenario_text = read(&scenario)?;
        // Variants are labelled by the parameters that differ between them.
        let varies = |name: &str| {
            let value = |set: &variation::ParameterSet| {
                set.iter().find(|(n, _)| n == name).map(|(_, v)| v.clone())
            };
            sets.iter().any(|s| value(s) != value(&sets[0]))
        };
        sets.iter()
            .map(|set| {
                let shown: Vec<&str> = set
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .filter(|n| varies(n))
                    .collect();
                import::convert_file(&scenario, &scenario_text, set, &shown, &mut roads)
            })
            .collect()
    } else {
        Ok(vec![import::convert_file(
            path,
            &text,
            &[],
            &[],
            &mut roads,
        )?])
    }
}

/// The scenario of an OpenSCENARIO file, validated; a distribution's variants are its
/// [`Scenario::variants`] (the first is the scenario as `run` runs it).
pub fn scenario_for(path: &Path) -> Result<Scenario, ScenarioError> {
    let converted = convert(path)?;
    let mut scenarios = converted
        .iter()
        .map(|c| c.scenario(path))
        .collect::<Result<Vec<_>, _>>()?;
    if scenarios.len() == 1 {
        return Ok(scenarios.remove(0));
    }
    let mut first = scenarios[0].clone();
    first.expanded = scenarios;
    Ok(first)
}

fn read(path: &Path) -> Result<String, ScenarioError> {
    crossloop_sim::limits::read_text(path, crossloop_sim::limits::MAX_SCENARIO_FILE_BYTES)
        .map_err(ScenarioError::File)
}

fn file_err(e: SimError) -> ScenarioError {
    ScenarioError::File(e)
}

/// `rel` (as written in `from`) relative to `from`'s folder.
fn beside(from: &Path, rel: &str) -> PathBuf {
    let p = PathBuf::from(rel);
    if p.is_absolute() {
        p
    } else {
        from.parent().unwrap_or(Path::new("")).join(p)
    }
}
