//! `--mcap`: a 30 s comparison written as MCAP with Foxglove's schemas and read back.

use std::collections::BTreeMap;

use super::helpers::{crossloop, ok, s};

#[test]
fn a_comparison_reads_back_as_mcap_with_every_topic_and_tick() {
    let dir = tempfile::tempdir().expect("tmp");
    let file = dir.path().join("c.mcap");
    let json = dir.path().join("c.json");
    let compare = |extra: &[&str]| {
        let mut args = vec![
            "compare",
            "scenarios/library/cpna.toml",
            "--predictors",
            "none,cvm",
            "--seeds",
            "1",
        ];
        args.extend_from_slice(extra);
        ok(&crossloop(&args));
    };
    compare(&["--mcap", s(&file), "--out", s(&json)]);
    let bytes = std::fs::read(&file).expect("mcap");
    let mut topics: BTreeMap<String, (usize, String, String)> = BTreeMap::new();
    let mut scene_agents = 0;
    for m in ::mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("schema");
        let e = topics.entry(m.channel.topic.clone()).or_insert((
            0,
            schema.name.clone(),
            m.channel.message_encoding.clone(),
        ));
        e.0 += 1;
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json message");
        if m.channel.topic == "/cvm/seed1/scene" && m.log_time == 5_000_000_000 {
            scene_agents = v["entities"].as_array().expect("entities").len();
            let cube = &v["entities"][0]["cubes"][0];
            assert!(cube["size"]["x"].as_f64().expect("length") > 4.0, "{cube}");
        }
        if m.channel.topic == "/cvm/seed1/metrics" && m.log_time == 0 {
            assert!((v["speed_mps"].as_f64().expect("speed") - 40.0 / 3.6).abs() < 1e-9);
        }
    }
    // 30 s at 10 Hz: 300 ticks per per-tick topic; the map and each route once.
    let want = |topic: &str, n: usize, schema: &str| {
        let got = topics
            .get(topic)
            .unwrap_or_else(|| panic!("{topic}: {topics:?}"));
        assert_eq!(
            (got.0, got.1.as_str(), got.2.as_str()),
            (n, schema, "json"),
            "{topic}"
        );
    };
    want("/map", 1, "foxglove.SceneUpdate");
    for p in ["none", "cvm"] {
        want(&format!("/{p}/seed1/scene"), 300, "foxglove.SceneUpdate");
        want(
            &format!("/{p}/seed1/predictions"),
            300,
            "foxglove.SceneUpdate",
        );
        want(&format!("/{p}/seed1/route"), 1, "foxglove.SceneUpdate");
        want(&format!("/{p}/seed1/metrics"), 300, "crossloop.EgoMetrics");
    }
    assert_eq!(topics.len(), 9);
    assert_eq!(scene_agents, 2, "the ego and the target at 5 s");
    // The comparison's JSON is what it is without --mcap (no per-run reports).
    let cmp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parse");
    assert!(cmp["runs"][0].get("report").is_none());
    // The same runs give the same bytes.
    let again = dir.path().join("again.mcap");
    compare(&["--mcap", s(&again)]);
    assert_eq!(std::fs::read(&again).expect("again"), bytes);
}
