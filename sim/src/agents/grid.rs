//! The per-tick spatial index of agents that the behaviours share: a uniform grid whose entries
//! are sorted by cell (row-major over the cells in use), so that a neighbour query costs
//! O(rows + neighbours) and reads contiguous memory, not a hash lookup per cell.

use bevy_ecs::prelude::*;
use glam::DVec2;

use crate::components::{AgentId, AgentKind, Footprint, Pose, Velocity};

/// Cell size of the grid (m), doubled while the agents' bounding box would need more than
/// [`MAX_CELLS_PER_ENTRY`] cells per agent (a world with one agent far away stays small).
const CELL_M: f64 = 8.0;

/// Most grid cells per indexed agent (plus [`MIN_CELLS`]).
const MAX_CELLS_PER_ENTRY: usize = 4;

/// Cells any grid may use, however few agents it holds.
const MIN_CELLS: usize = 256;

/// Agents inserted one by one are scanned linearly until there are this many (plus 1/16 of the
/// indexed ones); then the grid is rebuilt with them.
const LATE_MAX: usize = 32;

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

/// Entries sorted by cell, and the entries added since the last sort.
#[derive(Debug, Default)]
struct CellIndex {
    /// 1 / cell size (1/m).
    inv_cell: f64,
    /// Lower corner of the grid's first cell (m).
    corner: DVec2,
    /// Columns and rows.
    cols: usize,
    rows: usize,
    /// `starts[c]..starts[c + 1]` are the entries of cell `c = row * cols + col`.
    starts: Vec<u32>,
    /// Entries in cell order; within a cell, in insertion order.
    sorted: Vec<GridEntry>,
    /// Entries inserted since the last sort, in insertion order.
    late: Vec<GridEntry>,
    /// Scratch: each entry's cell, while sorting.
    cells: Vec<u32>,
}

impl CellIndex {
    fn clear(&mut self) {
        self.sorted.clear();
        self.late.clear();
        self.starts.clear();
        self.cols = 0;
        self.rows = 0;
    }

    fn insert(&mut self, e: GridEntry) {
        self.late.push(e);
        if self.late.len() > LATE_MAX + self.sorted.len() / 16 {
            self.sort();
        }
    }

    /// Moves the late entries into the sorted ones (a stable counting sort by cell).
    fn sort(&mut self) {
        let mut all = std::mem::take(&mut self.sorted);
        all.append(&mut self.late);
        // A non-finite position is within no radius of anything: such entries are never found.
        all.retain(|e| e.position.is_finite());
        let (lo, hi) = all.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), e| (lo.min(e.position), hi.max(e.position)),
        );
        let budget = MIN_CELLS + MAX_CELLS_PER_ENTRY * all.len();
        let mut cell_m = CELL_M;
        let span = |cell_m: f64| {
            let o = (lo / cell_m).floor();
            let n = (hi / cell_m).floor() - o + 1.0;
            (o, n)
        };
        let (mut origin, mut n) = span(cell_m);
        while !all.is_empty() && n.x * n.y > budget as f64 {
            cell_m *= 2.0;
            (origin, n) = span(cell_m);
        }
        self.inv_cell = 1.0 / cell_m;
        self.corner = origin * cell_m;
        (self.cols, self.rows) = if all.is_empty() {
            (0, 0)
        } else {
            (n.x as usize, n.y as usize)
        };
        let cells = self.cols * self.rows;
        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        self.cells.clear();
        for e in &all {
            let c = self.cell_at(e.position);
            self.cells.push(c as u32);
            self.starts[c + 1] += 1;
        }
        for c in 0..cells {
            self.starts[c + 1] += self.starts[c];
        }
        self.sorted = std::mem::take(&mut self.late);
        self.sorted.clear();
        self.sorted
            .resize(all.len(), all.first().copied().unwrap_or(EMPTY));
        // Each cell's start is its write cursor; afterwards it holds the next cell's start, so
        // one shift restores the starts (no second array).
        for (e, &c) in all.iter().zip(&self.cells) {
            let slot = &mut self.starts[c as usize];
            self.sorted[*slot as usize] = *e;
            *slot += 1;
        }
        self.starts.copy_within(0..cells, 1);
        self.starts[0] = 0;
        self.late = all;
        self.late.clear();
    }

    /// The column and row of `p`, clamped to the grid. Cells are counted from the grid's corner
    /// (`(p − corner) / cell` truncated: no `floor` call, and monotonic in `p`, so a query's
    /// corners bound the cells of every point between them).
    #[inline]
    fn col_row(&self, p: DVec2) -> (usize, usize) {
        self.clamped((p - self.corner) * self.inv_cell)
    }

    /// Fractional cell coordinates `c`, clamped to the grid and truncated.
    #[inline]
    fn clamped(&self, c: DVec2) -> (usize, usize) {
        (
            c.x.clamp(0.0, self.cols as f64 - 1.0) as usize,
            c.y.clamp(0.0, self.rows as f64 - 1.0) as usize,
        )
    }

    /// The cell index of `p`, which lies within the grid.
    fn cell_at(&self, p: DVec2) -> usize {
        let (col, row) = self.col_row(p);
        row * self.cols + col
    }

    fn query(&self, p: DVec2, radius: f64) -> Near<'_> {
        let mut near = Near {
            index: self,
            centre: p,
            r2: radius * radius,
            row: 1,
            row_end: 0,
            col0: 0,
            col1: 0,
            current: [].iter(),
            late: self.late.iter(),
        };
        let reach = DVec2::splat(radius);
        // Entries lie within cells 0..n (up to rounding): a query more than a cell beyond the
        // grid's edge finds nothing; one closer scans the edge cells (clamped).
        let (lo, hi) = (
            (p - reach - self.corner) * self.inv_cell,
            (p + reach - self.corner) * self.inv_cell,
        );
        let beyond = |lo: f64, hi: f64, n: usize| hi < -1.0 || lo > n as f64 + 1.0;
        if self.cols == 0
            || radius.is_nan()
            || radius < 0.0
            || !p.is_finite()
            || beyond(lo.x, hi.x, self.cols)
            || beyond(lo.y, hi.y, self.rows)
        {
            return near;
        }
        let (c0, r0) = self.clamped(lo);
        let (c1, r1) = self.clamped(hi);
        near.row = r0;
        near.row_end = r1 + 1;
        near.col0 = c0;
        near.col1 = c1 + 1;
        near
    }
}

