//! Floor plans: a rectilinear footprint of grid cells split into typed rooms, walls with
//! thickness on every room border, and doors on a random spanning tree of adjacent rooms plus
//! extras (the minimal generator of `objectnav.md` §3, after ProcTHOR).

use super::furnish::Object;
use super::geometry::Obb;
use crate::seed::{Draws, SeedTree};

/// What a room is for; it decides the floor colour and the furniture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomType {
    /// The largest room: sofa, TV, armchair.
    Living,
    /// Dining table with chairs.
    Kitchen,
    /// Bed, sometimes a desk.
    Bedroom,
    /// The smallest room: toilet, never a chair.
    Bathroom,
    /// Desk with chair.
    Office,
}

impl RoomType {
    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            RoomType::Living => "living",
            RoomType::Kitchen => "kitchen",
            RoomType::Bedroom => "bedroom",
            RoomType::Bathroom => "bathroom",
            RoomType::Office => "office",
        }
    }

    /// A stable small code for fingerprints.
    pub fn code(self) -> u64 {
        self as u64
    }
}

/// A rectangular room, bounded by the centre lines of its walls.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Room {
    /// Its type.
    pub kind: RoomType,
    /// Corner with the smallest x and z, in metres.
    pub min: [f64; 2],
    /// Corner with the largest x and z, in metres.
    pub max: [f64; 2],
}

impl Room {
    /// Whether `p` lies inside the room's rectangle (borders included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        (self.min[0]..=self.max[0]).contains(&p[0]) && (self.min[1]..=self.max[1]).contains(&p[1])
    }
}

/// A straight, full-height piece of wall: an axis-aligned box on the floor.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Wall {
    /// Corner with the smallest x and z.
    pub min: [f64; 2],
    /// Corner with the largest x and z.
    pub max: [f64; 2],
}

impl Wall {
    /// The wall's footprint.
    pub fn footprint(&self) -> Obb {
        Obb::aligned(self.min, self.max)
    }
}

/// An opening in the wall between two rooms.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Door {
    /// Centre of the opening on the wall's centre line.
    pub center: [f64; 2],
    /// Width of the opening in metres.
    pub width: f64,
    /// Whether the wall runs along x (the door is crossed along z).
    pub along_x: bool,
    /// The two rooms it joins (indices into [`House::rooms`]).
    pub rooms: [usize; 2],
}

impl Door {
    /// The area kept clear of furniture: the opening, `depth` metres to each side.
    pub fn clearance(&self, depth: f64) -> Obb {
        let (hx, hz) = if self.along_x { (self.width / 2.0, depth) } else { (depth, self.width / 2.0) };
        Obb::aligned([self.center[0] - hx, self.center[1] - hz], [self.center[0] + hx, self.center[1] + hz])
    }
}

/// A generated house: rooms, walls, doors and furniture.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct House {
    /// Rooms, in generation order.
    pub rooms: Vec<Room>,
    /// Wall pieces (door openings are gaps between pieces).
    pub walls: Vec<Wall>,
    /// Doors between rooms.
    pub doors: Vec<Door>,
    /// Furniture; `objects[i].instance == i + 1`.
    pub objects: Vec<Object>,
    /// Wall thickness in metres.
    pub wall_thickness: f64,
    /// Wall (and ceiling) height in metres.
    pub wall_height: f64,
    /// The footprint's bounding box is `[0, extent[0]] × [0, extent[1]]`.
    pub extent: [f64; 2],
}

impl House {
    /// The room holding `p`, if any.
    pub fn room_at(&self, p: [f64; 2]) -> Option<usize> {
        self.rooms.iter().position(|r| r.contains(p))
    }
}

/// A rectangle of grid cells `[c0, c1) × [r0, r1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct CellRect {
    c0: usize,
    r0: usize,
    c1: usize,
    r1: usize,
}

impl CellRect {
    fn area(&self) -> usize {
        (self.c1 - self.c0) * (self.r1 - self.r0)
    }
}

