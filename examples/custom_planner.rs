//! A planner of your own on the whole command line: register it by name and every command takes
//! `--planner cautious`.
//!
//! ```sh
//! cargo run --release --example custom_planner -- compare builtin:crossing_demo \
//!     --planner cautious --predictors none,cvm --seeds 1..3
//! ```

#[path = "shared/cautious.rs"]
mod cautious;

use std::process::ExitCode;

use crossloop::Registry;

fn main() -> ExitCode {
    match Registry::new().planner("cautious", || Ok(Box::new(cautious::Cautious))) {
        Ok(registry) => crossloop::main_with(registry),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
