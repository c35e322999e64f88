//! Agent behaviours and kinematics, and the per-tick spatial hash they share.

pub mod kinematics;
pub mod pedestrian;
pub mod vehicle;

use bevy_ecs::prelude::*;
use glam::DVec2;
use rustc_hash::FxHashMap;

use crate::components::{AgentId, AgentKind, Footprint, Pose, Velocity};

/// Cell size of the agent hash (m).
const CELL_M: f64 = 8.0;

/// One agent as the behaviours see it this tick.
#[derive(Clone, Copy, Debug)]
pub struct GridEntry {
    /// Agent id.
    pub id: AgentId,
    /// Kind.
    pub kind: AgentKind,
    /// Position (m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
    /// Footprint.
    pub footprint: Footprint,
}

/// Uniform spatial hash of all agents, rebuilt at the start of the Behaviours phase, so that
/// neighbour queries cost O(neighbours), not O(agents).
#[derive(Resource, Default, Debug)]
pub struct AgentGrid {
    entries: Vec<GridEntry>,
    cells: FxHashMap<(i32, i32), Vec<u32>>,
}

fn cell_of(p: DVec2) -> (i32, i32) {
    ((p.x / CELL_M).floor() as i32, (p.y / CELL_M).floor() as i32)
}

impl AgentGrid {
    /// Empties the grid, keeping its allocations.
    pub fn clear(&mut self) {
        self.entries.clear();
        self.cells.values_mut().for_each(Vec::clear);
    }

    /// Adds an agent.
    pub fn insert(&mut self, e: GridEntry) {
        let i = self.entries.len() as u32;
        self.cells.entry(cell_of(e.position)).or_default().push(i);
        self.entries.push(e);
    }

    /// Every agent within `radius` of `p`, in a deterministic order.
    pub fn near(&self, p: DVec2, radius: f64) -> impl Iterator<Item = &GridEntry> {
        let (x0, y0) = cell_of(p - DVec2::splat(radius));
        let (x1, y1) = cell_of(p + DVec2::splat(radius));
        let r2 = radius * radius;
        (x0..=x1)
            .flat_map(move |x| (y0..=y1).map(move |y| (x, y)))
            .filter_map(|c| self.cells.get(&c))
            .flatten()
            .map(|&i| &self.entries[i as usize])
            .filter(move |e| e.position.distance_squared(p) <= r2)
    }

    /// Every agent.
    pub fn all(&self) -> &[GridEntry] {
        &self.entries
    }
}

/// Rebuilds the [`AgentGrid`] from the true states.
pub fn index_agents(
    mut grid: ResMut<AgentGrid>,
    agents: Query<(&AgentId, &AgentKind, &Pose, &Velocity, &Footprint)>,
) {
    grid.clear();
    for (id, kind, pose, vel, fp) in &agents {
        grid.insert(GridEntry {
            id: *id,
            kind: *kind,
            position: pose.position,
            heading_rad: pose.heading_rad,
            velocity_mps: vel.linear_mps,
            footprint: *fp,
        });
    }
}
