//! A predictor of your own on the whole command line: register it by name and every command takes
//! it in `--predictors` (here beside the built-in constant velocity).
//!
//! ```sh
//! cargo run --release --example custom_predictor -- compare builtin:prediction/kerb_stopper \
//!     --predictors none,cvm,damped --seeds 1..5
//! ```

use std::process::ExitCode;

use crossloop::Registry;
use crossloop_predictor::PredictorError;
use crossloop_predictor::plugin::{Scene, TrajectoryPredictor};
use crossloop_sim::components::{PREDICTION_DT_S, PREDICTION_STEPS};
use glam::DVec2;

/// Constant velocity that fades out: the last observed velocity, decaying with a 2 s time
/// constant (pedestrians slow down more often than they keep going).
struct Damped;

/// Time constant of the decay (s).
const TAU_S: f64 = 2.0;

impl TrajectoryPredictor for Damped {
    fn name(&self) -> &str {
        "damped"
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        Ok(scene
            .pedestrians
            .iter()
            .map(|&i| {
                let h = &scene.tracks[i].history;
                let (prev, last) = (h[h.len() - 2], h[h.len() - 1]);
                let mut v = (last - prev) / PREDICTION_DT_S;
                let mut p = last;
                let keep = (-PREDICTION_DT_S / TAU_S).exp();
                (0..PREDICTION_STEPS)
                    .map(|_| {
                        p += v * PREDICTION_DT_S;
                        v *= keep;
                        p
                    })
                    .collect()
            })
            .collect())
    }
}

fn main() -> ExitCode {
    match Registry::new().predictor("damped", |_map| Ok(Box::new(Damped))) {
        Ok(registry) => crossloop::main_with(registry),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
