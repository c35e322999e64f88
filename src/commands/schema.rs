//! `crossloop schema`: the JSON Schema of the scenario file, generated from the format's types
//! (for editors: TOML language servers such as taplo and Even Better TOML read it).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop schema`.
#[derive(Args, Debug)]
pub struct SchemaArgs {
    /// Write the schema here (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(a: SchemaArgs) -> anyhow::Result<()> {
    let schema = crossloop_scenarios::format::json_schema();
    let text = serde_json::to_string_pretty(&schema).context("serialising the schema")? + "\n";
    match &a.out {
        Some(path) => {
            Outputs::reading(std::iter::empty::<&std::path::Path>()).claim(path)?;
            write_output(path, text.as_bytes())
        }
        None => print(&text),
    }
}
