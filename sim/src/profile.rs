//! Per-phase tick timing: where the tick goes, as a printout rather than a guess. Active only
//! when a [`TickProfile`] resource is present (benchmarks insert one).

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;

/// Phase names in tick order.
pub const PHASES: [&str; 9] = [
    "spawn",
    "perception",
    "prediction",
    "planning",
    "behaviours",
    "kinematics",
    "physics",
    "metrics",
    "record",
];

/// Accumulated wall time per phase.
#[derive(Resource, Debug, Default)]
pub struct TickProfile {
    /// Time per phase, in [`PHASES`] order.
    pub phases: [Duration; 9],
    /// Ticks measured.
    pub ticks: u64,
    last: Option<Instant>,
}

/// Marks the start of phase `I` (and the end of phase `I − 1`); `I = 9` marks the tick's end.
pub fn stamp<const I: usize>(profile: Option<ResMut<TickProfile>>) {
    let Some(mut p) = profile else { return };
    let now = Instant::now();
    if let (true, Some(last)) = (I > 0, p.last) {
        p.phases[I - 1] += now - last;
    }
    if I == 9 {
        p.ticks += 1;
    }
    p.last = Some(now);
}
