//! The study as text: the value-of-prediction table for the terminal and the Markdown report.

use std::fmt::Write as _;

use super::{FamilyStudy, Interval, MetricStats, Study};

/// Metrics the headline table shows, when some predictor moves them.
pub const HEADLINE: [&str; 8] = [
    "pedestrian collisions",
    "impact speed m/s",
    "min TTC s",
    "missed conflicts",
    "false-alarm brakes",
    "brake onset s",
    "max decel m/s²",
    "time to goal s",
];

fn num(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn signed(v: f64) -> String {
    if v >= 0.0 {
        format!("+{}", num(v))
    } else {
        num(v)
    }
}

/// `+0.12 [0.05, 0.20]*`: mean difference, interval, and `*` when it excludes zero.
pub fn interval(i: &Interval) -> String {
    format!(
        "{} [{}, {}]{}",
        signed(i.mean),
        num(i.lo),
        num(i.hi),
        if i.excludes_zero() { "*" } else { "" }
    )
}

/// The share of the gap closed; beyond ±500 % (a gap near zero) it is left out of the text.
fn share(v: Option<f64>) -> String {
    v.filter(|v| v.abs() <= 5.0)
        .map_or_else(String::new, |v| format!(" ({:.0} %)", 100.0 * v))
}

/// The metric a family's plot shows: the first headline metric on which a predictor other than
/// `none` and `oracle` differs from the oracle (interval excluding 0), else the largest
/// deceleration.
pub fn plot_metric(f: &FamilyStudy) -> &'static str {
    HEADLINE
        .iter()
        .find(|name| {
            f.metrics.iter().any(|m| {
                m.metric == **name
                    && m.predictors.iter().any(|p| {
                        p.predictor != "none"
                            && p.predictor != "oracle"
                            && p.vs("oracle").is_some_and(Interval::excludes_zero)
                    })
            })
        })
        .copied()
        .unwrap_or("max decel m/s²")
}

/// Whether any predictor's difference to `none` on `m` excludes zero.
fn moved(m: &MetricStats) -> bool {
    m.predictors
        .iter()
        .any(|p| p.vs("none").is_some_and(Interval::excludes_zero))
}

/// Per family, the headline metrics that some predictor moves: each predictor's paired
/// difference to `none` with its interval and the share of the none → oracle gap it closes.
pub fn value_table(study: &Study) -> String {
    let others: Vec<&String> = study.predictors.iter().filter(|p| *p != "none").collect();
    let mut t = String::new();
    let _ = writeln!(
        t,
        "What each predictor buys over no prediction: paired Δ (predictor − none) over {} seeds, \
         [bootstrap 95 % CI], * = excludes 0, (share of the none → oracle gap closed)",
        study.seeds.len()
    );
    let _ = write!(t, "{:<24} {:<22}", "family", "metric");
    for p in &others {
        let _ = write!(t, " {p:<34}");
    }
    t.push('\n');
    for f in &study.families {
        let rows: Vec<&MetricStats> = f
            .metrics
            .iter()
            .filter(|m| HEADLINE.contains(&m.metric.as_str()) && moved(m))
            .collect();
        if rows.is_empty() {
            let _ = writeln!(
                t,
                "{:<24} no headline metric separates any predictor from none",
                f.family
            );
            continue;
        }
        for (k, m) in rows.iter().enumerate() {
            let name = if k == 0 { f.family.as_str() } else { "" };
            let _ = write!(t, "{name:<24} {:<22}", m.metric);
            for p in &others {
                let cell = m
                    .predictors
                    .iter()
                    .find(|s| &&s.predictor == p)
                    .and_then(|s| {
                        let d = s.vs("none")?;
                        let gap = if p.as_str() == "oracle" {
                            String::new()
                        } else {
                            share(s.value_of_prediction)
                        };
                        Some(format!("{}{gap}", interval(d)))
                    })
                    .unwrap_or_else(|| "—".into());
                let _ = write!(t, " {cell:<34}");
            }
            t.push('\n');
        }
        if let Some((ok, n)) = f.oracle_consistent.filter(|(ok, n)| ok < n) {
            let _ = writeln!(
                t,
                "{:<24} (oracle: {ok} of {n} runs realised the future they were given; pedestrians here react to the ego)",
                ""
            );
        }
    }
    t
}

