//! Integration-test modules.

mod av2_data;
mod closed_loop;
mod helpers;
mod snapshot_golden;
mod snapshot_model;
