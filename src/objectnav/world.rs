//! What the indoor task needs of a world, whichever made it: a generated house or an imported
//! scene.

use crate::house::{AGENT_RADIUS, CAMERA_HEIGHT, Category, GoalSet, HouseWorld, NavGrid};
use crate::render::IndoorRenderer;
use crate::sim::{IndoorCollision, StepResult};

/// How forward steps meet obstacles.
pub trait Collider: Send + Sync {
    /// Steps `distance` metres from `from` along `yaw`, without sliding.
    fn step(&self, from: [f64; 2], yaw: f64, distance: f64) -> StepResult;
}

impl Collider for IndoorCollision {
    fn step(&self, from: [f64; 2], yaw: f64, distance: f64) -> StepResult {
        IndoorCollision::step(self, from, yaw, distance)
    }
}

/// A world the ObjectNav task runs in.
pub trait IndoorWorld: Send + Sync {
    /// Its free space.
    fn grid(&self) -> &NavGrid;
    /// The goals of a category, if it has any.
    fn goal(&self, category: Category) -> Option<&GoalSet>;
    /// Its renderer.
    fn renderer(&self) -> IndoorRenderer;
    /// The camera's height at a point (the floor there plus 0.88 m).
    fn eye_height(&self, p: [f64; 2]) -> f64;
    /// Its collision rule.
    fn collider(&self) -> Box<dyn Collider>;
}

impl IndoorWorld for HouseWorld {
    fn grid(&self) -> &NavGrid {
        &self.grid
    }

    fn goal(&self, category: Category) -> Option<&GoalSet> {
        HouseWorld::goal(self, category)
    }

    fn renderer(&self) -> IndoorRenderer {
        IndoorRenderer::new(&self.house)
    }

    fn eye_height(&self, _: [f64; 2]) -> f64 {
        CAMERA_HEIGHT
    }

    fn collider(&self) -> Box<dyn Collider> {
        Box::new(IndoorCollision::new(&self.house, AGENT_RADIUS))
    }
}

/// Habitat's navmesh rule on the grid, for scenes known only by their triangles: a step stops
/// at the last point of its segment, sampled every centimetre and then bisected to 0.1 mm,
/// whose cell is in the main component of the free space.
#[derive(Clone, Debug)]
pub struct GridCollider {
    grid: std::sync::Arc<NavGrid>,
}

impl GridCollider {
    /// The rule over `grid`.
    pub fn new(grid: std::sync::Arc<NavGrid>) -> Self {
        GridCollider { grid }
    }

    fn walkable(&self, p: [f64; 2]) -> bool {
        self.grid.cell_of(p).is_some_and(|c| self.grid.is_main(c))
    }
}

impl Collider for GridCollider {
    fn step(&self, from: [f64; 2], yaw: f64, distance: f64) -> StepResult {
        let dir = [core_math::cos(yaw), -core_math::sin(yaw)];
        let at = |t: f64| [from[0] + dir[0] * t, from[1] + dir[1] * t];
        let samples = (distance / 0.01).ceil().max(1.0) as usize;
        let mut good = 0.0;
        for k in 1..=samples {
            let t = distance * k as f64 / samples as f64;
            if !self.walkable(at(t)) {
                let mut bad = t;
                while bad - good > 1e-4 {
                    let mid = (good + bad) / 2.0;
                    if self.walkable(at(mid)) {
                        good = mid;
                    } else {
                        bad = mid;
                    }
                }
                return StepResult { position: at(good), collided: true };
            }
            good = t;
        }
        StepResult { position: at(distance), collided: false }
    }
}
