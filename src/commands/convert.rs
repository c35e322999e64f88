//! `crossloop convert`: an OpenSCENARIO XML file as crossloop scenario TOML.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop convert`.
#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// The OpenSCENARIO file (`.xosc`): a scenario, or a parameter distribution of one.
    pub file: PathBuf,
    /// Write here (default: stdout); a distribution needs a folder, one file per parameter set.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(a: ConvertArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        crossloop_scenarios::osc::is_openscenario(&a.file),
        "{}: not an OpenSCENARIO file (.xosc)",
        a.file.display()
    );
    let converted = crossloop_scenarios::osc::convert(&a.file)?;
    // Each one must also load as a scenario (the same checks as `run`).
    for c in &converted {
        c.scenario(&a.file)?;
    }
    let mut outputs = Outputs::reading([a.file.as_path()]);
    match (&a.out, converted.as_slice()) {
        (None, [one]) => print(&one.toml),
        (Some(path), [one]) => {
            outputs.claim(path)?;
            write_output(path, one.toml.as_bytes())
        }
        (None, many) => anyhow::bail!(
            "{} holds {} parameter sets: give --out FOLDER for one file each",
            a.file.display(),
            many.len()
        ),
        (Some(dir), many) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            for (k, c) in many.iter().enumerate() {
                let path = dir.join(format!("{}-{:03}.toml", c.name, k + 1));
                outputs.claim(&path)?;
                write_output(&path, c.toml.as_bytes())?;
            }
            crate::output::note(&format!(
                "wrote {} scenarios to {}",
                many.len(),
                dir.display()
            ));
            Ok(())
        }
    }
}
