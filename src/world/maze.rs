//! Maze layouts: which rooms of a rows × cols grid are connected.

use crate::seed::Draws;

/// A room of the grid: `row` is the z index, `col` the x index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Cell {
    /// Row (z index), 0 at z = 0.
    pub row: usize,
    /// Column (x index), 0 at x = 0.
    pub col: usize,
}

/// A maze: the grid size and its connected room pairs, in the order the DFS connected them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MazeLayout {
    /// Number of rows (along z).
    pub rows: usize,
    /// Number of columns (along x).
    pub cols: usize,
    /// Connected pairs `(from, to)` in DFS order; `from` is the room the DFS came from.
    pub connections: Vec<(Cell, Cell)>,
}

impl MazeLayout {
    /// The connections as `(lower, higher)` pairs, sorted: the canonical form used in listings
    /// and fingerprints.
    pub fn sorted_edges(&self) -> Vec<(Cell, Cell)> {
        let mut edges: Vec<_> = self.connections.iter().map(|&(a, b)| if a <= b { (a, b) } else { (b, a) }).collect();
        edges.sort();
        edges
    }

    /// Whether two adjacent rooms are connected.
    pub fn connected(&self, a: Cell, b: Cell) -> bool {
        self.connections.iter().any(|&(p, q)| (p == a && q == b) || (p == b && q == a))
    }

    /// The rooms on the path from room (0, 0) to the far corner, both included.
    pub fn solution_rooms(&self) -> usize {
        let target = Cell { row: self.rows - 1, col: self.cols - 1 };
        let mut parent = vec![None; self.rows * self.cols];
        let idx = |c: Cell| c.row * self.cols + c.col;
        let mut queue = std::collections::VecDeque::from([Cell { row: 0, col: 0 }]);
        parent[0] = Some(Cell { row: 0, col: 0 });
        while let Some(c) = queue.pop_front() {
            for &(a, b) in &self.connections {
                let next = if a == c {
                    b
                } else if b == c {
                    a
                } else {
                    continue;
                };
                if parent[idx(next)].is_none() {
                    parent[idx(next)] = Some(c);
                    queue.push_back(next);
                }
            }
        }
        let mut count = 1;
        let mut c = target;
        while c != (Cell { row: 0, col: 0 }) {
            match parent[idx(c)] {
                Some(p) => c = p,
                None => return 0,
            }
            count += 1;
        }
        count
    }
}

/// The reference's neighbour list, as (d_row, d_col) pairs, before its random reordering.
const NEIGHBOURS: [(isize, isize); 4] = [(0, 1), (0, -1), (-1, 0), (1, 0)];

/// Generates a maze as the reference does: a recursive-backtracker DFS from room (0, 0) that,
/// on entering a room, reorders the four neighbours with `subset(…, 4)` (four `choice` draws,
/// the last of which consumes nothing) and recurses into each unvisited one at once.
pub fn generate_layout<R: Draws>(rng: &mut R, rows: usize, cols: usize) -> MazeLayout {
    struct Frame {
        cell: Cell,
        order: [(isize, isize); 4],
        next: usize,
    }
    let mut visited = vec![false; rows * cols];
    let mut connections = Vec::with_capacity(rows * cols);
    let enter = |rng: &mut R, visited: &mut [bool], cell: Cell| {
        visited[cell.row * cols + cell.col] = true;
        let mut remaining = NEIGHBOURS.to_vec();
        let mut order = [(0, 0); 4];
        for slot in &mut order {
            *slot = remaining.remove(rng.randint(remaining.len() as u32) as usize);
        }
        Frame { cell, order, next: 0 }
    };
    let mut stack = vec![enter(rng, &mut visited, Cell { row: 0, col: 0 })];
    while let Some(frame) = stack.last_mut() {
        if frame.next == 4 {
            stack.pop();
            continue;
        }
        let (dr, dc) = frame.order[frame.next];
        frame.next += 1;
        let (r, c) = (frame.cell.row as isize + dr, frame.cell.col as isize + dc);
        if r < 0 || r >= rows as isize || c < 0 || c >= cols as isize {
            continue;
        }
        let next = Cell { row: r as usize, col: c as usize };
        if visited[next.row * cols + next.col] {
            continue;
        }
        connections.push((frame.cell, next));
        let child = enter(rng, &mut visited, next);
        stack.push(child);
    }
    MazeLayout { rows, cols, connections }
}
