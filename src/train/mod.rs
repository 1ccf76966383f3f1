//! Training the paper's agent: rollouts from several envs (`rollout`), PPO (`ppo`), action
//! selection and the ε schedule (`select`), driven update by update into a training run
//! directory:
//!
//! ```text
//! train.json                        the resolved configuration and the run's identity
//! checkpoints/update-NNNNNN.safetensors   parameters + Adam moments (every `checkpoint_every`)
//! checkpoints/update-NNNNNN.json    the state to resume from (env positions, Adam steps, hashes)
//! updates.parquet                   one row per update (losses, KL, clip fraction, ε, success, ...)
//! steps/update-NNNNNN.parquet       every env step of the update's rollout (`journal`)
//! log/update-NNNNNN.mcap            the same steps and the update's row as MCAP
//! episodes/update-NNNNNN.parquet    each episode's maze (layout hash) and results
//! ```
//!
//! A checkpoint lists the size and SHA-256 of every update file before it and a hash of the
//! updates table's rows, so `verify` finds damage without re-executing, and `replay`
//! re-executes a range of updates from a checkpoint and compares every step with the record.
//!
//! Everything random comes from the run's `SeedTree`: initial weights (`init/NAME`), each env's
//! mazes (`train/mazes/E`), exploration (`train/update/U/explore/E/episode/J`) and minibatch
//! order (`train/update/U/shuffle/EPOCH`); so the same configuration gives the same
//! checkpoints on 1 or 2 threads, and a resumed run continues exactly.

mod config;
mod golden;
mod journal;
mod ppo;
mod replay;
mod rollout;
mod schedule;

pub use config::{TaskConfig, TrainConfig};
pub use golden::{GoldenCopy, write_golden_copy};
pub use journal::{TRAIN_EPISODES_SCHEMA, TRAIN_STEPS_SCHEMA, TrainEpisode, TrainStep, read_steps};
pub use ppo::{Adam, EpisodeSamples, PpoConfig, RatioOf, Sample, UpdateStats, gae};
pub use replay::{TrainIntegrity, TrainReplay, replay_training, verify_training};
pub use rollout::{Rollout, TrainEnv, collect};
pub use schedule::EpsilonSchedule;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch};
use candle_core::{Device, Tensor};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use thiserror::Error;

use crate::agent::{ActorCritic, Features, PolicyError};
use crate::env::EnvError;
use crate::record::{FileSum, RecordError};
use crate::seed::SeedTree;

/// Schema of `train.json`.
pub const TRAIN_SCHEMA: &str = "vsn.train/1";
/// Schema of the updates table.
pub const UPDATES_SCHEMA: &str = "vsn.updates/1";

/// Errors of the training stage.
#[derive(Debug, Error)]
pub enum TrainError {
    /// A configuration that cannot run, or a run directory that does not fit it.
    #[error("training: {0}")]
    Config(String),
    /// The environment refused its configuration.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The network failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// A file of the run.
    #[error(transparent)]
    Record(#[from] RecordError),
}

impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        TrainError::Policy(PolicyError::Tensor(e))
    }
}

/// One row of the updates table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UpdateRow {
    /// Update index, from 0.
    pub update: i64,
    /// Env steps so far, this update's included.
    pub env_steps: i64,
    /// Episodes in this update.
    pub episodes: i64,
    /// Their success rate (the reference's flag).
    pub success: f64,
    /// Their mean return.
    pub episode_return: f64,
    /// Their mean steps per episode.
    pub steps_per_episode: f64,
    /// ε during the update.
    pub epsilon: f64,
    /// Share of exploratory actions.
    pub exploratory: f64,
    /// What PPO measured.
    #[serde(flatten)]
    pub stats: UpdateStats,
}

