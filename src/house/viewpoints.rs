//! Goal view points and the geodesic field to them (`objectnav.md` §1.8, on the grid).
//!
//! A view point of an object is a point on a 0.1 m lattice of free cells in the house's main
//! component, within [`MAX_VIEW_DISTANCE`] of the object's footprint, from which the object is
//! in plain sight: the floor-plane segment to its centre or to one of its footprint's corners
//! (pulled 10 % inwards) crosses no wall and no other object taller than the camera. Its yaw
//! faces the object's centre. Habitat renders a semantic view at three pitches instead; the
//! line-of-sight rule is checked against vsn's own instance view in `tests/house.rs`. An
//! object without view points is not a goal.

use super::CAMERA_HEIGHT;
use super::furnish::{Category, Object};
use super::geometry::{Obb, segment_hits_obb};
use super::nav::NavGrid;
use super::plan::House;

/// Farthest a view point may be from its object's footprint, in metres (Habitat's 1.0 m).
pub const MAX_VIEW_DISTANCE: f64 = 1.0;
/// View points lie on every `LATTICE`-th grid cell (0.1 m apart).
const LATTICE: usize = 2;

/// A point from which a goal instance is in sight.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ViewPoint {
    /// The grid cell; the position is its centre.
    pub cell: [usize; 2],
    /// Position (x, z).
    pub position: [f64; 2],
    /// Yaw facing the object's centre.
    pub yaw: f64,
    /// The object's instance id.
    pub instance: u32,
}

/// Every goal instance of one category in one house, their view points and the geodesic
/// field to the nearest of them (DTG is a lookup in it).
#[derive(Clone, Debug)]
pub struct GoalSet {
    /// The category.
    pub category: Category,
    /// Instance ids of the objects that have view points, ascending.
    pub instances: Vec<u32>,
    /// Their view points, by instance then row then column.
    pub view_points: Vec<ViewPoint>,
    field: Vec<f64>,
}

impl GoalSet {
    /// The goals of `category` in `house`, or `None` when no object of it has a view point.
    pub fn new(house: &House, grid: &NavGrid, category: Category) -> Option<GoalSet> {
        let mut instances = Vec::new();
        let mut view_points = Vec::new();
        for object in house.objects.iter().filter(|o| o.category == category) {
            let points = view_points_of(house, grid, object);
            if !points.is_empty() {
                instances.push(object.instance);
                view_points.extend(points);
            }
        }
        GoalSet::from_view_points(grid, category, instances, view_points)
    }

    /// The goals of `category` given their view points (e.g. found by rendering an imported
    /// scene's instance view), or `None` when there are none.
    pub fn from_view_points(
        grid: &NavGrid,
        category: Category,
        instances: Vec<u32>,
        view_points: Vec<ViewPoint>,
    ) -> Option<GoalSet> {
        if view_points.is_empty() {
            return None;
        }
        let cells: Vec<[usize; 2]> = view_points.iter().map(|v| v.cell).collect();
        let field = grid.field(&cells);
        Some(GoalSet { category, instances, view_points, field })
    }

    /// Geodesic distance from `p` to the nearest view point (Habitat's `distance_to_goal`).
    pub fn distance(&self, grid: &NavGrid, p: [f64; 2]) -> f64 {
        grid.distance_at(&self.field, p)
    }

    /// The field's value at cell `[c, r]`.
    pub fn field_at(&self, grid: &NavGrid, cell: [usize; 2]) -> f64 {
        self.field[cell[1] * grid.cols + cell[0]]
    }
}

/// The view points of one object.
fn view_points_of(house: &House, grid: &NavGrid, object: &Object) -> Vec<ViewPoint> {
    let fp = object.footprint;
    let occluders: Vec<Obb> = house
        .walls
        .iter()
        .map(|w| w.footprint())
        .chain(
            house
                .objects
                .iter()
                .filter(|o| o.instance != object.instance && o.height > CAMERA_HEIGHT)
                .map(|o| o.footprint),
        )
        .collect();
    let targets: Vec<[f64; 2]> = std::iter::once(fp.center)
        .chain(
            fp.corners()
                .map(|c| [fp.center[0] + 0.9 * (c[0] - fp.center[0]), fp.center[1] + 0.9 * (c[1] - fp.center[1])]),
        )
        .collect();
    let Some(lo) = grid.cell_of(fp.bounds(MAX_VIEW_DISTANCE).0.map(|v| v.max(0.0))) else { return Vec::new() };
    let hi = fp.bounds(MAX_VIEW_DISTANCE).1;
    let mut points = Vec::new();
    let r0 = lo[1].next_multiple_of(LATTICE);
    let c0 = lo[0].next_multiple_of(LATTICE);
    for r in (r0..grid.rows).step_by(LATTICE) {
        for c in (c0..grid.cols).step_by(LATTICE) {
            let p = grid.centre([c, r]);
            if p[0] > hi[0] || p[1] > hi[1] {
                continue;
            }
            if !grid.is_main([c, r]) || fp.distance(p) > MAX_VIEW_DISTANCE {
                continue;
            }
            let seen = targets.iter().any(|&t| !occluders.iter().any(|o| segment_hits_obb(p, t, o)));
            if seen {
                let yaw = core_math::atan2(-(fp.center[1] - p[1]), fp.center[0] - p[0]);
                points.push(ViewPoint { cell: [c, r], position: p, yaw, instance: object.instance });
            }
        }
    }
    points
}
