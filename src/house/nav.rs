//! The navigation grid: where the agent's centre may be (inside the house, farther than the
//! agent's radius from every wall and piece of furniture, `objectnav.md` §6), its connected
//! components, and multi-source geodesic fields over it.
//!
//! A cell is free when its centre is strictly farther than the radius from every footprint
//! (exact point-to-rectangle distances, no rasterisation error in the test itself). Geodesic
//! fields are Dijkstra over the free cells with 16-neighbour moves (the 8 neighbours and the
//! 8 knight moves, each allowed only when every cell its segment crosses is free), which
//! overestimates a straight line's length by at most 2.7 %; `tests/house.rs` checks them
//! against an exact visibility graph.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::plan::House;

/// Side of a grid cell, in metres.
pub const GRID_CELL: f64 = 0.05;
/// The widest block, in rings of cells around a point, searched when projecting it onto the
/// free space (1 m).
const PROJECTION_RINGS: isize = 20;

/// The 16 moves: (dx, dz) and the cells whose free-ness they need besides the target.
const MOVES: [(isize, isize); 16] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
    (2, 1),
    (2, -1),
    (-2, 1),
    (-2, -1),
    (1, 2),
    (1, -2),
    (-1, 2),
    (-1, -2),
];

/// Free space of one house for a disc of a given radius.
#[derive(Clone, Debug, PartialEq)]
pub struct NavGrid {
    /// The corner (x, z) of cell (0, 0).
    pub origin: [f64; 2],
    /// Cells along x.
    pub cols: usize,
    /// Cells along z.
    pub rows: usize,
    /// The agent radius the free space was grown by.
    pub radius: f64,
    free: Vec<bool>,
    component: Vec<u32>,
    main: u32,
    main_cells: usize,
}

impl NavGrid {
    /// The free space of `house` for a disc of `radius` (cells of [`GRID_CELL`] from (0, 0)).
    pub fn new(house: &House, radius: f64) -> Self {
        let cols = (house.extent[0] / GRID_CELL).ceil() as usize;
        let rows = (house.extent[1] / GRID_CELL).ceil() as usize;
        let mut free = vec![false; cols * rows];
        for room in &house.rooms {
            let (c0, r0) = ((room.min[0] / GRID_CELL).floor() as usize, (room.min[1] / GRID_CELL).floor() as usize);
            let (c1, r1) = ((room.max[0] / GRID_CELL).ceil() as usize, (room.max[1] / GRID_CELL).ceil() as usize);
            for r in r0..r1.min(rows) {
                for c in c0..c1.min(cols) {
                    if room.contains(cell_centre([0.0; 2], c, r)) {
                        free[r * cols + c] = true;
                    }
                }
            }
        }
        let obstacles = house.walls.iter().map(|w| w.footprint()).chain(house.objects.iter().map(|o| o.footprint));
        for obb in obstacles {
            let (min, max) = obb.bounds(radius);
            let c0 = ((min[0] / GRID_CELL).floor().max(0.0)) as usize;
            let r0 = ((min[1] / GRID_CELL).floor().max(0.0)) as usize;
            let c1 = ((max[0] / GRID_CELL).ceil().max(0.0) as usize).min(cols);
            let r1 = ((max[1] / GRID_CELL).ceil().max(0.0) as usize).min(rows);
            for r in r0..r1 {
                for c in c0..c1 {
                    if free[r * cols + c] && obb.distance(cell_centre([0.0; 2], c, r)) <= radius {
                        free[r * cols + c] = false;
                    }
                }
            }
        }
        NavGrid::from_free([0.0; 2], cols, rows, radius, free)
    }

    /// A grid from its free cells (row by row from `origin`), e.g. of an imported scene.
    pub fn from_free(origin: [f64; 2], cols: usize, rows: usize, radius: f64, free: Vec<bool>) -> Self {
        let (component, main, main_cells) = components(&free, cols, rows);
        NavGrid { origin, cols, rows, radius, free, component, main, main_cells }
    }

