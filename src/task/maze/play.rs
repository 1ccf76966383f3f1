//! Playing a maze episode: the one episode loop that evaluation, recording and replay share
//! ([`play_episode`]), and a run configuration resolved once to play its episodes
//! ([`Simulation`]): its maze source, task and agent (a policy loaded and checked), and the
//! rows an episode is stored as.

use std::path::Path;

use super::RunConfig;
use super::rows::{EpisodeRow, StepRow};
use crate::agent::{AgentError, AgentKind, BUILTIN_NAME, Choice, EmbeddingCache, Encoder, EncoderOptions, View};
use crate::env::{Action, EpisodeResult, MazeConfig, MazeEnv, StepChain, StepOutcome};
use crate::hash::hex;
use crate::render::EpisodePngs;
use crate::seed::SeedTree;
use crate::sim::reference_distance;
use crate::task::{EXTERNAL_AGENT, RecordError, RunSettings, agent_node, policy_step};
use crate::world::{MazeSource, TestSet};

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
    let mut agent = agent.build(seeds, episode, Action::ALL.len());
    let mut last = env.reset();
    agent.reset(&View { step: 0, observation: env.observation(), goal: None })?;
    let mut chain = StepChain::default();
    chain.push(&last);
    on_step(&last, None, &env, &chain);
    while !last.done {
        let choice = agent
            .act(&View { step: last.step, observation: env.observation(), goal: None })
            .map_err(|e| e.at(episode, last.step))?;
        if let Some(probs) = &choice.probs {
            probs.check().map_err(|message| AgentError::BadAnswer { episode, step: last.step, message })?;
        }
        let action =
            u8::try_from(choice.action).ok().and_then(Action::from_id).ok_or_else(|| AgentError::BadAnswer {
                episode,
                step: last.step,
                message: format!("action {} is out of range (accepted: 0, 1, 2)", choice.action),
            })?;
        match env.step(action) {
            Some(outcome) => last = outcome,
            None => break,
        }
        chain.push(&last);
        on_step(&last, Some(&choice), &env, &chain);
    }
    let result = env.episode_result().unwrap_or_default();
    Ok((result, chain))
}

/// A maze run configuration resolved once (its maze source, task and agent, a policy loaded
/// and checked), to simulate its episodes: the code path both recording and replay use.
pub struct Simulation {
    config: RunConfig,
    source: MazeSource,
    maze: MazeConfig,
    agent: Option<AgentKind>,
}

impl Simulation {
    /// Resolves `config` with `agent`, or the agent it names (none for an external agent's run
    /// without its choices: such a run's episodes cannot be played).
    pub fn new(config: &RunConfig, agent: Option<AgentKind>) -> Result<Self, RecordError> {
        let bad = |e: &dyn std::fmt::Display| RecordError::Config(e.to_string());
        let source = config.maze_source()?;
        if config.episodes == 0 || config.episodes > source.capacity() {
            return Err(RecordError::Config(format!(
                "{} episodes asked (accepted: 1 to {}{})",
                config.episodes,
                source.capacity(),
                if config.maze_stream { ", the most a maze stream hands out" } else { ", the test set's mazes" }
            )));
        }
        let maze = config.maze_config()?;
        if config.encoder.is_some() && config.observe.is_none() {
            return Err(RecordError::Config("storing embeddings needs observations (--observe WxH)".to_string()));
        }
        if config.images && config.observe.is_none() {
            return Err(RecordError::Config("storing images needs observations (--observe WxH)".to_string()));
        }
        match (&config.policy, &config.external) {
            (None, None) if agent.is_none() => drop(AgentKind::parse(&config.agent).map_err(|e| bad(&e))?),
            (Some(_), None) if config.agent != "policy" => {
                return Err(bad(&format!("agent '{}' with a policy (accepted: agent 'policy')", config.agent)));
            }
            (None, Some(_)) if config.agent != EXTERNAL_AGENT => {
                return Err(bad(&format!(
                    "agent '{}' with an external agent's name (accepted: agent '{EXTERNAL_AGENT}')",
                    config.agent
                )));
            }
            (Some(_), Some(_)) => return Err(bad(&"both a trained policy and an external agent (accepted: one)")),
            _ => {}
        }
        let external = matches!(agent, Some(AgentKind::External(_)));
        if agent.is_some() && external != config.external.is_some() {
            return Err(bad(&format!(
                "the agent given is {}, the configuration names agent '{}'",
                if external { "an external agent" } else { "vsn's own" },
                config.agent
            )));
        }
        let agent = match agent {
            Some(agent) => Some(agent),
            None => resolve_agent(config)?,
        };
        if let Some(name) = config.encoder.as_deref() {
            open_encoder(name)?; // checks the model against the encoder contract
        }
        Ok(Simulation { config: config.clone(), source, maze, agent })
    }

    /// The run's maze source.
    pub fn source(&self) -> MazeSource {
        self.source
    }

    /// Makes `agent` the one that acts.
    pub fn set_agent(&mut self, agent: AgentKind) {
        self.agent = Some(agent);
    }

    /// Episode `index`, reset, for an agent outside vsn to step.
    pub fn env(&self, index: usize) -> Result<MazeEpisode, RecordError> {
        let mut env = MazeEnv::new(self.maze.clone(), self.source.stream(index))
            .map_err(|e| RecordError::Config(e.to_string()))?;
        let last = env.reset();
        let mut chain = StepChain::default();
        chain.push(&last);
        Ok(MazeEpisode { env, chain, last })
    }

