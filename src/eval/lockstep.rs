//! An external policy (a batched Python callable) on the episodes of a run configuration of any
//! task: every episode in its own env, stepped in lockstep so the policy sees one batch of
//! observations per round. What it chose is then played through the usual episode loop
//! ([`super::evaluate`], [`crate::record::record`] with the external agent), so the table row,
//! the episode hashes and the recorded run are exactly what the CLI makes of the same actions;
//! the lockstep hashes are checked against them.

use rayon::prelude::*;

use super::{Evaluation, evaluate};
use crate::agent::{ActionProbs, Choice, ExternalChoices};
use crate::hash::hex;
use crate::record::{Manifest, RecordError, record};
use crate::task::{RunSettings, Task, TaskEnv, content_hash};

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

/// The episodes of a run configuration of task `T` played in lockstep by an external policy.
pub struct Lockstep<T: Task> {
    config: T::Config,
    envs: Vec<T::Env>,
    choices: Vec<Vec<Choice>>,
    pool: rayon::ThreadPool,
}

impl<T: Task> Lockstep<T> {
    /// The episodes of `config` (whose agent is the external one to come), reset and ready,
    /// stepped on `threads` threads (0: all cores).
    pub fn new(config: T::Config, threads: usize) -> Result<Self, RecordError> {
        let pool = crate::limits::thread_pool("threads", i64::try_from(threads).unwrap_or(i64::MAX))
            .map_err(|e| RecordError::Config(e.to_string()))?;
        if config.external().is_none() {
            return Err(RecordError::Config("a lockstep play's agent is an external one (name it)".to_string()));
        }
        if config.observe().is_none() {
            return Err(RecordError::Config("an external policy sees observations (give their size)".to_string()));
        }
        let source = T::source(&config)?;
        if config.episodes() == 0 || config.episodes() > T::capacity(&source) {
            return Err(RecordError::Config(format!(
                "{} episodes asked (accepted: 1 to {})",
                config.episodes(),
                T::capacity(&source)
            )));
        }
        let simulation = T::simulation(&config, &source, None)?;
        let range = config.episode_range();
        let envs =
            pool.install(|| range.into_par_iter().map(|k| T::env(&simulation, k)).collect::<Result<Vec<_>, _>>())?;
        let choices = vec![Vec::new(); envs.len()];
        Ok(Lockstep { config, envs, choices, pool })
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
        self.envs.iter().all(TaskEnv::done)
    }

    /// Every episode's steps taken and whether it has ended.
    pub fn state(&self) -> Vec<(usize, bool)> {
        self.envs.iter().map(|e| (e.steps(), e.done())).collect()
    }

    /// Writes every episode's latest observation into `out` (`len() · frame` bytes, episode
    /// order; an ended episode's last one).
    pub fn observations(&self, out: &mut [u8]) -> Result<(), RecordError> {
        let frame = self.config.observe().map_or(0, |[w, h]| w * h * 3);
        if out.len() != frame * self.envs.len() {
            return Err(RecordError::Input(format!(
                "an observation buffer of {} bytes (accepted: {})",
                out.len(),
                frame * self.envs.len()
            )));
        }
        for (env, buf) in self.envs.iter().zip(out.chunks_mut(frame)) {
            if let Some(img) = env.observation() {
                buf.copy_from_slice(&img.rgb);
            }
        }
        Ok(())
    }

    /// Every episode's goal one-hot (a house's), when the task has goals.
    pub fn goals(&self) -> Option<Vec<&[f32]>> {
        self.envs.iter().map(TaskEnv::goal).collect()
    }

