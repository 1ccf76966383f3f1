//! An agent over every episode of a house test set, with Habitat's metrics.

use std::sync::Arc;

use rayon::prelude::*;

use super::env::{HouseEnv, IndoorStep};
use super::metrics::{HouseEpisodeResult, HouseSummary};
use super::{IndoorAction, ObjectNavConfig, ObjectNavError, StopRule};
use crate::house::{Category, Episode, HouseSet, HouseWorld};
use crate::seed::{Draws, SeedTree};
#[cfg(feature = "train")]
use crate::{
    agent::{Selection, TrainedPolicy},
    house::GOAL_CATEGORIES,
};

/// One evaluated episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HouseEpisodeRecord {
    /// The episode's index in the test set.
    pub episode: usize,
    /// Its house.
    pub house: usize,
    /// Its goal category.
    pub category: Category,
    /// Its measures.
    pub result: HouseEpisodeResult,
    /// The chained hash of its steps.
    pub episode_hash: String,
    /// Every step, step 0 (the reset) first.
    #[serde(skip)]
    pub steps: Vec<IndoorStep>,
}

/// An evaluation's results.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HouseEvalReport {
    /// The test set's name.
    pub testset: String,
    /// Its fingerprint.
    pub fingerprint: String,
    /// The agent's name.
    pub agent: String,
    /// The run's root seed.
    pub seed: u64,
    /// The task's settings.
    pub config: ObjectNavConfig,
    /// The trained policy that acted, when the agent is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyOrigin>,
    /// The summary over the episodes.
    pub summary: HouseSummary,
    /// Every episode, in test-set order.
    pub episodes: Vec<HouseEpisodeRecord>,
}

/// Where a trained policy that acted comes from, so a recorded run can load it again.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PolicyOrigin {
    /// Its checkpoint file.
    pub checkpoint: String,
    /// SHA-256 of its parameters.
    pub params_sha256: String,
    /// The action selection it acted by.
    pub selection: String,
}

/// Who acts in a house.
#[derive(Clone)]
pub enum IndoorAgent {
    /// Uniform over the actions; episode k's draws come from seed-tree node `agent/k`.
    Random,
    /// The shortest-path follower: an oracle that knows the geodesic field (Habitat's
    /// `ShortestPathFollower` in spirit), an upper bound for learned agents.
    Follower,
    /// A policy trained on houses (`vsn train` with `[house]`), acting by a selection; episode
    /// k's draws come from seed-tree node `agent/k`. Its input is the last `n_stack`
    /// observations' features, each followed by the goal category's one-hot, as in training.
    #[cfg(feature = "train")]
    Policy(Arc<TrainedPolicy>, Selection),
}

impl std::fmt::Debug for IndoorAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl IndoorAgent {
    /// Parses `random` or `follower`.
    pub fn parse(name: &str) -> Result<Self, ObjectNavError> {
        match name {
            "random" => Ok(IndoorAgent::Random),
            "follower" => Ok(IndoorAgent::Follower),
            _ => Err(ObjectNavError::UnknownAgent(name.to_string())),
        }
    }

    /// Where the policy comes from, when the agent is a trained one.
    pub fn origin(&self) -> Option<PolicyOrigin> {
        match self {
            #[cfg(feature = "train")]
            IndoorAgent::Policy(policy, selection) => Some(PolicyOrigin {
                checkpoint: policy.checkpoint.display().to_string(),
                params_sha256: policy.params_sha256.clone(),
                selection: selection.name(),
            }),
            _ => None,
        }
    }

    /// The name: `random`, `follower`, or `policy CHECKPOINT (SELECTION)`.
    pub fn name(&self) -> String {
        match self {
            IndoorAgent::Random => "random".to_string(),
            IndoorAgent::Follower => "follower".to_string(),
            #[cfg(feature = "train")]
            IndoorAgent::Policy(policy, selection) => {
                format!("policy {} ({})", policy.checkpoint.display(), selection.name())
            }
        }
    }
}

