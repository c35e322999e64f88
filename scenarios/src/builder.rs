//! The Rust builder: a scenario made in code with the same power and the same checks as a file —
//! it is written out as scenario TOML and read back through [`Scenario::parse`], so validation,
//! sweeps, preflight and error messages (with line and column in that text) are the file's.
//!
//! ```
//! use crossloop_scenarios::builder::ScenarioBuilder;
//! use crossloop_scenarios::format::{EgoEntry, PedestrianEntry, Position, TriggerEntry};
//!
//! let s = ScenarioBuilder::new("cpna", "builtin:straight_crosswalk", 30.0)
//!     .ego(EgoEntry::new(Position::Point([10.0, -1.75]), Position::Point([190.0, -1.75]), 40.0))
//!     .pedestrian(
//!         PedestrianEntry::new(vec![Position::Point([80.0, -5.75]), Position::Point([80.0, 6.0])], 5.0)
//!             .scripted(1.0)
//!             .start(TriggerEntry::sync(25.0)),
//!     )
//!     .sweep("ego.speed_kmh", vec![20, 40, 60])
//!     .build()
//!     .expect("valid");
//! assert_eq!(s.variants().expect("variants").len(), 3);
//! ```

use std::path::Path;

use crate::format::{
    EgoEntry, ExpectEntry, Motion, NcapEntry, ObstacleEntry, PedestrianEntry, PlannerParams,
    Position, Scenario, ScenarioError, TriggerEntry, VehicleEntry,
};

impl EgoEntry {
    /// An ego from `start` to `goal` at `speed_kmh` (planner and predictor by default).
    pub fn new(start: Position, goal: Position, speed_kmh: f64) -> Self {
        Self {
            start,
            goal: Some(goal),
            route: None,
            speed_kmh,
            start_ttc_s: None,
            start_distance_m: None,
            length_m: None,
            width_m: None,
            planner: None,
            predictor: None,
            planner_params: PlannerParams::default(),
        }
    }
}

impl PedestrianEntry {
    /// A reactive pedestrian walking `waypoints` at `speed_kmh`, from the start of the run.
    pub fn new(waypoints: Vec<Position>, speed_kmh: f64) -> Self {
        Self {
            waypoints,
            speed_kmh: Some(speed_kmh),
            walker: None,
            size: None,
            motion: Motion::Reactive,
            accel_distance_m: None,
            start: None,
            spawn_s: 0.0,
            speed_jitter_kmh: 0.0,
            spawn_jitter_s: 0.0,
            kerb_wait: None,
            hesitate: None,
            speed_change: None,
            walk_on: None,
        }
    }

    /// Makes it a scripted target that accelerates over `accel_distance_m`.
    pub fn scripted(mut self, accel_distance_m: f64) -> Self {
        self.motion = Motion::Scripted;
        self.accel_distance_m = Some(accel_distance_m);
        self
    }

    /// Gives it a start trigger.
    pub fn start(mut self, trigger: TriggerEntry) -> Self {
        self.start = Some(trigger);
        self
    }
}

/// Builds a [`Scenario`] in code.
#[derive(Clone, Debug)]
pub struct ScenarioBuilder {
    table: toml::Table,
    error: Option<String>,
}

impl ScenarioBuilder {
    /// A scenario `name` on `map` (`builtin:NAME` or an AV2 map path) lasting `duration_s`.
    pub fn new(name: &str, map: &str, duration_s: f64) -> Self {
        let mut table = toml::Table::new();
        table.insert("name".into(), name.into());
        table.insert("map".into(), map.into());
        table.insert("duration_s".into(), duration_s.into());
        Self { table, error: None }
    }

    fn put(mut self, key: &str, value: impl serde::Serialize) -> Self {
        match toml::Value::try_from(value) {
            Ok(v) => {
                self.table.insert(key.into(), v);
            }
            Err(e) => self.error = Some(format!("{key}: {e}")),
        }
        self
    }

    fn push(mut self, key: &str, value: impl serde::Serialize) -> Self {
        match toml::Value::try_from(value) {
            Ok(v) => {
                let list = self
                    .table
                    .entry(key)
                    .or_insert_with(|| toml::Value::Array(Vec::new()));
                if let toml::Value::Array(items) = list {
                    items.push(v);
                }
            }
            Err(e) => self.error = Some(format!("{key}: {e}")),
        }
        self
    }

    /// Seed of every draw.
    pub fn seed(self, seed: u64) -> Self {
        self.put("seed", seed)
    }

    /// Seeds each variant runs with.
    pub fn seeds(self, seeds: &[u64]) -> Self {
        self.put("seeds", seeds)
    }

