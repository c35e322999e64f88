//! Planners and predictors by name: the built-in ones, `exec:PROGRAM ARGS…` peers, and the
//! user's own types registered with a [`Registry`], so that every command that takes
//! `--planner NAME` or `--predictors …` runs them.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use crossloop_planner::{NamedPlanner, Planner, PlannerError, PlannerKind};
use crossloop_predictor::PredictorError;
use crossloop_predictor::plugin::TrajectoryPredictor;
use crossloop_sim::peer::PeerSpec;

use crate::compare::{NamedPredictor, PredictorChoice};
use crate::format::{PlannerName, PredictorName};
use crate::runner::PlannerChoice;

/// The user's planners and predictors, by name.
#[derive(Clone, Default)]
pub struct Registry {
    predictors: BTreeMap<String, NamedPredictor>,
    planners: BTreeMap<String, NamedPlanner>,
}

/// Why a name could not be registered or resolved.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct RegistryError(pub String);

fn check_new(kind: &str, name: &str, builtin: bool, taken: bool) -> Result<(), RegistryError> {
    if name.is_empty() || name.contains([',', ' ']) || name.starts_with("exec:") {
        return Err(RegistryError(format!(
            "`{name}` cannot name a {kind} (no commas, spaces or exec: prefix)"
        )));
    }
    if builtin {
        return Err(RegistryError(format!(
            "`{name}` is the built-in {kind}'s name"
        )));
    }
    if taken {
        return Err(RegistryError(format!(
            "{kind} `{name}` is registered twice"
        )));
    }
    Ok(())
}

impl Registry {
    /// An empty registry: the built-in names and `exec:` only.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers predictor `name`, made once per run by `make` (given the run's map name).
    pub fn predictor(
        mut self,
        name: &str,
        make: impl Fn(&str) -> Result<Box<dyn TrajectoryPredictor>, PredictorError>
        + Send
        + Sync
        + 'static,
    ) -> Result<Self, RegistryError> {
        let builtin = PredictorName::ALL.iter().any(|p| p.as_str() == name);
        check_new(
            "predictor",
            name,
            builtin,
            self.predictors.contains_key(name),
        )?;
        self.predictors.insert(
            name.into(),
            NamedPredictor {
                name: name.into(),
                make: Arc::new(make),
            },
        );
        Ok(self)
    }

    /// Registers planner `name`, made once per run by `make`.
    pub fn planner(
        mut self,
        name: &str,
        make: impl Fn() -> Result<Box<dyn Planner>, PlannerError> + Send + Sync + 'static,
    ) -> Result<Self, RegistryError> {
        let builtin = PlannerName::ALL.iter().any(|p| p.as_str() == name);
        check_new("planner", name, builtin, self.planners.contains_key(name))?;
        self.planners.insert(
            name.into(),
            NamedPlanner {
                name: name.into(),
                make: Arc::new(make),
            },
        );
        Ok(self)
    }

    /// The registered predictor `name`.
    pub fn find_predictor(&self, name: &str) -> Option<PredictorChoice> {
        self.predictors
            .get(name)
            .map(|p| PredictorChoice::Custom(p.clone()))
    }

    /// Planner `name`: built-in, `exec:PROGRAM ARGS…` (answering within `timeout`), or
    /// registered.
    pub fn planner_choice(
        &self,
        name: &str,
        timeout: Duration,
    ) -> Result<PlannerChoice, RegistryError> {
        if let Some(b) = PlannerName::ALL.iter().find(|p| p.as_str() == name) {
            return Ok(PlannerChoice::Builtin(*b));
        }
        if name.starts_with("exec:") {
            let spec = PeerSpec::parse(name, timeout).map_err(RegistryError)?;
            return Ok(PlannerChoice::Given(PlannerKind::External(spec)));
        }
        self.planners
            .get(name)
            .map(|p| PlannerChoice::Given(PlannerKind::Custom(p.clone())))
            .ok_or_else(|| {
                let known: Vec<&str> = PlannerName::ALL
                    .iter()
                    .map(|p| p.as_str())
                    .chain(self.planners.keys().map(String::as_str))
                    .collect();
                RegistryError(format!(
                    "unknown planner `{name}` (known: {}, exec:PROGRAM ARGS…)",
                    known.join(", ")
                ))
            })
    }

    /// The registered predictors' names.
    pub fn predictor_names(&self) -> impl Iterator<Item = &str> {
        self.predictors.keys().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crossloop_planner::CruisePlanner;
    use crossloop_predictor::plugin::CvmPredictor;

    fn cvm(_: &str) -> Result<Box<dyn TrajectoryPredictor>, PredictorError> {
        Ok(Box::new(CvmPredictor))
    }

    #[test]
    fn built_in_names_bad_names_and_twice_registered_names_are_refused() {
        let t = Duration::from_secs(1);
        assert!(Registry::new().predictor("cvm", cvm).is_err());
        assert!(Registry::new().predictor("my model", cvm).is_err());
        assert!(Registry::new().predictor("exec:x", cvm).is_err());
        assert!(
            Registry::new()
                .planner("predictive", || Ok(Box::new(CruisePlanner)))
                .is_err()
        );
        let r = Registry::new()
            .predictor("mine", cvm)
            .and_then(|r| r.planner("calm", || Ok(Box::new(CruisePlanner))))
            .expect("registers");
        assert!(r.clone().predictor("mine", cvm).is_err());
        assert!(matches!(
            r.find_predictor("mine"),
            Some(PredictorChoice::Custom(p)) if &*p.name == "mine"
        ));
        assert!(r.find_predictor("cvm").is_none());
        assert_eq!(
            r.planner_choice("baseline", t).expect("built in"),
            PlannerChoice::Builtin(PlannerName::Baseline)
        );
        assert_eq!(
            r.planner_choice("calm", t).expect("registered").name(),
            "calm"
        );
        assert!(matches!(
            r.planner_choice("exec:python3 p.py", t),
            Ok(PlannerChoice::Given(PlannerKind::External(s))) if s.argv == ["python3", "p.py"]
        ));
        let err = r
            .planner_choice("calmer", t)
            .expect_err("unknown")
            .to_string();
        assert!(
            err.contains("known: baseline, predictive, cruise, calm, exec:"),
            "{err}"
        );
    }
}