/// A placeholder entry for resizing.
const EMPTY: GridEntry = GridEntry {
    id: AgentId(0),
    kind: AgentKind::Pedestrian,
    position: DVec2::ZERO,
    heading_rad: 0.0,
    velocity_mps: DVec2::ZERO,
    footprint: Footprint::PEDESTRIAN,
};

/// Uniform spatial grid of all agents, rebuilt at the start of the Behaviours phase, so that
/// neighbour queries cost O(neighbours), not O(agents); vehicles are also indexed on their own.
#[derive(Resource, Default, Debug)]
pub struct AgentGrid {
    all: CellIndex,
    vehicles: CellIndex,
}

/// Agents within a radius of a point: the grid rows that the radius covers, each one contiguous
/// run of entries, then the entries inserted since the last sort.
pub struct Near<'a> {
    index: &'a CellIndex,
    centre: DVec2,
    r2: f64,
    row: usize,
    row_end: usize,
    col0: usize,
    col1: usize,
    current: std::slice::Iter<'a, GridEntry>,
    late: std::slice::Iter<'a, GridEntry>,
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
            if self.row >= self.row_end {
                break;
            }
            let base = self.row * self.index.cols;
            let (a, b) = (
                self.index.starts[base + self.col0] as usize,
                self.index.starts[base + self.col1] as usize,
            );
            self.current = self.index.sorted[a..b].iter();
            self.row += 1;
        }
        let (centre, r2) = (self.centre, self.r2);
        self.late
            .by_ref()
            .find(|e| e.position.distance_squared(centre) <= r2)
    }
}

impl AgentGrid {
    /// Empties the grid, keeping its allocations.
    pub fn clear(&mut self) {
        self.all.clear();
        self.vehicles.clear();
    }

    /// Adds an agent (found by the next query).
    pub fn insert(&mut self, e: GridEntry) {
        if e.kind.is_vehicle() {
            self.vehicles.insert(e);
        }
        self.all.insert(e);
    }

    /// Adds many agents, then indexes them.
    pub fn extend(&mut self, entries: impl IntoIterator<Item = GridEntry>) {
        for e in entries {
            if e.kind.is_vehicle() {
                self.vehicles.late.push(e);
            }
            self.all.late.push(e);
        }
        self.all.sort();
        self.vehicles.sort();
    }

