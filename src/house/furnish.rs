//! Furniture: categories, sizes (ProcTHOR's asset medians, `objectnav.md` §3) and placement
//! rules. Chairs come mostly in groups around dining tables and at desks, plus standalone
//! ones; sofas, armchairs, beds, tables, plants, TVs and toilets are the rest.

use super::geometry::Obb;
use super::plan::{House, RoomType};
use crate::seed::Draws;

/// An object category. The first six are pyRIL's Habitat goal categories, with its ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Goal id 0.
    Chair,
    /// Goal id 1.
    Bed,
    /// Goal id 2 (a potted plant).
    Plant,
    /// Goal id 3.
    Toilet,
    /// Goal id 4 (`tv_monitor`).
    Tv,
    /// Goal id 5.
    Sofa,
    /// A dining or coffee table (a distractor).
    Table,
    /// A desk (a distractor).
    Desk,
    /// An armchair: a chair look-alike that does not count as a chair (HM3D's mapping sends
    /// "armchair" to mpcat40 `chair`; vsn keeps it apart as the harder distractor).
    Armchair,
}

/// The goal categories in pyRIL's id order (`chair 0, bed 1, plant 2, toilet 3, tv_monitor 4,
/// sofa 5`): the goal one-hot's layout.
pub const GOAL_CATEGORIES: [Category; 6] =
    [Category::Chair, Category::Bed, Category::Plant, Category::Toilet, Category::Tv, Category::Sofa];

impl Category {
    /// The name Habitat's datasets use.
    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Bed => "bed",
            Category::Plant => "plant",
            Category::Toilet => "toilet",
            Category::Tv => "tv_monitor",
            Category::Sofa => "sofa",
            Category::Table => "table",
            Category::Desk => "desk",
            Category::Armchair => "armchair",
        }
    }

    /// The goal category of a name (`chair`, `bed`, `plant`, `toilet`, `tv_monitor`, `sofa`).
    pub fn parse_goal(name: &str) -> Result<Category, super::HouseError> {
        GOAL_CATEGORIES
            .into_iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| super::HouseError::UnknownCategory(name.to_string()))
    }

    /// The goal id (pyRIL's one-hot index), for goal categories.
    pub fn goal_id(self) -> Option<usize> {
        GOAL_CATEGORIES.iter().position(|&c| c == self)
    }

    /// The goal's one-hot over pyRIL's six goal categories (all zeros for a distractor): what a
    /// house policy reads after each frame's features.
    pub fn one_hot(self) -> [f32; GOAL_CATEGORIES.len()] {
        let mut hot = [0.0; GOAL_CATEGORIES.len()];
        if let Some(id) = self.goal_id() {
            hot[id] = 1.0;
        }
        hot
    }

    /// A stable code for fingerprints.
    pub fn code(self) -> u64 {
        self as u64
    }
}

/// One piece of furniture: an oriented box standing on the floor.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Object {
    /// Its category.
    pub category: Category,
    /// Instance id, 1-based (0 is the house's structure in instance views).
    pub instance: u32,
    /// The room it stands in.
    pub room: usize,
    /// Footprint; the object's front faces the footprint's forward axis.
    pub footprint: Obb,
    /// Height in metres.
    pub height: f64,
    /// A colour variant (which palette entry its mesh uses).
    pub variant: u32,
}

/// An object before it has an instance id, in its group's frame.
struct Piece {
    category: Category,
    /// Centre in the group's frame (forward, right) and yaw relative to the group.
    at: [f64; 2],
    yaw: f64,
    /// Full depth (forward) and width (right), and height.
    size: [f64; 3],
}

/// Objects placed together (a table and its chairs), with one footprint for clearances.
struct Group {
    pieces: Vec<Piece>,
    /// Whether it stands against a wall (its back at the wall) or in the middle.
    against_wall: bool,
}

/// Gap between groups, and between a group and a door's clearance.
const CLEARANCE: f64 = 0.35;
/// Gap between a group and the walls.
const WALL_PADDING: f64 = 0.05;
/// Depth of a door's clearance zone on each side.
const DOOR_CLEARANCE: f64 = 0.5;
/// Placement tries per group.
const TRIES: usize = 12;

/// Places furniture in every room of `house`, by room type, from `rng`.
pub fn furnish(house: &mut House, rng: &mut impl Draws) {
    let mut placed: Vec<Obb> = house.doors.iter().map(|d| d.clearance(DOOR_CLEARANCE)).collect();
    for room in 0..house.rooms.len() {
        for (probability, make) in program(house.rooms[room].kind) {
            if rng.random_sample() >= probability {
                continue;
            }
            let group = make(rng);
            place(house, room, group, &mut placed, rng);
        }
    }
}

type Maker = fn(&mut dyn Draws) -> Group;

