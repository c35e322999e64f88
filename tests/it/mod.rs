//! Integration-test modules.

mod av2_data;
mod closed_loop;
mod helpers;
mod snapshot_model;
