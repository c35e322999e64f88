//! The `crossloop` command line as a library: [`main_with`] runs the whole CLI with the user's
//! own planners and predictors registered by name, so that `run`, `compare`, `batch` and `study`
//! take them (`--planner NAME`, `--predictors …,NAME`). The `crossloop` binary is
//! `main_with(Registry::new())`.

mod commands;
mod output;

pub use crossloop_scenarios::Registry;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Closed-loop pedestrian-crossing simulation on AV2 maps.
#[derive(Parser, Debug)]
#[command(name = "crossloop", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scenario (default: the built-in crossing demo) and report its metrics.
    /// Without a subcommand, crossloop runs a reduced value-of-prediction study.
    Run(commands::run::RunArgs),
    /// Paired runs of one scenario with several predictors and seeds, side by side.
    Compare(commands::compare::CompareArgs),
    /// What a better predictor buys: paired runs over scenario files with bootstrap intervals.
    Study(commands::study::StudyArgs),
    /// Export or inspect maps.
    #[command(subcommand)]
    Map(commands::map::MapCommand),
    /// Draw a run report (map, trajectories, collisions) as SVG.
    Render(commands::render::RenderArgs),
    /// Write a run or comparison as one self-contained HTML replay (canvas, predictions per
    /// predictor, metrics, time series).
    Replay(commands::viewer::ViewerArgs),
    /// Report plots (SVG, PNG) of a recorded run or comparison, a batch, or `eval av2
    /// --robustness`.
    Plot(commands::plot::PlotArgs),
    /// Open-loop evaluation of a predictor.
    #[command(subcommand)]
    Eval(commands::eval::EvalCommand),
    /// Training windows from simulated traffic or AV2 logs.
    #[command(subcommand)]
    Dataset(commands::dataset::DatasetCommand),
    /// Train Snapshot weights on dataset files.
    Train(commands::train::TrainArgs),
    /// Inspect or convert Snapshot weights.
    #[command(subcommand)]
    Model(commands::model::ModelCommand),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
    /// Run thousands of randomly drawn variants; fail on any panic, fault or memory growth.
    Soak(commands::soak::SoakArgs),
    /// Fit the headed walker's parameters to the pedestrians of AV2 logs (a parameter file).
    Fit(commands::fit::FitArgs),
    /// How like logged pedestrians a behaviour model moves: rollouts seeded from AV2 logs,
    /// scored per feature beside constant velocity and the logged oracle (docs/realism.md).
    /// Exit 0: scored; 1: a failure while scoring; 2: bad input, nothing scored.
    Realism(commands::realism::RealismArgs),
    /// Run every variant of scenario files with pass/fail (JSON lines, JUnit, shards).
    /// Exit 0: all passed; 1: a run failed; 2: bad input, nothing run.
    Batch(commands::batch::BatchArgs),
    /// Join shard outputs of `batch --shard` into the report one run gives.
    Merge(commands::batch::MergeArgs),
    /// Print the JSON Schema of the scenario file format.
    Schema(commands::schema::SchemaArgs),
    /// Write an OpenSCENARIO XML scenario (or each scenario of a parameter distribution) as
    /// crossloop scenario TOML (docs/openscenario.md); what lies outside the supported subset is
    /// an error naming file, line and element.
    Convert(commands::convert::ConvertArgs),
}

/// Runs the command line (from the process's arguments) with `registry`'s planners and
/// predictors known by name.
pub fn main_with(registry: Registry) -> ExitCode {
    commands::set_registry(registry);
    let cli = Cli::parse();
    let result = match cli.command {
        None => commands::study::default_suite(),
        Some(Command::Run(a)) => commands::run::run(a),
        Some(Command::Compare(a)) => commands::compare::run(a),
        Some(Command::Study(a)) => commands::study::run(a),
        Some(Command::Map(c)) => commands::map::run(c),
        Some(Command::Render(a)) => commands::render::run(a),
        Some(Command::Replay(a)) => commands::viewer::run(a),
        Some(Command::Plot(a)) => commands::plot::run(a),
        Some(Command::Eval(c)) => commands::eval::run(c),
        Some(Command::Dataset(c)) => commands::dataset::run(c),
        Some(Command::Train(a)) => commands::train::run(a),
        Some(Command::Model(c)) => commands::model::run(c),
        Some(Command::Bench(c)) => commands::bench::run(c),
        Some(Command::Soak(a)) => commands::soak::run(a),
        Some(Command::Schema(a)) => commands::schema::run(a),
        Some(Command::Convert(a)) => commands::convert::run(a),
        Some(Command::Fit(a)) => commands::fit::run(a),
        Some(Command::Realism(a)) => return commands::realism::run(a),
        Some(Command::Batch(a)) => return commands::batch::run(a),
        Some(Command::Merge(a)) => return commands::batch::merge(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e, 1),
    }
}

/// Prints `error: …` and gives exit status `code`.
fn fail(e: &anyhow::Error, code: u8) -> ExitCode {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "error: {}", message(e));
    ExitCode::from(code)
}

/// The error and its causes joined by `: `, leaving out a cause that the text before it already
/// says (library errors often print their source in their own message).
fn message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if !text.contains(&c) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&c);
        }
    }
    text
}
