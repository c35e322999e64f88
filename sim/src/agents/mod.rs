//! Agent behaviours and kinematics, and the per-tick spatial hash they share.

pub mod crossing;
pub mod exit;
pub mod junction;
pub mod kinematics;
pub mod lane_change;
pub mod pedestrian;
pub mod replay;
pub mod route;
pub mod trigger;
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
/// neighbour queries cost O(neighbours), not O(agents). Entries are stored in their cells (and
/// vehicles also in a vehicles-only hash), so a query reads contiguous memory.
#[derive(Resource, Default, Debug)]
pub struct AgentGrid {
    cells: FxHashMap<(i32, i32), Vec<GridEntry>>,
    vehicle_cells: FxHashMap<(i32, i32), Vec<GridEntry>>,
}

/// The grid cell holding `p`.
fn cell_of(p: DVec2) -> (i32, i32) {
    ((p.x / CELL_M).floor() as i32, (p.y / CELL_M).floor() as i32)
}

/// Agents of the cells `x0..=x1` × `y0..=y1` within `radius` of `centre`.
pub struct Near<'a> {
    cells: &'a FxHashMap<(i32, i32), Vec<GridEntry>>,
    centre: DVec2,
    r2: f64,
    x: i32,
    y: i32,
    x0: i32,
    x1: i32,
    y1: i32,
    current: std::slice::Iter<'a, GridEntry>,
}

impl<'a> Iterator for Near<'a> {
    type Item = &'a GridEntry;

    fn next(&mut self) -> Option<&'a GridEntry> {
        loop {
            for e in self.current.by_ref() {
                if e.position.distance_squared(self.centre) <= self.r2 {
                    return Some(e);
                }
            }
            if self.y > self.y1 {
                return None;
            }
            if let Some(v) = self.cells.get(&(self.x, self.y)) {
                self.current = v.iter();
            }
            self.x += 1;
            if self.x > self.x1 {
                self.x = self.x0;
                self.y += 1;
            }
        }
    }
}

impl AgentGrid {
    /// Empties the grid, keeping its allocations.
    pub fn clear(&mut self) {
        self.cells.values_mut().for_each(Vec::clear);
        self.vehicle_cells.values_mut().for_each(Vec::clear);
    }

    /// Adds an agent.
    pub fn insert(&mut self, e: GridEntry) {
        let c = cell_of(e.position);
        if e.kind.is_vehicle() {
            self.vehicle_cells.entry(c).or_default().push(e);
        }
        self.cells.entry(c).or_default().push(e);
    }

    /// Every agent within `radius` of `p`, in a deterministic order.
    pub fn near(&self, p: DVec2, radius: f64) -> Near<'_> {
        Self::query(&self.cells, p, radius)
    }

    /// Every vehicle (ego included) within `radius` of `p`, in a deterministic order.
    pub fn near_vehicles(&self, p: DVec2, radius: f64) -> Near<'_> {
        Self::query(&self.vehicle_cells, p, radius)
    }

    fn query(cells: &FxHashMap<(i32, i32), Vec<GridEntry>>, p: DVec2, radius: f64) -> Near<'_> {
        let (x0, y0) = cell_of(p - DVec2::splat(radius));
        let (x1, y1) = cell_of(p + DVec2::splat(radius));
        Near {
            cells,
            centre: p,
            r2: radius * radius,
            x: x0,
            y: y0,
            x0,
            x1,
            y1,
            current: [].iter(),
        }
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
