//! Recording a run: episodes simulated in parallel batches, written in episode order, each
//! flushed to Parquet and MCAP as it completes; `resume` continues an interrupted run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::RecordError;
use super::layout::{FileLayout, read_committed};
use super::manifest::{DerivedSeed, ExternalRef, FileSum, GrowingSum, MANIFEST_SCHEMA, Manifest, RunConfig};
use super::mcap_log::McapLog;
use super::tables::{EpisodeRow, PolicyStep, StepRow, write_tables};
use crate::agent::{AgentKind, BUILTIN_NAME, Choice, EmbeddingCache, Encoder, EncoderOptions, ExternalChoices};
use crate::env::{Action, EpisodeResult, MazeConfig, MazeEnv, RewardKind, StepOutcome};
use crate::eval::play_episode;
use crate::hash::{CanonicalHasher, hex};
use crate::render::RenderSettings;
use crate::seed::SeedTree;
use crate::sim::reference_distance;
use crate::world::{MazeSource, TestSet};

/// One simulated step, with what the tables store besides the outcome.
#[derive(Clone, Debug)]
pub struct StepData {
    /// The step.
    pub outcome: StepOutcome,
    /// Chained state hash after it.
    pub state_hash: [u8; 32],
    /// Straight-line distance to the box.
    pub distance: f64,
    /// The observation as PNG, when images are stored.
    pub image_png: Option<Vec<u8>>,
    /// The observation's embedding, when the run has an encoder.
    pub embedding: Option<Vec<f32>>,
    /// What a trained policy chose the step's action from.
    pub policy: Option<PolicyStep>,
}

/// One simulated episode.
#[derive(Clone, Debug)]
pub struct EpisodeData {
    /// Episode index (= test maze index).
    pub index: usize,
    /// Its steps, step 0 first.
    pub steps: Vec<StepData>,
    /// Results and metrics.
    pub result: EpisodeResult,
    /// Hash of the maze.
    pub layout_hash: String,
    /// The agent's derived seed.
    pub agent_seed: DerivedSeed,
}

impl EpisodeData {
    /// The episode hash (the last chained step hash).
    pub fn hash(&self) -> [u8; 32] {
        self.steps.last().map_or([0; 32], |s| s.state_hash)
    }
}

