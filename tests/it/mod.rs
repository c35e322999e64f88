//! Integration-test modules.

mod authoring;
mod av2_data;
mod bad_inputs;
mod browser;
mod build;
mod cli;
mod cli_safety;
mod closed_loop;
mod determinism;
mod external;
mod fuzz_regressions;
mod helpers;
mod perception;
mod plots;
mod plugins;
mod prediction_loop;
mod properties;
mod realism;
mod reliability;
mod replay;
mod snapshot_golden;
mod snapshot_model;
mod study;
mod traffic;
mod training;
mod viewer;