/// What a room of each type tries to hold, with probabilities, in placement order.
fn program(kind: RoomType) -> Vec<(f64, Maker)> {
    match kind {
        RoomType::Kitchen => vec![(1.0, dining), (0.5, plant), (0.3, standalone_chair)],
        RoomType::Living => vec![
            (1.0, sofa_with_table),
            (0.9, tv),
            (0.35, dining),
            (0.6, armchair),
            (0.6, plant),
            (0.4, standalone_chair),
        ],
        RoomType::Bedroom => vec![(1.0, bed), (0.5, desk_with_chair), (0.3, plant), (0.3, standalone_chair), (0.2, tv)],
        RoomType::Office => vec![(1.0, desk_with_chair), (0.6, standalone_chair), (0.5, plant), (0.3, armchair)],
        RoomType::Bathroom => vec![(1.0, toilet), (0.3, plant)],
    }
}

/// Tries to put `group` into `room`: against a random wall (p = 0.7 for groups that may), else
/// in the middle; kept clear of walls, doors and earlier groups.
fn place(house: &mut House, room: usize, group: Group, placed: &mut Vec<Obb>, rng: &mut impl Draws) {
    let (lo, hi) = {
        let r = &house.rooms[room];
        let inset = house.wall_thickness / 2.0 + WALL_PADDING;
        ([r.min[0] + inset, r.min[1] + inset], [r.max[0] - inset, r.max[1] - inset])
    };
    // The group's bounds in its own frame.
    let (mut bmin, mut bmax) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &group.pieces {
        let fp = Obb { center: p.at, yaw: p.yaw, half: [p.size[0] / 2.0, p.size[1] / 2.0] };
        let (a, b) = fp.bounds(0.0);
        for k in 0..2 {
            bmin[k] = bmin[k].min(a[k]);
            bmax[k] = bmax[k].max(b[k]);
        }
    }
    for _ in 0..TRIES {
        let against_wall = group.against_wall && rng.random_sample() < 0.7;
        // Quarter turns only, so the group's bounds stay axis-aligned in the world.
        let quarter = rng.randint(4);
        let yaw = quarter as f64 * std::f64::consts::FRAC_PI_2;
        let frame = Obb { center: [0.0, 0.0], yaw, half: [0.0, 0.0] };
        // World-axis extents of the group's bounds around its origin, at this yaw.
        let corners =
            [[bmin[0], bmin[1]], [bmax[0], bmin[1]], [bmax[0], bmax[1]], [bmin[0], bmax[1]]].map(|c| frame.to_world(c));
        let (mut wmin, mut wmax) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in corners {
            for k in 0..2 {
                wmin[k] = wmin[k].min(c[k]);
                wmax[k] = wmax[k].max(c[k]);
            }
        }
        let (fx, fz) = (lo[0] - wmin[0], hi[0] - wmax[0]);
        let (gx, gz) = (lo[1] - wmin[1], hi[1] - wmax[1]);
        if fx > fz || gx > gz {
            continue;
        }
        let mut origin = [rng.uniform(fx, fz), rng.uniform(gx, gz)];
        if against_wall {
            // The group's back (its −forward side) goes to the wall it faces away from.
            match quarter {
                0 => origin[0] = fx,
                1 => origin[1] = gz,
                2 => origin[0] = fz,
                _ => origin[1] = gx,
            }
        }
        let bounds =
            Obb::aligned([origin[0] + wmin[0], origin[1] + wmin[1]], [origin[0] + wmax[0], origin[1] + wmax[1]]);
        let grown = Obb { half: [bounds.half[0] + CLEARANCE / 2.0, bounds.half[1] + CLEARANCE / 2.0], ..bounds };
        if placed
            .iter()
            .any(|o| grown.overlaps(&Obb { half: [o.half[0] + CLEARANCE / 2.0, o.half[1] + CLEARANCE / 2.0], ..*o }))
        {
            continue;
        }
        placed.push(bounds);
        let frame = Obb { center: origin, yaw, half: [0.0, 0.0] };
        for p in group.pieces {
            let instance = house.objects.len() as u32 + 1;
            let variant = rng.randint(4);
            house.objects.push(Object {
                category: p.category,
                instance,
                room,
                footprint: Obb {
                    center: frame.to_world(p.at),
                    yaw: yaw + p.yaw,
                    half: [p.size[0] / 2.0, p.size[1] / 2.0],
                },
                height: p.size[2],
                variant,
            });
        }
        return;
    }
}

/// A chair's size (depth, width, height) around ProcTHOR's median 0.54 · 0.48 · 0.88.
fn chair_size(rng: &mut dyn Draws) -> [f64; 3] {
    [rng.uniform(0.46, 0.58), rng.uniform(0.42, 0.54), rng.uniform(0.82, 0.98)]
}

/// Yaw jitter of a chair at a table (about ±20°).
fn chair_jitter(rng: &mut dyn Draws) -> f64 {
    rng.uniform(-0.35, 0.35)
}