fn family_section(t: &mut String, f: &FamilyStudy, predictors: &[String]) {
    let _ = writeln!(t, "## {}\n", f.family);
    let _ = write!(t, "{} runs", f.runs);
    if f.errors > 0 {
        let _ = write!(t, ", {} could not run", f.errors);
    }
    if let Some((ok, n)) = f.oracle_consistent {
        let _ = write!(
            t,
            "; oracle consistent in {ok} of {n} runs{}",
            if ok < n {
                " (pedestrians react to the ego: the oracle's future is not the truth there)"
            } else {
                ""
            }
        );
    }
    t.push_str(".\n\n");
    let others: Vec<&String> = predictors.iter().filter(|p| *p != "none").collect();
    let _ = write!(t, "| metric |");
    for p in predictors {
        let _ = write!(t, " {p} |");
    }
    for p in &others {
        let _ = write!(t, " {p} − none |");
    }
    for p in others.iter().filter(|p| p.as_str() != "oracle") {
        if predictors.iter().any(|q| q == "oracle") {
            let _ = write!(t, " {p} − oracle |");
        }
    }
    if predictors.iter().any(|q| q == "snapshot") && predictors.iter().any(|q| q == "cvm") {
        let _ = write!(t, " snapshot − cvm |");
    }
    t.push('\n');
    let cols = t.lines().last().map_or(0, |l| l.matches('|').count() - 1);
    let _ = writeln!(t, "|{}", " --- |".repeat(cols));
    for m in f
        .metrics
        .iter()
        .filter(|m| m.predictors.iter().any(|p| p.runs > 0))
    {
        let better = if m.lower_is_better { "↓" } else { "↑" };
        let _ = write!(t, "| {} {better} |", m.metric);
        for s in &m.predictors {
            let cell = s.mean.map_or_else(|| "—".into(), num);
            let miss = if s.missing > 0 {
                format!(" ({} n/a)", s.missing)
            } else {
                String::new()
            };
            let _ = write!(t, " {cell}{miss} |");
        }
        let cell = |p: &str, q: &str| {
            m.predictors
                .iter()
                .find(|s| s.predictor == p)
                .and_then(|s| s.vs(q))
                .map_or_else(|| "—".into(), interval)
        };
        for p in &others {
            let _ = write!(t, " {} |", cell(p, "none"));
        }
        for p in others.iter().filter(|p| p.as_str() != "oracle") {
            if predictors.iter().any(|q| q == "oracle") {
                let _ = write!(t, " {} |", cell(p, "oracle"));
            }
        }
        if predictors.iter().any(|q| q == "snapshot") && predictors.iter().any(|q| q == "cvm") {
            let _ = write!(t, " {} |", cell("snapshot", "cvm"));
        }
        t.push('\n');
    }
    t.push('\n');
}

/// The Markdown report: the headline table, then per family and overall every metric's means
/// and paired differences; `plots` are image files (relative paths) to show under the headline.
pub fn report(study: &Study, command: &str, plots: &[(String, String)]) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "# Value-of-prediction study\n");
    let _ = writeln!(t, "`{command}`\n");
    let _ = writeln!(
        t,
        "Predictors {}; {} seeds; {} runs. Differences are paired over (file, variant, seed); \
         intervals are percentile bootstrap 95 % intervals ({} resamples, fixed seed); `*` marks an \
         interval that excludes 0. ↓ / ↑: lower / higher is better. A metric a run lacks (no finite \
         TTC, goal not reached) leaves its pair out; `goal not reached` counts those runs.\n",
        study.predictors.join(", "),
        study.seeds.len(),
        study.runs.len(),
        study.resamples
    );
    let _ = writeln!(
        t,
        "## What each predictor buys\n\n```\n{}```\n",
        value_table(study)
    );
    for (title, file) in plots {
        let _ = writeln!(t, "![{title}]({file})\n");
    }
    for f in &study.families {
        family_section(&mut t, f, &study.predictors);
    }
    family_section(&mut t, &study.overall, &study.predictors);
    t
}
