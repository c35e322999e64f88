//! Reliability: every failure is visible, absurd inputs are refused, contacts cannot tunnel.

use super::helpers::require_shared;
use std::path::Path;

use crossloop_predictor::PredictorError;
use crossloop_predictor::plugin::{PredictorPlugin, Scene, TrajectoryPredictor};
use crossloop_scenarios::Scenario;
use crossloop_scenarios::runner::{RunOptions, run, run_with};
use crossloop_sim::components::{AgentKind, Footprint};
use crossloop_sim::geometry::boxes_overlap;
use glam::DVec2;

fn scenario(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("test.toml")).expect("valid scenario")
}

fn invalid(text: &str) -> String {
    match Scenario::parse(text, Path::new("test.toml")) {
        Ok(_) => panic!("expected the scenario to be refused"),
        Err(e) => e.to_string(),
    }
}

const CROSSING: &str = r#"
name = "crossing"
map = "builtin:straight_crosswalk"
duration_s = 4.0

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, 8.0]]
speed_kmh = 5.0
"#;

/// A predictor that answers with whatever its closure makes of the scene.
struct Broken<F>(F);

impl<F> TrajectoryPredictor for Broken<F>
where
    F: Fn(&Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> + Send + Sync + 'static,
{
    fn name(&self) -> &str {
        "broken"
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        (self.0)(scene)
    }
}

fn run_broken<F>(f: F) -> String
where
    F: Fn(&Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> + Send + Sync + 'static,
{
    let opts = RunOptions {
        planner: crossloop_planner::PlannerKind::Predictive(Default::default()),
        ..RunOptions::default()
    };
    match run_with(&scenario(CROSSING), &opts, |app| {
        app.add_plugins(PredictorPlugin::new(Box::new(Broken(f))));
    }) {
        Ok(_) => panic!("a broken predictor must stop the run"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_failing_predictor_is_an_error_of_the_run_not_a_scored_prediction() {
    let msg = run_broken(|_| {
        Err(PredictorError::Predict {
            predictor: "broken".into(),
            message: "engine exploded".into(),
        })
    });
    assert!(
        msg.contains("engine exploded") && msg.contains("tick") && msg.contains("test.toml"),
        "{msg}"
    );
}

#[test]
fn short_or_missing_predictions_are_errors_naming_the_agent() {
    let msg = run_broken(|scene| {
        Ok(scene
            .pedestrians
            .iter()
            .map(|_| vec![DVec2::ZERO; 10])
            .collect())
    });
    assert!(
        msg.contains("returned 10 points (needs 60)") && msg.contains("agent 1"),
        "{msg}"
    );
    let msg = run_broken(|_| Ok(Vec::new()));
    assert!(
        msg.contains("returned 0 trajectories for 1 pedestrians"),
        "{msg}"
    );
}

/// The message of a run whose predictor answers a straight trajectory with point `k` set to `bad`.
fn run_with_bad_point(k: usize, bad: DVec2) -> String {
    run_broken(move |scene| {
        Ok(scene
            .pedestrians
            .iter()
            .map(|_| {
                let mut t = vec![DVec2::new(100.0, 0.0); 60];
                t[k] = bad;
                t
            })
            .collect())
    })
}

#[test]
fn non_finite_predictions_stop_the_run_instead_of_blinding_the_planner() {
    let msg = run_with_bad_point(5, DVec2::new(f64::NAN, 0.0));
    assert!(msg.contains("point 6 is not finite"), "{msg}");
    // Finite but absurd: beyond the coordinate limit (±1e7 m) is a fault too.
    let msg = run_with_bad_point(2, DVec2::new(1e300, 0.0));
    assert!(
        msg.contains("point 3 is beyond the coordinate limit of ±10000000 m"),
        "{msg}"
    );
}

#[test]
fn a_pedestrian_spawned_inside_the_ego_is_refused() {
    let text = CROSSING.replace(
        "[[100.0, -8.0], [100.0, 8.0]]",
        "[[20.5, -1.75], [20.5, 8.0]]",
    );
    let err = run(&scenario(&text), &RunOptions::default())
        .err()
        .expect("overlapping spawn refused")
        .to_string();
    assert!(
        err.contains("pedestrian spawned") && err.contains("overlapping ego 0"),
        "{err}"
    );
}

#[test]
fn absurd_scenarios_are_refused_before_running() {
    let head = "name = \"t\"\nmap = \"builtin:straight_crosswalk\"\n";
    let check = |text: String, expect: &str| {
        let msg = invalid(&text);
        assert!(msg.contains(expect), "{msg} (expected `{expect}`)");
    };
    check(
        format!("{head}duration_s = 1e7\n"),
        "over the limit of 3600 s",
    );
    check(
        format!("{head}duration_s = 10.0\ndt_s = 1e-300\n"),
        "dt_s: must be in [0.001, 1] s",
    );
    check(
        format!(
            "{head}duration_s = 10.0\n[ego]\nstart = [20.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 1e300\n"
        ),
        "ego.speed_kmh",
    );
    check(
        format!(
            "{head}duration_s = 10.0\n[ego]\nstart = [1e300, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 40.0\n"
        ),
        "within ±10000000 m",
    );
    check(
        format!(
            "{head}duration_s = 10.0\n[[pedestrian]]\nwaypoints = [[0.0, 0.0]]\nspeed_kmh = 500.0\n"
        ),
        "pedestrian.0.speed_kmh",
    );
    let many = "[[pedestrian]]\nwaypoints = [[0.0, 0.0]]\nspeed_kmh = 5.0\n".repeat(10_001);
    check(format!("{head}duration_s = 1.0\n{many}"), "10001 agents");
    let crowd = "[[pedestrian]]\nwaypoints = [[0.0, 0.0]]\nspeed_kmh = 5.0\n".repeat(9_000);
    check(
        format!("{head}duration_s = 3600.0\n{crowd}"),
        "recorded states",
    );
}

#[test]
fn a_duration_override_is_checked_like_the_file() {
    let s = scenario(CROSSING);
    let opts = RunOptions {
        duration_s: Some(1e9),
        ..RunOptions::default()
    };
    let err = run(&s, &opts).err().expect("refused").to_string();
    assert!(err.contains("over the limit of 3600 s"), "{err}");
}

// The pedestrian stands exactly still (the straight legs: the headed walker sways).
const FAST_CAR: &str = r#"
name = "fast_car"
map = "builtin:straight_crosswalk"
duration_s = 6.0
dt_s = 0.5
pedestrian_model = "legs"

[[vehicle]]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 50.0
attentive = false
"#;

#[test]
fn a_fast_car_cannot_tunnel_through_a_pedestrian_between_ticks() {
    require_shared!();
    // Where the car is at each tick at dt 0.5 s (6.9 m per tick), then a pedestrian standing
    // half-way between two tick positions: the boxes never overlap at a tick.
    let alone = run(&scenario(FAST_CAR), &RunOptions::default()).expect("run");
    let xs: Vec<f64> = alone.report.agents[0]
        .positions
        .iter()
        .map(|p| p[0])
        .collect();
    let k = xs.iter().position(|&x| x > 60.0).expect("passes x = 60");
    let mid = 0.5 * (xs[k] + xs[k + 1]);
    let text =
        format!("{FAST_CAR}\n[[pedestrian]]\nwaypoints = [[{mid}, -1.75]]\nspeed_kmh = 0.0\n");
    let out = run(&scenario(&text), &RunOptions::default()).expect("run");
    let half = |f: Footprint| DVec2::new(0.5 * f.length_m, 0.5 * f.width_m);
    for t in &out.log.ticks {
        if let [a, b] = t.states.as_slice() {
            assert!(
                !boxes_overlap(
                    (a.position, a.heading_rad, half(Footprint::CAR)),
                    (b.position, b.heading_rad, half(Footprint::PEDESTRIAN))
                ),
                "overlap at tick {}: the test needs a gap at every tick",
                t.tick
            );
        }
    }
    let c = &out.report.collisions;
    assert_eq!(c.len(), 1, "{c:?}");
    let mut kinds = [c[0].a_kind, c[0].b_kind];
    kinds.sort();
    assert_eq!(kinds, [AgentKind::Vehicle, AgentKind::Pedestrian]);
    assert!((c[0].relative_speed_mps - 50.0 / 3.6).abs() < 0.1, "{c:?}");
}

mod weights {
    use burn::module::Param;
    use burn::tensor::{Device, Tensor, TensorData};
    use crossloop_predictor::Snapshot;
    use crossloop_predictor::fast::FastSnapshot;
    use crossloop_predictor::model::{MAP_COLS, MAP_ROWS, SOCIAL_COLS, SOCIAL_ROWS, SnapshotInput};

    /// The embedded weights with `decoder_post` replaced by `weight` and `bias` values.
    fn with_post(weight: f32, bias: f32) -> Snapshot {
        let device = Device::flex();
        let (mut m, _) =
            crossloop_predictor::default_weights::load(&device).expect("embedded weights");
        m.decoder_post.weight = Param::from_tensor(Tensor::from_data(
            TensorData::new(vec![weight; 60], [30, 2]),
            &device,
        ));
        m.decoder_post.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(vec![bias; 2], [2]),
            &device,
        )));
        m
    }

    fn one_sample() -> SnapshotInput {
        let mut input = SnapshotInput::default();
        let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
        for (c, v) in social[0].iter_mut().enumerate() {
            *v = if c % 2 == 0 { -0.6 } else { 0.1 * c as f32 };
        }
        let mut map = [[0.0f32; MAP_COLS]; MAP_ROWS];
        map[0] = [1.0, 0.5, -0.5, 2.0, 1.0, 0.3];
        input.push(&social, &map);
        input
    }

    #[test]
    fn pth_tensor_data_is_read_only_for_tensors_the_network_takes() {
        super::require_shared!();
        use crossloop_predictor::model::is_unused_leftover;
        use crossloop_predictor::weights::StateDict;
        let sd = StateDict::load_pth(&super::super::helpers::shared(
            "snapshot/weights/snapshot_main.pth",
        ))
        .expect("official weights");
        assert_eq!(
            sd.tensors_read(),
            0,
            "nothing read before names are checked"
        );
        Snapshot::from_state_dict(&sd, &Device::flex()).expect("loads");
        let names: Vec<&str> = sd.names().collect();
        let leftovers = names.iter().filter(|n| is_unused_leftover(n)).count();
        assert!(leftovers > 0);
        // The `upsample` leftovers (and the integer counters) are never read.
        assert!(
            sd.tensors_read() <= names.len() - leftovers,
            "{} of {} read",
            sd.tensors_read(),
            names.len()
        );
    }

    #[test]
    fn a_burnpack_with_nan_tensors_is_refused_naming_the_tensor() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("nan.bpk");
        with_post(f32::NAN, 0.0).save_burnpack(&path).expect("save");
        let err = Snapshot::load_burnpack(&path, &Device::flex())
            .expect_err("NaN weights refused")
            .to_string();
        assert!(
            err.contains("nan.bpk") && err.contains("decoder_post.weight") && err.contains("NaN"),
            "{err}"
        );
        let ok = dir.path().join("ok.bpk");
        with_post(0.01, 0.0).save_burnpack(&ok).expect("save");
        Snapshot::load_burnpack(&ok, &Device::flex()).expect("finite weights load");
    }

    #[test]
    fn finite_but_absurd_weights_give_an_error_not_a_null_score() {
        let m = with_post(f32::MAX, f32::MAX);
        let input = one_sample();
        let err = m
            .forward(&input, &Device::flex())
            .expect_err("overflowing outputs refused")
            .to_string();
        assert!(err.contains("sample 0 is not finite"), "{err}");
        let err = FastSnapshot::from_model(&m)
            .forward(&input)
            .expect_err("the fast engine refuses them too")
            .to_string();
        assert!(err.contains("sample 0 is not finite"), "{err}");
        // And the same network with sane weights answers.
        let sane = with_post(0.01, 0.0);
        sane.forward(&input, &Device::flex()).expect("finite");
        FastSnapshot::from_model(&sane)
            .forward(&input)
            .expect("finite");
    }

    #[test]
    fn the_fast_engine_reads_weights_of_any_float_dtype() {
        let device = Device::flex();
        let mut m = with_post(0.01, 0.02);
        let w: Vec<f64> = (0..60).map(|i| 0.001 * i as f64).collect();
        m.decoder_post.weight =
            Param::from_tensor(Tensor::from_data(TensorData::new(w, [30, 2]), &device));
        let input = one_sample();
        let burn = m.forward(&input, &device).expect("burn");
        let fast = FastSnapshot::from_model(&m).forward(&input).expect("fast");
        let worst = burn
            .raw
            .iter()
            .zip(&fast.raw)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{worst}");
    }
}