    /// Every agent within `radius` of `p`, in a deterministic order.
    pub fn near(&self, p: DVec2, radius: f64) -> Near<'_> {
        self.all.query(p, radius)
    }

    /// Every vehicle (ego included) within `radius` of `p`, in a deterministic order.
    pub fn near_vehicles(&self, p: DVec2, radius: f64) -> Near<'_> {
        self.vehicles.query(p, radius)
    }
}

/// Rebuilds the [`AgentGrid`] from the true states.
pub fn index_agents(
    mut grid: ResMut<AgentGrid>,
    agents: Query<(&AgentId, &AgentKind, &Pose, &Velocity, &Footprint)>,
) {
    grid.clear();
    grid.extend(agents.iter().map(|(id, kind, pose, vel, fp)| GridEntry {
        id: *id,
        kind: *kind,
        position: pose.position,
        heading_rad: pose.heading_rad,
        velocity_mps: vel.linear_mps,
        footprint: *fp,
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn entry(i: u32, x: f64, y: f64) -> GridEntry {
        GridEntry {
            id: AgentId(i),
            kind: if i.is_multiple_of(3) {
                AgentKind::Vehicle
            } else {
                AgentKind::Pedestrian
            },
            position: DVec2::new(x, y),
            ..EMPTY
        }
    }

    fn ids<'a>(it: impl Iterator<Item = &'a GridEntry>) -> Vec<u32> {
        let mut v: Vec<u32> = it.map(|e| e.id.0).collect();
        v.sort_unstable();
        v
    }

    fn brute(entries: &[GridEntry], p: DVec2, r: f64, vehicles: bool) -> Vec<u32> {
        ids(entries.iter().filter(|e| {
            e.position.distance_squared(p) <= r * r && (!vehicles || e.kind.is_vehicle())
        }))
    }

    proptest! {
        /// Queries find exactly the agents within the radius, whether the agents were indexed
        /// together or inserted one by one, however spread out.
        #[test]
        fn queries_find_exactly_the_agents_within_the_radius(
            points in prop::collection::vec((-1.0e3f64..1.0e3, -1.0e3f64..1.0e3), 0..300),
            far in prop::option::of(-1.0e9f64..1.0e9),
            queries in prop::collection::vec((-1.1e3f64..1.1e3, -1.1e3f64..1.1e3, 0.0f64..300.0), 1..20),
        ) {
            let mut entries: Vec<GridEntry> =
                points.iter().enumerate().map(|(i, &(x, y))| entry(i as u32, x, y)).collect();
            if let Some(f) = far {
                entries.push(entry(100_000, f, -f));
            }
            let mut built = AgentGrid::default();
            built.extend(entries.iter().copied());
            let mut one_by_one = AgentGrid::default();
            for e in &entries {
                one_by_one.insert(*e);
            }
            for &(x, y, r) in &queries {
                let p = DVec2::new(x, y);
                let all = brute(&entries, p, r, false);
                let cars = brute(&entries, p, r, true);
                prop_assert_eq!(&ids(built.near(p, r)), &all);
                prop_assert_eq!(&ids(one_by_one.near(p, r)), &all);
                prop_assert_eq!(&ids(built.near_vehicles(p, r)), &cars);
                prop_assert_eq!(&ids(one_by_one.near_vehicles(p, r)), &cars);
            }
        }
    }

    #[test]
    fn results_come_row_by_row_then_in_insertion_order() {
        let mut grid = AgentGrid::default();
        grid.extend([
            entry(1, 9.0, 9.0),
            entry(2, 1.0, 1.0),
            entry(4, 1.5, 1.0),
            entry(5, 9.5, 1.0),
        ]);
        let order: Vec<u32> = grid
            .near(DVec2::new(5.0, 5.0), 20.0)
            .map(|e| e.id.0)
            .collect();
        assert_eq!(order, [2, 4, 5, 1]);
    }

    #[test]
    fn non_finite_positions_and_queries_find_nothing() {
        let mut grid = AgentGrid::default();
        grid.extend([
            entry(1, f64::NAN, 0.0),
            entry(2, f64::INFINITY, 0.0),
            entry(4, 0.0, 0.0),
        ]);
        assert_eq!(ids(grid.near(DVec2::ZERO, 1.0)), [4]);
        assert_eq!(grid.near(DVec2::new(f64::NAN, 0.0), 1.0).count(), 0);
        assert_eq!(grid.near(DVec2::ZERO, f64::NAN).count(), 0);
        assert_eq!(ids(grid.near(DVec2::ZERO, f64::INFINITY)), [4]);
    }
}
