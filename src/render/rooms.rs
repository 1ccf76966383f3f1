//! Which rooms of a house the eye can see, so that a frame draws only their floors, ceilings,
//! walls and furniture. Walls are full height and close every room but at its doors, so a line of
//! sight leaves a room only through a door's opening: a room is potentially visible when some
//! chain of doors from the eye's room leaves a non-empty window of directions (the portal
//! test, in the plan, over every direction, whatever the camera's yaw and pitch). The test is
//! conservative (each door's window is widened by [`MARGIN`]), so a triangle it leaves out is
//! one no pixel shows: the frames are the same bits with and without it (`tests/house.rs`
//! compares them on many views), and only the work changes.

use std::f64::consts::{PI, TAU};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::house::House;

/// How much wider than the exact angle each door's window is taken, in radians: far more than
/// the rounding of the rasteriser's edge functions near a door's edge.
const MARGIN: f64 = 1e-6;

/// Set by [`super::force_no_room_culling`]: draw every triangle of every house.
static OFF: AtomicBool = AtomicBool::new(false);

/// See [`super::force_no_room_culling`].
pub(super) fn force_off(on: bool) {
    OFF.store(on, Ordering::Relaxed);
}

/// A house's rooms and doors as the test needs them, with the room each triangle of its mesh
/// belongs to.
#[derive(Clone, Debug)]
pub(super) struct RoomCulling {
    /// Each room's rectangle, `[min, max]` in (x, z).
    rooms: Vec<[[f64; 2]; 2]>,
    /// Each door's opening on its wall's centre line (two endpoints) and the rooms it joins.
    doors: Vec<([[f64; 2]; 2], [usize; 2])>,
    /// Per triangle of the mesh: the rooms it can be seen from, one bit each (a floor, a
    /// ceiling or furniture: its room; a wall: every room its footprint touches; all bits:
    /// drawn always).
    rooms_of: Vec<u64>,
    /// The walls' height: between it and the floor, lines of sight leave a room only through
    /// its doors.
    wall_height: f64,
}

/// The most rooms a house may have for the test (one bit each); a larger one is drawn whole.
pub(super) const MAX_ROOMS: usize = 64;

impl RoomCulling {
    /// The test for `house`, whose mesh has a triangle per entry of `rooms_of`.
    pub(super) fn new(house: &House, rooms_of: Vec<u64>) -> RoomCulling {
        let doors = house
            .doors
            .iter()
            .map(|d| {
                let h = d.width / 2.0;
                let [x, z] = d.center;
                let ends = if d.along_x { [[x - h, z], [x + h, z]] } else { [[x, z - h], [x, z + h]] };
                (ends, d.rooms)
            })
            .collect();
        RoomCulling {
            rooms: house.rooms.iter().map(|r| [r.min, r.max]).collect(),
            doors,
            rooms_of,
            wall_height: house.wall_height,
        }
    }

    /// Which triangles a frame from `eye` (x, y, z) must draw when the camera sees the
    /// directions `view` (plan angles; `None`: all), or `None` for all of them (the eye in no
    /// room or not between floor and ceiling, a house of more than [`MAX_ROOMS`] rooms, or the
    /// test switched off).
    pub(super) fn drawn(&self, eye: [f64; 3], view: Option<[f64; 2]>) -> Option<Vec<bool>> {
        if OFF.load(Ordering::Relaxed) || !(0.0 < eye[1] && eye[1] < self.wall_height) {
            return None;
        }
        let eye = [eye[0], eye[2]];
        let inside = |r: &[[f64; 2]; 2]| (0..2).all(|k| r[0][k] < eye[k] && eye[k] < r[1][k]);
        let start = self.rooms.iter().position(inside).filter(|_| self.rooms.len() <= MAX_ROOMS)?;
        let mut visible = 0;
        let mut path = vec![start];
        self.explore(eye, start, view, &mut path, &mut visible);
        Some(self.rooms_of.iter().map(|rooms| rooms & visible != 0).collect())
    }

