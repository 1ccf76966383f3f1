//! The scene a maze layout describes, with the reference's exact geometry (`maze.py`,
//! `miniworld.py`): 3 m rooms 0.25 m apart, full-width portals with their corridor stubs,
//! zero-thickness collision walls, the red box in the far-corner room and the agent's start.

use super::maze::{Cell, MazeLayout};

/// Side of a room, in metres.
pub const ROOM_SIZE: f64 = 3.0;
/// Gap between neighbouring rooms, in metres.
pub const GAP_SIZE: f64 = 0.25;
/// Wall height (miniworld's `DEFAULT_WALL_HEIGHT`), in metres.
pub const WALL_HEIGHT: f64 = 2.74;
/// Edge of the goal cube, in metres.
pub const BOX_SIZE: f64 = 0.8;
/// The agent's collision radius, in metres.
pub const AGENT_RADIUS: f64 = 0.4;

/// What a [`Solid`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolidKind {
    /// A floor slab.
    Floor,
    /// A wall.
    Wall,
    /// The red box.
    Goal,
}

impl SolidKind {
    /// The colour viewers draw it in, linear RGB in 0..1.
    pub fn display_rgb(self) -> [f64; 3] {
        match self {
            SolidKind::Floor => [0.55, 0.55, 0.55],
            SolidKind::Wall => [0.55, 0.3, 0.25],
            SolidKind::Goal => [1.0, 0.0, 0.0],
        }
    }
}

/// A box of the maze for display: centre and size in metres, turned by `yaw` about +y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solid {
    /// What it is.
    pub kind: SolidKind,
    /// Centre, maze frame.
    pub centre: [f64; 3],
    /// Edge lengths along x, y, z.
    pub size: [f64; 3],
    /// Rotation about +y, radians.
    pub yaw: f64,
}

/// An axis-aligned rectangle of floor (a room or a corridor), in the x-z plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Smallest x.
    pub min_x: f64,
    /// Largest x.
    pub max_x: f64,
    /// Smallest z.
    pub min_z: f64,
    /// Largest z.
    pub max_z: f64,
}

impl Rect {
    /// The rectangle of grid room `cell`: x ∈ [3.25·col, 3.25·col + 3], z likewise by row.
    pub fn room(cell: Cell) -> Self {
        let min_x = cell.col as f64 * (ROOM_SIZE + GAP_SIZE);
        let min_z = cell.row as f64 * (ROOM_SIZE + GAP_SIZE);
        Rect { min_x, max_x: min_x + ROOM_SIZE, min_z, max_z: min_z + ROOM_SIZE }
    }
}

/// A zero-thickness collision wall on the floor, from `a` to `b` as (x, z).
///
/// The endpoint order is the reference's (`[s_p1, s_p0]` of `gen_seg_poly`), which the
/// exact circle/segment test depends on for its rounding.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallSegment {
    /// First endpoint (x, z).
    pub a: [f64; 2],
    /// Second endpoint (x, z).
    pub b: [f64; 2],
}

/// The red goal box: a 0.8 m cube standing on the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalBox {
    /// Centre x.
    pub x: f64,
    /// Centre z.
    pub z: f64,
    /// Yaw in radians (changes pixels only: the box is a cube).
    pub yaw: f64,
    /// Collision radius, `sqrt(0.8² + 0.8²) / 2` as miniworld computes it.
    pub radius: f64,
}

/// Everything static about one episode's world.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The maze this scene was built from.
    pub layout: MazeLayout,
    /// Grid rooms in row-major order, then one corridor per connection in DFS order.
    pub floors: Vec<Rect>,
    /// Each floor's outline (x, z) in the reference's vertex order (rooms: east, north, west,
    /// south corners; corridors: `[c, b, a, d]`), which fixes how GL splits it into triangles.
    pub floor_outlines: Vec<[[f64; 2]; 4]>,
    /// Collision walls, in the reference's order.
    pub walls: Vec<WallSegment>,
    /// The goal.
    pub goal: GoalBox,
    /// The agent's start (x, z); it faces +x (heading 0).
    pub start: [f64; 2],
}

