//! Configuration of a maze task.

use super::{EnvError, RewardKind};
use crate::render::RenderSettings;

/// The maze task's parameters; [`MazeConfig::paper`] gives the paper's main setting.
#[derive(Clone, Debug, PartialEq)]
pub struct MazeConfig {
    /// Rooms per side.
    pub size: usize,
    /// Forward step, metres (paper: 0.7; alternative 0.4).
    pub forward_step: f64,
    /// Turn step, degrees (paper: 45; alternative 22.5).
    pub turn_step: f64,
    /// Steps after which an episode times out.
    pub max_steps: usize,
    /// The reward function.
    pub reward: RewardKind,
    /// Egocentric observations rendered at reset and after every step, if set.
    pub observation: Option<RenderSettings>,
}

/// The step limit of the paper's configs: 300 for S3, 600 for S5, and the reference's
/// `rows · cols · 24` for other sizes.
pub fn default_max_steps(size: usize) -> usize {
    match size {
        3 => 300,
        5 => 600,
        n => n * n * 24,
    }
}

impl MazeConfig {
    /// The paper's main setting for a maze size: 0.7 m / 45°, distance reward.
    pub fn paper(size: usize) -> Self {
        MazeConfig {
            size,
            forward_step: 0.7,
            turn_step: 45.0,
            max_steps: default_max_steps(size),
            reward: RewardKind::Distance,
            observation: None,
        }
    }

    /// Checks that steps and limits are usable.
    pub fn validate(&self) -> Result<(), EnvError> {
        for (name, value) in [("forward step", self.forward_step), ("turn step", self.turn_step)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnvError::BadParameter { name, value });
            }
        }
        if let Some(r) = &self.observation
            && (r.width == 0 || r.height == 0 || r.supersample == 0)
        {
            return Err(EnvError::BadParameter { name: "observation size", value: 0.0 });
        }
        crate::limits::max_steps("max_steps", i64::try_from(self.max_steps).unwrap_or(i64::MAX))?;
        Ok(())
    }

    /// The success distance: box radius + agent radius + 1.1 × forward step (miniworld's `near`).
    pub fn success_distance(&self, box_radius: f64, agent_radius: f64) -> f64 {
        box_radius + agent_radius + 1.1 * self.forward_step
    }
}
