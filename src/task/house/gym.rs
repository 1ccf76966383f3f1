//! Gymnasium's contract over the house task, for the Python package (`vsn/ObjectNav-v0`):
//! `reset(seed, episode)` plays test episode `episode` when given, else the next episode of the
//! stream of fresh houses of that seed (episode e of `reset(seed=N)` is episode e of `vsn record
//! --mazes NAME --seed N`; before any seed, seed 0); `step(action)` takes an action id under the
//! stop rule. `terminated` is True when the episode ends before the step limit (the goal
//! reached, or STOP called), `truncated` when the limit ends it.

use std::sync::Arc;

use super::source::HouseSource;
use crate::env::{EnvError, GymEnvironment, GymOutcome, InfoValue};
use crate::hash::hex;
use crate::house::{Category, GOAL_CATEGORIES, HouseSetName};
use crate::objectnav::{HouseEnv, HouseEpisodeResult, IndoorAction, IndoorStep, ObjectNavConfig};
use crate::render::Image;

/// What a reset or step of a house env gives back besides the observation.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseGymStep {
    /// The step (step 0 after a reset).
    pub step: IndoorStep,
    /// The chained state hash up to this step (the episode hash once it ends).
    pub state_hash: [u8; 32],
    /// The test episode being played (`None`: a stream's episode).
    pub episode: Option<usize>,
    /// The goal category.
    pub category: Category,
    /// The step limit ended the episode.
    pub truncated: bool,
    /// The episode's measures, on the step that ends it.
    pub result: Option<HouseEpisodeResult>,
}

impl GymOutcome for HouseGymStep {
    fn reward(&self) -> f64 {
        self.step.reward
    }

    fn terminated(&self) -> bool {
        self.step.done && !self.truncated
    }

    fn truncated(&self) -> bool {
        self.truncated
    }

    fn steps(&self) -> usize {
        self.step.step
    }

    /// The pose, the geodesic distance to the goal, success, the chained hash and the goal;
    /// Habitat's measures on the step that ends the episode.
    fn info(&self) -> Vec<(&'static str, InfoValue)> {
        let s = &self.step;
        let mut info = vec![
            ("step", InfoValue::Int(s.step as i64)),
            ("x", InfoValue::Real(s.position[0])),
            ("z", InfoValue::Real(s.position[1])),
            ("yaw", InfoValue::Real(s.yaw)),
            ("pitch", InfoValue::Real(s.pitch)),
            ("distance_to_goal", InfoValue::Real(s.dtg)),
            ("collided", InfoValue::Flag(s.collided)),
            ("success", InfoValue::Flag(s.success)),
            ("state_hash", InfoValue::Text(hex(&self.state_hash))),
            ("episode", InfoValue::Int(self.episode.map_or(-1, |e| e as i64))),
            ("category", InfoValue::Text(self.category.name().to_string())),
        ];
        if let Some(r) = &self.result {
            info.extend([
                ("episode_reward", InfoValue::Real(r.reward)),
                ("spl", InfoValue::Real(r.spl)),
                ("spl_oracle", InfoValue::Real(r.spl_oracle)),
                ("soft_spl", InfoValue::Real(r.soft_spl)),
                ("oracle_success", InfoValue::Flag(r.oracle_success)),
                ("path_length", InfoValue::Real(r.path_length)),
                ("geodesic", InfoValue::Real(r.geodesic)),
            ]);
        }
        info
    }
}

/// One house env with Gymnasium's reset and step contract.
pub struct HouseGym {
    name: HouseSetName,
    task: ObjectNavConfig,
    /// The test set (shared by every env of a vector).
    set: Arc<HouseSource>,
    /// The stream resets without an episode draw from, and its next episode's index.
    stream: Option<(HouseSource, usize)>,
    env: Option<HouseEnv>,
    last: Option<HouseGymStep>,
}