    /// Tick length (s).
    pub fn dt_s(self, dt_s: f64) -> Self {
        self.put("dt_s", dt_s)
    }

    /// The ego.
    pub fn ego(self, ego: EgoEntry) -> Self {
        self.put("ego", ego)
    }

    /// Adds a pedestrian.
    pub fn pedestrian(self, p: PedestrianEntry) -> Self {
        self.push("pedestrian", p)
    }

    /// Adds a vehicle.
    pub fn vehicle(self, v: VehicleEntry) -> Self {
        self.push("vehicle", v)
    }

    /// Adds a parked vehicle or obstacle.
    pub fn obstacle(self, o: ObstacleEntry) -> Self {
        self.push("obstacle", o)
    }

    /// Adds a crowd of pedestrians that choose their own way.
    pub fn crowd(self, c: crate::format::crowd::CrowdEntry) -> Self {
        self.push("crowd", c)
    }

    /// Assertions.
    pub fn expect(self, e: ExpectEntry) -> Self {
        self.put("expect", e)
    }

    /// Euro NCAP scoring.
    pub fn ncap(self, n: NcapEntry) -> Self {
        self.put("ncap", n)
    }

    /// Sweeps the dotted field `key` over `values` (a list, or a range text `"10..60 step 5"`).
    pub fn sweep(mut self, key: &str, values: impl Into<toml::Value>) -> Self {
        let sweep = self
            .table
            .entry("sweep")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = sweep {
            t.insert(key.into(), values.into());
        }
        self
    }

    /// The scenario, checked as a file would be (errors name `builder:NAME` and the line and
    /// column in its TOML text, [`ScenarioBuilder::to_toml`]).
    pub fn build(self) -> Result<Scenario, ScenarioError> {
        let name = self
            .table
            .get("name")
            .and_then(toml::Value::as_str)
            .unwrap_or("scenario")
            .to_string();
        let source = format!("builder:{name}");
        let text = self.to_toml().map_err(|message| ScenarioError::Parse {
            path: source.clone().into(),
            line_col: None,
            message,
        })?;
        Scenario::parse(&text, Path::new(&source))
    }

    /// The scenario file this builder stands for.
    pub fn to_toml(&self) -> Result<String, String> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        toml::to_string(&self.table).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::SizeEntry;

    #[test]
    fn a_built_scenario_equals_the_library_file() {
        let file = Scenario::load(
            &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("library/cpna.toml"),
        )
        .expect("library file");
        let mut ego = EgoEntry::new(
            Position::Point([10.0, -1.75]),
            Position::Point([190.0, -1.75]),
            40.0,
        );
        ego.predictor = Some(crate::format::PredictorName::Cvm);
        let mut ped = PedestrianEntry::new(
            vec![Position::Point([80.0, -5.75]), Position::Point([80.0, 6.0])],
            5.0,
        )
        .scripted(1.0)
        .start(TriggerEntry::sync(50.0));
        ped.size = Some(SizeEntry::Class(crate::format::SizeClass::Adult));
        let built = ScenarioBuilder::new("CPNA", "builtin:straight_crosswalk", 30.0)
            .seed(1)
            .ego(ego)
            .pedestrian(ped)
            .ncap(NcapEntry {
                protocol: "CPNA".into(),
                turning: false,
                points: 1.0,
            })
            .sweep("ego.speed_kmh", "10..60 step 10")
            .sweep("pedestrian.0.start.impact_pct", vec![25, 50, 75])
            .build()
            .expect("valid");
        let strip = |mut s: Scenario| {
            s.text = Default::default();
            s.source = Default::default();
            s.base_dir = Default::default();
            s
        };
        let a: Vec<Scenario> = file.variants().expect("v").into_iter().map(strip).collect();
        let b: Vec<Scenario> = built
            .variants()
            .expect("v")
            .into_iter()
            .map(strip)
            .collect();
        assert_eq!(a.len(), 18);
        assert_eq!(a, b);
    }

    #[test]
    fn a_bad_built_scenario_is_the_same_error_as_a_bad_file() {
        let err = ScenarioBuilder::new("b", "builtin:straight_crosswalk", 10.0)
            .ego(EgoEntry::new(
                Position::Point([10.0, -1.75]),
                Position::Point([190.0, -1.75]),
                -5.0,
            ))
            .build()
            .expect_err("negative speed");
        let msg = err.to_string();
        assert!(
            msg.starts_with("builder:b:") && msg.contains("ego.speed_kmh"),
            "{msg}"
        );
    }
}
