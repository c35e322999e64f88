//! `crossloop plot`: report plots of CLI outputs as SVG (and PNG): from a recorded run or
//! comparison, the ego's speed and acceleration, the gap to the nearest pedestrian and the TTC
//! against time per predictor, and the closed-loop error against the prediction horizon; from a
//! batch's JSON lines, one Euro NCAP colour grid (speed × impact position) per family and
//! predictor and a metric against each swept key; from a study, the metric against each swept
//! key per family; from `eval av2 --robustness`, ADE and FDE against the observed steps; from
//! a population realism report, each feature's histogram of the models against the logs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::RunReport;
use crossloop_scenarios::batch::BatchRecord;
use crossloop_scenarios::ncap::Band;
use crossloop_sim::limits::read_text;
use plotters::style::RGBColor;

use super::chart::{GridPanel, Line, grids, lines, png};
use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop plot`.
#[derive(Args, Debug)]
pub struct PlotArgs {
    /// A run report or comparison written with `--record predictions`, a batch's JSON lines
    /// (`batch --out`), a study (`study --out`), an `eval av2 --robustness` report, a population
    /// realism report (`realism --scenarios … --out`), or a scenario (`builtin:NAME`,
    /// `.toml`: compared first, recorded, with `--predictors`).
    pub input: PathBuf,
    /// With a scenario: the predictors compared.
    #[arg(long, value_delimiter = ',', default_value = "none,cvm,snapshot")]
    pub predictors: Vec<String>,
    /// With a scenario: Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded
    /// weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Folder for the plots (created when missing).
    #[arg(long)]
    pub out_dir: PathBuf,
    /// Also write each plot as PNG.
    #[arg(long)]
    pub png: bool,
    /// With a batch or a study: the metric drawn against each swept key (a `study` metric
    /// name, e.g. "min TTC s", "time to goal s", "ADE m").
    #[arg(long, default_value = "pedestrian collisions")]
    pub metric: String,
    /// The comparison's seed to plot (default: its first; with a scenario, its first seed).
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Largest input read (bytes).
const MAX_INPUT_BYTES: u64 = 1 << 31;

/// The plot colour of a predictor (the viewer's).
pub fn predictor_colour(name: &str, k: usize) -> RGBColor {
    match name {
        "none" => RGBColor(127, 127, 127),
        "cvm" => RGBColor(255, 127, 14),
        "snapshot" => RGBColor(148, 103, 189),
        "oracle" => RGBColor(23, 190, 207),
        _ => [
            RGBColor(227, 119, 194),
            RGBColor(188, 189, 34),
            RGBColor(140, 86, 75),
        ][k % 3],
    }
}

/// A per-tick series of every run as lines against time.
fn over_time(
    runs: &[RunReport],
    pick: impl Fn(&crossloop_sim::metrics::series::EgoSeries) -> &Vec<Option<f64>>,
) -> Vec<Line> {
    runs.iter()
        .enumerate()
        .filter_map(|(k, r)| {
            let s = &r.recording.as_ref()?.series;
            Some(Line {
                label: r.accuracy.predictor.clone(),
                colour: predictor_colour(&r.accuracy.predictor, k),
                points: pick(s)
                    .iter()
                    .enumerate()
                    .map(|(i, v)| ((s.first_tick + i as u64) as f64 * r.dt_s, *v))
                    .collect(),
            })
        })
        .collect()
}

/// The plots of a recorded run or comparison: (file stem, SVG).
fn run_plots(runs: &[RunReport]) -> anyhow::Result<Vec<(String, String)>> {
    anyhow::ensure!(
        runs.iter().any(|r| r.recording.is_some()),
        "no run carries a recording: write it with `run --record predictions` or `compare --record predictions`"
    );
    let title = |what: &str| format!("{what} · {} · seed {}", runs[0].scenario, runs[0].seed);
    let mut out = vec![
        (
            "ego_speed".to_string(),
            lines(
                &title("ego speed"),
                "time (s)",
                "m/s",
                &over_time(runs, |s| &s.speed_mps),
            )?,
        ),
        (
            "ego_acceleration".to_string(),
            lines(
                &title("ego acceleration"),
                "time (s)",
                "m/s²",
                &over_time(runs, |s| &s.accel_mps2),
            )?,
        ),
        (
            "pedestrian_gap".to_string(),
            lines(
                &title("gap to the nearest pedestrian"),
                "time (s)",
                "m",
                &over_time(runs, |s| &s.nearest_pedestrian_m),
            )?,
        ),
    ];
    let mut ttc = over_time(runs, |s| &s.ttc_s);
    let ticks = runs.iter().map(|r| r.ticks).max().unwrap_or(0);
    ttc.push(Line {
        label: format!("τ = {} s", crossloop_sim::metrics::ttc::TAU_S),
        colour: RGBColor(214, 39, 40),
        points: [0, ticks]
            .iter()
            .map(|t| {
                (
                    *t as f64 * runs[0].dt_s,
                    Some(crossloop_sim::metrics::ttc::TAU_S),
                )
            })
            .collect(),
    });
    out.push((
        "ttc".to_string(),
        lines(&title("time to collision"), "time (s)", "s", &ttc)?,
    ));
    let error: Vec<Line> = runs
        .iter()
        .enumerate()
        .filter_map(|(k, r)| {
            let e = &r.recording.as_ref()?.error_by_step_m;
            (!e.is_empty()).then(|| Line {
                label: r.accuracy.predictor.clone(),
                colour: predictor_colour(&r.accuracy.predictor, k),
                points: e
                    .iter()
                    .enumerate()
                    .map(|(i, v)| ((i + 1) as f64 * 0.1, Some(*v)))
                    .collect(),
            })
        })
        .collect();
    if !error.is_empty() {
        out.push((
            "error_by_horizon".to_string(),
            lines(
                &title("closed-loop displacement error"),
                "prediction horizon (s)",
                "mean error (m)",
                &error,
            )?,
        ));
    }
    Ok(out)
}

/// `s` as a file-name stem: characters other than letters, digits, `-` and `_` become `_`.
fn stem_of(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The colour of an NCAP band.
fn band_colour(b: Band) -> RGBColor {
    match b {
        Band::Green => RGBColor(0, 150, 60),
        Band::Yellow => RGBColor(250, 215, 0),
        Band::Orange => RGBColor(250, 140, 0),
        Band::Brown => RGBColor(150, 90, 40),
        Band::Red => RGBColor(215, 25, 30),
    }
}

/// One colour grid per family of a batch's records (a panel per predictor; a cell's colour is
/// the worst band over its seeds, its text the worst impact speed in km/h).
fn ncap_plots(records: &[BatchRecord]) -> anyhow::Result<Vec<(String, String)>> {
    /// Worst band and impact speed per (speed, impact position) in 0.1 units, per predictor.
    type Grid<'a> = BTreeMap<&'a str, BTreeMap<(i64, i64), (Band, f64)>>;
    let mut families: BTreeMap<&str, Grid> = BTreeMap::new();
    for r in records {
        let Some(c) = &r.ncap else { continue };
        let key = (
            (c.test_speed_kmh * 10.0).round() as i64,
            c.impact_pct.map_or(-1, |p| (p * 10.0).round() as i64),
        );
        let cell = families
            .entry(&r.family)
            .or_default()
            .entry(&r.predictor)
            .or_default()
            .entry(key)
            .or_insert((c.band, c.impact_speed_kmh));
        *cell = (cell.0.min(c.band), cell.1.max(c.impact_speed_kmh));
    }
    anyhow::ensure!(
        !families.is_empty(),
        "no record carries a Euro NCAP cell (`ncap = …` in the scenario's [expect])"
    );
    families
        .into_iter()
        .map(|(family, predictors)| {
            let mut speeds: Vec<i64> = predictors
                .values()
                .flat_map(|m| m.keys().map(|k| k.0))
                .collect();
            let mut impacts: Vec<i64> = predictors
                .values()
                .flat_map(|m| m.keys().map(|k| k.1))
                .collect();
            speeds.sort_unstable();
            speeds.dedup();
            impacts.sort_unstable();
            impacts.dedup();
            let panels: Vec<GridPanel> = predictors
                .iter()
                .map(|(p, cells)| GridPanel {
                    title: (*p).to_string(),
                    cells: cells
                        .iter()
                        .map(|(&(s, i), &(band, kmh))| {
                            let col = impacts.binary_search(&i).unwrap_or(0);
                            let row = speeds.binary_search(&s).unwrap_or(0);
                            let text = if kmh > 0.0 {
                                format!("{kmh:.0}")
                            } else {
                                String::new()
                            };
                            (col, row, band_colour(band), text)
                        })
                        .collect(),
                })
                .collect();
            let columns: Vec<String> = impacts
                .iter()
                .map(|&i| {
                    if i < 0 {
                        "—".into()
                    } else {
                        format!("{}%", i as f64 / 10.0)
                    }
                })
                .collect();
            let rows: Vec<String> = speeds
                .iter()
                .map(|&s| format!("{} km/h", s as f64 / 10.0))
                .collect();
            let svg = grids(
                &format!("Euro NCAP grid · {family} (cell text: impact km/h)"),
                &columns,
                &rows,
                "impact position",
                "ego test speed",
                &panels,
            )?;
            Ok((format!("ncap_{}", stem_of(family)), svg))
        })
        .collect()
}

/// The numeric `key=value` pairs of a variant label (`a=1,b=2`).
fn swept_values(variant: &str) -> Vec<(&str, f64)> {
    variant
        .split(',')
        .filter_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            Some((k.trim(), v.trim().parse().ok()?))
        })
        .collect()
}

/// Per family and swept key with two or more values: `metric`'s mean against the key's value,
/// one line per predictor (the other keys' values pooled).
fn sweep_plots(records: &[BatchRecord], metric: &str) -> anyhow::Result<Vec<(String, String)>> {
    let m = crossloop_scenarios::study::METRICS
        .iter()
        .find(|m| m.name == metric)
        .with_context(|| {
            format!(
                "--metric {metric}: unknown (known: {})",
                crossloop_scenarios::study::METRICS
                    .iter()
                    .map(|m| m.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    /// Sum and count of the metric per predictor and swept value (0.001 units).
    type Means<'a> = BTreeMap<&'a str, BTreeMap<i64, (f64, usize)>>;
    let mut groups: BTreeMap<(&str, &str), Means> = BTreeMap::new();
    let mut predictors: Vec<&str> = Vec::new();
    for r in records {
        if !predictors.contains(&r.predictor.as_str()) {
            predictors.push(&r.predictor);
        }
        let Some(v) = (m.value)(r) else { continue };
        for (key, x) in swept_values(&r.variant) {
            let e = groups
                .entry((&r.family, key))
                .or_default()
                .entry(&r.predictor)
                .or_default()
                .entry((x * 1000.0).round() as i64)
                .or_default();
            e.0 += v;
            e.1 += 1;
        }
    }
    groups
        .into_iter()
        .filter(|(_, by)| by.values().any(|v| v.len() > 1))
        .map(|((family, key), by)| {
            let series: Vec<Line> = predictors
                .iter()
                .enumerate()
                .filter_map(|(k, p)| {
                    let points = by.get(p)?;
                    Some(Line {
                        label: (*p).to_string(),
                        colour: predictor_colour(p, k),
                        points: points
                            .iter()
                            .map(|(x, (sum, n))| (*x as f64 / 1000.0, Some(sum / *n as f64)))
                            .collect(),
                    })
                })
                .collect();
            let svg = lines(
                &format!("{family}: {metric} by {key}"),
                key,
                metric,
                &series,
            )?;
            Ok((
                format!(
                    "sweep_{}_{}_{}",
                    stem_of(family),
                    stem_of(key),
                    stem_of(metric)
                ),
                svg,
            ))
        })
        .collect()
}

/// ADE and FDE against the observed steps of an `eval av2 --robustness` report.
fn robustness_plot(path: &Path, v: &serde_json::Value) -> anyhow::Result<Vec<(String, String)>> {
    let curve = v["robustness"]
        .as_array()
        .with_context(|| format!("{}: `robustness` is not a list", path.display()))?;
    let pick = |key: &str| -> anyhow::Result<Vec<(f64, Option<f64>)>> {
        curve
            .iter()
            .enumerate()
            .map(|(i, p)| {
                Ok((
                    p["obs_steps"]
                        .as_f64()
                        .with_context(|| format!("{}: robustness.{i}.obs_steps", path.display()))?,
                    p[key].as_f64(),
                ))
            })
            .collect()
    };
    let svg = lines(
        "open-loop error against observed steps",
        "observed steps",
        "m",
        &[
            Line {
                label: "ADE".into(),
                colour: RGBColor(148, 103, 189),
                points: pick("ade")?,
            },
            Line {
                label: "FDE".into(),
                colour: RGBColor(255, 127, 14),
                points: pick("fde")?,
            },
        ],
    )?;
    Ok(vec![("robustness".into(), svg)])
}

/// The colour of a histogram's source in a realism report.
fn source_colour(name: &str) -> RGBColor {
    match name {
        "logs" => RGBColor(0, 0, 0),
        "headed" => RGBColor(148, 103, 189),
        "legs" => RGBColor(255, 127, 14),
        _ => RGBColor(127, 127, 127),
    }
}

/// From a realism report with histograms (`realism --scenarios … --out`), one plot per feature:
/// the bin probabilities of the logs and of each model, as steps over the bins.
fn histogram_plots(path: &Path, v: &serde_json::Value) -> anyhow::Result<Vec<(String, String)>> {
    let features = v["histograms"]
        .as_object()
        .with_context(|| format!("{}: `histograms` is not an object", path.display()))?;
    let mut plots = Vec::new();
    for (feature, h) in features {
        let at = |key: &str| format!("{}: histograms.{feature}.{key}", path.display());
        let bins = &h["bins"];
        let (lo, hi, count) = (
            bins["lo"].as_f64().with_context(|| at("bins.lo"))?,
            bins["hi"].as_f64().with_context(|| at("bins.hi"))?,
            bins["count"].as_u64().with_context(|| at("bins.count"))? as usize,
        );
        anyhow::ensure!(count > 0 && hi > lo, "{}: empty bins", at("bins"));
        let width = (hi - lo) / count as f64;
        let mut lines_of = Vec::new();
        for (name, p) in h.as_object().into_iter().flatten() {
            if name == "bins" {
                continue;
            }
            let p: Vec<f64> = p
                .as_array()
                .with_context(|| at(name))?
                .iter()
                .map(|x| x.as_f64().with_context(|| at(name)))
                .collect::<anyhow::Result<_>>()?;
            anyhow::ensure!(
                p.len() == count,
                "{}: {} bins, not {count}",
                at(name),
                p.len()
            );
            let points = p
                .iter()
                .enumerate()
                .flat_map(|(i, &p)| {
                    let x = lo + i as f64 * width;
                    [(x, Some(p)), (x + width, Some(p))]
                })
                .collect();
            lines_of.push(Line {
                label: name.clone(),
                colour: source_colour(name),
                points,
            });
        }
        let svg = lines(
            &format!("{feature}: pooled pedestrians, models against the logs"),
            feature,
            "probability",
            &lines_of,
        )?;
        plots.push((format!("realism_{feature}"), svg));
    }
    Ok(plots)
}

/// The plots of the file at `path` (its text `text`): (file stem, SVG).
fn plots_of(
    path: &Path,
    text: &str,
    seed: Option<u64>,
    metric: &str,
) -> anyhow::Result<Vec<(String, String)>> {
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    if serde_json::from_str::<BatchRecord>(first).is_ok() {
        let records = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str::<BatchRecord>(l)
                    .with_context(|| format!("{}:{}: not a batch record", path.display(), i + 1))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut plots = sweep_plots(&records, metric)?;
        if records.iter().any(|r| r.ncap.is_some()) {
            plots.extend(ncap_plots(&records).with_context(|| path.display().to_string())?);
        }
        anyhow::ensure!(
            !plots.is_empty(),
            "{}: no Euro NCAP cell and no swept key with two or more values",
            path.display()
        );
        return Ok(plots);
    }
    if let Ok(v) = serde_json::from_str::<serde_json::Value>(text) {
        if v.get("robustness").is_some() {
            return robustness_plot(path, &v);
        }
        if v.get("histograms").is_some() {
            return histogram_plots(path, &v);
        }
        if v.get("families").is_some() && v.get("runs").is_some() {
            let study: crossloop_scenarios::study::Study = serde_json::from_value(v)
                .with_context(|| format!("{}: not a crossloop study", path.display()))?;
            let records: Vec<BatchRecord> = study.runs.into_iter().map(|r| r.record).collect();
            return sweep_plots(&records, metric).with_context(|| path.display().to_string());
        }
        let runs = super::viewer::runs_of(path, text, seed)?;
        return run_plots(&runs).with_context(|| path.display().to_string());
    }
    anyhow::bail!(
        "{}: neither a run report, a comparison, batch JSON lines, a study nor an `eval av2 --robustness` report",
        path.display()
    )
}

/// The plots of a scenario compared on one seed with `predictors`, recorded.
fn scenario_plots(a: &PlotArgs, name: &str) -> anyhow::Result<Vec<(String, String)>> {
    let scenario = super::load_scenario(name, None, None, &super::ReplayArgs::default(), true)?
        .overridden()?;
    let seed = a
        .seed
        .or_else(|| scenario.seeds.as_ref().and_then(|s| s.first().copied()))
        .unwrap_or(scenario.seed);
    let cmp = crossloop_scenarios::compare::compare_recorded(
        &scenario,
        &super::compare::choices_with(
            &a.predictors,
            a.weights.clone(),
            crossloop_predictor::external::DEFAULT_TIMEOUT_S,
        )?,
        &[seed],
        a.predictors.len().min(2),
        None,
        true,
    )?;
    let runs: Vec<RunReport> = cmp
        .runs
        .into_iter()
        .filter_map(|r| r.report.map(|b| *b))
        .collect();
    run_plots(&runs)
}

/// Runs the command.
pub fn run(a: PlotArgs) -> anyhow::Result<()> {
    let name = a.input.to_string_lossy().into_owned();
    let plots = if name.starts_with("builtin:") || name.ends_with(".toml") {
        scenario_plots(&a, &name)?
    } else {
        let text = read_text(&a.input, MAX_INPUT_BYTES)?;
        plots_of(&a.input, &text, a.seed, &a.metric)?
    };
    std::fs::create_dir_all(&a.out_dir)
        .with_context(|| format!("{}: cannot create the folder", a.out_dir.display()))?;
    let mut outputs =
        Outputs::reading((!name.starts_with("builtin:")).then_some(a.input.as_path()));
    let mut files = Vec::new();
    for (stem, svg) in &plots {
        let svg_path = a.out_dir.join(format!("{stem}.svg"));
        outputs.claim(&svg_path)?;
        files.push((svg_path, svg.as_bytes().to_vec()));
        if a.png {
            let png_path = a.out_dir.join(format!("{stem}.png"));
            outputs.claim(&png_path)?;
            files.push((png_path, png(svg)?));
        }
    }
    let mut list = String::new();
    for (path, bytes) in &files {
        write_output(path, bytes)?;
        list.push_str(&format!("{}\n", path.display()));
    }
    print(&list)
}
