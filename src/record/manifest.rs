//! `manifest.json`: everything needed to re-execute a run, and its identity.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::RecordError;
use crate::agent::AgentKind;
use crate::env::MazeConfig;
use crate::hash::hex;
use crate::seed::SeedTree;
use crate::world::{MazeSource, TestSetName};

/// Schema of the manifest this build writes and reads (2: with file checksums).
pub const MANIFEST_SCHEMA: &str = "vsn.manifest/2";

/// The running size and SHA-256 of a file that only grows (the MCAP log while it is written):
/// each [`GrowingSum::update`] reads just the bytes appended since the last, so committing
/// every episode does not hash the whole log again. As a writer, it sums what is written to it
/// (content compared by its sum and never stored, as a house log that `verify` rebuilds).
#[derive(Clone, Debug, Default)]
pub(crate) struct GrowingSum {
    hasher: Sha256,
    size: u64,
}

impl GrowingSum {
    /// Takes in what was appended to `path` and returns the whole file's sum so far.
    pub(crate) fn update(&mut self, path: &Path) -> Result<FileSum, RecordError> {
        use std::io::{Seek, SeekFrom};
        let mut file = std::fs::File::open(path).map_err(|e| RecordError::io(path, e))?;
        file.seek(SeekFrom::Start(self.size)).map_err(|e| RecordError::io(path, e))?;
        let mut buf = vec![0u8; 1 << 16];
        loop {
            let n = file.read(&mut buf).map_err(|e| RecordError::io(path, e))?;
            if n == 0 {
                break;
            }
            self.hasher.update(&buf[..n]);
            self.size += n as u64;
        }
        Ok(self.sum())
    }

    /// The size and SHA-256 of everything taken in so far.
    pub(crate) fn sum(&self) -> FileSum {
        FileSum { size: self.size, sha256: hex(&self.hasher.clone().finalize()) }
    }
}

impl std::io::Write for GrowingSum {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.hasher.update(buf);
        self.size += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The size and SHA-256 of a committed file of a run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    /// Bytes.
    pub size: u64,
    /// SHA-256 of those bytes, hex.
    pub sha256: String,
}

impl FileSum {
    /// The size and SHA-256 of the first `limit` bytes of `path` (all of it when `None`), or
    /// `None` when the file is shorter than `limit`.
    pub fn of(path: &Path, limit: Option<u64>) -> Result<Option<FileSum>, RecordError> {
        let file = std::fs::File::open(path).map_err(|e| RecordError::io(path, e))?;
        let mut reader = std::io::BufReader::new(file).take(limit.unwrap_or(u64::MAX));
        let mut h = Sha256::new();
        let mut buf = vec![0u8; 1 << 16];
        let mut size = 0u64;
        loop {
            let n = reader.read(&mut buf).map_err(|e| RecordError::io(path, e))?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
            size += n as u64;
        }
        if limit.is_some_and(|l| size < l) {
            return Ok(None);
        }
        Ok(Some(FileSum { size, sha256: hex(&h.finalize()) }))
    }

    /// The size and SHA-256 of `bytes` (a file's content held in memory).
    pub fn of_bytes(bytes: &[u8]) -> FileSum {
        FileSum { size: bytes.len() as u64, sha256: hex(&Sha256::digest(bytes)) }
    }
}

/// The resolved configuration of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Test set name (`paper-s3`, ...).
    pub testset: String,
    /// Agent name.
    pub agent: String,
    /// Root seed.
    pub seed: u64,
    /// Reward name.
    pub reward: String,
    /// Forward step, metres.
    pub forward_step: f64,
    /// Turn step, degrees.
    pub turn_step: f64,
    /// Step limit.
    pub max_steps: usize,
    /// Observation size `[width, height]`, if observations are rendered.
    pub observe: Option<[usize; 2]>,
    /// Whether observation images are stored (Parquet and MCAP).
    pub images: bool,
    /// Number of episodes (test mazes 0..episodes).
    pub episodes: usize,
    /// Encoder whose embeddings are stored: a model file, or `builtin:tiny`.
    #[serde(default)]
    pub encoder: Option<String>,
    /// The part of the episodes this run records, when it is one shard of a larger run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The mazes are the run's own seeded stream of `testset`'s size (`vsn record --mazes`),
    /// not the test set's.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub maze_stream: bool,
    /// Episodes per Parquet and MCAP file (1: a file per episode and one growing `run.mcap`).
    #[serde(default = "one_per_file", skip_serializing_if = "is_one_per_file")]
    pub episodes_per_file: usize,
    /// The trained policy the agent acts with, when `agent` is `policy`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyRef>,
    /// The external agent (a Python policy) whose recorded actions the run holds, when `agent`
    /// is `external`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalRef>,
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

