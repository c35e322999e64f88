//! `crossloop`: closed-loop pedestrian-crossing simulation with trajectory prediction in the loop.

fn main() -> std::process::ExitCode {
    crossloop::main_with(crossloop::Registry::new())
}
