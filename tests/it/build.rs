//! The README's two commands share one build: every dependency of `cargo run --release` is
//! compiled with the features `cargo test --workspace --release` turns on, so the test command
//! compiles no dependency again (the root Cargo.toml turns on what the dev-dependencies add).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each package of the workspace's dependency graph over `edges`, with its features.
fn features(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = Command::new(cargo)
        .args([
            "tree",
            "--workspace",
            "--locked",
            "--offline",
            "--prefix",
            "none",
        ])
        .args(["-e", edges, "-f", "{p}|{f}"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        o.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&o.stdout).lines() {
        let Some((package, feats)) = line.split_once('|') else {
            continue;
        };
        let package = package.split(" (").next().unwrap_or(package).trim();
        map.entry(package.to_string()).or_default().extend(
            feats
                .replace("(*)", "")
                .split(',')
                .map(str::trim)
                .filter(|f| !f.is_empty())
                .map(String::from),
        );
    }
    map
}

#[test]
fn the_test_build_turns_on_no_feature_the_main_build_lacks() {
    let main = features("normal,build");
    let test = features("normal,build,dev");
    assert!(
        main.len() > 100,
        "{} packages in the main build",
        main.len()
    );
    let differ: Vec<String> = main
        .iter()
        .filter_map(|(package, feats)| {
            let extra: Vec<&String> = test.get(package)?.difference(feats).collect();
            (!extra.is_empty()).then(|| format!("{package}: {extra:?}"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "the test build turns on features the main build lacks (turn them on in the root \
         Cargo.toml's [dependencies]), so it would compile these again:\n{}",
        differ.join("\n")
    );
}