/// A trained policy a run's agent acts with: which checkpoint, checked by its parameters' hash,
/// and how it picks actions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyRef {
    /// The checkpoint file (absolute, so the run replays from any directory).
    pub checkpoint: String,
    /// SHA-256 of its parameters.
    pub params_sha256: String,
    /// The action selection, by name (`egreedy:0.2`, `argmax`, ...).
    pub selection: String,
}

fn one_per_file() -> usize {
    1
}

fn is_one_per_file(n: &usize) -> bool {
    *n == 1
}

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
    pub fn range(self, episodes: usize, per_file: usize) -> std::ops::Range<usize> {
        let per_file = per_file.max(1);
        let parts = episodes.div_ceil(per_file);
        let edge = |i: usize| (i * parts / self.count * per_file).min(episodes);
        edge(self.index)..edge(self.index + 1)
    }
}

impl RunConfig {
    /// The run configuration of `agent` from root seed `seed` on every maze of `testset` under
    /// `maze`: no images or embeddings, one file per episode. A policy is named by its file's
    /// absolute path (so the run replays from any directory) and its hash; an external agent by
    /// the name and version its user gave.
    pub fn of(agent: &AgentKind, seed: u64, testset: TestSetName, maze: &MazeConfig) -> Result<Self, RecordError> {
        let absolute =
            |path: &Path| path.canonicalize().map(|p| p.display().to_string()).map_err(|e| RecordError::io(path, e));
        let (name, policy, external) = match agent {
            AgentKind::Random => ("random", None, None),
            #[cfg(feature = "train")]
            AgentKind::Policy(p, mode) => {
                let checkpoint = absolute(&p.checkpoint)?;
                (
                    "policy",
                    Some(PolicyRef { checkpoint, params_sha256: p.params_sha256.clone(), selection: mode.name() }),
                    None,
                )
            }
            AgentKind::Onnx(p, mode) => {
                let checkpoint = absolute(&p.path)?;
                (
                    "policy",
                    Some(PolicyRef { checkpoint, params_sha256: p.sha256.clone(), selection: mode.name() }),
                    None,
                )
            }
            AgentKind::External(c) => (
                super::run::EXTERNAL_AGENT,
                None,
                Some(ExternalRef { name: c.name.clone(), version: c.version.clone() }),
            ),
        };
        Ok(RunConfig {
            testset: testset.name(),
            agent: name.to_string(),
            seed,
            reward: maze.reward.name().to_string(),
            forward_step: maze.forward_step,
            turn_step: maze.turn_step,
            max_steps: maze.max_steps,
            observe: maze.observation.map(|r| [r.width, r.height]),
            images: false,
            episodes: crate::world::TESTSET_MAZES,
            encoder: None,
            shard: None,
            maze_stream: false,
            episodes_per_file: 1,
            policy,
            external,
        })
    }

    /// The agent seed of every episode of the run (all of them, shard or not), then, for a run
    /// on its own maze stream, every episode's maze seed.
    pub fn derived_seeds(&self) -> Vec<DerivedSeed> {
        let agent = SeedTree::new(self.seed).child("agent");
        let mut seeds: Vec<_> = (0..self.episodes).map(|k| DerivedSeed::of(&agent.index(k as u64))).collect();
        if let Ok(source) = MazeSource::new(&self.testset, self.maze_stream, self.seed) {
            seeds.extend((0..self.episodes).filter_map(|k| source.maze_seed(k)).map(|node| DerivedSeed::of(&node)));
        }
        seeds
    }

    /// Where the run's mazes come from.
    pub fn maze_source(&self) -> Result<MazeSource, RecordError> {
        MazeSource::new(&self.testset, self.maze_stream, self.seed).map_err(|e| RecordError::Config(e.to_string()))
    }