/// A house policy's inputs over an episode: the last `n_stack` observations' features, each
/// followed by the goal's one-hot (copies of the first at reset).
#[cfg(feature = "train")]
struct PolicyInputs<'a> {
    policy: &'a TrainedPolicy,
    goal: [f32; GOAL_CATEGORIES.len()],
    stack: std::collections::VecDeque<Vec<f32>>,
}

#[cfg(feature = "train")]
impl<'a> PolicyInputs<'a> {
    /// The inputs after `env`'s reset.
    fn new(policy: &'a TrainedPolicy, env: &HouseEnv) -> Result<Self, ObjectNavError> {
        let mut inputs = PolicyInputs { policy, goal: env.category().one_hot(), stack: Default::default() };
        let first = inputs.features(env)?;
        inputs.stack = std::iter::repeat_n(first, policy.n_stack()).collect();
        Ok(inputs)
    }

    /// The features of `env`'s observation, then the goal's one-hot.
    fn features(&self, env: &HouseEnv) -> Result<Vec<f32>, ObjectNavError> {
        let frame = env.frame().ok_or_else(|| ObjectNavError::Policy("the env renders no observations".into()))?;
        let mut f =
            self.policy.features().encode_all(&[&frame.image]).map_err(|e| ObjectNavError::Policy(e.to_string()))?;
        let mut out = f.pop().ok_or_else(|| ObjectNavError::Policy("the features gave no values".into()))?;
        out.extend(self.goal);
        Ok(out)
    }

    /// Adds `env`'s new observation.
    fn push(&mut self, env: &HouseEnv) -> Result<(), ObjectNavError> {
        let next = self.features(env)?;
        self.stack.pop_front();
        self.stack.push_back(next);
        Ok(())
    }
}

/// The follower's action: STOP once within the success distance (the STOP-action rule), else
/// of the 12 headings a whole number of turns away, the one whose forward step leaves the
/// least distance: forward when it is the current one, else a turn towards it (ties: fewer
/// turns, then left).
pub fn follower_action(env: &HouseEnv) -> IndoorAction {
    let config = env.config();
    let (yaw, dtg) = env.heading_and_distance();
    if config.stop == StopRule::Action && dtg < config.success_distance {
        return IndoorAction::Stop;
    }
    let turns = (360.0 / config.turn_deg).round() as i64;
    let mut best = (f64::INFINITY, 0i64);
    for k in 0..turns {
        // Relative turn in (−half, half], as left (+) or right (−) turns.
        let rel = if k <= turns / 2 { k } else { k - turns };
        let d = env.look_ahead(yaw + rel as f64 * config.turn_deg.to_radians());
        let better =
            d < best.0 || (d == best.0 && (rel.abs() < best.1.abs() || (rel.abs() == best.1.abs() && rel > best.1)));
        if better {
            best = (d, rel);
        }
    }
    match best.1 {
        0 => IndoorAction::MoveForward,
        r if r > 0 => IndoorAction::TurnLeft,
        _ => IndoorAction::TurnRight,
    }
}

/// Plays `env`'s episode to its end with `agent` (episode `k` of a run with root `seed`: the
/// random agent draws from seed-tree node `agent/k`), calling `on_step` after every step with
/// the step and the env after it.
pub fn play_episode(
    env: &mut HouseEnv,
    agent: &IndoorAgent,
    seed: u64,
    k: usize,
    on_step: &mut dyn FnMut(&IndoorStep, &HouseEnv),
) -> Result<(), ObjectNavError> {
    let rule = env.config().stop;
    let mut rng = SeedTree::new(seed).child("agent").index(k as u64).stream();
    #[cfg(feature = "train")]
    let mut inputs = match agent {
        IndoorAgent::Policy(policy, _) => Some(PolicyInputs::new(policy, env)?),
        _ => None,
    };
    while !env.is_done() {
        let action = match agent {
            IndoorAgent::Random => IndoorAction::from_id(rng.randint(rule.action_count() as u32) as usize, rule)?,
            IndoorAgent::Follower => follower_action(env),
            #[cfg(feature = "train")]
            IndoorAgent::Policy(policy, selection) => {
                let stack =
                    inputs.as_ref().map(|i| &i.stack).ok_or_else(|| ObjectNavError::Policy("no inputs".into()))?;
                let (probs, _) = policy.decide(stack).map_err(|e| ObjectNavError::Policy(e.to_string()))?;
                IndoorAction::from_id(selection.pick(&probs, &mut rng).0, rule)?
            }
        };
        let step = env.step(action)?;
        on_step(&step, env);
        #[cfg(feature = "train")]
        if let Some(inputs) = inputs.as_mut().filter(|_| !env.is_done()) {
            inputs.push(env)?;
        }
    }
    Ok(())
}

