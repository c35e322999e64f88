//! OpenSCENARIO XML in: the Euro NCAP pedestrian files of ../shared/osc-ncap run as they are
//! (synchronised impacts under `cruise`, the library's grids), every file runs or names what it
//! does not support, and bad input exits 2 naming file and line with nothing run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crossloop_scenarios::format::{PlannerName, Position, TriggerEntry};
use crossloop_scenarios::library;
use crossloop_scenarios::runner::{RunOptions, builtin_planner, run_with};
use crossloop_sim::geometry::Path as Polyline;
use glam::DVec2;

use super::authoring::sync_errors;
use super::helpers::{crossloop, require_shared, s, shared};

fn ncap(rel: &str) -> PathBuf {
    shared(&format!("osc-ncap/OpenSCENARIO/NCAP/CA-FC_2026/{rel}"))
}

fn point(p: &Position) -> DVec2 {
    match p {
        Position::Point([x, y]) => DVec2::new(*x, *y),
        other => panic!("a converted position is a point: {other:?}"),
    }
}

#[test]
fn every_cpla_cell_is_hit_once_the_target_has_walked_its_acceleration_and_steady_distances() {
    require_shared!();
    let path = ncap("Variations/StandardRange/CPLA.xosc");
    let variants = library::resolve(s(&path))
        .expect("CPLA")
        .variants()
        .expect("variants");
    assert_eq!(variants.len(), 12);
    for v in &variants {
        let opts = RunOptions {
            planner: builtin_planner(v, PlannerName::Cruise),
            ..RunOptions::default()
        };
        let out = run_with(v, &opts, |_| {}).expect("runs");
        let hit = out
            .log
            .collisions
            .iter()
            .find(|c| c.ego_involved && c.pedestrian_involved)
            .unwrap_or_else(|| panic!("{}: no impact", v.variant_name()));
        let ped = out
            .report
            .agents
            .iter()
            .find(|a| a.kind == crossloop_sim::components::AgentKind::Pedestrian)
            .expect("target");
        let at = |tick: u64| {
            let p = ped.positions[(tick - ped.spawn_tick) as usize];
            DVec2::new(p[0], p[1])
        };
        // CPLA: acceleration distance 1 m, then 10 m at 5 km/h to the impact.
        let walked = at(hit.tick).distance(at(ped.spawn_tick));
        assert!(
            (walked - 11.0).abs() <= 0.3,
            "{}: walked {walked:.2} m",
            v.variant_name()
        );
    }
}

#[test]
fn every_standard_range_cell_is_hit_at_the_synchronised_position_under_cruise() {
    require_shared!();
    for (file, cells) in [("CPNA", 36), ("CPFA", 12), ("CPNCO", 12)] {
        let path = ncap(&format!("Variations/StandardRange/{file}.xosc"));
        let scenario = library::resolve(s(&path)).expect(file);
        let variants = scenario.variants().expect("variants");
        assert_eq!(variants.len(), cells, "{file}");
        for v in &variants {
            let ego = v.ego.as_ref().expect("ego");
            let ped = &v.pedestrian[0];
            let Some(TriggerEntry::Sync {
                impact_pct,
                front_gap_m,
            }) = ped.start
            else {
                panic!("{file}: a synchronised start");
            };
            let opts = RunOptions {
                planner: builtin_planner(v, PlannerName::Cruise),
                ..RunOptions::default()
            };
            let out = run_with(v, &opts, |_| {}).expect("runs");
            assert!(
                out.report.safety.ego_pedestrian_collisions >= 1,
                "{}",
                v.variant_name()
            );
            let goal = ego.goal.as_ref().expect("goal");
            let route = Polyline::new(vec![point(&ego.start), point(goal)]);
            let (dt, dy) = sync_errors(&out.log, &route, impact_pct, front_gap_m);
            assert!(
                dt <= 0.1 && dy <= 0.1,
                "{}: Δt {dt:.3} s, Δy {dy:.3} m",
                v.variant_name()
            );
        }
    }
}

/// (test speed, impact % (−1: none), predictor) → the bands of a batch's JSON lines.
fn bands(lines: &str) -> BTreeMap<(i64, i64, String), Vec<String>> {
    let mut out: BTreeMap<_, Vec<String>> = BTreeMap::new();
    for l in lines.lines() {
        let r: serde_json::Value = serde_json::from_str(l).expect("json");
        let c = &r["ncap"];
        let key = (
            c["test_speed_kmh"].as_f64().expect("speed") as i64,
            c["impact_pct"].as_f64().map_or(-1, |v| v as i64),
            r["predictor"].as_str().expect("predictor").to_string(),
        );
        out.entry(key)
            .or_default()
            .push(c["band"].as_str().expect("band").to_string());
    }
    out
}

