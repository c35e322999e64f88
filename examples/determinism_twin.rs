//! The `crossloop` command line itself, as a second build: tests/it/determinism.rs builds this
//! example under the `bench` profile (the workspace crates unoptimised — the predictor at
//! opt-level 1 — with debug assertions and overflow checks, the dependencies those of release)
//! and checks that its reports equal the release binary's byte for byte.
//!
//! ```sh
//! cargo build --profile bench --example determinism_twin
//! ```

fn main() -> std::process::ExitCode {
    crossloop::main_with(crossloop::Registry::new())
}