    /// The cell holding `p`, if it is on the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<[usize; 2]> {
        let (c, r) = (((p[0] - self.origin[0]) / GRID_CELL).floor(), ((p[1] - self.origin[1]) / GRID_CELL).floor());
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some([c as usize, r as usize])
    }

    /// The centre of cell `[c, r]`.
    pub fn centre(&self, cell: [usize; 2]) -> [f64; 2] {
        cell_centre(self.origin, cell[0], cell[1])
    }

    /// Whether cell `[c, r]` is free.
    pub fn is_free(&self, cell: [usize; 2]) -> bool {
        self.free[cell[1] * self.cols + cell[0]]
    }

    /// Whether cell `[c, r]` is free and in the largest connected component.
    pub fn is_main(&self, cell: [usize; 2]) -> bool {
        self.is_free(cell) && self.component[cell[1] * self.cols + cell[0]] == self.main
    }

    /// Free cells, and those in the largest component.
    pub fn counts(&self) -> (usize, usize) {
        (self.free.iter().filter(|&&f| f).count(), self.main_cells)
    }

    /// The cells of the largest component, row by row.
    pub fn main_cells(&self) -> Vec<[usize; 2]> {
        (0..self.rows).flat_map(|r| (0..self.cols).map(move |c| [c, r])).filter(|&cell| self.is_main(cell)).collect()
    }

    /// Geodesic distances from every free cell to the nearest of `sources` (cells), by
    /// Dijkstra with 16-neighbour moves; `f64::INFINITY` where none is reachable.
    pub fn field(&self, sources: &[[usize; 2]]) -> Vec<f64> {
        let mut dist = vec![f64::INFINITY; self.cols * self.rows];
        // Distances are non-negative, so their bits order as the values do; ties go to the
        // lower cell index: the order of settling never depends on anything but the input.
        let mut heap = BinaryHeap::new();
        for &s in sources {
            let i = s[1] * self.cols + s[0];
            if self.free[i] && dist[i] > 0.0 {
                dist[i] = 0.0;
                heap.push(Reverse((0u64, i)));
            }
        }
        let steps: Vec<f64> = MOVES.iter().map(|&(dx, dz)| ((dx * dx + dz * dz) as f64).sqrt() * GRID_CELL).collect();
        while let Some(Reverse((bits, i))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > dist[i] {
                continue;
            }
            let (c, r) = ((i % self.cols) as isize, (i / self.cols) as isize);
            for (k, &(dx, dz)) in MOVES.iter().enumerate() {
                if !self.move_is_free(c, r, dx, dz) {
                    continue;
                }
                let j = (r + dz) as usize * self.cols + (c + dx) as usize;
                let nd = d + steps[k];
                if nd < dist[j] {
                    dist[j] = nd;
                    heap.push(Reverse((nd.to_bits(), j)));
                }
            }
        }
        dist
    }

    /// A field's value at a point, after projecting it onto the free space as Habitat
    /// projects points onto its navmesh: the best, over the free cells with a finite value in
    /// the smallest square block around the point's cell that holds any (at least 5×5, at most
    /// 2 m across) grown by one more ring, of the cell's value plus the straight line to its
    /// centre. A point the agent can reach always finds one: its disc touches no obstacle,
    /// so free cells lie within a few cells of it.
    pub fn distance_at(&self, field: &[f64], p: [f64; 2]) -> f64 {
        let (c, r) = (
            ((p[0] - self.origin[0]) / GRID_CELL).floor() as isize,
            ((p[1] - self.origin[1]) / GRID_CELL).floor() as isize,
        );
        let best_within = |k: isize| {
            let mut best = f64::INFINITY;
            for dz in -k..=k {
                for dx in -k..=k {
                    let (cc, rr) = (c + dx, r + dz);
                    if cc < 0 || rr < 0 || cc as usize >= self.cols || rr as usize >= self.rows {
                        continue;
                    }
                    let i = rr as usize * self.cols + cc as usize;
                    if !self.free[i] || !field[i].is_finite() {
                        continue;
                    }
                    let q = cell_centre(self.origin, cc as usize, rr as usize);
                    let (ex, ez) = (p[0] - q[0], p[1] - q[1]);
                    best = best.min(field[i] + (ex * ex + ez * ez).sqrt());
                }
            }
            best
        };
        (2..=PROJECTION_RINGS).find(|&k| best_within(k).is_finite()).map_or(f64::INFINITY, |k| best_within(k + 1))
    }

    /// Whether a move from cell (c, r) by (dx, dz) stays on free cells: the target, and for
    /// diagonal and knight moves the cells the segment between the centres passes through.
    fn move_is_free(&self, c: isize, r: isize, dx: isize, dz: isize) -> bool {
        let free = |cc: isize, rr: isize| {
            cc >= 0
                && rr >= 0
                && (cc as usize) < self.cols
                && (rr as usize) < self.rows
                && self.free[rr as usize * self.cols + cc as usize]
        };
        if !free(c + dx, r + dz) {
            return false;
        }
        match (dx.abs(), dz.abs()) {
            (1, 1) => free(c + dx, r) && free(c, r + dz),
            (2, 1) => free(c + dx / 2, r) && free(c + dx / 2, r + dz),
            (1, 2) => free(c, r + dz / 2) && free(c + dx, r + dz / 2),
            _ => true,
        }
    }
}

/// The centre of cell (c, r) of a grid whose cell (0, 0) has its corner at `origin`.
fn cell_centre(origin: [f64; 2], c: usize, r: usize) -> [f64; 2] {
    [origin[0] + (c as f64 + 0.5) * GRID_CELL, origin[1] + (r as f64 + 0.5) * GRID_CELL]
}

/// 4-connected components of the free cells: labels, the largest's label (the first found on
/// a tie) and its size.
fn components(free: &[bool], cols: usize, rows: usize) -> (Vec<u32>, u32, usize) {
    let mut label = vec![u32::MAX; free.len()];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..free.len() {
        if !free[start] || label[start] != u32::MAX {
            continue;
        }
        let mut size = 0;
        label[start] = next;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (c, r) = (i % cols, i / cols);
            let neighbours = [
                (c > 0).then(|| i - 1),
                (c + 1 < cols).then(|| i + 1),
                (r > 0).then(|| i - cols),
                (r + 1 < rows).then(|| i + cols),
            ];
            for j in neighbours.into_iter().flatten() {
                if free[j] && label[j] == u32::MAX {
                    label[j] = next;
                    stack.push(j);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
        next += 1;
    }
    (label, best, best_size)
}
