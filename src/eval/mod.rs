//! Evaluation, for any task: an agent on every episode of a run configuration (a test set, a
//! shard of one, a stream), in parallel, with results in episode order whatever the thread
//! count; the table row `vsn eval --json` prints.

mod lockstep;

pub use lockstep::{Lockstep, PolicyAnswer};
use rayon::prelude::*;

pub use crate::env::StepChain;
use crate::record::{RecordError, Run, read_committed_rows};
use crate::task::{RunSettings, Summary, Task};

/// An evaluation's results: the configuration played, its test set's fingerprint and every
/// episode's row, in episode order.
#[derive(Debug)]
pub struct Evaluation<T: Task> {
    /// What was evaluated.
    pub config: T::Config,
    /// The test set's (or stream's) fingerprint.
    pub fingerprint: String,
    /// Every episode, in order.
    pub episodes: Vec<T::Episode>,
}

impl<T: Task> Evaluation<T> {
    /// The task's results table over the episodes.
    pub fn summary(&self) -> Summary {
        Summary::of(&self.episodes, &T::summary_lines(&self.config))
    }

    /// The row `vsn eval --json` prints: the run's identity, the task's settings and every
    /// summary line's mean ± std; with `per_episode`, every episode too.
    pub fn table_row(&self, per_episode: bool) -> serde_json::Value {
        let c = &self.config;
        let mut row = serde_json::Map::new();
        row.insert("testset".into(), c.episodes_name().into());
        row.insert("fingerprint".into(), self.fingerprint.clone().into());
        row.insert("agent".into(), c.agent_label().into());
        row.insert("seed".into(), c.seed().into());
        row.extend(T::settings_json(c));
        let summary = self.summary();
        row.insert("episodes".into(), summary.episodes.into());
        row.extend(summary.to_json());
        row.insert("spl_shown".into(), spl_shown::<T>(c).0.into());
        if per_episode {
            row.insert("per_episode".into(), self.episodes.iter().map(T::episode_json).collect());
        }
        serde_json::Value::Object(row)
    }

    /// The evaluation a recorded run holds (its committed episodes' rows).
    pub fn of_run(run: &Run<T>) -> Result<Self, RecordError> {
        Ok(Evaluation {
            config: run.manifest.config.clone(),
            fingerprint: run.manifest.testset_fingerprint.clone(),
            episodes: read_committed_rows(&run.dir, &run.manifest)?,
        })
    }
}

/// The SPL measure a results table shows for `config`, as (key, label): the stop rule's (a
/// house under the oracle stop shows `spl_oracle`, as the paper's pyRIL computes it; Habitat's
/// `spl` needs the STOP action), else `spl`. Table rows name it as `spl_shown`.
pub fn spl_shown<T: Task>(config: &T::Config) -> (&'static str, &'static str) {
    T::summary_lines(config)
        .iter()
        .find(|l| l.table && l.key.starts_with("spl"))
        .map_or(("spl", "SPL"), |l| (l.key, l.label))
}

/// Plays every episode of `config` (its shard's, when it is one) with `agent` (or the agent it
/// names); `on_episode` is called (from any thread) as each episode finishes.
pub fn evaluate<T: Task>(
    config: &T::Config,
    agent: Option<T::Agent>,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Evaluation<T>, RecordError> {
    let source = T::source(config)?;
    let fingerprint = T::fingerprint(&source, config)?;
    let simulation = T::simulation(config, &source, agent)?;
    // Every episode is played before an error is reported, so the error is the first failing
    // episode's in episode order, whatever the thread count.
    let played: Vec<Result<T::Episode, RecordError>> = config
        .episode_range()
        .into_par_iter()
        .map(|k| {
            let (_, row) = T::play(&simulation, k)?;
            on_episode();
            Ok(row)
        })
        .collect();
    let episodes = played.into_iter().collect::<Result<Vec<_>, RecordError>>()?;
    Ok(Evaluation { config: config.clone(), fingerprint, episodes })
}