/// The state a checkpoint resumes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Updates done.
    pub updates_done: usize,
    /// Episodes each env has started.
    pub env_episodes: Vec<u64>,
    /// Adam steps of the actor and the critic.
    pub adam_steps: [u64; 2],
    /// SHA-256 of the parameters ([`ActorCritic::params_sha256`]).
    pub params_sha256: String,
    /// The weights file and its size and SHA-256.
    pub weights: FileSum,
    /// SHA-256 over the updates table's rows up to this checkpoint (none in runs made before
    /// vsn recorded it).
    #[serde(default)]
    pub updates_sha256: Option<String>,
    /// Every update file before this checkpoint (`steps/…`, `log/…`), by name.
    #[serde(default)]
    pub files: BTreeMap<String, FileSum>,
    /// `train.json`'s size and SHA-256 (none in runs made before vsn recorded them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_json: Option<FileSum>,
    /// `updates.parquet`'s size and SHA-256 as this checkpoint left it (later updates rewrite it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub updates_file: Option<FileSum>,
    /// Set in a golden copy of the run ([`write_golden_copy`]): this checkpoint only, its step
    /// records left behind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub golden: Option<GoldenCopy>,
    /// SHA-256 of this state written without this field: the checkpoint file's own seal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_sha256: Option<String>,
}

impl CheckpointState {
    /// The SHA-256 `state_sha256` must hold: of the state as written, without the seal.
    pub fn own_sha256(&self) -> Result<String, serde_json::Error> {
        let bare = CheckpointState { state_sha256: None, ..self.clone() };
        Ok(crate::hash::hex(&sha2::Sha256::digest(serde_json::to_string_pretty(&bare)?.as_bytes())))
    }
}

/// `train.json`: a training run's configuration and identity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainManifest {
    /// [`TRAIN_SCHEMA`].
    pub schema: String,
    /// `vsn` version.
    pub vsn_version: String,
    /// The configuration.
    pub config: TrainConfig,
    /// SHA-256 of the initial parameters.
    pub initial_params_sha256: String,
    /// SHA-256 of the features' encoder model, when they have one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features_sha256: Option<String>,
}

/// The live state of a training run.
pub struct Trainer {
    dir: PathBuf,
    config: TrainConfig,
    net: ActorCritic,
    actor_opt: Adam,
    critic_opt: Adam,
    envs: Vec<TrainEnv>,
    rows: Vec<UpdateRow>,
    /// The update files written so far, by name.
    files: BTreeMap<String, FileSum>,
    /// The observation features.
    features: Features,
    /// `train.json` as written (the MCAP logs carry it).
    train_json: String,
    env_steps: i64,
    seconds: [f64; 3],
}

impl Trainer {
    /// Starts a new run in `dir` (which must not hold one).
    pub fn create(dir: &Path, config: TrainConfig) -> Result<Self, TrainError> {
        config.check()?;
        if dir.join("train.json").exists() {
            return Err(TrainError::Config(format!("{} already holds a training run; use --resume", dir.display())));
        }
        let features = config.features()?;
        let net = ActorCritic::new(config.shape(&features), &SeedTree::new(config.seed).child("init"))?;
        let manifest = TrainManifest {
            schema: TRAIN_SCHEMA.to_string(),
            vsn_version: env!("CARGO_PKG_VERSION").to_string(),
            config: config.clone(),
            initial_params_sha256: net.params_sha256()?,
            features_sha256: config.features_sha256()?,
        };
        prepare_folders(dir, &config)?;
        write_json(&dir.join("train.json"), &manifest)?;
        Trainer::open_at(dir, 0, dir)
    }

    /// Reopens the run in `dir` at its latest checkpoint.
    pub fn resume(dir: &Path) -> Result<Self, TrainError> {
        read_manifest(dir)?;
        let at = latest_checkpoint(dir)?.map_or(0, |s| s.updates_done);
        Trainer::open_at(dir, at, dir)
    }

