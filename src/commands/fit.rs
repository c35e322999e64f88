//! `crossloop fit`: the headed walker's parameters fitted to the pedestrians of AV2 logs, written
//! as a parameter file that `realism --params` (and the scenarios) can name.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use crossloop_sim::agents::walker::WalkerParams;
use crossloop_sim::realism::fit;
use crossloop_sim::tracks;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop fit`.
#[derive(Args, Debug)]
pub struct FitArgs {
    /// AV2 `scenario_*.parquet` files or folders of them.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// The parameter file to write (TOML).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `crossloop fit`.
pub fn run(a: FitArgs) -> anyhow::Result<()> {
    let files = super::dataset::scenario_files(&a.logs)?;
    Outputs::reading(files.iter().map(PathBuf::as_path)).claim(&a.out)?;
    let logs = files
        .iter()
        .map(|f| tracks::av2::load(f))
        .collect::<Result<Vec<_>, _>>()?;
    let (params, report) = fit::fit(&logs, &WalkerParams::default()).with_context(|| {
        format!(
            "{}: cannot fit the walker",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    let names: Vec<String> = files
        .iter()
        .map(|f| {
            f.file_name()
                .map_or_else(|| f.display().to_string(), |n| n.to_string_lossy().into())
        })
        .collect();
    let comment = format!(
        "The headed walker fitted by `crossloop fit` to {} pedestrian tracks ({} left out as runners;\n{} walking long enough for a preferred speed; fluctuations fitted to {} walking stretches\nof 3 s or more; the sway fitted to {} standing stretches of 3 s or more pooled; {} walking\nand {} standing samples at 10 Hz; {} stops, {} starts) of\n{}.",
        report.tracks,
        report.runners,
        report.walkers,
        report.stretches,
        report.standing_stretches,
        report.walking_samples,
        report.standing_samples,
        report.stops,
        report.starts,
        names.join(", ")
    );
    let text = crossloop_scenarios::walker_params::to_text(&params, &comment)
        .context("serialising the parameters")?;
    write_output(&a.out, text.as_bytes())?;
    print(&text)
}