fn batch(file: &Path, out: &Path) -> BTreeMap<(i64, i64, String), Vec<String>> {
    let o = crossloop(&[
        "batch",
        s(file),
        "--predictors",
        "none,cvm,snapshot",
        "--jobs",
        "2",
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    bands(&std::fs::read_to_string(out).expect("records"))
}

#[test]
fn the_ncap_grids_equal_the_librarys_cell_for_cell() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    for (xosc, toml) in [("CPNA", "cpna"), ("CPNCO", "cpnco"), ("CPLA", "cpla")] {
        let osc = batch(
            &ncap(&format!("Variations/StandardRange/{xosc}.xosc")),
            &dir.path().join(format!("{xosc}.jsonl")),
        );
        let lib = batch(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join(format!("scenarios/library/{toml}.toml")),
            &dir.path().join(format!("{toml}.jsonl")),
        );
        assert_eq!(osc.len(), lib.len(), "{xosc}: the same cells");
        for (cell, want) in &lib {
            // The OpenSCENARIO grid runs every cell by day and by night (the same run here).
            let got = &osc[cell];
            assert!(
                got.iter().all(|b| b == &want[0]),
                "{xosc} {cell:?}: {got:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn every_ncap_file_runs_or_names_what_it_does_not_support() {
    require_shared!();
    let table = [
        ("CPNA.xosc", None),
        ("CPNCO.xosc", None),
        (
            "CBLA.xosc",
            Some((
                "Vehicles.xosc:22:5",
                "entity `Target`: a bicycle: not supported",
            )),
        ),
        ("Variations/StandardRange/CPNA.xosc", None),
        ("Variations/StandardRange/CPFA.xosc", None),
        ("Variations/StandardRange/CPNCO.xosc", None),
        ("Variations/StandardRange/CPLA.xosc", None),
        ("Variations/StandardRange/CPLA_FCW.xosc", None),
        ("Variations/SingleExecution/CPNA_25_50kph.xosc", None),
        ("Variations/SingleExecution/CPFA_50_50kph.xosc", None),
        ("Variations/SingleExecution/CPNCO_50_50kph.xosc", None),
        ("Variations/SingleExecution/CPLA_50_50kph.xosc", None),
    ];
    let on_disk = [
        "",
        "Variations/StandardRange/",
        "Variations/SingleExecution/",
    ]
    .iter()
    .flat_map(|d| {
        std::fs::read_dir(ncap(d))
            .expect("dir")
            .map(move |e| (d, e))
    })
    .filter_map(|(d, e)| {
        let name = e.expect("entry").file_name().to_string_lossy().into_owned();
        name.ends_with(".xosc").then(|| format!("{d}{name}"))
    })
    .count();
    assert_eq!(
        on_disk,
        table.len(),
        "every scenario and variation file is in the table"
    );
    for (rel, want) in table {
        let o = crossloop(&["run", s(&ncap(rel)), "--duration", "2"]);
        let err = String::from_utf8_lossy(&o.stderr);
        match want {
            None => assert!(o.status.success(), "{rel}: {err}"),
            Some((at, m)) => {
                assert!(!o.status.success() && err.contains(m), "{rel}: {err}");
                assert!(err.contains(at), "{rel}: names file:line:col: {err}");
            }
        }
    }
}

#[test]
fn convert_writes_scenarios_that_run_like_the_file() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let one = dir.path().join("cpna.toml");
    let xosc = ncap("CPNA.xosc");
    assert!(
        crossloop(&["convert", s(&xosc), "--out", s(&one)])
            .status
            .success()
    );
    let run = |f: &Path| {
        let o = crossloop(&["run", s(f), "--predictor", "cvm"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .skip(1)
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(run(&xosc), run(&one));
    let folder = dir.path().join("grid");
    let dist = ncap("Variations/StandardRange/CPNA.xosc");
    let o = crossloop(&["convert", s(&dist)]);
    assert!(!o.status.success(), "a distribution needs --out FOLDER");
    assert!(
        crossloop(&["convert", s(&dist), "--out", s(&folder)])
            .status
            .success()
    );
    assert_eq!(std::fs::read_dir(&folder).expect("folder").count(), 36);
}

#[test]
fn bad_openscenario_input_exits_2_naming_file_and_line_and_runs_nothing() {
    require_shared!();
    let base = std::fs::read_to_string(ncap("CPNA.xosc")).expect("CPNA");
    let catalogs = ncap("../Catalogs");
    let road = shared("osc-ncap/OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks.xodr");
    let base = base
        .replace("\"../Catalogs/", &format!("\"{}/", catalogs.display()))
        .replace(
            "../../../OpenDRIVE/NCAP/StraightRoad_NCAP_noRoadmarks.xodr",
            s(&road),
        );
    let dir = tempfile::tempdir().expect("tmp");
    let cases = [
        ("malformed", "</Entities>", "</Entitie>", "malformed.xosc:"),
        (
            "catalog",
            "entryName=\"NCAP_Adult\"",
            "entryName=\"NCAP_Nobody\"",
            "no entry `NCAP_Nobody` in catalog `Pedestrians`",
        ),
        (
            "reference",
            "s=\"$_Ego_initS\"",
            "s=\"$_Ego_nope\"",
            "parameter `$_Ego_nope` is not declared",
        ),
        (
            "zero",
            "${$Ego_speed_kph/3.6}",
            "${$Ego_speed_kph/(3.6-3.6)}",
            "division by zero",
        ),
        ("road", s(&road), "/nowhere/road.xodr", "/nowhere/road.xodr"),
    ];
    for (name, from, to, want) in cases {
        let text = base.replacen(from, to, 1);
        assert_ne!(text, base, "{name}");
        let file = dir.path().join(format!("{name}.xosc"));
        std::fs::write(&file, text).expect("write");
        let out = dir.path().join(format!("{name}.jsonl"));
        let o = crossloop(&["batch", s(&file), "--out", s(&out)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: {err}");
        let located = format!("{}.xosc:", name);
        assert!(
            err.lines().any(|l| l.contains(&located)
                && l.split(&located)
                    .nth(1)
                    .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))),
            "{name}: file:line: {err}"
        );
        assert!(!out.exists(), "{name}: nothing run");
    }
}