    /// The run in `run` as it was after `at` updates (0, or a checkpoint's), writing what it
    /// does next into `out` (the run itself to resume it; another folder to replay it).
    pub fn open_at(run: &Path, at: usize, out: &Path) -> Result<Self, TrainError> {
        let manifest = read_manifest(run)?;
        let config = manifest.config;
        config.check()?;
        if config.features_sha256()? != manifest.features_sha256 {
            return Err(TrainError::Config(format!(
                "{}: the encoder of '{}' is not the file the run was trained with (SHA-256 differs)",
                run.join("train.json").display(),
                config.features
            )));
        }
        let features = config.features()?;
        let net = ActorCritic::new(config.shape(&features), &SeedTree::new(config.seed).child("init"))?;
        if net.params_sha256()? != manifest.initial_params_sha256 {
            return Err(TrainError::Config(format!(
                "{}: the initial parameters do not hash as recorded (another vsn or CPU?)",
                run.join("train.json").display()
            )));
        }
        let rows = read_updates(&run.join("updates.parquet"))?;
        if rows.len() < at {
            return Err(TrainError::Config(format!(
                "{} records {} updates, fewer than the {at} to start from",
                run.display(),
                rows.len()
            )));
        }
        let state = if at == 0 { None } else { Some(checkpoint_state(run, at)?) };
        let env_episodes = state.as_ref().map_or_else(|| vec![0; config.envs], |s| s.env_episodes.clone());
        if env_episodes.len() != config.envs {
            return Err(TrainError::Config(format!(
                "checkpoint {at} has {} envs, the run {}",
                env_episodes.len(),
                config.envs
            )));
        }
        let envs = env_episodes
            .iter()
            .enumerate()
            .map(|(e, &n)| TrainEnv::new(&config, config.seed, e, n))
            .collect::<Result<Vec<_>, _>>()?;
        let (actor_opt, critic_opt) = (
            Adam::new(net.param_dims(true), config.ppo.actor_lr),
            Adam::new(net.param_dims(false), config.ppo.critic_lr),
        );
        let rows: Vec<UpdateRow> = rows.into_iter().take(at).collect();
        let env_steps = rows.last().map_or(0, |r| r.env_steps);
        if out != run {
            prepare_folders(out, &config)?;
        }
        let train_json =
            std::fs::read_to_string(run.join("train.json")).map_err(|e| RecordError::io(&run.join("train.json"), e))?;
        let mut trainer = Trainer {
            dir: out.to_path_buf(),
            config,
            net,
            actor_opt,
            critic_opt,
            envs,
            rows,
            files: BTreeMap::new(),
            features,
            train_json,
            env_steps,
            seconds: [0.0; 3],
        };
        if let Some(state) = &state {
            let path = run.join(checkpoint_name(at, "safetensors"));
            let found = FileSum::of(&path, None)?;
            if found.as_ref() != Some(&state.weights) {
                return Err(TrainError::Config(format!(
                    "{} does not match its checkpoint record (damaged)",
                    path.display()
                )));
            }
            let tensors: BTreeMap<String, Tensor> =
                candle_core::safetensors::load(&path, &Device::Cpu)?.into_iter().collect();
            trainer.net.load_tensors(&tensors, &path)?;
            trainer.actor_opt.restore("adam.actor", &tensors, state.adam_steps[0])?;
            trainer.critic_opt.restore("adam.critic", &tensors, state.adam_steps[1])?;
            if trainer.net.params_sha256()? != state.params_sha256 {
                return Err(TrainError::Config(format!("{}: parameters do not hash as recorded", path.display())));
            }
            trainer.files = state.files.clone();
        }
        Ok(trainer)
    }

    /// Updates done so far.
    pub fn updates_done(&self) -> usize {
        self.rows.len()
    }

    /// The rows of the updates done so far, in order.
    pub fn updates(&self) -> &[UpdateRow] {
        &self.rows
    }

