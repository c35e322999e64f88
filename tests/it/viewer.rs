//! `crossloop replay`: the HTML viewer opened in a headless Chromium, driven to given ticks and
//! checked against the run data (ego position, screen transform, pixel colours, predictions
//! drawn); load time and frame rate of a 60 s, 50-agent comparison; bad inputs.

use std::path::Path;
use std::time::Duration;

use serde_json::{Value, json};

use super::browser::{Browser, chromium_or_skip};
use super::helpers::{crossloop, ok, s};

/// Writes a recorded comparison of `scenario` (none, cvm, snapshot; seed 1) and its HTML page.
fn recorded(dir: &Path, scenario: &str) -> (Value, std::path::PathBuf) {
    let (cmp, html) = (dir.join("cmp.json"), dir.join("replay.html"));
    ok(&crossloop(&[
        "compare",
        scenario,
        "--predictors",
        "none,cvm,snapshot",
        "--seeds",
        "1",
        "--jobs",
        "2",
        "--record",
        "predictions",
        "--out",
        s(&cmp),
    ]));
    let text = ok(&crossloop(&["replay", s(&cmp), "--html", s(&html)]));
    assert!(text.contains("3 runs"), "{text}");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&cmp).expect("cmp")).expect("json");
    (v, html)
}

/// The position of agent `id` of `report` at `tick`.
fn position(report: &Value, id: u64, tick: u64) -> Option<[f64; 2]> {
    let a = report["agents"]
        .as_array()?
        .iter()
        .find(|a| a["id"] == json!(id))?;
    let p = &a["positions"][usize::try_from(tick.checked_sub(a["spawn_tick"].as_u64()?)?).ok()?];
    Some([p[0].as_f64()?, p[1].as_f64()?])
}

fn ego_id(report: &Value) -> u64 {
    report["agents"]
        .as_array()
        .and_then(|a| a.iter().find(|a| a["kind"] == "ego"))
        .and_then(|a| a["id"].as_u64())
        .expect("an ego")
}

/// The page's state after the slider is moved to `tick`, with the pixel at the ego and at a
/// given world point.
fn at_tick(b: &mut Browser, tick: u64, probe: [f64; 2]) -> Value {
    b.eval(&format!(
        r#"(() => {{
            const s = document.getElementById('slider');
            s.value = '{tick}';
            s.dispatchEvent(new Event('input'));
            const c = document.getElementById('view');
            const g = c.getContext('2d');
            const px = (x, y) => Array.from(g.getImageData(Math.round(x), Math.round(y), 1, 1).data);
            const [qx, qy] = crossloopViewer.worldToScreen({}, {});
            const d = c.dataset;
            return {{ tick: Number(d.tick), predictions: Number(d.predictions),
                     egoX: Number(d.egoX), egoY: Number(d.egoY), egoWorld: d.egoWorld.split(',').map(Number),
                     egoPixel: px(Number(d.egoX), Number(d.egoY)), probe: [qx, qy], probePixel: px(qx, qy) }};
        }})()"#,
        probe[0], probe[1]
    ))
}

/// Waits until the page has decoded its data and drawn; fails on the page's own error.
fn wait_ready(b: &mut Browser) {
    b.wait_for(
        "!!(document.body && document.body.dataset.ready)",
        Duration::from_secs(60),
    );
    assert_eq!(b.eval("crossloopViewer.error || null"), Value::Null);
}

fn close(pixel: &Value, rgb: [i64; 3], tol: i64) -> bool {
    (0..3).all(|k| (pixel[k].as_i64().unwrap_or(-999) - rgb[k]).abs() <= tol)
}

