//! The task interface the pipeline is generic over, and its two implementations: the paper's
//! maze task ([`Maze`]) and indoor ObjectNav on houses ([`ObjectNav`]).
//!
//! A task says what a run of it records and how: its configuration (a manifest's `config`),
//! where its episodes come from (a test set or a stream), how an episode is played from the
//! run's seed, its step and episode rows (Arrow schemas, reading and writing, the first
//! difference between two rows), its named measures, and how an episode is written to the MCAP
//! log. Recording, verifying, replaying, goldens, merging, reports and exports are written once,
//! in `record`, `replay`, `report` and `export`, over any [`Task`]; `record::open_run` reads a
//! manifest's tag and says which task a run holds, and nothing else asks.

mod error;
pub mod house;
pub mod maze;
mod measures;
mod policy;
mod table;

use std::ops::Range;
use std::path::Path;

pub use error::RecordError;
pub use house::ObjectNav;
pub use maze::Maze;
pub use measures::{Measure, Measures, Summary};
pub(crate) use policy::load_policy;
pub use policy::{PolicyFor, load_policy_fresh};
pub(crate) use table::{
    ImageCells, ParquetFile, StepReader, StepsTable, column, hash32, policy_columns, policy_fields, read_batches,
    read_policy, write_batch,
};
pub use table::{PolicyStep, episode_file, read_all_steps};

use arrow_array::RecordBatch;
use serde::{Deserialize, Serialize};

use crate::agent::{Choice, ExternalChoices};
use crate::render::{Image, ImageCompression};
use crate::seed::SeedTree;

/// Shard `index` of `count`: a contiguous block of a run's episodes, so that shard runs made on
/// several machines merge (`vsn merge`) into the run one machine makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which shard, from 0.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// Parses `K/N` (0 ≤ K < N).
    pub fn parse(text: &str) -> Result<Shard, RecordError> {
        let bad = || RecordError::Config(format!("bad shard '{text}' (accepted: K/N with 0 <= K < N, e.g. 0/4)"));
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// This shard's episodes out of `episodes` stored `per_file` to a file: the files (parts)
    /// `index·P/N .. (index+1)·P/N` of the `P` parts, so each part is written by one shard
    /// (with one episode per file: episodes `index·E/N .. (index+1)·E/N`).
    pub fn range(self, episodes: usize, per_file: usize) -> Range<usize> {
        let per_file = per_file.max(1);
        let parts = episodes.div_ceil(per_file);
        let edge = |i: usize| (i * parts / self.count * per_file).min(episodes);
        edge(self.index)..edge(self.index + 1)
    }
}

/// A derived seed a run used: its `SeedTree` path and the SHA-256 it derives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DerivedSeed {
    /// Path below the root, e.g. `/agent/3`.
    pub path: String,
    /// The derived seed, hex.
    pub sha256: String,
}

impl DerivedSeed {
    /// The record of a seed-tree node: its path and the seed it derives.
    pub fn of(node: &SeedTree) -> DerivedSeed {
        DerivedSeed { path: node.path().to_string(), sha256: node.seed_hex() }
    }
}

/// The seed-tree node episode `k`'s agent draws from, in every task: `agent/k` below the root.
pub fn agent_node(seed: u64, k: usize) -> SeedTree {
    SeedTree::new(seed).child("agent").index(k as u64)
}

/// An agent outside `vsn` that a run's actions came from: named by the user. Its policy cannot
/// be re-run, so such a run replays the world from the recorded actions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExternalRef {
    /// The agent's name.
    pub name: String,
    /// The agent's version.
    pub version: String,
}

/// A trained policy a run's agent acts with: which checkpoint (or ONNX model), checked by its
/// parameters' hash, and how it picks actions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyRef {
    /// The checkpoint or model file (absolute, so the run replays from any directory).
    pub checkpoint: String,
    /// SHA-256 of its parameters (of the file, for an ONNX model).
    pub params_sha256: String,
    /// The action selection, by name (`egreedy:0.2`, `argmax`, ...).
    pub selection: String,
}

/// The agent name of a run whose actions came from outside `vsn` (see [`ExternalRef`]).
pub const EXTERNAL_AGENT: &str = "external";