    /// Env steps taken so far.
    pub fn env_steps(&self) -> i64 {
        self.env_steps
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Wall-clock seconds of the last update's rollout, of its PPO optimisation and of
    /// writing its records (steps, log, updates table, checkpoint), for progress and
    /// benchmarks only.
    pub fn last_seconds(&self) -> [f64; 3] {
        self.seconds
    }

    /// The network.
    pub fn net(&self) -> &ActorCritic {
        &self.net
    }

    /// Runs the next update: a rollout, PPO, the updates table, a checkpoint when due.
    pub fn step(&mut self) -> Result<&UpdateRow, TrainError> {
        let u = self.rows.len();
        let seeds = SeedTree::new(self.config.seed).child("train").child("update").index(u as u64);
        let eps = self.config.epsilon.at(u);
        let selection = self.config.selection(eps)?;
        // Wall-clock time is only reported (`seconds`), never written into the run.
        let clock = std::time::Instant::now();
        let rollout_of = (selection, self.config.ppo.ratio);
        let mut rollout =
            collect(&self.net, &mut self.envs, &self.features, rollout_of, self.config.steps_per_update, &seeds)?;
        let collected = clock.elapsed().as_secs_f64();
        if self.config.ppo.anneal_lr {
            let left = 1.0 - u as f64 / self.config.updates as f64;
            self.actor_opt.set_lr(self.config.ppo.actor_lr * left);
            self.critic_opt.set_lr(self.config.ppo.critic_lr * left);
        }
        let stats = ppo::update(
            &self.net,
            (&mut self.actor_opt, &mut self.critic_opt),
            &rollout.episodes,
            &self.config.ppo,
            &seeds,
        )?;
        let trained = clock.elapsed().as_secs_f64();
        self.env_steps += rollout.steps as i64;
        let n = rollout.results.len().max(1) as f64;
        self.rows.push(UpdateRow {
            update: u as i64,
            env_steps: self.env_steps,
            episodes: rollout.results.len() as i64,
            success: rollout.results.iter().filter(|r| r.success).count() as f64 / n,
            episode_return: rollout.results.iter().map(|r| r.reward).sum::<f64>() / n,
            steps_per_episode: rollout.results.iter().map(|r| r.steps as f64).sum::<f64>() / n,
            epsilon: selection.epsilon().unwrap_or(f64::NAN),
            exploratory: rollout.exploratory as f64 / rollout.steps.max(1) as f64,
            stats,
        });
        if self.config.record_steps {
            let steps: Vec<TrainStep> = std::mem::take(&mut rollout.records)
                .into_iter()
                .flatten()
                .map(|s| TrainStep { update: u as i64, ..s })
                .collect();
            let episodes: Vec<TrainEpisode> = std::mem::take(&mut rollout.house_episode_rows)
                .into_iter()
                .map(|e| TrainEpisode { update: u as i64, ..e })
                .collect();
            // The three files at once, each written and then summed.
            let names = update_files(u);
            let (dir, actions, row) = (&self.dir, self.net.shape().actions, &self.rows[u]);
            let write = |k: usize| -> Result<FileSum, TrainError> {
                let path = dir.join(&names[k]);
                match k {
                    0 => journal::write_steps(&path, &steps, actions)?,
                    1 => journal::write_log(&path, &self.train_json, &steps, row)?,
                    _ => journal::write_episodes(&path, &episodes)?,
                }
                Ok(FileSum::of(&path, None)?.ok_or_else(|| RecordError::io(&path, "vanished after writing"))?)
            };
            let sums = (0..names.len()).into_par_iter().map(write).collect::<Result<Vec<_>, _>>()?;
            self.files.extend(names.into_iter().zip(sums));
        }
        write_updates(&self.dir.join("updates.parquet"), &self.rows)?;
        let done = self.rows.len();
        if done.is_multiple_of(self.config.checkpoint_every) || done == self.config.updates {
            self.checkpoint()?;
        }
        self.seconds = [collected, trained - collected, clock.elapsed().as_secs_f64() - trained];
        Ok(&self.rows[done - 1])
    }

    /// Saves the parameters and optimiser state after the updates done so far.
    pub fn checkpoint(&self) -> Result<CheckpointState, TrainError> {
        let u = self.rows.len();
        let path = self.dir.join(checkpoint_name(u, "safetensors"));
        let mut tensors: BTreeMap<String, Tensor> = self.net.tensors();
        tensors.extend(self.actor_opt.state("adam.actor")?);
        tensors.extend(self.critic_opt.state("adam.critic")?);
        let tmp = path.with_extension("safetensors.tmp");
        candle_core::safetensors::save(&tensors.into_iter().collect(), &tmp)?;
        std::fs::rename(&tmp, &path).map_err(|e| RecordError::io(&path, e))?;
        let sum = |path: &Path| FileSum::of(path, None)?.ok_or_else(|| RecordError::io(path, "vanished after writing"));
        let mut state = CheckpointState {
            updates_done: u,
            env_episodes: self.envs.iter().map(|e| e.episodes).collect(),
            adam_steps: [self.actor_opt.t, self.critic_opt.t],
            params_sha256: self.net.params_sha256()?,
            weights: sum(&path)?,
            updates_sha256: Some(updates_sha256(&self.rows)),
            files: self.files.clone(),
            // The run's own train.json (a replay's scratch folder has none; the text is the file's).
            train_json: Some(FileSum::of_bytes(self.train_json.as_bytes())),
            updates_file: Some(sum(&self.dir.join("updates.parquet"))?),
            golden: None,
            state_sha256: None,
        };
        state.state_sha256 = Some(state.own_sha256().map_err(|e| RecordError::io(&path, e))?);
        write_json(&path.with_extension("json"), &state)?;
        Ok(state)
    }
}

/// The files of update `u`: its steps table, its MCAP log and its episodes table.
pub fn update_files(u: usize) -> [String; 3] {
    [
        format!("steps/update-{u:06}.parquet"),
        format!("log/update-{u:06}.mcap"),
        format!("episodes/update-{u:06}.parquet"),
    ]
}

/// The checkpoint file after `u` updates, with extension `ext` (`safetensors` or `json`).
fn checkpoint_name(u: usize, ext: &str) -> String {
    format!("checkpoints/update-{u:06}.{ext}")
}

/// SHA-256 over the canonical JSON of `rows`, in order.
pub fn updates_sha256(rows: &[UpdateRow]) -> String {
    let mut h = crate::hash::CanonicalHasher::new("vsn-updates-v1");
    for row in rows {
        h.bytes(serde_json::to_string(row).unwrap_or_default().as_bytes());
    }
    crate::hash::hex(&h.finish())
}

/// Creates a run's folders.
fn prepare_folders(dir: &Path, config: &TrainConfig) -> Result<(), TrainError> {
    let folders: &[&str] =
        if config.record_steps { &["checkpoints", "steps", "log", "episodes"] } else { &["checkpoints"] };
    for f in folders {
        std::fs::create_dir_all(dir.join(f)).map_err(|e| RecordError::io(&dir.join(f), e))?;
    }
    Ok(())
}

/// The name of the seed group the training run in `dir` belongs to: a sweep's folder for its
/// runs `DIR/seed-K` (`vsn train --seeds`), else the run's own folder name.
pub fn seed_group_name(dir: &Path) -> String {
    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string());
    let in_sweep = name.strip_prefix("seed-").is_some_and(|k| k.parse::<u64>().is_ok());
    match dir.parent().and_then(Path::file_name) {
        Some(parent) if in_sweep => parent.to_string_lossy().to_string(),
        _ => name,
    }
}