/// `agent` on every episode of `set`, in parallel; results do not depend on the thread count.
pub fn evaluate(
    set: &HouseSet,
    config: &ObjectNavConfig,
    agent: &IndoorAgent,
    seed: u64,
    on_episode: &(dyn Fn() + Sync),
) -> Result<HouseEvalReport, ObjectNavError> {
    config.validate()?;
    #[cfg(feature = "train")]
    if let IndoorAgent::Policy(policy, _) = agent {
        check_policy_task(policy, config)?;
    }
    let episodes: Vec<HouseEpisodeRecord> = (0..set.episodes.len())
        .into_par_iter()
        .map(|k| {
            let e = set.episodes[k].clone();
            let record = evaluate_episode((set.houses[e.house].clone(), e), config, agent, seed, k, &mut |_| {})?;
            on_episode();
            Ok(record)
        })
        .collect::<Result<_, ObjectNavError>>()?;
    let results: Vec<HouseEpisodeResult> = episodes.iter().map(|e| e.result.clone()).collect();
    Ok(HouseEvalReport {
        testset: set.name.name().to_string(),
        fingerprint: set.fingerprint(),
        agent: agent.name(),
        policy: agent.origin(),
        seed,
        config: *config,
        summary: HouseSummary::of(&results),
        episodes,
    })
}

/// Episode `k` of a run (`episode` in `world`) played by `agent` from root seed `seed` (as
/// [`evaluate`] plays a test set's), calling `on_frame` with the env after the reset and after
/// every step.
pub fn evaluate_episode(
    (world, episode): (Arc<HouseWorld>, Episode),
    config: &ObjectNavConfig,
    agent: &IndoorAgent,
    seed: u64,
    k: usize,
    on_frame: &mut dyn FnMut(&HouseEnv),
) -> Result<HouseEpisodeRecord, ObjectNavError> {
    let mut env = HouseEnv::new(world, episode.clone(), *config)?;
    let mut steps = vec![env.start_step()];
    on_frame(&env);
    play_episode(&mut env, agent, seed, k, &mut |s, env| {
        steps.push(*s);
        on_frame(env);
    })?;
    Ok(HouseEpisodeRecord {
        episode: k,
        house: episode.house,
        category: episode.category,
        result: env.result(),
        episode_hash: env.episode_hash(),
        steps,
    })
}

/// Checks that a house policy fits the task it is evaluated on: the stop rule it was trained
/// under (its action count) and observations of the size it was trained on.
#[cfg(feature = "train")]
pub fn check_policy_task(policy: &TrainedPolicy, config: &ObjectNavConfig) -> Result<(), ObjectNavError> {
    let trained = policy.house_stop_rule().unwrap_or(StopRule::Oracle);
    if trained != config.stop {
        return Err(ObjectNavError::Policy(format!(
            "the policy was trained under the {} stop rule ({} actions), the evaluation asks for {} (accepted: --stop {})",
            trained.name(),
            trained.action_count(),
            config.stop.name(),
            trained.name()
        )));
    }
    let [w, h] = policy.observe();
    if config.observation != Some([w, h]) {
        return Err(ObjectNavError::Policy(format!(
            "the policy was trained on {w}x{h} observations, the evaluation renders {} (accepted: --observe {w}x{h}, the default with --checkpoint)",
            config.observation.map_or("none".to_string(), |[a, b]| format!("{a}x{b}"))
        )));
    }
    Ok(())
}
