//! Every scenario file of the library as its own test: `cargo test --test library` lists one
//! test per file (filter by name as usual), and each runs every variant × seed of its file with
//! the file's predictor and fails with the assertions that do not hold. Another folder:
//! `CROSSLOOP_SCENARIOS=path cargo test --test library`.

use std::path::PathBuf;
use std::sync::Arc;

use burn::tensor::Device;
use crossloop_predictor::default_weights;
use crossloop_predictor::fast::FastSnapshot;
use crossloop_scenarios::batch::{self, BatchRecord};
use crossloop_scenarios::compare::PredictorChoice;
use crossloop_scenarios::format::PredictorName;
use crossloop_scenarios::library;
use libtest_mimic::{Arguments, Failed, Trial};

fn choice(name: &str) -> Result<PredictorChoice, Failed> {
    let p = PredictorName::ALL
        .into_iter()
        .find(|p| p.as_str() == name)
        .ok_or_else(|| format!("a library file names predictor `{name}`"))?;
    Ok(match p {
        PredictorName::None => PredictorChoice::None,
        PredictorName::Cvm => PredictorChoice::Cvm,
        PredictorName::Oracle => PredictorChoice::Oracle,
        PredictorName::Snapshot => {
            let (model, id) = default_weights::load(&Device::flex()).map_err(|e| e.to_string())?;
            PredictorChoice::Snapshot(Arc::new(FastSnapshot::from_model(&model).with_id(id)))
        }
    })
}

fn run_file(file: &str) -> Result<(), Failed> {
    let scenario = library::resolve(file).map_err(|e| e.to_string())?;
    let jobs =
        batch::plan(&[(file.to_string(), scenario)], None, None).map_err(|e| e.to_string())?;
    let total = jobs.len();
    let mut failed: Vec<String> = Vec::new();
    for job in &jobs {
        let r: BatchRecord = batch::run_job(job, total, &choice(&job.predictor)?);
        if let Some(e) = &r.error {
            failed.push(format!("{}: {e}", job.id()));
        }
        for c in r.checks.iter().filter(|c| !c.passed) {
            failed.push(format!(
                "{}: {} expected {}, got {}",
                job.id(),
                c.name,
                c.limit,
                c.actual
            ));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(failed.join("\n").into())
    }
}

fn main() {
    let args = Arguments::from_args();
    let dir = std::env::var_os("CROSSLOOP_SCENARIOS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/library"));
    let files = match batch::collect_files(&[dir]) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let trials = files
        .into_iter()
        .map(|f| {
            let name = PathBuf::from(&f)
                .file_stem()
                .map_or_else(|| f.clone(), |s| s.to_string_lossy().into_owned());
            Trial::test(name, move || run_file(&f))
        })
        .collect();
    libtest_mimic::run(&args, trials).exit();
}