/// Reads `train.json`.
pub fn read_manifest(dir: &Path) -> Result<TrainManifest, TrainError> {
    let path = dir.join("train.json");
    if !path.is_file() {
        return Err(TrainError::Config(not_a_training_run(dir)));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| RecordError::io(&path, e))?;
    let manifest: TrainManifest = serde_json::from_str(&text).map_err(|e| RecordError::corrupt(&path, e))?;
    if manifest.schema != TRAIN_SCHEMA {
        return Err(RecordError::Version {
            path: path.display().to_string(),
            found: manifest.schema,
            expected: TRAIN_SCHEMA.to_string(),
        }
        .into());
    }
    Ok(manifest)
}

/// The checkpoint after `u` updates in `dir`.
pub fn checkpoint_state(dir: &Path, u: usize) -> Result<CheckpointState, TrainError> {
    let path = dir.join(checkpoint_name(u, "json"));
    if !path.exists() {
        let have = checkpoints(dir)?;
        return Err(TrainError::Config(format!(
            "{} has no checkpoint after {u} updates (accepted: 0{})",
            dir.display(),
            have.iter().map(|n| format!(", {n}")).collect::<String>()
        )));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| RecordError::io(&path, e))?;
    Ok(serde_json::from_str(&text).map_err(|e| RecordError::corrupt(&path, e))?)
}

/// The update counts of the checkpoints in `dir`, ascending.
pub fn checkpoints(dir: &Path) -> Result<Vec<usize>, TrainError> {
    let folder = dir.join("checkpoints");
    let mut found: Vec<usize> = std::fs::read_dir(&folder)
        .map_err(|e| RecordError::io(&folder, e))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter_map(|n| n.strip_prefix("update-")?.strip_suffix(".json")?.parse().ok())
        .collect();
    found.sort_unstable();
    Ok(found)
}

/// The checkpoint with the most updates in `dir`, if any.
pub fn latest_checkpoint(dir: &Path) -> Result<Option<CheckpointState>, TrainError> {
    checkpoints(dir)?.last().map(|&u| checkpoint_state(dir, u)).transpose()
}