/// The task a run configuration describes, every value checked (a named agent too; a trained
/// policy is only loaded by [`resolve_agent`]).
pub(crate) fn resolve_task(config: &RunConfig) -> Result<(MazeSource, MazeConfig), RecordError> {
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
    if !(1..=MAX_EPISODES_PER_FILE).contains(&config.episodes_per_file) {
        return Err(RecordError::Config(format!(
            "{} episodes per file (accepted: 1 to {MAX_EPISODES_PER_FILE})",
            config.episodes_per_file
        )));
    }
    let maze = MazeConfig {
        size: source.size(),
        forward_step: config.forward_step,
        turn_step: config.turn_step,
        max_steps: config.max_steps,
        reward: RewardKind::parse(&config.reward).map_err(|e| bad(&e))?,
        observation: config.observe.map(|[w, h]| RenderSettings::sized(w, h)),
    };
    maze.validate().map_err(|e| bad(&e))?;
    if config.encoder.is_some() && config.observe.is_none() {
        return Err(RecordError::Config("storing embeddings needs observations (--observe WxH)".to_string()));
    }
    if config.images && config.observe.is_none() {
        return Err(RecordError::Config("storing images needs observations (--observe WxH)".to_string()));
    }
    match (&config.policy, &config.external) {
        (None, None) => drop(AgentKind::parse(&config.agent).map_err(|e| bad(&e))?),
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
    Ok((source, maze))
}

/// The agent name of a run whose actions came from outside `vsn` (see [`RunConfig::external`]).
pub const EXTERNAL_AGENT: &str = "external";

/// The agent a run configuration names: a named one, or its trained policy loaded and checked.
/// An external agent's run has none (its actions come from the record: [`external_choices`]).
pub(crate) fn resolve_agent(config: &RunConfig) -> Result<Option<AgentKind>, RecordError> {
    match (&config.policy, &config.external) {
        (_, Some(_)) => Ok(None),
        (None, None) => AgentKind::parse(&config.agent).map(Some).map_err(|e| RecordError::Config(e.to_string())),
        (Some(policy), None) => load_policy(policy, config.observe).map(Some),
    }
}

/// The choices an external agent made in the recorded episodes `episodes` (step rows, step 0
/// first), to play them again.
pub fn external_choices(external: &ExternalRef, episodes: &[(usize, &[StepRow])]) -> ExternalChoices {
    let choices = episodes
        .iter()
        .map(|&(index, steps)| {
            let played = steps
                .iter()
                .filter_map(|s| {
                    let action = Action::from_id(u8::try_from(s.action?).ok()?)?;
                    Some(Choice {
                        action,
                        probs: s.policy.and_then(|p| <[f32; 3]>::try_from(&p.probs[..]).ok()),
                        value: s.policy.map(|p| p.value),
                        epsilon: s.policy.and_then(|p| p.epsilon),
                        exploratory: s.policy.map(|p| p.exploratory),
                    })
                })
                .collect();
            (index, played)
        })
        .collect();
    ExternalChoices { name: external.name.clone(), version: external.version.clone(), episodes: choices }
}

/// The policy a run names: an ONNX model (a `.onnx` file) or a training checkpoint, checked
/// against its recorded hash and the run's observation size.
fn load_policy(policy: &super::PolicyRef, observe: Option<[usize; 2]>) -> Result<AgentKind, RecordError> {
    let path = Path::new(&policy.checkpoint);
    let selection =
        crate::agent::Selection::parse(&policy.selection).map_err(|e| RecordError::Config(e.to_string()))?;
    let (kind, hash, takes) = if path.extension().is_some_and(|e| e == "onnx") {
        let sessions = rayon::current_num_threads();
        let loaded =
            crate::agent::OnnxPolicy::load(path, observe, sessions).map_err(|e| RecordError::Config(e.to_string()))?;
        let (hash, takes) = (loaded.sha256.clone(), loaded.observe());
        (AgentKind::Onnx(std::sync::Arc::new(loaded), selection), hash, takes)
    } else {
        load_checkpoint(path, selection)?
    };
    if hash != policy.params_sha256 {
        return Err(RecordError::Config(format!(
            "{}: parameters hash {hash}, the run recorded {} (another model?)",
            path.display(),
            policy.params_sha256
        )));
    }
    if observe != Some(takes) {
        let [w, h] = takes;
        return Err(RecordError::Config(format!("the policy sees {w}x{h} observations (accepted: --observe {w}x{h})")));
    }
    Ok(kind)
}

/// A training checkpoint as an agent, with its parameters' hash and observation size.
#[cfg(feature = "train")]
fn load_checkpoint(
    path: &Path,
    selection: crate::agent::Selection,
) -> Result<(AgentKind, String, [usize; 2]), RecordError> {
    let loaded = crate::agent::TrainedPolicy::load(path).map_err(|e| RecordError::Config(e.to_string()))?;
    let (hash, takes) = (loaded.params_sha256.clone(), loaded.observe());
    Ok((AgentKind::Policy(std::sync::Arc::new(loaded), selection), hash, takes))
}

/// Without the training feature a run of a trained policy cannot be executed.
#[cfg(not(feature = "train"))]
fn load_checkpoint(
    path: &Path,
    _selection: crate::agent::Selection,
) -> Result<(AgentKind, String, [usize; 2]), RecordError> {
    Err(RecordError::Config(format!(
        "the run's agent is the trained policy {}; this vsn was built without the 'train' feature",
        path.display()
    )))
}

/// The most episodes one part file may hold.
pub const MAX_EPISODES_PER_FILE: usize = 10_000;

/// A run configuration resolved once (its maze source, task and agent, a policy loaded and
/// checked), to simulate its episodes: the code path both recording and replay use.
pub struct Simulation {
    config: RunConfig,
    source: MazeSource,
    maze: MazeConfig,
    agent: Option<AgentKind>,
}

impl Simulation {
    /// Resolves `config`.
    pub fn new(config: &RunConfig) -> Result<Self, RecordError> {
        let (source, maze) = resolve_task(config)?;
        Ok(Simulation { config: config.clone(), source, maze, agent: resolve_agent(config)? })
    }

    /// Resolves `config`, whose agent is the external one that made `choices`.
    pub fn external(config: &RunConfig, choices: ExternalChoices) -> Result<Self, RecordError> {
        let (source, maze) = resolve_task(config)?;
        if config.external.is_none() {
            return Err(RecordError::Config(format!("agent '{}' is not an external agent", config.agent)));
        }
        let agent = Some(AgentKind::External(std::sync::Arc::new(choices)));
        Ok(Simulation { config: config.clone(), source, maze, agent })
    }

    /// Simulates episode `index`.
    pub fn episode(&self, index: usize) -> Result<EpisodeData, RecordError> {
        let config = &self.config;
        let agent = self.agent.as_ref().ok_or_else(|| {
            let who = config.external.as_ref().map_or(String::new(), |e| format!(" {} {}", e.name, e.version));
            RecordError::Config(format!(
                "the run's actions came from the external agent{who}, which vsn cannot re-run; only its recorded episodes replay"
            ))
        })?;
        let seeds = SeedTree::new(config.seed).child("agent").index(index as u64);
        let env = MazeEnv::new(self.maze.clone(), self.source.stream(index))
            .map_err(|e| RecordError::Config(e.to_string()))?;
        let layout_hash = TestSet::maze_hash(&self.source.stream(index).next_maze());
        let mut encoder = config.encoder.as_deref().map(open_encoder).transpose()?;
        // The encoder is frozen: a view seen again in the episode is not encoded again.
        let mut cache = EmbeddingCache::default();
        let mut steps = Vec::new();
        let mut failure = None;
        let played = play_episode(env, agent, &seeds, index, &mut |outcome, choice, env, chain| {
            let scene = env.scene();
            let distance =
                scene.map_or(f64::NAN, |s| reference_distance(s.goal.x - outcome.pose.x, s.goal.z - outcome.pose.z));
            let image_png = if config.images {
                env.observation().and_then(|img| match img.to_png() {
                    Ok(png) => Some(png),
                    Err(e) => {
                        failure = Some(e.to_string());
                        None
                    }
                })
            } else {
                None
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
            let policy = choice.and_then(|c| {
                Some(PolicyStep {
                    probs: c.probs?.into(),
                    value: c.value?,
                    epsilon: c.epsilon,
                    exploratory: c.exploratory.unwrap_or(false),
                })
            });
            steps.push(StepData {
                outcome: *outcome,
                state_hash: chain.digest(),
                distance,
                image_png,
                embedding,
                policy,
            });
        });
        let (result, _) = played.map_err(|e| RecordError::failed("playing", format!("episode {index}: {e}")))?;
        if let Some(message) = failure {
            return Err(RecordError::failed("encoding an observation", message));
        }
        Ok(EpisodeData { index, steps, result, layout_hash, agent_seed: DerivedSeed::of(&seeds) })
    }
}

/// Opens a run's encoder: a model file, or the built-in one.
fn open_encoder(name: &str) -> Result<Encoder, RecordError> {
    let options = EncoderOptions::default();
    let enc = if name == BUILTIN_NAME { Encoder::builtin(options) } else { Encoder::load(Path::new(name), options) };
    enc.map_err(|e| RecordError::Config(e.to_string()))
}

/// The SHA-256 of a run's encoder model (hashed, not loaded).
pub fn encoder_sha256(name: &str) -> Result<String, RecordError> {
    crate::agent::model_sha256(name).map_err(|e| RecordError::Config(e.to_string()))
}

/// The step rows of an episode; `first_index` is the global index of its step 0.
pub fn step_rows(ep: &EpisodeData, first_index: i64) -> Vec<StepRow> {
    ep.steps
        .iter()
        .enumerate()
        .map(|(k, s)| StepRow {
            episode_index: ep.index as i64,
            frame_index: s.outcome.step as i64,
            index: first_index + k as i64,
            timestamp: s.outcome.step as f64 * 0.1,
            action: s.outcome.action.map(|a| i64::from(a.id())),
            reward: s.outcome.reward,
            done: s.outcome.done,
            success: s.outcome.success,
            reached: s.outcome.reached,
            pose: [s.outcome.pose.x, s.outcome.pose.z, s.outcome.pose.dir],
            distance: s.distance,
            state_hash: s.state_hash,
            observation_hash: s.outcome.observation_hash,
            image_png: s.image_png.clone(),
            embedding: s.embedding.clone(),
            policy: s.policy,
        })
        .collect()
}

/// The rows an episode is stored as; `first_index` is the global index of its step 0.
fn rows(ep: &EpisodeData, testset: &str, first_index: i64) -> (Vec<StepRow>, EpisodeRow) {
    let steps = step_rows(ep, first_index);
    let r = &ep.result;
    let row = EpisodeRow {
        episode_index: ep.index as i64,
        maze_index: ep.index as i64,
        testset: testset.to_string(),
        layout_hash: ep.layout_hash.clone(),
        agent_seed: ep.agent_seed.sha256.clone(),
        length: r.steps as i64,
        episode_return: r.reward,
        success: r.success,
        reached: r.reached,
        spl: r.spl,
        dtg: r.dtg,
        path_length: r.path_length,
        shortest_path: r.shortest_path,
        episode_hash: hex(&ep.hash()),
    };
    (steps, row)
}

/// The run's content hash: SHA-256 chained over its episodes' indices and hashes, in order.
pub fn content_hash(episode_hashes: &[String]) -> String {
    let mut h = CanonicalHasher::new("vsn-run-v1");
    for (i, e) in episode_hashes.iter().enumerate() {
        h.u64(i as u64).bytes(e.as_bytes());
    }
    hex(&h.finish())
}

/// Records (or, with `resume`, continues) the run in `dir`; a resumed run's `config` must be
/// its manifest's, and its committed files must pass their checksums. Everything a fresh run
/// needs is checked before anything is created, and a fresh run that fails before its first
/// episode is committed leaves nothing behind. `on_episode` is called as each episode is
/// written. Returns the final manifest.
pub fn record(
    dir: &Path,
    config: RunConfig,
    resume: bool,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest, RecordError> {
    record_as(dir, config, resume, None, on_episode)
}

/// Records the run in `dir` whose agent is the external one that made `choices` (every
/// episode's, played in Python): the same checks, files and hashes as [`record`]. Such a run
/// cannot be resumed, since its agent cannot be asked again.
pub fn record_external(
    dir: &Path,
    config: RunConfig,
    choices: ExternalChoices,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest, RecordError> {
    if config.external.is_none() || config.agent != EXTERNAL_AGENT {
        return Err(RecordError::Config(format!(
            "agent '{}' without an external agent's name (accepted: agent '{EXTERNAL_AGENT}' with one)",
            config.agent
        )));
    }
    record_as(dir, config, false, Some(choices), on_episode)
}

fn record_as(
    dir: &Path,
    config: RunConfig,
    resume: bool,
    external: Option<ExternalChoices>,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest, RecordError> {
    let manifest_path = dir.join("manifest.json");
    if resume {
        let manifest = Manifest::load(&manifest_path)?;
        if manifest.config != config {
            return Err(RecordError::Config(format!(
                "{} was recorded with another configuration; resume it with its manifest's",
                dir.display()
            )));
        }
        if let Some(problem) = super::integrity::check_committed(dir, &manifest, false).into_iter().next() {
            return Err(RecordError::Input(format!(
                "{} is damaged, so it is not resumed: {problem} (run `vsn verify {}`)",
                dir.display(),
                dir.display()
            )));
        }
        let mut writer = RunWriter::open(dir, manifest.clone(), true, on_episode)?;
        for episode in read_committed(dir, &manifest) {
            let (steps, row) = episode?;
            writer.committed(&steps, &row)?;
        }
        return simulate_rest(writer, None);
    }
    if manifest_path.exists() {
        return Err(RecordError::Output {
            path: dir.display().to_string(),
            message: "already holds a run; continue it with --resume or choose another --out".to_string(),
        });
    }
    let (source, _) = resolve_task(&config)?;
    resolve_agent(&config)?;
    let encoder_hash = config.encoder.as_deref().map(encoder_sha256).transpose()?;
    if let Some(name) = config.encoder.as_deref() {
        open_encoder(name)?; // checks the model against the encoder contract
    }
    let layout = FileLayout::of(&config);
    let made: Vec<PathBuf> =
        std::iter::once(dir.to_path_buf()).chain(layout.folders().iter().map(|f| dir.join(f))).collect();
    let existed: Vec<bool> = made.iter().map(|p| p.exists()).collect();
    for folder in &made[1..] {
        std::fs::create_dir_all(folder).map_err(|e| RecordError::io(folder, e))?;
    }
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_string(),
        table_schemas: vec![
            super::tables::STEPS_SCHEMA.to_string(),
            super::tables::EPISODES_SCHEMA.to_string(),
            "vsn.Step/1".to_string(),
            "vsn.EpisodeEvent/1".to_string(),
        ],
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        git_revision: env!("VSN_GIT_REV").to_string(),
        testset_fingerprint: source.fingerprint(config.episodes),
        derived_seeds: config.derived_seeds(),
        config,
        encoder_sha256: encoder_hash,
        completed_episodes: 0,
        content_hash: None,
        created_at: utc_now(),
        files: BTreeMap::new(),
        manifest_sha256: None,
    };
    let result = manifest
        .save(&manifest_path)
        .and_then(|()| RunWriter::open(dir, manifest, false, on_episode))
        .and_then(|writer| simulate_rest(writer, external));
    if result.is_err() && Manifest::load(&manifest_path).is_ok_and(|m| m.completed_episodes == 0) {
        // Nothing was committed: take back what this call created.
        if !existed[0] {
            let _ = std::fs::remove_dir_all(dir);
        } else {
            for (folder, existed) in made.iter().zip(&existed).skip(1) {
                if !existed {
                    let _ = std::fs::remove_dir_all(folder);
                }
            }
            let _ = std::fs::remove_file(dir.join("run.mcap"));
            let _ = std::fs::remove_file(&manifest_path);
        }
    }
    result
}

/// Simulates the episodes a writer still lacks, in parallel batches, and commits them in order;
/// an external agent's run plays `external`.
fn simulate_rest(mut writer: RunWriter, external: Option<ExternalChoices>) -> Result<Manifest, RecordError> {
    let config = writer.manifest.config.clone();
    let simulation = match external {
        Some(choices) => Simulation::external(&config, choices)?,
        None => Simulation::new(&config)?,
    };
    let range = config.episode_range();
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut k = writer.next_episode();
    while k < range.end {
        let upto = (k + batch).min(range.end);
        let episodes = (k..upto).into_par_iter().map(|i| simulation.episode(i)).collect::<Result<Vec<_>, _>>()?;
        for ep in &episodes {
            let (steps, row) = rows(ep, &config.testset, 0);
            writer.push(steps, row)?;
        }
        k = upto;
    }
    writer.finish()
}

/// Writes a run's episodes in order, committing part by part: a part's tables, its MCAP (its
/// own file, or its episodes appended to the growing `run.mcap`), then the manifest with every
/// file's sum. Recording, resuming and merging all write through it.
pub(crate) struct RunWriter<'a> {
    dir: PathBuf,
    manifest: Manifest,
    layout: FileLayout,
    source: MazeSource,
    /// The manifest as created, embedded in every MCAP file.
    manifest_text: String,
    /// The growing `run.mcap` of the one-file-per-episode layout: its writer, running sum and
    /// the path written (`run.mcap.resume` while a resumed run rebuilds it).
    growing: Option<(McapLog, GrowingSum, PathBuf)>,
    resume: bool,
    pending: Vec<(Vec<StepRow>, EpisodeRow)>,
    next_index: i64,
    hashes: Vec<String>,
    on_episode: &'a (dyn Fn() + Sync),
}

impl<'a> RunWriter<'a> {
    /// Starts writing the run in `dir` (whose folders exist) described by `manifest`; with
    /// `resume`, the committed episodes are then handed in by [`RunWriter::committed`].
    pub(crate) fn open(
        dir: &Path,
        manifest: Manifest,
        resume: bool,
        on_episode: &'a (dyn Fn() + Sync),
    ) -> Result<Self, RecordError> {
        let (source, _) = resolve_task(&manifest.config)?;
        let layout = FileLayout::of(&manifest.config);
        let manifest_path = dir.join("manifest.json");
        let manifest_text = serde_json::to_string(&manifest).map_err(|e| RecordError::io(&manifest_path, e))?;
        let growing = if layout.rolling() {
            None
        } else {
            // A resumed run rewrites its MCAP from the stored rows, then continues it; until the
            // new log replaces the old, the manifest keeps the old log's sum.
            let writing = dir.join(if resume { "run.mcap.resume" } else { "run.mcap" });
            Some((McapLog::create(&writing, &manifest_text, source)?, GrowingSum::default(), writing))
        };
        let hashes = Vec::with_capacity(manifest.config.episode_range().len());
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            manifest,
            layout,
            source,
            manifest_text,
            growing,
            resume,
            pending: Vec::new(),
            next_index: 0,
            hashes,
            on_episode,
        })
    }

    /// The next episode the run needs.
    pub(crate) fn next_episode(&self) -> usize {
        self.manifest.config.episode_range().start + self.hashes.len() + self.pending.len()
    }

    /// Takes in an episode a resumed run has committed: its hash and length, and in the
    /// one-file-per-episode layout its part of the rebuilt `run.mcap`.
    pub(crate) fn committed(&mut self, steps: &[StepRow], row: &EpisodeRow) -> Result<(), RecordError> {
        if let Some((log, _, writing)) = &mut self.growing {
            log.write_episode(steps, row, writing)?;
        }
        self.hashes.push(row.episode_hash.clone());
        self.next_index += steps.len() as i64;
        (self.on_episode)();
        Ok(())
    }

    /// Adds the next episode (its steps get the run's next global indices); commits its part
    /// once the part is whole.
    pub(crate) fn push(&mut self, mut steps: Vec<StepRow>, row: EpisodeRow) -> Result<(), RecordError> {
        let k = self.next_episode();
        if row.episode_index != k as i64 {
            return Err(RecordError::Input(format!("episode {} written where episode {k} belongs", row.episode_index)));
        }
        for (n, s) in steps.iter_mut().enumerate() {
            s.index = self.next_index + n as i64;
        }
        self.next_index += steps.len() as i64;
        self.pending.push((steps, row));
        let part = self.layout.part_of(k);
        if k + 1 == self.layout.part_episodes(part).end {
            self.commit_part(part)?;
        }
        Ok(())
    }

    /// Writes the pending episodes (part `part`, whole) and commits them in the manifest.
    fn commit_part(&mut self, part: usize) -> Result<(), RecordError> {
        let pending = std::mem::take(&mut self.pending);
        let dir = &self.dir;
        let names = [self.layout.table_name("steps", part), self.layout.table_name("episodes", part)];
        let steps: Vec<StepRow> = pending.iter().flat_map(|(s, _)| s.iter().cloned()).collect();
        let rows: Vec<EpisodeRow> = pending.iter().map(|(_, r)| r.clone()).collect();
        write_tables(&dir.join(&names[0]), &dir.join(&names[1]), &steps, &rows)?;
        for name in names {
            self.manifest.files.insert(name.clone(), sum(&dir.join(&name))?);
        }
        match &mut self.growing {
            Some((log, log_sum, writing)) => {
                for (steps, row) in &pending {
                    log.write_episode(steps, row, writing)?;
                }
                if !self.resume {
                    self.manifest.files.insert("run.mcap".to_string(), log_sum.update(writing)?);
                }
            }
            None => {
                let name = self.layout.log_name(part);
                let path = dir.join(&name);
                let tmp = path.with_extension("mcap.tmp");
                let mut log = McapLog::create(&tmp, &self.manifest_text, self.source)?;
                for (steps, row) in &pending {
                    log.write_episode(steps, row, &tmp)?;
                }
                log.finish(&tmp)?;
                std::fs::rename(&tmp, &path).map_err(|e| RecordError::io(&path, e))?;
                self.manifest.files.insert(name, sum(&path)?);
            }
        }
        self.hashes.extend(rows.iter().map(|r| r.episode_hash.clone()));
        self.manifest.completed_episodes = self.hashes.len();
        self.manifest.save(&self.dir.join("manifest.json"))?;
        for _ in &rows {
            (self.on_episode)();
        }
        Ok(())
    }

    /// Closes the run once every episode is in: the MCAP summary, the content hash.
    pub(crate) fn finish(mut self) -> Result<Manifest, RecordError> {
        let range = self.manifest.config.episode_range();
        if self.hashes.len() != range.len() || !self.pending.is_empty() {
            return Err(RecordError::Input(format!(
                "the run ends after {} of its {} episodes",
                self.hashes.len() + self.pending.len(),
                range.len()
            )));
        }
        if let Some((log, mut log_sum, writing)) = self.growing.take() {
            log.finish(&writing)?;
            let log_final = log_sum.update(&writing)?;
            let mcap_path = self.dir.join("run.mcap");
            if self.resume {
                std::fs::rename(&writing, &mcap_path).map_err(|e| RecordError::io(&mcap_path, e))?;
            }
            self.manifest.files.insert("run.mcap".to_string(), log_final);
        }
        self.manifest.completed_episodes = range.len();
        self.manifest.content_hash = Some(content_hash(&self.hashes));
        self.manifest.save(&self.dir.join("manifest.json"))?;
        Ok(self.manifest)
    }
}

/// The size and SHA-256 of a whole file just written.
pub(crate) fn sum(path: &Path) -> Result<FileSum, RecordError> {
    FileSum::of(path, None)?.ok_or_else(|| RecordError::io(path, "the file shrank while being read"))
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ` (only for the manifest's `created_at`).
pub(crate) fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}
