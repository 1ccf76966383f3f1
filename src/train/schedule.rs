//! The ε schedule of training: ε ← max(ε·decay, floor) per update.

use serde::{Deserialize, Serialize};

/// The ε schedule: start, ×decay after every update, never below the floor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpsilonSchedule {
    /// ε of the first update.
    pub start: f64,
    /// Factor per update (the paper: 0.97).
    pub decay: f64,
    /// Floor (the paper's runs: 0.2).
    pub floor: f64,
}

impl EpsilonSchedule {
    /// ε during update `u` (from 0), as the reference's multiply-if-above-floor loop gives it.
    pub fn at(&self, u: usize) -> f64 {
        let mut eps = self.start;
        for _ in 0..u {
            if eps > self.floor {
                eps *= self.decay;
            }
        }
        eps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_schedule_reaches_its_floor_after_53_updates() {
        // 1.0 → 0.2 by ×0.97 takes 53 updates (the reference's schedule).
        let s = EpsilonSchedule { start: 1.0, decay: 0.97, floor: 0.2 };
        assert!(s.at(52) > 0.2 && s.at(53) < 0.2 && s.at(53) == s.at(80));
    }
}
