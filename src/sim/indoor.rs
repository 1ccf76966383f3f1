//! Indoor motion without sliding: the agent's disc is shape-cast (parry, under rapier) along
//! the step against every wall and piece of furniture, and stops just short of the first
//! contact, as Habitat's `try_step_no_sliding` stops at the first navmesh edge.
//!
//! The contact rule: a step of length `s` along the heading moves the agent by
//! `min(s, toi − CONTACT_GAP)` (never backwards), where `toi` is the distance at which the
//! disc of the agent's radius first touches an obstacle's footprint. The step counts as a
//! collision when the agent moved less than asked: `moved + 1e-5 < s`, Habitat's
//! `collided` test.

use rapier3d_f64::parry::query::{ShapeCastOptions, cast_shapes};
use rapier3d_f64::parry::shape::{Ball, Cuboid};
use rapier3d_f64::prelude::{Pose, Vector};

use crate::house::{House, Obb};

/// How far short of a contact a blocked step stops, in metres (Habitat nudges 0.1 mm).
pub const CONTACT_GAP: f64 = 1e-4;
/// A step shorter than asked by more than this is a collision.
const COLLIDED_EPS: f64 = 1e-5;
/// Half height of the obstacle boxes: the cast runs in the plane y = 0 inside them.
const HALF_HEIGHT: f64 = 1.0;

/// The static obstacles of one house for the agent's disc.
#[derive(Clone, Debug)]
pub struct IndoorCollision {
    obstacles: Vec<Obb>,
    radius: f64,
}

/// Where a step ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepResult {
    /// The new position.
    pub position: [f64; 2],
    /// Whether the step was cut short.
    pub collided: bool,
}

impl IndoorCollision {
    /// The walls and furniture of `house`, for a disc of `radius`.
    pub fn new(house: &House, radius: f64) -> Self {
        let obstacles =
            house.walls.iter().map(|w| w.footprint()).chain(house.objects.iter().map(|o| o.footprint)).collect();
        IndoorCollision { obstacles, radius }
    }

    /// The first contact of the disc moving from `from` along the unit vector `dir`, within
    /// `max` metres: the distance travelled at contact, if any.
    pub fn first_contact(&self, from: [f64; 2], dir: [f64; 2], max: f64) -> Option<f64> {
        let ball = Ball::new(self.radius);
        let options = ShapeCastOptions { max_time_of_impact: max, ..ShapeCastOptions::default() };
        self.obstacles
            .iter()
            .filter_map(|o| {
                // Cast in the obstacle's own frame (CORE-MATH's cos and sin), against an
                // axis-aligned box: no rotation math of parry's enters the result.
                let p = o.to_local(from);
                let v = o.dir_to_local(dir);
                let cuboid = Cuboid::new(Vector::new(o.half[0], HALF_HEIGHT, o.half[1]));
                let hit = cast_shapes(
                    &Pose::translation(p[0], 0.0, p[1]),
                    Vector::new(v[0], 0.0, v[1]),
                    &ball,
                    &Pose::IDENTITY,
                    Vector::ZERO,
                    &cuboid,
                    options,
                )
                .ok()
                .flatten()?;
                Some(hit.time_of_impact)
            })
            .fold(None, |best: Option<f64>, t| Some(best.map_or(t, |b| b.min(t))))
    }

    /// Steps `distance` metres from `from` along `yaw` (heading `(cos, −sin)`), stopping short
    /// of the first contact.
    pub fn step(&self, from: [f64; 2], yaw: f64, distance: f64) -> StepResult {
        let dir = [core_math::cos(yaw), -core_math::sin(yaw)];
        let moved = match self.first_contact(from, dir, distance) {
            Some(toi) => (toi - CONTACT_GAP).clamp(0.0, distance),
            None => distance,
        };
        let position = [from[0] + dir[0] * moved, from[1] + dir[1] * moved];
        StepResult { position, collided: moved + COLLIDED_EPS < distance }
    }

    /// The smallest distance from `p` to any obstacle's footprint.
    pub fn clearance(&self, p: [f64; 2]) -> f64 {
        self.obstacles.iter().map(|o| o.distance(p)).fold(f64::INFINITY, f64::min)
    }
}
