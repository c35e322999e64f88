//! `crossloop model info|convert`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use burn::module::Module;
use burn::tensor::Device;
use clap::Subcommand;
use crossloop_predictor::Snapshot;
use crossloop_predictor::default_weights::{self, WeightsId};
use crossloop_predictor::model::is_unused_leftover;
use crossloop_predictor::weights::StateDict;

use crate::output::{Outputs, print, write_output};

/// Environment variable naming a weight file used when `--weights` is not given.
pub const WEIGHTS_ENV: &str = "CROSSLOOP_WEIGHTS";

/// Model subcommands.
#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// Print the layers, the weights in use and their parameter counts.
    Info {
        /// `.pth` state dict or burnpack file (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
        #[arg(long)]
        weights: Option<PathBuf>,
    },
    /// Convert a `.pth` state dict to burn's native format (burnpack).
    Convert {
        /// `.pth` state dict.
        #[arg(long)]
        weights: PathBuf,
        /// Output burnpack file, written at exactly this path (`.bpk` by convention).
        #[arg(long)]
        out: PathBuf,
    },
}

/// The weights to use: `--weights`, else the file named by `CROSSLOOP_WEIGHTS`, else the
/// embedded default; with their identity (name + SHA-256), which the caller reports.
pub fn load_weights(given: Option<&Path>) -> anyhow::Result<(Snapshot, WeightsId)> {
    let device = Device::flex();
    let from_env = std::env::var_os(WEIGHTS_ENV)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from);
    match given.map(Path::to_path_buf).or(from_env.clone()) {
        Some(path) => {
            let how = if given.is_some() {
                "--weights"
            } else {
                WEIGHTS_ENV
            };
            default_weights::load_file(&path, &device)
                .with_context(|| format!("loading the weights of {how}"))
        }
        None => Ok(default_weights::load(&device)?),
    }
}

const LAYERS: &str = "\
Snapshot (embedding 64, 8 heads, LeakyReLU 0.01)
  scenario_encoder   Linear(21→64) → LayerNorm → self-attention block (MHA, LN, FF 64→256→64, LN) → Linear(64→8)   (N,8,21) → (N,1,8,8)
  map_encoder        Linear(6→64) → LayerNorm → cross-attention block (query: social embedding) → Linear(64→8)    (N,100,6) → (N,1,8,8)
  scenario_decoder   ConvT(2→16,k4,s2) Conv(16→16,k3)×2 ConvT(16→32,k4,s2,p1) Conv(32→32,k3) Conv(32→16,k5) Conv(16→8,k3) Conv(8→1,k3), each BN+LeakyReLU   (N,2,8,8) → (N,30,30)
  decoder_post       Linear(30→2), tanh | ReLU   → (N,30,2) = 30 × (heading/π, speed m/s) → 60 positions at 10 Hz
";

/// Runs the command.
pub fn run(cmd: ModelCommand) -> anyhow::Result<()> {
    let device = Device::flex();
    match cmd {
        ModelCommand::Info { weights } => {
            let mut text = LAYERS.to_string();
            let (model, id) = load_weights(weights.as_deref())?;
            text += &format!("weights: {id}\n");
            text += &format!(
                "burn parameter count: {} (includes BatchNorm running statistics)\n",
                model.num_params()
            );
            if let Some(w) = weights.filter(|w| w.extension().is_some_and(|e| e == "pth")) {
                let sd = StateDict::load_pth(&w)?;
                let learnable =
                    |n: &str| !n.contains("running_") && !n.ends_with("num_batches_tracked");
                let total = sd.count_values(learnable);
                let leftovers = sd.count_values(|n| is_unused_leftover(n) && learnable(n));
                text += &format!(
                    "learnable parameters in {}: {total}; used by the network: {} ({leftovers} sit in the unused `upsample` leftovers)\n",
                    w.display(),
                    total - leftovers
                );
            }
            print(&text)?;
        }
        ModelCommand::Convert { weights, out } => {
            Outputs::reading([weights.as_path()]).claim(&out)?;
            let model = Snapshot::from_pth(&weights, &device)?;
            let bytes = model
                .to_burnpack()
                .with_context(|| format!("converting {}", weights.display()))?;
            write_output(&out, &bytes)?;
            print(&format!("wrote {}\n", out.display()))?;
        }
    }
    Ok(())
}