/// What the pipeline reads of any task's run configuration.
pub trait RunSettings:
    Serialize + serde::de::DeserializeOwned + Clone + PartialEq + std::fmt::Debug + Send + Sync
{
    /// The task whose runs this configures.
    type Task: Task<Config = Self>;
    /// The test set's name (a stream's: the test set whose rules it draws by).
    fn testset(&self) -> &str;
    /// The run's root seed.
    fn seed(&self) -> u64;
    /// Episodes of the whole run (every shard's).
    fn episodes(&self) -> usize;
    /// The shard this run records, if it is one.
    fn shard(&self) -> Option<Shard>;
    /// The same configuration as a whole run (no shard) or as shard `shard`.
    fn with_shard(&self, shard: Option<Shard>) -> Self;
    /// Episodes per Parquet and MCAP file (1: a file per episode and one growing `run.mcap`).
    fn episodes_per_file(&self) -> usize;
    /// Whether the episodes are a stream's rather than a test set's.
    fn stream(&self) -> bool;
    /// The observation size `[width, height]`, when observations are rendered.
    fn observe(&self) -> Option<[usize; 2]>;
    /// Whether every observation is stored as PNG.
    fn images(&self) -> bool;
    /// The PNG compression the configuration names for its stored images.
    fn image_compression(&self) -> Option<ImageCompression>;
    /// The encoder whose embeddings the run stores (a model file, or `builtin:tiny`).
    fn encoder(&self) -> Option<&str>;
    /// The external agent whose recorded actions the run holds.
    fn external(&self) -> Option<&ExternalRef>;
    /// The agent as people read it: `external NAME VERSION`, `policy (SELECTION)`, or its name.
    fn agent_label(&self) -> String;
    /// The same configuration with its encoder named `encoder` (a replay's re-encoding; a task
    /// without encoders keeps its configuration).
    fn with_encoder(&self, encoder: String) -> Self;

    /// The episodes this run records: all of them, or its shard's.
    fn episode_range(&self) -> Range<usize> {
        self.shard().map_or(0..self.episodes(), |s| s.range(self.episodes(), self.episodes_per_file()))
    }

    /// The PNG compression the stored images are encoded at: the one named, else (a manifest
    /// written before the level was a setting) [`ImageCompression::Balanced`].
    fn png_compression(&self) -> ImageCompression {
        self.image_compression().unwrap_or(ImageCompression::Balanced)
    }

    /// Where the episodes come from, for people: the test set's name, or `NAME stream`.
    fn episodes_name(&self) -> String {
        if self.stream() { format!("{} stream", self.testset()) } else { self.testset().to_string() }
    }
}

/// One stored step of any task.
pub trait StepRecord: Clone + std::fmt::Debug + PartialEq + Send + Sync {
    /// The episode's index in the run.
    fn episode_index(&self) -> i64;
    /// The step within its episode (0: after the reset).
    fn frame_index(&self) -> i64;
    /// The step's global index in the run.
    fn index(&self) -> i64;
    /// Sets the global index (the run writer numbers the steps).
    fn set_index(&mut self, index: i64);
    /// The action that led here (none at step 0).
    fn action(&self) -> Option<i64>;
    /// The step's reward.
    fn reward(&self) -> f64;
    /// Whether the episode ended at this step.
    fn done(&self) -> bool;
    /// Whether it ended in success (under the task's rule).
    fn success(&self) -> bool;
    /// The episode's chained state hash after this step.
    fn state_hash(&self) -> [u8; 32];
    /// The observation's SHA-256, when observations are on.
    fn observation_hash(&self) -> Option<[u8; 32]>;
    /// The observation as PNG, when the run stores images.
    fn image_png(&self) -> Option<&[u8]>;
    /// The observation's embedding, when the run stores embeddings.
    fn embedding(&self) -> Option<&[f32]>;
    /// What a policy chose the step's action from.
    fn policy(&self) -> Option<PolicyStep>;
    /// The agent's position `[x, z]` and heading (yaw), for logs, figures and exports.
    fn pose(&self) -> [f64; 3];
}

