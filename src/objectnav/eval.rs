//! An agent over every episode of a house test set, with Habitat's metrics.

use rayon::prelude::*;

use super::env::{HouseEnv, IndoorStep};
use super::metrics::{HouseEpisodeResult, HouseSummary};
use super::{IndoorAction, ObjectNavConfig, ObjectNavError, StopRule};
use crate::house::{Category, HouseSet};
use crate::seed::{Draws, SeedTree};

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
    /// The summary over the episodes.
    pub summary: HouseSummary,
    /// Every episode, in test-set order.
    pub episodes: Vec<HouseEpisodeRecord>,
}

/// Who acts in a house.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IndoorAgent {
    /// Uniform over the actions; episode k's draws come from seed-tree node `agent/k`.
    Random,
    /// The shortest-path follower: an oracle that knows the geodesic field (Habitat's
    /// `ShortestPathFollower` in spirit), an upper bound for learned agents.
    Follower,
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

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            IndoorAgent::Random => "random",
            IndoorAgent::Follower => "follower",
        }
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
/// random agent draws from seed-tree node `agent/k`), calling `on_step` after every step.
pub fn play_episode(
    env: &mut HouseEnv,
    agent: IndoorAgent,
    seed: u64,
    k: usize,
    on_step: &mut dyn FnMut(&IndoorStep),
) -> Result<(), ObjectNavError> {
    let rule = env.config().stop;
    let mut rng = SeedTree::new(seed).child("agent").index(k as u64).stream();
    while !env.is_done() {
        let action = match agent {
            IndoorAgent::Random => IndoorAction::from_id(rng.randint(rule.action_count() as u32) as usize, rule)?,
            IndoorAgent::Follower => follower_action(env),
        };
        on_step(&env.step(action)?);
    }
    Ok(())
}

/// `agent` on every episode of `set`, in parallel; results do not depend on the thread count.
pub fn evaluate(
    set: &HouseSet,
    config: &ObjectNavConfig,
    agent: IndoorAgent,
    seed: u64,
    on_episode: &(dyn Fn() + Sync),
) -> Result<HouseEvalReport, ObjectNavError> {
    config.validate()?;
    let episodes: Vec<HouseEpisodeRecord> = (0..set.episodes.len())
        .into_par_iter()
        .map(|k| {
            let episode = set.episodes[k].clone();
            let world = set.houses[episode.house].clone();
            let mut env = HouseEnv::new(world, episode.clone(), *config)?;
            let mut steps = vec![env.start_step()];
            play_episode(&mut env, agent, seed, k, &mut |s| steps.push(*s))?;
            on_episode();
            Ok(HouseEpisodeRecord {
                episode: k,
                house: episode.house,
                category: episode.category,
                result: env.result(),
                episode_hash: env.episode_hash(),
                steps,
            })
        })
        .collect::<Result<_, ObjectNavError>>()?;
    let results: Vec<HouseEpisodeResult> = episodes.iter().map(|e| e.result.clone()).collect();
    Ok(HouseEvalReport {
        testset: set.name.name().to_string(),
        fingerprint: set.fingerprint(),
        agent: agent.name().to_string(),
        seed,
        config: *config,
        summary: HouseSummary::of(&results),
        episodes,
    })
}