fn single(category: Category, size: [f64; 3], against_wall: bool) -> Group {
    Group { pieces: vec![Piece { category, at: [size[0] / 2.0, 0.0], yaw: 0.0, size }], against_wall }
}

/// A dining table (1.2–1.8 × 0.8–1.0 m) with 2–6 chairs on its sides, 0.1–0.16 m out, facing it.
fn dining(rng: &mut dyn Draws) -> Group {
    let (long, short) = (rng.uniform(1.2, 1.8), rng.uniform(0.8, 1.0));
    let table =
        Piece { category: Category::Table, at: [0.0, 0.0], yaw: 0.0, size: [short, long, rng.uniform(0.72, 0.78)] };
    let per_side = if long >= 1.5 { 2 } else { 1 };
    // Slots: along both long sides, then the two ends.
    let mut slots: Vec<([f64; 2], f64)> = Vec::new();
    for side in [-1.0, 1.0] {
        for k in 0..per_side {
            let across = (k as f64 + 0.5) / per_side as f64 * long - long / 2.0;
            // A chair on the +forward side faces −forward (yaw π) and the other way round.
            slots.push(([side, across], if side > 0.0 { std::f64::consts::PI } else { 0.0 }));
        }
    }
    slots.push(([0.0, -1.0], std::f64::consts::FRAC_PI_2));
    slots.push(([0.0, 1.0], -std::f64::consts::FRAC_PI_2));
    let chairs = 2 + rng.randint((slots.len() - 1) as u32) as usize;
    let mut pieces = vec![table];
    for &(slot, facing) in slots.iter().take(chairs) {
        let size = chair_size(rng);
        let gap = rng.uniform(0.1, 0.16);
        let at = if slot[0] != 0.0 {
            [slot[0] * (short / 2.0 + gap + size[0] / 2.0), slot[1]]
        } else {
            [0.0, slot[1] * (long / 2.0 + gap + size[0] / 2.0)]
        };
        pieces.push(Piece { category: Category::Chair, at, yaw: facing + chair_jitter(rng), size });
    }
    Group { pieces, against_wall: false }
}

/// A desk against the wall with a chair in front of it, facing it.
fn desk_with_chair(rng: &mut dyn Draws) -> Group {
    let desk = [rng.uniform(0.55, 0.7), rng.uniform(1.0, 1.4), rng.uniform(0.72, 0.78)];
    let size = chair_size(rng);
    let gap = rng.uniform(0.0, 0.15);
    Group {
        pieces: vec![
            Piece { category: Category::Desk, at: [desk[0] / 2.0, 0.0], yaw: 0.0, size: desk },
            Piece {
                category: Category::Chair,
                at: [desk[0] + gap + size[0] / 2.0, rng.uniform(-0.2, 0.2)],
                yaw: std::f64::consts::PI + chair_jitter(rng),
                size,
            },
        ],
        against_wall: true,
    }
}

/// One chair against a wall or in the open, facing into the room.
fn standalone_chair(rng: &mut dyn Draws) -> Group {
    single(Category::Chair, chair_size(rng), true)
}

/// A sofa against the wall with a coffee table in front.
fn sofa_with_table(rng: &mut dyn Draws) -> Group {
    let sofa = [rng.uniform(0.85, 1.0), rng.uniform(1.8, 2.4), rng.uniform(0.8, 0.95)];
    let table = [rng.uniform(0.45, 0.6), rng.uniform(0.9, 1.2), rng.uniform(0.4, 0.48)];
    let gap = rng.uniform(0.35, 0.5);
    Group {
        pieces: vec![
            Piece { category: Category::Sofa, at: [sofa[0] / 2.0, 0.0], yaw: 0.0, size: sofa },
            Piece { category: Category::Table, at: [sofa[0] + gap + table[0] / 2.0, 0.0], yaw: 0.0, size: table },
        ],
        against_wall: true,
    }
}

fn armchair(rng: &mut dyn Draws) -> Group {
    let s = rng.uniform(0.8, 0.95);
    single(Category::Armchair, [s, s, rng.uniform(0.8, 0.92)], true)
}

fn bed(rng: &mut dyn Draws) -> Group {
    single(Category::Bed, [rng.uniform(1.95, 2.15), rng.uniform(1.2, 1.7), rng.uniform(0.9, 1.1)], true)
}

fn plant(rng: &mut dyn Draws) -> Group {
    let s = rng.uniform(0.35, 0.5);
    single(Category::Plant, [s, s, rng.uniform(0.9, 1.4)], true)
}

/// A TV on a low stand, against the wall.
fn tv(rng: &mut dyn Draws) -> Group {
    single(Category::Tv, [rng.uniform(0.35, 0.45), rng.uniform(1.0, 1.4), rng.uniform(1.1, 1.3)], true)
}

fn toilet(rng: &mut dyn Draws) -> Group {
    single(Category::Toilet, [rng.uniform(0.6, 0.7), rng.uniform(0.38, 0.45), rng.uniform(0.7, 0.8)], true)
}
