//! Agent motion and collision: rapier3d (f64 build, `enhanced-determinism`) holds the static
//! world and answers proximity queries; the decisive blocking test is the reference's own
//! arithmetic, so ties at exactly the agent's radius resolve as they do there.

mod collision;
mod indoor;
mod motion;

pub use collision::CollisionWorld;
pub use indoor::{CONTACT_GAP, IndoorCollision, StepResult};
pub use motion::{AgentPose, reference_distance};