/// One stored episode of any task.
pub trait EpisodeRecord: Clone + std::fmt::Debug + PartialEq + Send + Sync {
    /// Its index in the run.
    fn episode_index(&self) -> i64;
    /// Steps taken.
    fn length(&self) -> i64;
    /// Its hash (the last step's state hash), hex.
    fn episode_hash(&self) -> &str;
    /// The agent's derived seed, hex.
    fn agent_seed(&self) -> &str;
    /// Whether it ended in success (under the task's rule).
    fn success(&self) -> bool;
    /// Its measures, by name, in the task's order (what goldens store).
    fn measures(&self) -> Measures;
}

/// One episode of a task stepped by an agent outside vsn, one action id at a time.
pub trait TaskEnv: Send {
    /// The observation after the latest step (or the reset).
    fn observation(&self) -> Option<&Image>;
    /// The goal's one-hot (a house's category; none in a maze).
    fn goal(&self) -> Option<&[f32]>;
    /// Applies the action with id `action` (checked by the caller against the task's actions).
    fn step(&mut self, action: usize) -> Result<(), RecordError>;
    /// Steps taken.
    fn steps(&self) -> usize;
    /// Whether the episode has ended.
    fn done(&self) -> bool;
    /// The chained state hash so far (the episode hash once it ends).
    fn digest(&self) -> [u8; 32];
}

/// Where one field of two rows differs: its name and both values as text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// The column, as the table names it.
    pub field: String,
    /// The left-hand (recorded) value.
    pub expected: String,
    /// The right-hand (replayed) value.
    pub got: String,
}

/// A line of a task's results: the summary key, its label, whether tables show it (else only
/// `--json`), and the episodes' values.
pub struct SummaryLine<E> {
    /// The key in `--json` output.
    pub key: &'static str,
    /// The label people read.
    pub label: &'static str,
    /// Whether results tables show it.
    pub table: bool,
    /// The value of one episode.
    pub value: fn(&E) -> f64,
}

/// An MCAP channel's JSON schema, as a task's log writes it.
pub struct StepChannel {
    /// The schema's name and version, as the manifest lists it (`vsn.Step/1`).
    pub versioned: &'static str,
    /// The JSON schema's name.
    pub schema_name: &'static str,
    /// The JSON schema.
    pub schema: &'static str,
}

