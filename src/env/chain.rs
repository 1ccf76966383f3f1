//! The chained state hash of an episode (DESIGN.md, determinism contract item 3).

use super::StepOutcome;
use crate::hash::{CanonicalHasher, hex};

/// The chained state hash of an episode: each step hashes the previous digest with the step's
/// index, action, pose bits, reward bits, flags and observation hash (empty when off).
#[derive(Clone, Default)]
pub struct StepChain([u8; 32]);

impl StepChain {
    /// Chains one step.
    pub fn push(&mut self, s: &StepOutcome) {
        let mut h = CanonicalHasher::new("vsn-step-v1");
        h.bytes(&self.0)
            .u64(s.step as u64)
            .u64(s.action.map_or(u64::MAX, |a| u64::from(a.id())))
            .f64(s.pose.x)
            .f64(s.pose.z)
            .f64(s.pose.dir)
            .f64(s.reward)
            .bool(s.done)
            .bool(s.success)
            .bool(s.reached)
            .bytes(s.observation_hash.as_ref().map_or(&[][..], |h| &h[..]));
        self.0 = h.finish();
    }

    /// The current digest.
    pub fn digest(&self) -> [u8; 32] {
        self.0
    }

    /// The current digest as hex.
    pub fn hex(&self) -> String {
        hex(&self.0)
    }
}
