//! Integration-test modules.

mod av2_data;
mod cli;
mod closed_loop;
mod helpers;
mod prediction_loop;
mod snapshot_golden;
mod snapshot_model;