/// A task: everything the pipeline needs to record, check and replay its runs.
pub trait Task: Sized + Send + Sync + 'static {
    /// The manifest's task tag (`None` for the maze task, whose manifests carry none).
    const TAG: Option<&'static str>;
    /// Its name as people read it.
    const NAME: &'static str;
    /// Schema names of its steps and episodes tables.
    const TABLES: [&'static str; 2];
    /// Its step messages' channel on `/vsn/step`.
    const STEP_CHANNEL: StepChannel;
    /// The JSON schema's name and text of its episode events on `/vsn/episode`.
    const EVENT_CHANNEL: StepChannel;
    /// The name of its world's frame in the log (`maze`, `house`).
    const FRAME: &'static str;
    /// The episodes table's column naming an episode's place (`maze_index`, `house`).
    const PLACE: &'static str;

    /// Its run configuration.
    type Config: RunSettings<Task = Self>;
    /// A stored step.
    type Step: StepRecord;
    /// A stored episode.
    type Episode: EpisodeRecord;
    /// Where its episodes come from, resolved from a configuration.
    type Source: Send + Sync;
    /// Who acts: the agent kinds the task takes.
    type Agent: Clone + Send + Sync;
    /// A configuration resolved once (source, task, agent) to play its episodes.
    type Simulation: Send + Sync;
    /// One episode stepped by an agent outside vsn (a Python policy played in lockstep).
    type Env: TaskEnv;

    /// The source of `config`'s episodes (a test set generated, or a stream).
    fn source(config: &Self::Config) -> Result<Self::Source, RecordError>;
    /// The fingerprint a manifest records of `source` for a run of `config`.
    fn fingerprint(source: &Self::Source, config: &Self::Config) -> Result<String, RecordError>;
    /// The most episodes `source` hands out.
    fn capacity(source: &Self::Source) -> usize;
    /// The derived seeds a manifest lists for `config`.
    fn derived_seeds(config: &Self::Config) -> Vec<DerivedSeed>;
    /// Resolves `config` over its `source` (with `agent`, or the agent it names) to play its
    /// episodes; every value is checked.
    fn simulation(
        config: &Self::Config,
        source: &Self::Source,
        agent: Option<Self::Agent>,
    ) -> Result<Self::Simulation, RecordError>;
    /// The agent that made `choices` (an external agent's recorded actions).
    fn external_agent(choices: ExternalChoices) -> Self::Agent;
    /// Makes `agent` the one that acts in `simulation` (an external agent's next choices).
    fn set_agent(simulation: &mut Self::Simulation, agent: Self::Agent);
    /// Plays episode `k` of a resolved configuration: its step rows (global indices from 0) and
    /// its episode row.
    fn play(simulation: &Self::Simulation, k: usize) -> Result<(Vec<Self::Step>, Self::Episode), RecordError>;
    /// Episode `k` of a resolved configuration, reset, for an agent outside vsn to step.
    fn env(simulation: &Self::Simulation, k: usize) -> Result<Self::Env, RecordError>;
    /// How many actions the task has under `config`.
    fn actions(config: &Self::Config) -> usize;

    /// The steps table's columns of `rows`, with the policy columns over `policy` actions when
    /// it names them (a row without policy outputs holds nulls there).
    fn steps_batch(rows: &[Self::Step], policy: Option<usize>) -> Result<RecordBatch, RecordError>;
    /// Writes a steps table (a chunk of rows at a time, as a recording streams it; frames as
    /// a run at the default level stores them).
    fn write_steps(path: &Path, rows: &[Self::Step]) -> Result<(), RecordError> {
        let images = rows.iter().any(|r| r.image_png().is_some()).then(ImageCompression::default);
        let mut table = table::StepsTable::<Self>::create(path, images);
        table.push(rows.iter().cloned())?;
        table.finish().map(drop)
    }
    /// The step rows of one batch of its steps table (read from `path`).
    fn steps_of_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self::Step>, RecordError>;
    /// Reads a steps table of a run of `config`.
    fn read_steps(path: &Path, _config: &Self::Config) -> Result<Vec<Self::Step>, RecordError> {
        read_all_steps::<Self>(path)
    }
    /// Writes an episodes table.
    fn write_episodes(path: &Path, rows: &[Self::Episode]) -> Result<(), RecordError>;
    /// Reads an episodes table.
    fn read_episodes(path: &Path) -> Result<Vec<Self::Episode>, RecordError>;
    /// The first field in which two steps differ, in a fixed order (embeddings and policy
    /// outputs are compared by the caller, within a tolerance).
    fn first_difference(a: &Self::Step, b: &Self::Step) -> Option<Difference>;
    /// Task-specific checks of committed episode `k` of a run of `config` (its steps and row;
    /// what every task checks is checked by the caller): the problems found, as field and
    /// message.
    fn check_episode(
        config: &Self::Config,
        k: usize,
        steps: &[Self::Step],
        row: &Self::Episode,
    ) -> Vec<(&'static str, String)>;
    /// The lines of its results table under `config`.
    fn summary_lines(config: &Self::Config) -> Vec<SummaryLine<Self::Episode>>;
    /// An episode's place in its source (its test maze, its house).
    fn place(row: &Self::Episode) -> i64;
    /// The task's settings as `vsn eval`'s header line says them.
    fn settings_line(config: &Self::Config) -> String;
    /// The task's settings in `vsn eval --json`'s row (beside the test set, agent and seed).
    fn settings_json(config: &Self::Config) -> serde_json::Map<String, serde_json::Value>;
    /// An episode as `vsn eval --json --per-episode` lists it.
    fn episode_json(row: &Self::Episode) -> serde_json::Value;

    /// The `/vsn/step` message of a step, as its bytes.
    fn step_message(step: &Self::Step) -> Vec<u8>;
    /// The agent's orientation at a step as a quaternion `[x, y, z, w]` in the world's frame.
    fn orientation(step: &Self::Step) -> [f64; 4];
    /// The `/vsn/episode` start event of an episode.
    fn start_event(row: &Self::Episode) -> serde_json::Value;
    /// The `/vsn/episode` end event of an episode.
    fn end_event(row: &Self::Episode) -> serde_json::Value;
    /// An episode's world as Foxglove cubes in its frame (`None`: not in the source).
    fn scene_cubes(source: &Self::Source, row: &Self::Episode) -> Option<Vec<serde_json::Value>>;
    /// The top-down map of an episode's world with its path (x right, z down), 40 px/m.
    fn top_down(source: &Self::Source, row: &Self::Episode, steps: &[Self::Step]) -> Result<Image, RecordError>;
    /// An episode's results as a figure's caption says them.
    fn caption(row: &Self::Episode) -> String;
}

/// An agent as people read it: `external NAME VERSION` for an external agent, `policy FILE
/// (SELECTION)` for a policy (its file's name, not this machine's path), else its name.
pub(crate) fn agent_label(agent: &str, policy: Option<&PolicyRef>, external: Option<&ExternalRef>) -> String {
    match (external, policy) {
        (Some(e), _) => format!("{agent} {} {}", e.name, e.version),
        (None, Some(p)) => {
            let file =
                Path::new(&p.checkpoint).file_name().map_or_else(String::new, |n| n.to_string_lossy().to_string());
            format!("{agent} {file} ({})", p.selection)
        }
        (None, None) => agent.to_string(),
    }
}

/// The choices an external agent made in the recorded episodes `episodes` (step rows, step 0
/// first), to play them again.
pub fn external_choices<S: StepRecord>(external: &ExternalRef, episodes: &[(usize, &[S])]) -> ExternalChoices {
    let choices = episodes
        .iter()
        .map(|&(index, steps)| {
            let played = steps
                .iter()
                .filter_map(|s| {
                    let p = s.policy();
                    Some(Choice {
                        action: usize::try_from(s.action()?).ok()?,
                        probs: p.map(|p| p.probs),
                        value: p.map(|p| p.value),
                        epsilon: p.and_then(|p| p.epsilon),
                        exploratory: p.map(|p| p.exploratory),
                    })
                })
                .collect();
            (index, played)
        })
        .collect();
    ExternalChoices { name: external.name.clone(), version: external.version.clone(), episodes: choices }
}

/// The run's content hash: SHA-256 chained over its episodes' indices and hashes, in order.
pub fn content_hash(episode_hashes: &[String]) -> String {
    let mut h = crate::hash::CanonicalHasher::new("vsn-run-v1");
    for (i, e) in episode_hashes.iter().enumerate() {
        h.u64(i as u64).bytes(e.as_bytes());
    }
    crate::hash::hex(&h.finish())
}

/// The policy's view of a step from an agent's choice (none for an agent without a policy).
pub fn policy_step(choice: Option<&Choice>) -> Option<PolicyStep> {
    choice.and_then(|c| {
        Some(PolicyStep {
            probs: c.probs?,
            value: c.value?,
            epsilon: c.epsilon,
            exploratory: c.exploratory.unwrap_or(false),
        })
    })
}

/// A stored image as a difference shows it: `none`, or `PNG with SHA-256 …`.
/// Appends `text` (a message's punctuation and member names, which need no escaping), then
/// `value` as serde_json writes it: log messages written member by member are the bytes
/// serde_json writes for a struct of those members, without escaping each name again (verify
/// writes a few messages a step to compare them with the log's).
pub(crate) fn json_member(bytes: &mut Vec<u8>, text: &str, value: impl Serialize) {
    bytes.extend_from_slice(text.as_bytes());
    // Numbers, booleans, hex digits and fixed names serialise into memory without failing.
    let _ = serde_json::to_writer(&mut *bytes, &value);
}

pub(crate) fn image_text(png: Option<&[u8]>) -> String {
    png.map_or("none".to_string(), |p| {
        format!("PNG with SHA-256 {}", crate::hash::hex(&<sha2::Sha256 as sha2::Digest>::digest(p)))
    })
}
