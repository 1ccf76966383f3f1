//! The static collision world of a scene.

use rapier3d_f64::parry::shape::Ball;
use rapier3d_f64::prelude::{ColliderBuilder, PhysicsWorld, Pose, QueryFilter, RigidBodyBuilder, Vector};

use super::motion::reference_distance;
use crate::world::{Scene, WallSegment};

/// Marks the goal box's collider; walls carry their index in [`Scene::walls`].
const BOX_USER_DATA: u128 = u128::MAX;
/// Growth of the query ball, so rapier's candidates include every reference-level hit.
const CANDIDATE_MARGIN: f64 = 1e-6;

/// Walls as rapier segment colliders and the goal box as a ball collider, all on the floor
/// plane (y = 0, which the reference's tests ignore).
pub struct CollisionWorld {
    world: PhysicsWorld,
    walls: Vec<WallSegment>,
    goal: [f64; 2],
    goal_radius: f64,
}

impl CollisionWorld {
    /// Builds the collision world of a scene.
    pub fn new(scene: &Scene) -> Self {
        let mut world = PhysicsWorld::new();
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        for (i, w) in scene.walls.iter().enumerate() {
            let collider = ColliderBuilder::segment(Vector::new(w.a[0], 0.0, w.a[1]), Vector::new(w.b[0], 0.0, w.b[1]))
                .user_data(i as u128);
            world.insert_collider(collider, Some(ground));
        }
        let goal = scene.goal;
        world.insert_collider(
            ColliderBuilder::ball(goal.radius).translation(Vector::new(goal.x, 0.0, goal.z)).user_data(BOX_USER_DATA),
            Some(ground),
        );
        // One step with nothing dynamic in it builds the broad phase the queries use.
        world.step();
        CollisionWorld { world, walls: scene.walls.clone(), goal: [goal.x, goal.z], goal_radius: goal.radius }
    }

    /// miniworld's `intersect(agent, pos, radius)`: whether a disc of `radius` at `(x, z)`
    /// would overlap a wall (closest point strictly nearer than the radius) or the box
    /// (centres strictly nearer than the two radii).
    pub fn blocked(&self, x: f64, z: f64, radius: f64) -> bool {
        let probe = Ball::new(radius + CANDIDATE_MARGIN);
        self.world.intersect_shape(Pose::translation(x, 0.0, z), &probe, QueryFilter::default()).any(|(_, collider)| {
            match collider.user_data {
                BOX_USER_DATA => reference_distance(self.goal[0] - x, self.goal[1] - z) < radius + self.goal_radius,
                i => self.walls.get(i as usize).is_some_and(|w| circle_hits_segment(x, z, radius, w)),
            }
        })
    }
}

/// miniworld's `intersect_circle_segs` for one segment, with numpy's arithmetic order:
/// the projection of the point onto `a→b` clamped to the segment, then a strict `<`.
fn circle_hits_segment(px: f64, pz: f64, radius: f64, w: &WallSegment) -> bool {
    let (abx, abz) = (w.b[0] - w.a[0], w.b[1] - w.a[1]);
    let (apx, apz) = (px - w.a[0], pz - w.a[1]);
    let t = ((apx * abx + apz * abz) / (abx * abx + abz * abz)).clamp(0.0, 1.0);
    let (dx, dz) = (w.a[0] + t * abx - px, w.a[1] + t * abz - pz);
    (dx * dx + dz * dz).sqrt() < radius
}