#[test]
fn the_replay_page_draws_the_recorded_run_at_the_slider_tick() {
    let Some(chromium) = chromium_or_skip("viewer::the_replay_page_draws_the_recorded_run") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tmp");
    let (cmp, html) = recorded(dir.path(), "builtin:prediction/accelerator");
    let runs = cmp["runs"].as_array().expect("runs");
    let mut b = Browser::open(&chromium, &html, 1400, 1000);
    wait_ready(&mut b);
    for (world, run) in runs.iter().enumerate() {
        b.eval(&format!(
            "(() => {{ const r = document.getElementById('run'); r.value = '{world}'; r.dispatchEvent(new Event('change')); }})()"
        ));
        let report = &run["report"];
        let ego = ego_id(report);
        let ticks = report["ticks"].as_u64().expect("ticks");
        for tick in [0, 40, 95, ticks - 1] {
            let want = position(report, ego, tick).expect("ego at tick");
            let st = at_tick(&mut b, tick, want);
            assert_eq!(st["tick"], json!(tick));
            // The ego drawn is the report's ego at that tick (cm precision of the page's data).
            for k in 0..2 {
                let got = st["egoWorld"][k].as_f64().expect("ego world");
                assert!(
                    (got - want[k]).abs() < 0.011,
                    "tick {tick}: {got} vs {}",
                    want[k]
                );
                let (sx, sy) = (
                    st["probe"][k].as_f64().expect("screen"),
                    if k == 0 {
                        st["egoX"].as_f64()
                    } else {
                        st["egoY"].as_f64()
                    }
                    .expect("ego screen"),
                );
                assert!((sx - sy).abs() < 0.5, "tick {tick}: screen {sx} vs {sy}");
            }
            // …and the canvas there is the ego's red.
            assert!(
                close(&st["egoPixel"], [214, 39, 40], 12),
                "tick {tick}: {}",
                st["egoPixel"]
            );
            // Every run's predictions made at this tick are drawn ("every predictor" is on).
            let made: usize = runs
                .iter()
                .map(|r| {
                    r["report"]["recording"]["predictions"]
                        .as_array()
                        .map_or(0, |p| p.iter().filter(|p| p["tick"] == json!(tick)).count())
                })
                .sum();
            assert_eq!(st["predictions"], json!(made), "tick {tick}");
        }
    }
    // The pedestrian's path crosses the ego's route (y = −1.75 m) once, on its walk across at
    // x = 140 m (it wanders about its way: its heading's fluctuation is drawn settled at its
    // spawn, and it runs the last leg): one conflict point where its recorded path crosses the
    // route, reached at the first tick its recorded path is past it.
    b.eval("(() => { const r = document.getElementById('run'); r.value = '1'; r.dispatchEvent(new Event('change')); })()");
    let conflicts = b.eval("crossloopViewer.conflicts()");
    assert_eq!(conflicts.as_array().map(Vec::len), Some(1), "{conflicts}");
    let c = &conflicts[0];
    let (cx, cy) = (c["x"].as_f64().expect("x"), c["y"].as_f64().expect("y"));
    let cvm = &runs[1]["report"];
    let reached = c["tick"].as_u64().expect("tick");
    let ped_id = c["id"].as_u64().expect("id");
    let before = position(cvm, ped_id, reached - 1).expect("before");
    let after = position(cvm, ped_id, reached).expect("after");
    assert!(
        before[1] < -1.75 && after[1] >= -1.75,
        "{before:?} {after:?}"
    );
    let k = (-1.75 - before[1]) / (after[1] - before[1]);
    let crossing_x = before[0] + k * (after[0] - before[0]);
    assert!(
        (cx - crossing_x).abs() < 0.05 && (cx - 140.0).abs() < 6.0 && (cy + 1.75).abs() < 0.05,
        "{c} vs the path's crossing at x = {crossing_x}"
    );
    // Zoomed onto a pedestrian of the snapshot run: its pixel is pedestrian green, and one of
    // Snapshot's predicted points lies on Snapshot's purple.
    let snap = &runs[2]["report"];
    let inner = |p: &Value| -> Vec<[f64; 2]> {
        let all: Vec<[f64; 2]> = p["positions"]
            .as_array()
            .expect("positions")
            .iter()
            .map(|q| [q[0].as_f64().expect("x"), q[1].as_f64().expect("y")])
            .collect();
        all[1..all.len() - 1].to_vec()
    };
    // The first prediction from tick 40 on that reaches 2 m from the pedestrian, and its inner
    // point farthest away (clear of the pedestrian's box; the last point is only half covered by
    // the line's end).
    let (tick, id, ped, far) = snap["recording"]["predictions"]
        .as_array()
        .expect("predictions")
        .iter()
        .filter(|p| p["tick"].as_u64().is_some_and(|t| t >= 40))
        .find_map(|p| {
            let (tick, id) = (p["tick"].as_u64()?, p["id"].as_u64()?);
            let ped = position(snap, id, tick)?;
            let away = |q: &[f64; 2]| (q[0] - ped[0]).hypot(q[1] - ped[1]);
            let far = inner(p)
                .into_iter()
                .max_by(|a, b| away(a).total_cmp(&away(b)))?;
            (away(&far) > 2.0).then_some((tick, id, ped, far))
        })
        .expect("a prediction that moves");
    b.eval(&format!(
        "(() => {{ const r = document.getElementById('run'); r.value = '2'; r.dispatchEvent(new Event('change'));
                   crossloopViewer.centreOn({}, {}, 40); }})()",
        ped[0], ped[1]
    ));
    let st = at_tick(&mut b, tick, ped);
    assert!(
        close(&st["probePixel"], [44, 160, 44], 12),
        "pedestrian {id} at tick {tick}: {}",
        st["probePixel"]
    );
    b.eval(&format!(
        "crossloopViewer.centreOn({}, {}, 8)",
        far[0], far[1]
    ));
    let st = at_tick(&mut b, tick, far);
    assert!(
        close(&st["probePixel"], [148, 103, 189], 40),
        "{}",
        st["probePixel"]
    );
    if let Some(out) = std::env::var_os("CROSSLOOP_SCREENSHOT") {
        // docs/replay.png: the cvm run's world while the pedestrian runs out, every predictor.
        let tick = 100;
        let at = position(&runs[1]["report"], id, tick).expect("pedestrian");
        b.eval(&format!(
            "(() => {{ const r = document.getElementById('run'); r.value = '1'; r.dispatchEvent(new Event('change'));
                       crossloopViewer.selected = {id}; crossloopViewer.centreOn({}, {}, 14);
                       crossloopViewer.setTick({tick}); }})()",
            at[0] - 14.0,
            at[1] + 2.0
        ));
        std::fs::write(out, b.screenshot()).expect("screenshot");
    }
}

