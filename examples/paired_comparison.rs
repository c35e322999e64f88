//! A paired comparison of your planner against the built-in one, through the library API: the
//! same scenario, seeds and predictor (constant velocity) for both, safety side by side, and the
//! paired difference per seed.
//!
//! ```sh
//! cargo run --release --example paired_comparison -- builtin:prediction/kerb_stopper 1..10
//! ```

#[path = "shared/cautious.rs"]
mod cautious;

use std::process::ExitCode;
use std::sync::Arc;

use crossloop_planner::{NamedPlanner, PlannerKind};
use crossloop_scenarios::PlannerChoice;
use crossloop_scenarios::compare::{CompareRun, PredictorChoice, compare_planned};
use crossloop_scenarios::format::PlannerName;
use crossloop_scenarios::library;

fn seeds(text: &str) -> Result<Vec<u64>, String> {
    let bad = |_| format!("`{text}`: give seeds as A..B");
    let (a, b) = text
        .split_once("..")
        .ok_or(format!("`{text}`: give A..B"))?;
    Ok((a.parse().map_err(bad)?..=b.parse().map_err(bad)?).collect())
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), |v| format!("{v:.2}"))
}

/// Ego collisions, hard brakes, min TTC, min distance, time to goal.
const COLUMNS: [&str; 5] = ["hit", "brake", "TTC s", "dist m", "goal s"];

fn header() -> String {
    format!(
        "{:>5} {:>5} {:>7} {:>7} {:>7}",
        COLUMNS[0], COLUMNS[1], COLUMNS[2], COLUMNS[3], COLUMNS[4]
    )
}

fn row(r: &CompareRun) -> String {
    let s = &r.safety;
    format!(
        "{:>5} {:>5} {:>7} {:>7} {:>7}",
        s.ego_collisions,
        s.hard_brakes,
        cell(s.min_ttc_s),
        cell(s.min_distance_m),
        cell(s.time_to_goal_s)
    )
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let scenario = args
        .next()
        .unwrap_or_else(|| "builtin:prediction/kerb_stopper".into());
    let seeds = seeds(&args.next().unwrap_or_else(|| "1..5".into()))?;
    let scenario = library::resolve(&scenario).map_err(|e| e.to_string())?;
    let mine = PlannerChoice::Given(PlannerKind::Custom(NamedPlanner {
        name: "cautious".into(),
        make: Arc::new(|| Ok(Box::new(cautious::Cautious))),
    }));
    let theirs = PlannerChoice::Builtin(PlannerName::Predictive);
    let predictors = [PredictorChoice::Cvm];
    let run = |p: &PlannerChoice| {
        compare_planned(&scenario, &predictors, &seeds, 2, Some(p)).map_err(|e| e.to_string())
    };
    let (a, b) = (run(&theirs)?, run(&mine)?);
    println!("{} with cvm, {} seeds", scenario.name, seeds.len());
    println!(
        "{:>5} | {:<35} | {:<35} |",
        "", "predictive (built-in)", "cautious (yours)"
    );
    println!("{:>5} | {} | {} | Δ min TTC s", "seed", header(), header());
    let mut deltas = Vec::new();
    for (x, y) in a.runs.iter().zip(&b.runs) {
        let d = y
            .safety
            .min_ttc_s
            .zip(x.safety.min_ttc_s)
            .map(|(y, x)| y - x);
        deltas.extend(d);
        println!("{:>5} | {} | {} | {:>11}", x.seed, row(x), row(y), cell(d));
    }
    let hits = |c: &[CompareRun]| c.iter().filter(|r| r.safety.ego_collisions > 0).count();
    println!(
        "runs with an ego collision: predictive {} / cautious {} of {}; mean Δ min TTC {}",
        hits(&a.runs),
        hits(&b.runs),
        seeds.len(),
        cell((!deltas.is_empty()).then(|| deltas.iter().sum::<f64>() / deltas.len() as f64))
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
