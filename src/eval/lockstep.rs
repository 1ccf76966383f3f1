//! An external policy (a batched Python callable) on a test set or a maze stream: every
//! episode in its own env, stepped in lockstep so the policy sees one batch of observations per
//! round. What it chose is then played through the usual episode loop ([`super::evaluate`],
//! [`crate::record::record`] with the external agent), so the table row, the episode hashes and
//! the recorded run are exactly what the CLI makes of the same actions; the lockstep hashes are
//! checked against them.

use rayon::prelude::*;

use super::{Evaluation, evaluate};
use crate::agent::{ActionProbs, AgentKind, Choice, ExternalChoices};
use crate::env::{Action, EnvError, MazeConfig, MazeEnv, StepChain, StepOutcome};
use crate::hash::hex;
use crate::record::RecordError;
use crate::task::Maze;
use crate::task::maze::RunConfig;
use crate::world::MazeSource;

/// What an external policy answered for one episode in one round.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyAnswer {
    /// The action id; checked when the episode steps.
    pub action: i64,
    /// The action probabilities, when the policy gives them (checked to be a distribution).
    pub probs: Option<ActionProbs>,
    /// The value of the state, when the policy gives one.
    pub value: Option<f32>,
}

/// Episodes of one maze source played in lockstep by an external policy.
pub struct Lockstep {
    source: MazeSource,
    config: MazeConfig,
    envs: Vec<MazeEnv>,
    last: Vec<StepOutcome>,
    chains: Vec<StepChain>,
    choices: Vec<Vec<Choice>>,
    pool: rayon::ThreadPool,
}

impl Lockstep {
    /// Episodes 0..`episodes` of `source` under `config` (which must render observations),
    /// reset and ready, stepped on `threads` threads (0: all cores).
    pub fn new(source: MazeSource, config: MazeConfig, episodes: usize, threads: usize) -> Result<Self, EnvError> {
        if config.observation.is_none() {
            return Err(EnvError::BadParameter { name: "observation size", value: 0.0 });
        }
        if episodes == 0 || episodes > source.capacity() {
            return Err(EnvError::BadMaze(format!("{episodes} episodes asked (accepted: 1 to {})", source.capacity())));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EnvError::ThreadPool(e.to_string()))?;
        let mut envs =
            (0..episodes).map(|i| MazeEnv::new(config.clone(), source.stream(i))).collect::<Result<Vec<_>, _>>()?;
        let last: Vec<StepOutcome> = pool.install(|| envs.par_iter_mut().map(MazeEnv::reset).collect());
        let chains = last
            .iter()
            .map(|s| {
                let mut c = StepChain::default();
                c.push(s);
                c
            })
            .collect();
        Ok(Lockstep { source, config, envs, last, chains, choices: vec![Vec::new(); episodes], pool })
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are none (never: [`Lockstep::new`] refuses 0).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Whether every episode has ended.
    pub fn finished(&self) -> bool {
        self.last.iter().all(|s| s.done)
    }

    /// The latest step of every episode.
    pub fn last(&self) -> &[StepOutcome] {
        &self.last
    }

    /// Writes every episode's latest observation into `out` (`len() · frame` bytes, episode
    /// order; an ended episode's last one).
    pub fn observations(&self, out: &mut [u8]) -> Result<(), EnvError> {
        let frame = self.config.observation.map_or(0, |r| r.width * r.height * 3);
        if out.len() != frame * self.envs.len() {
            return Err(EnvError::BadParameter { name: "observation buffer length", value: out.len() as f64 });
        }
        for (env, buf) in self.envs.iter().zip(out.chunks_mut(frame)) {
            if let Some(img) = env.observation() {
                buf.copy_from_slice(&img.rgb);
            }
        }
        Ok(())
    }

    /// One round: episode i takes `choices[i]` unless it has ended (its entry is ignored).
    /// Every action of an unfinished episode is checked before any episode steps.
    pub fn step(&mut self, choices: &[PolicyAnswer]) -> Result<(), EnvError> {
        if choices.len() != self.envs.len() {
            return Err(EnvError::BadParameter { name: "number of actions", value: choices.len() as f64 });
        }
        let mut parsed = Vec::with_capacity(choices.len());
        for (episode, (last, &PolicyAnswer { action: id, probs, value })) in self.last.iter().zip(choices).enumerate() {
            let action = u8::try_from(id).ok().and_then(Action::from_id);
            match action {
                _ if last.done => parsed.push(None),
                Some(action) => {
                    if let Some(p) = &probs {
                        p.check().map_err(|message| EnvError::BadAnswer { episode, step: last.step, message })?;
                    }
                    let choice =
                        Choice { action: action.id() as usize, probs, value, epsilon: None, exploratory: None };
                    parsed.push(Some((action, choice)))
                }
                None => return Err(EnvError::ActionOutOfRange { value: id }),
            }
        }
        let (envs, last, chains, made) = (&mut self.envs, &mut self.last, &mut self.chains, &mut self.choices);
        self.pool.install(|| {
            envs.par_iter_mut()
                .zip(last.par_iter_mut())
                .zip(chains.par_iter_mut())
                .zip(made.par_iter_mut())
                .zip(parsed)
                .for_each(|((((env, last), chain), made), choice)| {
                    if let Some((action, choice)) = choice
                        && let Some(outcome) = env.step(action)
                    {
                        *last = outcome;
                        chain.push(&outcome);
                        made.push(choice);
                    }
                })
        });
        Ok(())
    }

    /// The chained hash of every episode so far.
    pub fn hashes(&self) -> Vec<[u8; 32]> {
        self.chains.iter().map(StepChain::digest).collect()
    }

    /// What the policy chose, as an external agent named `name` at `version`.
    pub fn choices(&self, name: &str, version: &str) -> ExternalChoices {
        ExternalChoices {
            name: name.to_string(),
            version: version.to_string(),
            episodes: self.choices.iter().cloned().enumerate().collect(),
        }
    }

    /// The source the episodes come from.
    pub fn source(&self) -> MazeSource {
        self.source
    }

    /// The task configuration.
    pub fn config(&self) -> &MazeConfig {
        &self.config
    }

    /// The evaluation of what the policy chose (every episode ended, the source a whole test
    /// set), played again through [`evaluate`] as the external agent `name` `version` from root
    /// seed `seed`; each episode's hash must be the lockstep one.
    pub fn evaluate(&self, seed: u64, name: &str, version: &str) -> Result<Evaluation<Maze>, RecordError> {
        let MazeSource::TestSet(testset) = self.source else {
            return Err(RecordError::Input("an evaluation plays a test set, not a maze stream".to_string()));
        };
        if self.envs.len() != crate::world::TESTSET_MAZES || !self.finished() {
            return Err(RecordError::Input(format!(
                "{} of the test set's {} episodes have ended",
                self.last.iter().filter(|s| s.done).count(),
                crate::world::TESTSET_MAZES
            )));
        }
        let agent = AgentKind::External(std::sync::Arc::new(self.choices(name, version)));
        let config = RunConfig::of(&agent, seed, testset, &self.config)?;
        let report = evaluate::<Maze>(&config, Some(agent), &|| {})?;
        for (k, (episode, hash)) in report.episodes.iter().zip(self.hashes()).enumerate() {
            if episode.episode_hash != hex(&hash) {
                return Err(RecordError::Input(format!(
                    "episode {k}: the evaluation's hash {} differs from the lockstep play's {}",
                    episode.episode_hash,
                    hex(&hash)
                )));
            }
        }
        Ok(report)
    }
}
