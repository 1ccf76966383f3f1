//! Reward functions, by name.

use super::EnvError;

/// Which reward the environment pays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RewardKind {
    /// The reference code's dense reward: −0.01 slack + decrease of the straight-line distance
    /// to the box, plus `1 − 0.2·t/T` on success.
    Distance,
    /// The paper text's reward: the same with the geodesic distance around the walls.
    Geodesic,
    /// Sparse: `1 − 0.2·t/T` on success only.
    Navigation,
}

impl RewardKind {
    /// Every reward, in listing order.
    pub const ALL: [RewardKind; 3] = [RewardKind::Distance, RewardKind::Geodesic, RewardKind::Navigation];

    /// The reward's name.
    pub fn name(self) -> &'static str {
        match self {
            RewardKind::Distance => "distance",
            RewardKind::Geodesic => "geodesic",
            RewardKind::Navigation => "navigation",
        }
    }

    /// Parses a reward name.
    pub fn parse(name: &str) -> Result<Self, EnvError> {
        RewardKind::ALL.into_iter().find(|r| r.name() == name).ok_or_else(|| EnvError::UnknownReward(name.to_string()))
    }

    /// One step's reward, in the reference's order of additions: `(0 + −0.01) + (d_prev −
    /// d_cur)`, then `+ (1 − 0.2·(t / T))` when the agent is near the box.
    pub fn step_reward(self, prev_measure: f64, measure: f64, near: bool, step: usize, max_steps: usize) -> f64 {
        let terminal = 1.0 - 0.2 * (step as f64 / max_steps as f64);
        match self {
            RewardKind::Navigation => {
                if near {
                    terminal
                } else {
                    0.0
                }
            }
            RewardKind::Distance | RewardKind::Geodesic => {
                let mut reward = -0.01 + (prev_measure - measure);
                if near {
                    reward += terminal;
                }
                reward
            }
        }
    }
}