impl Scene {
    /// Builds the scene of a layout with the given box yaw.
    pub fn new(layout: &MazeLayout, box_yaw: f64) -> Self {
        let mut floors = Vec::new();
        let mut floor_outlines = Vec::new();
        let mut walls = Vec::new();
        for row in 0..layout.rows {
            for col in 0..layout.cols {
                let cell = Cell { row, col };
                let r = Rect::room(cell);
                floors.push(r);
                floor_outlines.push([[r.max_x, r.max_z], [r.max_x, r.min_z], [r.min_x, r.min_z], [r.min_x, r.max_z]]);
                // Outline edges p0 → p1 in the reference's order: east, north, west, south.
                let edges = [
                    ([r.max_x, r.max_z], [r.max_x, r.min_z], (0, 1)),
                    ([r.max_x, r.min_z], [r.min_x, r.min_z], (-1, 0)),
                    ([r.min_x, r.min_z], [r.min_x, r.max_z], (0, -1)),
                    ([r.min_x, r.max_z], [r.max_x, r.max_z], (1, 0)),
                ];
                for (p0, p1, (dr, dc)) in edges {
                    let open = neighbour(layout, cell, dr, dc).is_some_and(|n| layout.connected(cell, n));
                    if !open {
                        walls.push(WallSegment { a: p1, b: p0 });
                    }
                }
            }
        }
        for &(from, to) in &layout.connections {
            let (ra, rb) = (Rect::room(from), Rect::room(to));
            // a, b: the portal's start and end on room `from`; c, d: on room `to`.
            let (a, b, c, d) = if to.row > from.row {
                ([ra.min_x, ra.max_z], [ra.max_x, ra.max_z], [rb.max_x, rb.min_z], [rb.min_x, rb.min_z])
            } else if to.col > from.col {
                ([ra.max_x, ra.max_z], [ra.max_x, ra.min_z], [rb.min_x, rb.min_z], [rb.min_x, rb.max_z])
            } else if to.row < from.row {
                ([ra.max_x, ra.min_z], [ra.min_x, ra.min_z], [rb.min_x, rb.max_z], [rb.max_x, rb.max_z])
            } else {
                ([ra.min_x, ra.min_z], [ra.min_x, ra.max_z], [rb.max_x, rb.max_z], [rb.max_x, rb.min_z])
            };
            floors.push(Rect {
                min_x: a[0].min(b[0]).min(c[0]).min(d[0]),
                max_x: a[0].max(b[0]).max(c[0]).max(d[0]),
                min_z: a[1].min(b[1]).min(c[1]).min(d[1]),
                max_z: a[1].max(b[1]).max(c[1]).max(d[1]),
            });
            floor_outlines.push([c, b, a, d]);
            // The corridor room's outline is [c, b, a, d]; its edges 0 (c→b) and 2 (a→d)
            // are the two 0.25 m side stubs.
            walls.push(WallSegment { a: b, b: c });
            walls.push(WallSegment { a: d, b: a });
        }
        let n = layout.cols as f64;
        let m = layout.rows as f64;
        let goal = GoalBox {
            x: (n - 0.5) * ROOM_SIZE + (n - 1.0) * GAP_SIZE,
            z: (m - 0.5) * ROOM_SIZE + (m - 1.0) * GAP_SIZE,
            yaw: box_yaw,
            radius: (BOX_SIZE * BOX_SIZE + BOX_SIZE * BOX_SIZE).sqrt() / 2.0,
        };
        Scene { layout: layout.clone(), floors, floor_outlines, walls, goal, start: [0.5 * ROOM_SIZE, 0.5 * ROOM_SIZE] }
    }

    /// The maze as boxes for 3-D viewers (Foxglove, Rerun): floor slabs, walls (2 cm thick, for
    /// visibility; collision walls have none) and the goal cube, in the maze's y-up frame.
    pub fn solids(&self) -> Vec<Solid> {
        let mut solids: Vec<Solid> = self
            .floors
            .iter()
            .map(|r| Solid {
                kind: SolidKind::Floor,
                centre: [(r.min_x + r.max_x) / 2.0, -0.005, (r.min_z + r.max_z) / 2.0],
                size: [r.max_x - r.min_x, 0.01, r.max_z - r.min_z],
                yaw: 0.0,
            })
            .collect();
        for w in &self.walls {
            let (dx, dz) = ((w.b[0] - w.a[0]).abs(), (w.b[1] - w.a[1]).abs());
            solids.push(Solid {
                kind: SolidKind::Wall,
                centre: [(w.a[0] + w.b[0]) / 2.0, WALL_HEIGHT / 2.0, (w.a[1] + w.b[1]) / 2.0],
                size: [dx.max(0.02), WALL_HEIGHT, dz.max(0.02)],
                yaw: 0.0,
            });
        }
        let g = self.goal;
        solids.push(Solid {
            kind: SolidKind::Goal,
            centre: [g.x, BOX_SIZE / 2.0, g.z],
            size: [BOX_SIZE; 3],
            yaw: g.yaw,
        });
        solids
    }

    /// The floor plan's extent: (max x, max z); the minimum is (0, 0).
    pub fn extent(&self) -> [f64; 2] {
        let r = Rect::room(Cell { row: self.layout.rows - 1, col: self.layout.cols - 1 });
        [r.max_x, r.max_z]
    }
}

fn neighbour(layout: &MazeLayout, cell: Cell, dr: isize, dc: isize) -> Option<Cell> {
    let r = cell.row.checked_add_signed(dr)?;
    let c = cell.col.checked_add_signed(dc)?;
    (r < layout.rows && c < layout.cols).then_some(Cell { row: r, col: c })
}