impl HouseGym {
    /// An env over the test set `set` (named `name`) under `task`, which must render
    /// observations.
    pub fn new(name: HouseSetName, set: Arc<HouseSource>, task: ObjectNavConfig) -> Result<Self, EnvError> {
        task.validate().map_err(|e| EnvError::BadMaze(e.to_string()))?;
        if task.observation.is_none() {
            return Err(EnvError::BadParameter { name: "observation size", value: 0.0 });
        }
        Ok(HouseGym { name, task, set, stream: None, env: None, last: None })
    }

    /// The task's settings.
    pub fn task(&self) -> &ObjectNavConfig {
        &self.task
    }

    /// Keeps the env's latest step.
    fn record(&mut self, step: IndoorStep, episode: Option<usize>) -> &HouseGymStep {
        let env = self.env.as_ref();
        let (category, state_hash) = env.map_or((Category::Chair, [0; 32]), |e| (e.category(), e.digest()));
        let truncated =
            step.done && !step.success && step.action != Some(IndoorAction::Stop) && step.step >= self.task.max_steps;
        let result = step.done.then(|| env.map(HouseEnv::result)).flatten();
        self.last.insert(HouseGymStep { step, state_hash, episode, category, truncated, result })
    }
}

impl GymEnvironment for HouseGym {
    type Outcome = HouseGymStep;

    fn reset(&mut self, seed: Option<u64>, index: Option<usize>) -> Result<&HouseGymStep, EnvError> {
        let bad = |e: &dyn std::fmt::Display| EnvError::BadMaze(e.to_string());
        if seed.is_some() || self.stream.is_none() {
            self.stream = Some((HouseSource::new(self.name, true, seed.unwrap_or(0)), 0));
        }
        let (world, episode) = match (index, &mut self.stream) {
            (Some(k), _) => {
                if k >= self.set.capacity() {
                    return Err(EnvError::BadMaze(format!(
                        "episode {k} is out of range for test set '{}' (accepted: 0 to {})",
                        self.name.name(),
                        self.set.capacity() - 1
                    )));
                }
                self.set.episode(k).map_err(|e| bad(&e))?
            }
            (None, Some((stream, next))) => {
                *next += 1;
                stream.episode(*next - 1).map_err(|e| bad(&e))?
            }
            (None, None) => return Err(EnvError::NotStarted),
        };
        let env = HouseEnv::new(world, episode, self.task).map_err(|e| bad(&e))?;
        let first = env.start_step();
        self.env = Some(env);
        Ok(self.record(first, index))
    }

    fn step(&mut self, action: i64) -> Result<&HouseGymStep, EnvError> {
        let rule = self.task.stop;
        let action = usize::try_from(action)
            .ok()
            .and_then(|id| IndoorAction::from_id(id, rule).ok())
            .ok_or(EnvError::ActionOutOfRange { value: action, names: rule.action_names() })?;
        let last = self.last.as_ref().ok_or(EnvError::NotStarted)?;
        if last.step.done {
            return Err(EnvError::EpisodeOver { step: last.step.step });
        }
        let episode = last.episode;
        let env = self.env.as_mut().ok_or(EnvError::NotStarted)?;
        let step = env.step(action).map_err(|e| EnvError::BadMaze(e.to_string()))?;
        Ok(self.record(step, episode))
    }

    fn last(&self) -> Option<&HouseGymStep> {
        self.last.as_ref()
    }

    fn observation(&self) -> Option<&Image> {
        self.env.as_ref().and_then(HouseEnv::frame).map(|f| &f.image)
    }

    fn goal(&self) -> Option<usize> {
        let category = self.last.as_ref()?.category;
        GOAL_CATEGORIES.iter().position(|&c| c == category)
    }

    fn test_episodes(&self) -> usize {
        self.set.capacity()
    }

    fn action_names(&self) -> &'static [&'static str] {
        self.task.stop.action_names()
    }

    fn frame_len(&self) -> usize {
        self.task.observation.map_or(0, |[w, h]| w * h * 3)
    }
}
