//! A vectorised runner: many environments stepped together on a rayon pool, with results
//! that do not depend on the number of threads (each env is independent; outputs are kept in
//! env order).

use rayon::prelude::*;

use super::{Action, EpisodeResult, MazeEnv, StepOutcome};
use crate::render::Image;

/// Smallest run of envs a worker steps at once.
const ENVS_PER_TASK: usize = 16;

/// Many environments stepped in lockstep; a finished episode is reset automatically.
pub struct VecEnv {
    envs: Vec<MazeEnv>,
}

/// One env's answer to a vectorised step.
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep {
    /// The step's outcome (the final step when the episode ended).
    pub outcome: StepOutcome,
    /// The finished episode's results, when it ended on this step.
    pub finished: Option<EpisodeResult>,
    /// Step 0 of the next episode, when the env was reset after finishing.
    pub reset: Option<StepOutcome>,
    /// The observation after the step (when observations are on).
    pub observation: Option<Image>,
    /// The first observation of the next episode, when the env was reset.
    pub reset_observation: Option<Image>,
}

impl VecEnv {
    /// Wraps and resets the environments; returns the runner and every env's step 0.
    pub fn new(envs: Vec<MazeEnv>) -> (Self, Vec<StepOutcome>) {
        let mut runner = VecEnv { envs };
        let first = runner.reset();
        (runner, first)
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are no environments.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Env `i`'s frames taken from its recent-frame cache and frames rendered (see
    /// [`MazeEnv::frame_counts`]); (0, 0) past the last env.
    pub fn frame_counts(&self, i: usize) -> (u64, u64) {
        self.envs.get(i).map_or((0, 0), MazeEnv::frame_counts)
    }

    /// The current observation of env `i` (when observations are on).
    pub fn observation(&self, i: usize) -> Option<&Image> {
        self.envs.get(i).and_then(MazeEnv::observation)
    }

    /// Resets every environment; returns their step 0, in env order.
    pub fn reset(&mut self) -> Vec<StepOutcome> {
        self.envs.par_iter_mut().map(MazeEnv::reset).collect()
    }

    /// Steps env `i` with `actions[i]`, in parallel, and returns the steps in env order.
    /// Every env always has an episode running (finished ones are reset), so there is one
    /// entry per action; extra actions are ignored and envs without one are not stepped.
    pub fn step(&mut self, actions: &[Action]) -> Vec<VecStep> {
        self.envs
            .par_iter_mut()
            .zip(actions.par_iter())
            // A step is ~0.5 µs: hand each worker runs of envs, not single ones.
            .with_min_len(ENVS_PER_TASK)
            .filter_map(|(env, &action)| {
                let outcome = env.step(action)?;
                let observation = env.observation().cloned();
                let (finished, reset, reset_observation) = if outcome.done {
                    (env.episode_result(), Some(env.reset()), env.observation().cloned())
                } else {
                    (None, None, None)
                };
                Some(VecStep { outcome, finished, reset, observation, reset_observation })
            })
            .collect()
    }
}