/// Smallest room side, in cells.
const MIN_ROOM_CELLS: usize = 2;

/// Generates a house's floor plan (no furniture yet) from `node`, or `None` when this draw
/// cannot be split into the rooms it asked for (the caller draws again).
pub fn generate_plan(node: &SeedTree) -> Option<House> {
    let mut rng = node.child("plan").stream();
    let rooms_wanted = 3 + rng.randint(4) as usize;
    let cell = rng.uniform(1.6, 2.2);
    let cols = 4 + rng.randint(3) as usize;
    let rows = ((rooms_wanted * 9).div_ceil(2 * cols)).max(4);
    let drop_corner = rng.random_sample() < 0.5;
    let mut leaves = vec![CellRect { c0: 0, r0: 0, c1: cols, r1: rows }];
    while leaves.len() < rooms_wanted + usize::from(drop_corner) {
        let splittable = |r: &CellRect| r.c1 - r.c0 >= 2 * MIN_ROOM_CELLS || r.r1 - r.r0 >= 2 * MIN_ROOM_CELLS;
        let Some(k) =
            (0..leaves.len()).filter(|&k| splittable(&leaves[k])).max_by_key(|&k| (leaves[k].area(), usize::MAX - k))
        else {
            break;
        };
        let r = leaves[k];
        let (w, h) = (r.c1 - r.c0, r.r1 - r.r0);
        let along_cols = if w >= 2 * MIN_ROOM_CELLS && h >= 2 * MIN_ROOM_CELLS {
            if w == h { rng.randint(2) == 0 } else { w > h }
        } else {
            w >= 2 * MIN_ROOM_CELLS
        };
        let len = if along_cols { w } else { h };
        let cut = MIN_ROOM_CELLS + rng.randint((len - 2 * MIN_ROOM_CELLS + 1) as u32) as usize;
        let (a, b) = if along_cols {
            (CellRect { c1: r.c0 + cut, ..r }, CellRect { c0: r.c0 + cut, ..r })
        } else {
            (CellRect { r1: r.r0 + cut, ..r }, CellRect { r0: r.r0 + cut, ..r })
        };
        leaves[k] = a;
        leaves.push(b);
    }
    if drop_corner {
        drop_a_corner_room(&mut leaves, cols, rows, &mut rng);
    }
    if leaves.len() != rooms_wanted {
        return None;
    }
    let kinds = room_types(&leaves);
    let rooms: Vec<Room> = leaves
        .iter()
        .zip(&kinds)
        .map(|(r, &kind)| Room {
            kind,
            min: [r.c0 as f64 * cell, r.r0 as f64 * cell],
            max: [r.c1 as f64 * cell, r.r1 as f64 * cell],
        })
        .collect();
    let thickness = rng.uniform(0.1, 0.15);
    let height = rng.uniform(2.5, 3.0);
    let runs = wall_runs(&leaves, cols, rows);
    let doors = place_doors(&runs, &rooms, cell, thickness, &mut rng)?;
    let walls = build_walls(&runs, &doors, cell, thickness);
    Some(House {
        rooms,
        walls,
        doors: doors.into_iter().map(|(_, d)| d).collect(),
        objects: Vec::new(),
        wall_thickness: thickness,
        wall_height: height,
        extent: [cols as f64 * cell, rows as f64 * cell],
    })
}

/// Removes one room in a corner of the footprint when the others stay connected, which turns
/// the rectangle into an L or a notched shape.
fn drop_a_corner_room(leaves: &mut Vec<CellRect>, cols: usize, rows: usize, rng: &mut impl Draws) {
    let corner = |r: &CellRect| (r.c0 == 0 || r.c1 == cols) && (r.r0 == 0 || r.r1 == rows);
    let candidates: Vec<usize> = (0..leaves.len())
        .filter(|&k| corner(&leaves[k]))
        .filter(|&k| {
            let rest: Vec<CellRect> = leaves.iter().enumerate().filter(|&(i, _)| i != k).map(|(_, r)| *r).collect();
            connected(&rest)
        })
        .collect();
    if !candidates.is_empty() {
        let k = candidates[rng.randint(candidates.len() as u32) as usize];
        leaves.remove(k);
    }
}