    /// Plays episode `index`: its step rows (global indices from 0) and its episode row.
    pub fn episode(&self, index: usize) -> Result<(Vec<StepRow>, EpisodeRow), RecordError> {
        let config = &self.config;
        let agent = self.agent.as_ref().ok_or_else(|| {
            let who = config.external.as_ref().map_or(String::new(), |e| format!(" {} {}", e.name, e.version));
            RecordError::Config(format!(
                "the run's actions came from the external agent{who}, which vsn cannot re-run; only its recorded episodes replay"
            ))
        })?;
        let seeds = agent_node(config.seed, index);
        let env = MazeEnv::new(self.maze.clone(), self.source.stream(index))
            .map_err(|e| RecordError::Config(e.to_string()))?;
        let layout_hash = TestSet::maze_hash(&self.source.stream(index).next_maze());
        let mut encoder = config.encoder.as_deref().map(open_encoder).transpose()?;
        // The encoder is frozen: a view seen again in the episode is not encoded again.
        let mut cache = EmbeddingCache::default();
        let mut steps = Vec::new();
        let mut failure = None;
        let mut pngs = EpisodePngs::new(config.png_compression());
        let played = play_episode(env, agent, &seeds, index, &mut |outcome, choice, env, chain| {
            let scene = env.scene();
            let distance =
                scene.map_or(f64::NAN, |s| reference_distance(s.goal.x - outcome.pose.x, s.goal.z - outcome.pose.z));
            let image_png = match (config.images, env.observation(), &outcome.observation_hash) {
                (true, Some(img), Some(hash)) => {
                    match pngs.png(steps.len(), hash, img, |i| steps.get(i).and_then(|s: &StepRow| s.image_png.clone()))
                    {
                        Ok(png) => Some(png),
                        Err(e) => {
                            failure = Some(e.to_string());
                            None
                        }
                    }
                }
                _ => None,
            };
            let embedding = match (&mut encoder, env.observation(), &outcome.observation_hash) {
                (Some(enc), Some(img), Some(hash)) => match cache.embed(enc, &[(hash, img)]) {
                    Ok(mut e) => e.pop(),
                    Err(e) => {
                        failure = Some(e.to_string());
                        None
                    }
                },
                _ => None,
            };
            steps.push(StepRow {
                episode_index: index as i64,
                frame_index: outcome.step as i64,
                index: steps.len() as i64,
                timestamp: outcome.step as f64 * 0.1,
                action: outcome.action.map(|a| i64::from(a.id())),
                reward: outcome.reward,
                done: outcome.done,
                success: outcome.success,
                reached: outcome.reached,
                pose: [outcome.pose.x, outcome.pose.z, outcome.pose.dir],
                distance,
                state_hash: chain.digest(),
                observation_hash: outcome.observation_hash,
                image_png,
                embedding,
                policy: policy_step(choice),
            });
        });
        let (r, chain) = played.map_err(|e| match e {
            // It names its episode and step itself.
            AgentError::BadAnswer { .. } => RecordError::failed("playing", e),
            e => RecordError::failed("playing", format!("episode {index}: {e}")),
        })?;
        if let Some(message) = failure {
            return Err(RecordError::failed("encoding an observation", message));
        }
        let row = EpisodeRow {
            episode_index: index as i64,
            maze_index: index as i64,
            testset: config.testset.clone(),
            layout_hash,
            agent_seed: seeds.seed_hex(),
            length: r.steps as i64,
            episode_return: r.reward,
            success: r.success,
            reached: r.reached,
            spl: r.spl,
            dtg: r.dtg,
            path_length: r.path_length,
            shortest_path: r.shortest_path,
            episode_hash: hex(&chain.digest()),
        };
        Ok((steps, row))
    }
}

/// A maze episode stepped by an agent outside vsn: the env, its chained hash, its last step.
pub struct MazeEpisode {
    env: MazeEnv,
    chain: StepChain,
    last: StepOutcome,
}

impl crate::task::TaskEnv for MazeEpisode {
    fn observation(&self) -> Option<&crate::render::Image> {
        self.env.observation()
    }

    fn goal(&self) -> Option<&[f32]> {
        None
    }

    fn step(&mut self, action: usize) -> Result<(), RecordError> {
        let action = u8::try_from(action)
            .ok()
            .and_then(Action::from_id)
            .ok_or_else(|| RecordError::Input(format!("action {action} is out of range (accepted: 0, 1, 2)")))?;
        if let Some(outcome) = self.env.step(action) {
            self.last = outcome;
            self.chain.push(&outcome);
        }
        Ok(())
    }

    fn steps(&self) -> usize {
        self.last.step
    }

    fn done(&self) -> bool {
        self.last.done
    }

    fn digest(&self) -> [u8; 32] {
        self.chain.digest()
    }
}

/// The agent a run configuration names: a named one, or its trained policy loaded and checked.
/// An external agent's run has none (its actions come from the record).
fn resolve_agent(config: &RunConfig) -> Result<Option<AgentKind>, RecordError> {
    match (&config.policy, &config.external) {
        (_, Some(_)) => Ok(None),
        (None, None) => AgentKind::parse(&config.agent).map(Some).map_err(|e| RecordError::Config(e.to_string())),
        (Some(policy), None) => {
            let (kind, takes) = crate::task::load_policy(policy, config.observe, crate::task::PolicyFor::Maze)?;
            if config.observe != Some(takes) {
                let [w, h] = takes;
                return Err(RecordError::Config(format!(
                    "the policy sees {w}x{h} observations (accepted: --observe {w}x{h})"
                )));
            }
            Ok(Some(kind))
        }
    }
}

/// Opens a run's encoder: a model file, or the built-in one.
fn open_encoder(name: &str) -> Result<Encoder, RecordError> {
    let options = EncoderOptions::default();
    let enc = if name == BUILTIN_NAME { Encoder::builtin(options) } else { Encoder::load(Path::new(name), options) };
    enc.map_err(|e| RecordError::Config(e.to_string()))
}
