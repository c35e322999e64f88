//! `crossloop soak`: thousands of randomly drawn variants (maps, routes, speeds, behaviours,
//! predictors), each run to its end; no panic, no fault, no memory growth, or the command fails.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use clap::Args;
use crossloop_scenarios::Scenario;
use crossloop_scenarios::compare::{PredictorChoice, run_predicting};
use crossloop_scenarios::soak::{SoakMap, draw, is_refusal};
use crossloop_sim::limits::MAX_JOBS;
use rand::SeedableRng;
use rayon::prelude::*;

use crate::output::print;

/// Arguments of `crossloop soak`.
#[derive(Args, Debug)]
pub struct SoakArgs {
    /// Number of variants.
    #[arg(long, default_value_t = 10_000)]
    pub variants: u64,
    /// Seed of the draw.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Parallel runs.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Extra AV2 map files to draw on (besides the built-in maps and the shared AV2 maps).
    #[arg(long, value_delimiter = ',')]
    pub maps: Vec<PathBuf>,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

/// Resident and peak resident memory of this process (MiB), from /proc.
fn rss_mib() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(0.0, |kb| kb / 1024.0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// Largest growth of resident memory from the first tenth of the soak to its end (MiB).
const MAX_GROWTH_MIB: f64 = 64.0;

/// Runs the command.
pub fn run(a: SoakArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=10_000_000).contains(&a.variants),
        "--variants must be 1…10000000"
    );
    super::compare::check_jobs(a.jobs)?;
    let mut sources: Vec<String> = crossloop_sim::map::builtin::NAMES
        .iter()
        .map(|n| format!("builtin:{n}"))
        .collect();
    let shared = Path::new("../shared/av2");
    if let Ok(dirs) = std::fs::read_dir(shared) {
        let mut found: Vec<String> = dirs
            .filter_map(|d| d.ok())
            .filter_map(|d| std::fs::read_dir(d.path()).ok())
            .flatten()
            .filter_map(|f| f.ok().map(|f| f.path()))
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("log_map_archive_"))
            })
            .filter_map(|p| std::fs::canonicalize(p).ok())
            .map(|p| p.display().to_string())
            .collect();
        found.sort();
        sources.extend(found);
    }
    sources.extend(a.maps.iter().map(|p| p.display().to_string()));
    let maps: Vec<SoakMap> = sources
        .iter()
        .map(|s| SoakMap::load(s))
        .collect::<Result<_, _>>()?;
    let mut predictors = vec![
        PredictorChoice::None,
        PredictorChoice::Cvm,
        PredictorChoice::Oracle,
    ];
    predictors.extend(super::compare::choices(
        &["snapshot".to_string()],
        a.weights.clone(),
    )?);
    let names: Vec<String> = predictors.iter().map(|p| p.name().into_owned()).collect();
    print(&format!(
        "soak: {} variants on {} maps ({}), predictors {}, {} jobs\n",
        a.variants,
        maps.len(),
        sources.join(", "),
        names.join("/"),
        a.jobs
    ))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs.min(MAX_JOBS))
        .build()?;
    let t0 = Instant::now();
    let (done, no_route, overlap) = (
        AtomicUsize::new(0),
        AtomicUsize::new(0),
        AtomicUsize::new(0),
    );
    let mut failures: Vec<(u64, String, String)> = Vec::new();
    let mut rss_after_first_tenth = 0.0;
    let chunk = (a.variants / 10).max(1);
    let mut start = 0;
    while start < a.variants {
        let end = (start + chunk).min(a.variants);
        let mut found: Vec<(u64, String, String)> = pool.install(|| {
            (start..end)
                .into_par_iter()
                .filter_map(|i| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ (i << 20));
                    let v = draw(&maps, predictors.len(), &mut rng, i)?;
                    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<(), String> {
                        let s = Scenario::parse(&v.toml, Path::new("soak.toml"))
                            .map_err(|e| e.to_string())?;
                        run_predicting(&s, s.seed, None, &predictors[v.predictor])
                            .map(|_| ())
                            .map_err(|e| e.to_string())
                    }));
                    done.fetch_add(1, Ordering::Relaxed);
                    match outcome {
                        Ok(Ok(())) => None,
                        Ok(Err(e)) if is_refusal(&e) => {
                            let counter = if e.contains("no lane route") {
                                &no_route
                            } else {
                                &overlap
                            };
                            counter.fetch_add(1, Ordering::Relaxed);
                            None
                        }
                        Ok(Err(e)) => Some((i, e, v.toml)),
                        Err(p) => Some((
                            i,
                            format!(
                                "panic: {}",
                                p.downcast_ref::<String>()
                                    .cloned()
                                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                                    .unwrap_or_default()
                            ),
                            v.toml,
                        )),
                    }
                })
                .collect()
        });
        failures.append(&mut found);
        let (rss, peak) = rss_mib();
        if start == 0 {
            rss_after_first_tenth = rss;
        }
        print(&format!(
            "  {:>8} variants  {:>6.1} s  no route {:>5}  overlap {:>5}  failures {:>4}  RSS {:>7.1} MiB (peak {:.1})\n",
            done.load(Ordering::Relaxed),
            t0.elapsed().as_secs_f64(),
            no_route.load(Ordering::Relaxed),
            overlap.load(Ordering::Relaxed),
            failures.len(),
            rss,
            peak
        ))?;
        start = end;
    }
    let (rss, peak) = rss_mib();
    let growth = rss - rss_after_first_tenth;
    print(&format!(
        "soak done: {} variants in {:.1} s, refused by the draw: {} without a lane route, {} with overlapping spawns; {} failures; RSS {rss:.1} MiB (+{growth:.1} since the first tenth), peak {peak:.1} MiB\n",
        done.load(Ordering::Relaxed),
        t0.elapsed().as_secs_f64(),
        no_route.load(Ordering::Relaxed),
        overlap.load(Ordering::Relaxed),
        failures.len()
    ))?;
    failures.sort_by_key(|f| f.0);
    for (i, e, toml) in failures.iter().take(5) {
        print(&format!("\nvariant {i}: {e}\n{toml}"))?;
    }
    anyhow::ensure!(failures.is_empty(), "{} variants failed", failures.len());
    anyhow::ensure!(
        growth <= MAX_GROWTH_MIB,
        "resident memory grew by {growth:.1} MiB over the soak (limit {MAX_GROWTH_MIB} MiB)"
    );
    Ok(())
}
