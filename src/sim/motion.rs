//! The agent's pose and the reference's motion arithmetic.

use super::CollisionWorld;

/// The agent's pose: position in the floor plane and heading.
///
/// `dir` is in radians, accumulated without wrapping as the reference keeps it; the agent
/// looks along `(cos dir, 0, −sin dir)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentPose {
    /// Position x, metres.
    pub x: f64,
    /// Position z, metres.
    pub z: f64,
    /// Heading, radians (unwrapped).
    pub dir: f64,
}

impl AgentPose {
    /// `turn_agent(degrees)`: `dir += degrees · (π / 180)`.
    pub fn turn(&mut self, degrees: f64) {
        self.dir += degrees * (std::f64::consts::PI / 180.0);
    }

    /// `move_agent(step, 0)`: moves `step` metres along the heading unless the disc of
    /// `radius` at the new position is blocked; a blocked move leaves the pose unchanged.
    /// Returns whether the agent moved.
    pub fn move_forward(&mut self, step: f64, radius: f64, world: &CollisionWorld) -> bool {
        // numpy: pos + dir_vec·step + right_vec·drift, with drift 0 (adding ±0 changes nothing).
        // cos/sin are CORE-MATH's correctly rounded ones: the same bits on every machine, and
        // the same as glibc's (which the reference calls) on every heading tested.
        let x = self.x + core_math::cos(self.dir) * step;
        let z = self.z + -core_math::sin(self.dir) * step;
        if world.blocked(x, z, radius) {
            return false;
        }
        self.x = x;
        self.z = z;
        true
    }
}

/// The Euclidean distance as the reference's `np.linalg.norm` of a 3-vector with y = 0
/// computes it: OpenBLAS's `ddot` accumulates with fused multiply-adds on x86-64 (checked
/// against numpy 2.4 with OpenBLAS 0.3.31, Haswell kernels), i.e. `sqrt(fma(dz, dz, dx·dx))`.
pub fn reference_distance(dx: f64, dz: f64) -> f64 {
    dz.mul_add(dz, dx * dx).sqrt()
}