    /// Marks `room` visible (its bit in `visible`) through `window` (directions from the eye, `None`: all), then
    /// every room beyond its doors whose window is left open; `path` holds the rooms a line of
    /// sight has crossed to get here (a straight line crosses a rectangle once).
    fn explore(&self, eye: [f64; 2], room: usize, window: Option<[f64; 2]>, path: &mut Vec<usize>, visible: &mut u64) {
        *visible |= 1 << room;
        for (ends, joins) in &self.doors {
            let next = match *joins {
                [a, b] if a == room => b,
                [a, b] if b == room => a,
                _ => continue,
            };
            if path.contains(&next) {
                continue;
            }
            let through = door_window(eye, ends);
            let Some(narrower) = window.map_or(Some(through), |w| overlap(w, through)) else { continue };
            path.push(next);
            self.explore(eye, next, Some(narrower), path, visible);
            path.pop();
        }
    }
}

/// The plan directions (angles, widened by [`MARGIN`]) of every ray of a camera at `yaw` and
/// `pitch` (radians; yaw 0 looks along +x, positive yaw turns left) whose image has the half
/// field of view `tan_h` across and `tan_v` down, or `None` where they go all round (the view
/// reaches straight up or down).
pub(super) fn camera_window(yaw: f64, pitch: f64, tan_h: f64, tan_v: f64) -> Option<[f64; 2]> {
    // A ray (u, v, 1) in the camera's frame runs u to the right and cos p − v · sin p forward
    // in the plan: the widest plan angle from straight ahead is where forward is least.
    let forward = core_math::cos(pitch) - core_math::sin(pitch).abs() * tan_v;
    if forward.is_nan() || forward <= 0.0 {
        return None;
    }
    let half = core_math::atan2(tan_h, forward) + MARGIN;
    // Straight ahead, as atan2(z, x) measures it: (cos yaw, −sin yaw).
    (half < PI / 2.0).then_some([-yaw - half, -yaw + half])
}

/// The directions (angles, less than π apart, widened by [`MARGIN`]) from `eye` through the
/// door opening between `ends`.
fn door_window(eye: [f64; 2], ends: &[[f64; 2]; 2]) -> [f64; 2] {
    let angle = |p: [f64; 2]| core_math::atan2(p[1] - eye[1], p[0] - eye[0]);
    let (a, b) = (angle(ends[0]), angle(ends[1]));
    // The other end, on the short way round from the first.
    let b = a + wrap(b - a);
    [a.min(b) - MARGIN, a.max(b) + MARGIN]
}

/// `d` in (−π, π], up to a multiple of 2π.
fn wrap(d: f64) -> f64 {
    let d = d.rem_euclid(TAU);
    if d > PI { d - TAU } else { d }
}

/// The directions in both windows (each less than 2π wide), or `None`.
fn overlap(w: [f64; 2], v: [f64; 2]) -> Option<[f64; 2]> {
    // `v` turned by whole turns to lie nearest `w`.
    let shift = (w[0] + w[1]) / 2.0 - (v[0] + v[1]) / 2.0;
    let turn = TAU * (shift / TAU).round();
    let (lo, hi) = (w[0].max(v[0] + turn), w[1].min(v[1] + turn));
    (lo <= hi).then_some([lo, hi])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_overlap_across_the_turn() {
        assert_eq!(overlap([0.0, 1.0], [0.5, 2.0]), Some([0.5, 1.0]));
        assert_eq!(overlap([0.0, 1.0], [1.5, 2.0]), None);
        // Just below +π and just above −π: the same directions.
        let [lo, hi] = overlap([3.0, 3.2], [-3.2, -3.0]).unwrap();
        assert!((lo - (TAU - 3.2)).abs() < 1e-12 && (hi - 3.2).abs() < 1e-12, "{lo} {hi}");
        let w = door_window([0.0, 0.0], &[[-1.0, 0.1], [-1.0, -0.1]]);
        assert!(w[1] - w[0] < 0.21 && w[1] - w[0] > 0.19, "{w:?}: the short way round, through π");
    }
}