    /// One round: episode i takes `answers[i]` unless it has ended (its entry is ignored).
    /// Every answer of an unfinished episode is checked before any episode steps.
    pub fn step(&mut self, answers: &[PolicyAnswer]) -> Result<(), RecordError> {
        if answers.len() != self.envs.len() {
            return Err(RecordError::Input(format!(
                "{} answers for {} episodes (accepted: one per episode)",
                answers.len(),
                self.envs.len()
            )));
        }
        let actions = T::actions(&self.config);
        let mut parsed = Vec::with_capacity(answers.len());
        for (k, (env, a)) in self.envs.iter().zip(answers).enumerate() {
            if env.done() {
                parsed.push(None);
                continue;
            }
            let step = env.steps();
            let bad = |message: String| RecordError::Input(format!("episode {k} step {step}: {message}"));
            let action = usize::try_from(a.action)
                .ok()
                .filter(|&id| id < actions)
                .ok_or_else(|| bad(format!("action {} is out of range (accepted: 0 to {})", a.action, actions - 1)))?;
            if let Some(p) = &a.probs {
                if p.len() != actions {
                    return Err(bad(format!("{} probabilities for {actions} actions", p.len())));
                }
                p.check().map_err(bad)?;
            }
            parsed.push(Some(Choice { action, probs: a.probs, value: a.value, epsilon: None, exploratory: None }));
        }
        let (envs, made) = (&mut self.envs, &mut self.choices);
        self.pool.install(|| {
            envs.par_iter_mut().zip(made.par_iter_mut()).zip(parsed).try_for_each(|((env, made), choice)| {
                if let Some(choice) = choice {
                    env.step(choice.action)?;
                    made.push(choice);
                }
                Ok(())
            })
        })
    }

    /// The chained hash of every episode so far.
    pub fn hashes(&self) -> Vec<[u8; 32]> {
        self.envs.iter().map(TaskEnv::digest).collect()
    }

    /// What the policy chose, as an external agent named `name` at `version`.
    pub fn choices(&self, name: &str, version: &str) -> ExternalChoices {
        let first = self.config.episode_range().start;
        ExternalChoices {
            name: name.to_string(),
            version: version.to_string(),
            episodes: self.choices.iter().cloned().enumerate().map(|(i, c)| (first + i, c)).collect(),
        }
    }

    /// The configuration played.
    pub fn config(&self) -> &T::Config {
        &self.config
    }

    /// The evaluation of what the policy chose (every episode ended), played again through
    /// [`evaluate`]; each episode's hash must be the lockstep one.
    pub fn evaluate(&self) -> Result<Evaluation<T>, RecordError> {
        self.check_finished()?;
        let agent = T::external_agent(self.named_choices());
        let report = evaluate::<T>(&self.config, Some(agent), &|| {})?;
        for (k, (row, hash)) in report.episodes.iter().zip(self.hashes()).enumerate() {
            if crate::task::EpisodeRecord::episode_hash(row) != hex(&hash) {
                return Err(RecordError::Input(format!(
                    "episode {k}: the evaluation's hash {} differs from the lockstep play's {}",
                    crate::task::EpisodeRecord::episode_hash(row),
                    hex(&hash)
                )));
            }
        }
        Ok(report)
    }

    /// Records what the policy chose as a run in the new folder `out`; its content hash must
    /// be the lockstep play's.
    pub fn record(&self, out: &std::path::Path) -> Result<Manifest<T::Config>, RecordError> {
        self.check_finished()?;
        let expected = content_hash(&self.hashes().iter().map(|h| hex(h)).collect::<Vec<_>>());
        let agent = T::external_agent(self.named_choices());
        let manifest = record::<T>(out, self.config.clone(), Some(agent), &|| {})?;
        if manifest.content_hash.as_deref() != Some(expected.as_str()) {
            return Err(RecordError::Input(format!(
                "{}: the recorded content hash {} differs from the play's {expected}",
                out.display(),
                manifest.content_hash.clone().unwrap_or_default()
            )));
        }
        Ok(manifest)
    }

    /// The choices under the external agent's recorded name.
    fn named_choices(&self) -> ExternalChoices {
        let who = self
            .config
            .external()
            .cloned()
            .unwrap_or(crate::task::ExternalRef { name: String::new(), version: String::new() });
        self.choices(&who.name, &who.version)
    }

    fn check_finished(&self) -> Result<(), RecordError> {
        if self.finished() {
            return Ok(());
        }
        Err(RecordError::Input(format!(
            "{} of the {} episodes have ended: play them to the end first",
            self.envs.iter().filter(|e| e.done()).count(),
            self.envs.len()
        )))
    }
}