/// Writes `value` as pretty JSON through a temporary file and a rename, so a kill never leaves
/// half a checkpoint's state (or train.json) behind.
fn write_json(path: &Path, value: &impl Serialize) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RecordError::io(path, e))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e).into())
}

/// Writes the updates table.
fn write_updates(path: &Path, rows: &[UpdateRow]) -> Result<(), TrainError> {
    let int = |f: fn(&UpdateRow) -> i64| Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>())) as ArrayRef;
    let float =
        |f: fn(&UpdateRow) -> f64| Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>())) as ArrayRef;
    let batch = RecordBatch::try_from_iter([
        ("update", int(|r| r.update)),
        ("env_steps", int(|r| r.env_steps)),
        ("episodes", int(|r| r.episodes)),
        ("success", float(|r| r.success)),
        ("episode_return", float(|r| r.episode_return)),
        ("steps_per_episode", float(|r| r.steps_per_episode)),
        ("epsilon", float(|r| r.epsilon)),
        ("exploratory", float(|r| r.exploratory)),
        ("actor_loss", float(|r| r.stats.actor_loss)),
        ("critic_loss", float(|r| r.stats.critic_loss)),
        ("entropy", float(|r| r.stats.entropy)),
        ("approx_kl", float(|r| r.stats.approx_kl)),
        ("clip_fraction", float(|r| r.stats.clip_fraction)),
        ("explained_variance", float(|r| r.stats.explained_variance)),
    ])
    .map_err(|e| RecordError::io(path, e))?;
    crate::record::write_batch(path, &batch, UPDATES_SCHEMA)?;
    Ok(())
}

/// Reads the updates table (empty when there is none yet).
pub fn read_updates(path: &Path) -> Result<Vec<UpdateRow>, TrainError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let batches = crate::record::read_batches(path, UPDATES_SCHEMA)?;
    let mut rows = Vec::new();
    for b in &batches {
        let int = |name: &str| -> Result<Vec<i64>, TrainError> {
            let col = b.column_by_name(name).and_then(|c| c.as_any().downcast_ref::<Int64Array>());
            Ok(col.ok_or_else(|| RecordError::corrupt(path, format!("column '{name}' missing")))?.values().to_vec())
        };
        let float = |name: &str| -> Result<Vec<f64>, TrainError> {
            let col = b.column_by_name(name).and_then(|c| c.as_any().downcast_ref::<Float64Array>());
            Ok(col.ok_or_else(|| RecordError::corrupt(path, format!("column '{name}' missing")))?.values().to_vec())
        };
        let (update, env_steps, episodes) = (int("update")?, int("env_steps")?, int("episodes")?);
        let f: Vec<Vec<f64>> = [
            "success",
            "episode_return",
            "steps_per_episode",
            "epsilon",
            "exploratory",
            "actor_loss",
            "critic_loss",
            "entropy",
            "approx_kl",
            "clip_fraction",
            "explained_variance",
        ]
        .iter()
        .map(|n| float(n))
        .collect::<Result<_, _>>()?;
        for i in 0..update.len() {
            rows.push(UpdateRow {
                update: update[i],
                env_steps: env_steps[i],
                episodes: episodes[i],
                success: f[0][i],
                episode_return: f[1][i],
                steps_per_episode: f[2][i],
                epsilon: f[3][i],
                exploratory: f[4][i],
                stats: UpdateStats {
                    actor_loss: f[5][i],
                    critic_loss: f[6][i],
                    entropy: f[7][i],
                    approx_kl: f[8][i],
                    clip_fraction: f[9][i],
                    explained_variance: f[10][i],
                },
            });
        }
    }
    Ok(rows)
}

/// What to say of a folder that is not a training run.
fn not_a_training_run(dir: &Path) -> String {
    if dir.is_dir() {
        if crate::record::is_training_run(dir) {
            return format!(
                "{}: missing (the folder holds a training run's updates.parquet or checkpoints, so the run is damaged)",
                dir.join("train.json").display()
            );
        }
        let what =
            if dir.join("manifest.json").is_file() { " (it is a recorded run: vsn record/eval --out)" } else { "" };
        format!("not a training run: {} has no train.json{what}", dir.display())
    } else {
        format!(
            "not a training run: {} does not exist (accepted: a folder vsn train wrote, with its train.json)",
            dir.display()
        )
    }
}
