//! Evaluation: an agent on every maze of a test set, one episode each, in parallel, with
//! results in maze order whatever the thread count.

mod lockstep;

pub use lockstep::{Lockstep, PolicyAnswer};
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

use crate::agent::{AgentError, AgentKind, Choice};
pub use crate::env::StepChain;
use crate::env::{EnvError, EpisodeResult, MazeConfig, MazeEnv, StepOutcome, Summary};
use crate::seed::SeedTree;
use crate::world::{TestSet, TestSetName};

/// Errors of an evaluation.
#[derive(Debug, Error)]
pub enum EvalError {
    /// The environment refused its configuration.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The agent could not act.
    #[error(transparent)]
    Agent(#[from] AgentError),
    /// An external policy's play that cannot be evaluated as it stands.
    #[error("{0}")]
    External(String),
}

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalSpec {
    /// The test set.
    pub testset: TestSetName,
    /// The task configuration (its size must match the test set's).
    pub config: MazeConfig,
    /// The agent.
    pub agent: AgentKind,
    /// The run's root seed (the agent's streams derive from it).
    pub seed: u64,
    /// The test mazes to evaluate, when this is one shard of an evaluation (`None`: every
    /// maze). Per-episode results equal the whole evaluation's.
    pub mazes: Option<std::ops::Range<usize>>,
}

/// One evaluated episode.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRecord {
    /// Index of the test maze.
    pub maze: usize,
    /// Results and metrics.
    #[serde(flatten)]
    pub result: EpisodeResult,
    /// SHA-256 chained over every step's canonical encoding.
    pub episode_hash: String,
}

/// The evaluation's results.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Test-set name.
    pub testset: String,
    /// Test-set fingerprint.
    pub fingerprint: String,
    /// Agent name.
    pub agent: String,
    /// Root seed.
    pub seed: u64,
    /// Per-episode results, in maze order.
    pub episodes: Vec<EpisodeRecord>,
    /// Summary over the episodes.
    pub summary: Summary,
}

impl EvalReport {
    /// The paper's table row as `vsn eval --json` prints it: the run's identity, the task and
    /// every metric's mean ± std.
    pub fn table_row(&self, config: &MazeConfig) -> serde_json::Value {
        let s = &self.summary;
        serde_json::json!({
            "testset": self.testset,
            "fingerprint": self.fingerprint,
            "agent": self.agent,
            "seed": self.seed,
            "reward_kind": config.reward.name(),
            "forward_step": config.forward_step,
            "turn_step": config.turn_step,
            "max_steps": config.max_steps,
            "episodes": s.episodes,
            "success": s.success,
            "spe": s.spe,
            "reward": s.reward,
            "spl": s.spl,
            "dtg": s.dtg,
        })
    }
}

/// Runs the evaluation; `on_episode` is called (from any thread) as each episode finishes.
pub fn evaluate(spec: &EvalSpec, on_episode: &(dyn Fn() + Sync)) -> Result<EvalReport, EvalError> {
    spec.config.validate()?;
    let testset = TestSet::generate(spec.testset);
    let seeds = SeedTree::new(spec.seed).child("agent");
    let mazes = spec.mazes.clone().unwrap_or(0..testset.mazes.len());
    let first = mazes.start;
    let results: Vec<(EpisodeResult, String)> = mazes
        .into_par_iter()
        .map(|i| {
            let env = MazeEnv::new(spec.config.clone(), spec.testset.stream(i))?;
            let out = run_episode(env, &spec.agent, &seeds.index(i as u64), i)?;
            on_episode();
            Ok(out)
        })
        .collect::<Result<_, EvalError>>()?;
    let summary = Summary::of(&results.iter().map(|(r, _)| r.clone()).collect::<Vec<_>>());
    let episodes = results
        .into_iter()
        .enumerate()
        .map(|(k, (result, episode_hash))| EpisodeRecord { maze: first + k, result, episode_hash })
        .collect();
    Ok(EvalReport {
        testset: spec.testset.name(),
        fingerprint: testset.fingerprint(),
        agent: spec.agent.name(),
        seed: spec.seed,
        episodes,
        summary,
    })
}

/// Plays episode `episode` to its end; returns its results and chained hash.
pub fn run_episode(
    env: MazeEnv,
    agent: &AgentKind,
    seeds: &SeedTree,
    episode: usize,
) -> Result<(EpisodeResult, String), AgentError> {
    let (result, chain) = play_episode(env, agent, seeds, episode, &mut |_, _, _, _| {})?;
    Ok((result, chain.hex()))
}

/// What [`play_episode`] calls with every step: the step, the agent's choice that led to it,
/// the env and the chained hash.
pub type OnStep<'a> = dyn FnMut(&StepOutcome, Option<&Choice>, &MazeEnv, &StepChain) + 'a;

/// Plays episode `episode` to its end, calling `on_step` with every step (step 0 first), the
/// agent's choice that led to it (none at step 0), the env (for its observation) and the chained
/// hash up to that step. Evaluation, recording and replay all use this.
pub fn play_episode(
    mut env: MazeEnv,
    agent: &AgentKind,
    seeds: &SeedTree,
    episode: usize,
    on_step: &mut OnStep,
) -> Result<(EpisodeResult, StepChain), AgentError> {
    let mut agent = agent.build(seeds, episode);
    let mut last = env.reset();
    agent.reset(&last, env.observation())?;
    let mut chain = StepChain::default();
    chain.push(&last);
    on_step(&last, None, &env, &chain);
    while !last.done {
        let choice = agent.act(&last, env.observation())?;
        match env.step(choice.action) {
            Some(outcome) => last = outcome,
            None => break,
        }
        chain.push(&last);
        on_step(&last, Some(&choice), &env, &chain);
    }
    let result = env.episode_result().unwrap_or_default();
    Ok((result, chain))
}
