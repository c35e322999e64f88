//! Scenario TOML: parse, validate, build the world on its (built-in) map and run a few ticks;
//! errors are fine, panics are not.
#![no_main]

use std::path::Path;

use crossloop_scenarios::Scenario;
use crossloop_scenarios::runner::{RunOptions, build};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scenario) = Scenario::parse(text, Path::new("fuzz.toml")) else {
        return;
    };
    if !scenario.map.starts_with("builtin:") {
        return;
    }
    let Ok(mut sim) = build(&scenario, &RunOptions::default(), |_| {}) else {
        return;
    };
    for _ in 0..20 {
        if sim.step().is_err() {
            break;
        }
    }
});