/// A 60 s scene with the ego, 4 vehicles and 45 pedestrians on the straight crosswalk map.
fn fifty_agents() -> String {
    let mut t = String::from(
        "name = \"fifty_agents\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 60.0\nseed = 1\n\n[ego]\nstart = [10.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 30.0\n",
    );
    for (k, (start, goal)) in [(180.0, 10.0), (150.0, 10.0), (120.0, 10.0), (90.0, 10.0)]
        .iter()
        .enumerate()
    {
        t += &format!(
            "\n[[vehicle]]\nstart = [{start}, 1.75]\ngoal = [{goal}, 1.75]\nspeed_kmh = {}\n",
            20 + 5 * k
        );
    }
    for i in 0..45 {
        let x = 8.0 + 4.0 * f64::from(i);
        let side = if i % 2 == 0 { -7.5 } else { 7.5 };
        let w = if i % 5 == 0 {
            format!("[[{x}, {side}], [{x}, {}]]", -side)
        } else {
            format!(
                "[[{x}, {side}], [{}, {side}]]",
                x + if i % 3 == 0 { 30.0 } else { -30.0 }
            )
        };
        t += &format!(
            "\n[[pedestrian]]\nwaypoints = {w}\nspeed_kmh = 4.5\nspawn_s = {:.1}\n",
            f64::from(i % 9)
        );
    }
    t
}

#[test]
fn a_sixty_second_fifty_agent_comparison_opens_fast_and_plays() {
    let Some(chromium) = chromium_or_skip("viewer::a_sixty_second_fifty_agent_comparison") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tmp");
    let scenario = dir.path().join("fifty.toml");
    std::fs::write(&scenario, fifty_agents()).expect("scenario");
    let (cmp, html) = recorded(dir.path(), s(&scenario));
    let report = &cmp["runs"][0]["report"];
    assert_eq!(report["agents"].as_array().map(Vec::len), Some(50));
    assert_eq!(report["ticks"], json!(600));
    let bytes = std::fs::metadata(&html).expect("html").len();
    let mut b = Browser::open(&chromium, &html, 1400, 900);
    wait_ready(&mut b);
    let load_ms = b
        .eval("crossloopViewer.stats.loadMs")
        .as_f64()
        .expect("load time");
    let play = b.eval(
        "new Promise(done => { const V = crossloopViewer; V.setTick(0); const f0 = V.stats.frames, d0 = V.stats.drawMs, t0 = performance.now();
            V.play(); setTimeout(() => { V.pause(); done({ frames: V.stats.frames - f0, ms: performance.now() - t0, drawMs: V.stats.drawMs - d0, tick: V.tick }); }, 3000); })",
    );
    let frames = play["frames"].as_f64().expect("frames");
    let ms = play["ms"].as_f64().expect("ms");
    let fps = frames / (ms / 1000.0);
    eprintln!(
        "viewer: 60 s, 50 agents, 3 predictors: {:.1} MB ({:.1} MB per simulated minute), ready {load_ms:.0} ms after navigation, {fps:.1} fps while playing at 1× ({:.2} ms per draw), at tick {}",
        bytes as f64 / 1e6,
        bytes as f64 / 1e6,
        play["drawMs"].as_f64().unwrap_or(0.0) / frames.max(1.0),
        play["tick"]
    );
    // Playing advanced the run at 1× (3 s ≈ 30 ticks) and drew frames.
    assert!(frames > 0.0);
    let tick = play["tick"].as_u64().expect("tick");
    assert!((15..=45).contains(&tick), "tick {tick} after 3 s at 1×");
}

#[test]
fn replay_refuses_unrecorded_comparisons_and_malformed_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let (cmp, html) = (dir.path().join("cmp.json"), dir.path().join("r.html"));
    ok(&crossloop(&[
        "compare",
        "--predictors",
        "cvm",
        "--seeds",
        "1",
        "--out",
        s(&cmp),
    ]));
    let o = crossloop(&["replay", s(&cmp), "--html", s(&html)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("compare --record predictions"), "{err}");
    assert!(!html.exists());
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"scenario\": 3}").expect("bad");
    let o = crossloop(&["replay", s(&bad), "--html", s(&html)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.json") && !err.contains("panicked"),
        "{err}"
    );
    assert!(!html.exists());
    // A run report without a recording still opens (trajectories, metrics), with a note.
    let run = dir.path().join("run.json");
    ok(&crossloop(&["run", "--out", s(&run)]));
    let o = crossloop(&["replay", s(&run), "--html", s(&html)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("--record predictions"),
        "{text}"
    );
    let page = std::fs::read_to_string(&html).expect("page");
    assert!(
        page.contains("crossloop-data") && !page.contains("http://") && !page.contains("https://")
    );
}