    /// The agent as people read it: `external NAME VERSION` for an external agent, `policy
    /// (SELECTION)` for a policy, else its name.
    pub fn agent_label(&self) -> String {
        match (&self.external, &self.policy) {
            (Some(e), _) => format!("{} {} {}", self.agent, e.name, e.version),
            (None, Some(p)) => format!("{} ({})", self.agent, p.selection),
            (None, None) => self.agent.clone(),
        }
    }

    /// The episodes this run records: all of them, or its shard's.
    pub fn episode_range(&self) -> std::ops::Range<usize> {
        self.shard.map_or(0..self.episodes, |s| s.range(self.episodes, self.episodes_per_file))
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

/// The run manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Manifest schema ([`MANIFEST_SCHEMA`]).
    pub schema: String,
    /// Schemas of the Parquet tables and MCAP channels.
    pub table_schemas: Vec<String>,
    /// `vsn` version that wrote the run.
    pub vsn_version: String,
    /// Git revision of that build.
    pub git_revision: String,
    /// The configuration.
    pub config: RunConfig,
    /// Test-set fingerprint.
    pub testset_fingerprint: String,
    /// Derived seeds, in episode order.
    pub derived_seeds: Vec<DerivedSeed>,
    /// SHA-256 of the encoder file, when an encoder is used.
    pub encoder_sha256: Option<String>,
    /// Episodes completed so far (the first of [`RunConfig::episode_range`]).
    pub completed_episodes: usize,
    /// The run's content hash (chained episode hashes), once complete.
    pub content_hash: Option<String>,
    /// When the run was created (the only wall-clock field; never hashed or compared).
    pub created_at: String,
    /// Every committed file of the run but the manifest (path relative to the run directory,
    /// `/`-separated), with its size and SHA-256 as of the last committed episode. The MCAP
    /// log grows: its entry covers its first `size` bytes.
    pub files: BTreeMap<String, FileSum>,
    /// SHA-256 of this manifest as saved with this field `null`: damage to the manifest itself
    /// is detected too.
    pub manifest_sha256: Option<String>,
}

impl Manifest {
    /// Reads and checks a manifest.
    pub fn load(path: &Path) -> Result<Manifest, RecordError> {
        let text = std::fs::read_to_string(path).map_err(|e| RecordError::io(path, e))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| RecordError::corrupt(path, format!("not valid JSON ({e})")))?;
        let schema = value.get("schema").and_then(|s| s.as_str()).unwrap_or("(none)").to_string();
        if schema != MANIFEST_SCHEMA {
            return Err(RecordError::Version {
                path: path.display().to_string(),
                found: schema,
                expected: MANIFEST_SCHEMA.to_string(),
            });
        }
        serde_json::from_value(value).map_err(|e| RecordError::corrupt(path, format!("not a vsn manifest ({e})")))
    }

    /// Writes the manifest atomically (temporary file, then rename), with its own SHA-256.
    pub fn save(&self, path: &Path) -> Result<(), RecordError> {
        let mut sealed = self.clone();
        sealed.manifest_sha256 = Some(self.own_sha256().map_err(|e| RecordError::io(path, e))?);
        let text = serde_json::to_string_pretty(&sealed).map_err(|e| RecordError::io(path, e))?;
        let _writing = hold_manifest_writes();
        write_atomically(path, text.as_bytes())
    }

    /// The SHA-256 this manifest's `manifest_sha256` must hold.
    pub fn own_sha256(&self) -> Result<String, serde_json::Error> {
        let mut bare = self.clone();
        bare.manifest_sha256 = None;
        Ok(hex(&Sha256::digest(serde_json::to_string_pretty(&bare)?.as_bytes())))
    }
}

/// Taken by every manifest write of this process.
static MANIFEST_WRITES: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Waits for a manifest write in progress, then holds off every other for as long as the guard
/// lives: what a run's manifest says is then what stays committed (an interrupt handler reads it
/// and exits holding this).
pub fn hold_manifest_writes() -> std::sync::MutexGuard<'static, ()> {
    MANIFEST_WRITES.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Writes `bytes` to `path` through `path.tmp` and a rename, so readers never see half a file.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}