/// Whether the rectangles form one group through shared edges.
fn connected(rects: &[CellRect]) -> bool {
    let mut seen = vec![false; rects.len()];
    let mut stack = vec![0];
    seen[0] = true;
    while let Some(i) = stack.pop() {
        for j in 0..rects.len() {
            if !seen[j] && shared_edge(&rects[i], &rects[j]) > 0 {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    seen.iter().all(|&s| s)
}

/// Length, in cells, of the border two rectangles share.
fn shared_edge(a: &CellRect, b: &CellRect) -> usize {
    let overlap = |a0: usize, a1: usize, b0: usize, b1: usize| a1.min(b1).saturating_sub(a0.max(b0));
    if a.c1 == b.c0 || b.c1 == a.c0 {
        overlap(a.r0, a.r1, b.r0, b.r1)
    } else if a.r1 == b.r0 || b.r1 == a.r0 {
        overlap(a.c0, a.c1, b.c0, b.c1)
    } else {
        0
    }
}

/// Room types: the largest room is the living room, the smallest the bathroom (from four
/// rooms on), the rest kitchen, bedroom, office, bedroom by decreasing area.
fn room_types(leaves: &[CellRect]) -> Vec<RoomType> {
    let mut order: Vec<usize> = (0..leaves.len()).collect();
    order.sort_by_key(|&k| (usize::MAX - leaves[k].area(), k));
    let mut kinds = vec![RoomType::Bedroom; leaves.len()];
    let mut rest = vec![RoomType::Kitchen, RoomType::Bedroom, RoomType::Office, RoomType::Bedroom].into_iter();
    for (rank, &k) in order.iter().enumerate() {
        kinds[k] = if rank == 0 {
            RoomType::Living
        } else if leaves.len() >= 4 && rank == leaves.len() - 1 {
            RoomType::Bathroom
        } else {
            rest.next().unwrap_or(RoomType::Bedroom)
        };
    }
    kinds
}

/// A maximal straight run of wall between the same two sides (two rooms, or a room and the
/// outside), in cell units.
#[derive(Clone, Debug)]
struct Run {
    /// Whether it lies on a line of constant z (runs along x).
    along_x: bool,
    /// The line's cell coordinate (z for runs along x, x otherwise).
    line: usize,
    /// Start and end along the run, in cells.
    from: usize,
    to: usize,
    /// The rooms on either side (`None`: outside).
    sides: [Option<usize>; 2],
}

/// Every wall run of the plan, in a fixed order (lines along x first, then along z).
fn wall_runs(leaves: &[CellRect], cols: usize, rows: usize) -> Vec<Run> {
    let owner = |c: isize, r: isize| -> Option<usize> {
        if c < 0 || r < 0 || c >= cols as isize || r >= rows as isize {
            return None;
        }
        let (c, r) = (c as usize, r as usize);
        leaves.iter().position(|l| (l.c0..l.c1).contains(&c) && (l.r0..l.r1).contains(&r))
    };
    let mut runs: Vec<Run> = Vec::new();
    for along_x in [true, false] {
        let (lines, span) = if along_x { (rows, cols) } else { (cols, rows) };
        for line in 0..=lines {
            let mut current: Option<Run> = None;
            for s in 0..span {
                let (a, b) = if along_x {
                    (owner(s as isize, line as isize - 1), owner(s as isize, line as isize))
                } else {
                    (owner(line as isize - 1, s as isize), owner(line as isize, s as isize))
                };
                let sides = if a != b && (a.is_some() || b.is_some()) { Some([a, b]) } else { None };
                match (&mut current, sides) {
                    (Some(run), Some(sides)) if run.sides == sides && run.to == s => run.to = s + 1,
                    (_, sides) => {
                        if let Some(run) = current.take() {
                            runs.push(run);
                        }
                        current = sides.map(|sides| Run { along_x, line, from: s, to: s + 1, sides });
                    }
                }
            }
            runs.extend(current);
        }
    }
    runs
}

/// Doors: one per edge of a random spanning tree over adjacent rooms, then each other adjacent
/// pair with p = 0.3 (never a second door into the bathroom). Returns (run index, door).
fn place_doors(
    runs: &[Run],
    rooms: &[Room],
    cell: f64,
    thickness: f64,
    rng: &mut impl Draws,
) -> Option<Vec<(usize, Door)>> {
    let mut inner: Vec<usize> = (0..runs.len()).filter(|&k| runs[k].sides.iter().all(Option::is_some)).collect();
    // Fisher-Yates with the stream's draws: the tree is a random one.
    for i in (1..inner.len()).rev() {
        let j = rng.randint(i as u32 + 1) as usize;
        inner.swap(i, j);
    }
    let mut group: Vec<usize> = (0..rooms.len()).collect();
    let find = |group: &[usize], mut i: usize| {
        while group[i] != i {
            i = group[i];
        }
        i
    };
    let mut doors = Vec::new();
    let mut bathroom_doors = 0;
    for &k in &inner {
        let [Some(a), Some(b)] = runs[k].sides else { continue };
        let (ga, gb) = (find(&group, a), find(&group, b));
        let touches_bathroom = rooms[a].kind == RoomType::Bathroom || rooms[b].kind == RoomType::Bathroom;
        let wanted = if ga != gb {
            group[ga] = gb;
            true
        } else {
            let extra = rng.random_sample() < 0.3;
            extra && !(touches_bathroom && bathroom_doors > 0)
        };
        if wanted {
            bathroom_doors += usize::from(touches_bathroom);
            doors.push((k, door_on(&runs[k], [a, b], cell, thickness, rng)?));
        }
    }
    let root = find(&group, 0);
    (0..rooms.len()).all(|i| find(&group, i) == root).then_some(doors)
}

/// A door on `run`: 0.9–1.1 m wide, at least 0.2 m clear of the run's ends (beyond the
/// crossing walls' half thickness).
fn door_on(run: &Run, rooms: [usize; 2], cell: f64, thickness: f64, rng: &mut impl Draws) -> Option<Door> {
    let (from, to) = (run.from as f64 * cell, run.to as f64 * cell);
    let margin = 0.2 + thickness / 2.0;
    let width_max = (to - from - 2.0 * margin).min(1.1);
    if width_max < 0.9 {
        return None;
    }
    let width = rng.uniform(0.9, width_max);
    let centre = rng.uniform(from + margin + width / 2.0, to - margin - width / 2.0);
    let line = run.line as f64 * cell;
    let center = if run.along_x { [centre, line] } else { [line, centre] };
    Some(Door { center, width, along_x: run.along_x, rooms })
}

/// Wall pieces: each run as a box of the wall's thickness, extended by half the thickness at
/// its ends (so corners close), with a gap at each door.
fn build_walls(runs: &[Run], doors: &[(usize, Door)], cell: f64, thickness: f64) -> Vec<Wall> {
    let half = thickness / 2.0;
    let mut walls = Vec::new();
    for (k, run) in runs.iter().enumerate() {
        let (from, to) = (run.from as f64 * cell - half, run.to as f64 * cell + half);
        let mut pieces = vec![(from, to)];
        for (_, door) in doors.iter().filter(|(r, _)| *r == k) {
            let c = if run.along_x { door.center[0] } else { door.center[1] };
            let (g0, g1) = (c - door.width / 2.0, c + door.width / 2.0);
            pieces = pieces
                .into_iter()
                .flat_map(|(a, b)| [(a, b.min(g0)), (a.max(g1), b)])
                .filter(|(a, b)| b - a > 1e-9)
                .collect();
        }
        let line = run.line as f64 * cell;
        for (a, b) in pieces {
            walls.push(if run.along_x {
                Wall { min: [a, line - half], max: [b, line + half] }
            } else {
                Wall { min: [line - half, a], max: [line + half, b] }
            });
        }
    }
    walls
}
