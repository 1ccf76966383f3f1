//! A maze run's configuration, as its manifest records it (`config`): the test set (or maze
//! stream), the agent and seed, the paper's task options, what is stored.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::agent::AgentKind;
use crate::env::{MazeConfig, RewardKind};
use crate::render::{ImageCompression, RenderSettings};
use crate::task::{EXTERNAL_AGENT, ExternalRef, PolicyRef, RecordError, RunSettings, Shard};
use crate::world::{MazeSource, TestSetName};

/// The resolved configuration of a maze run.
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
    /// How the stored images are PNG-compressed; none when no images are stored (a manifest of
    /// an image run without it means [`ImageCompression::Balanced`], what vsn wrote before the
    /// level was a setting).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_compression: Option<ImageCompression>,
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

fn one_per_file() -> usize {
    1
}

fn is_one_per_file(n: &usize) -> bool {
    *n == 1
}

/// A policy file's absolute path, so a run replays from any directory.
fn absolute(path: &Path) -> Result<String, RecordError> {
    path.canonicalize().map(|p| p.display().to_string()).map_err(|e| RecordError::io(path, e))
}

/// The agent name, policy and external agent a run configuration records of `agent`.
fn agent_fields(agent: &AgentKind) -> Result<(&'static str, Option<PolicyRef>, Option<ExternalRef>), RecordError> {
    Ok(match agent {
        AgentKind::Random => ("random", None, None),
        #[cfg(feature = "train")]
        AgentKind::Policy(p, mode) => (
            "policy",
            Some(PolicyRef {
                checkpoint: absolute(&p.checkpoint)?,
                params_sha256: p.params_sha256.clone(),
                selection: mode.name(),
            }),
            None,
        ),
        AgentKind::Onnx(p, mode) => (
            "policy",
            Some(PolicyRef { checkpoint: absolute(&p.path)?, params_sha256: p.sha256.clone(), selection: mode.name() }),
            None,
        ),
        AgentKind::External(c) => {
            (EXTERNAL_AGENT, None, Some(ExternalRef { name: c.name.clone(), version: c.version.clone() }))
        }
    })
}

impl RunConfig {
    /// The run configuration of `agent` from root seed `seed` on every maze of `testset` under
    /// `maze`: no images or embeddings, one file per episode. A policy is named by its file's
    /// absolute path (so the run replays from any directory) and its hash; an external agent by
    /// the name and version its user gave.
    pub fn of(agent: &AgentKind, seed: u64, testset: TestSetName, maze: &MazeConfig) -> Result<Self, RecordError> {
        let (name, policy, external) = agent_fields(agent)?;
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
            image_compression: None,
            episodes: crate::world::TESTSET_MAZES,
            encoder: None,
            shard: None,
            maze_stream: false,
            episodes_per_file: 1,
            policy,
            external,
        })
    }

    /// Where the run's mazes come from.
    pub fn maze_source(&self) -> Result<MazeSource, RecordError> {
        MazeSource::new(&self.testset, self.maze_stream, self.seed).map_err(|e| RecordError::Config(e.to_string()))
    }

    /// The maze task the configuration describes, every value checked.
    pub fn maze_config(&self) -> Result<MazeConfig, RecordError> {
        let bad = |e: &dyn std::fmt::Display| RecordError::Config(e.to_string());
        let maze = MazeConfig {
            size: self.maze_source()?.size(),
            forward_step: self.forward_step,
            turn_step: self.turn_step,
            max_steps: self.max_steps,
            reward: RewardKind::parse(&self.reward).map_err(|e| bad(&e))?,
            observation: self.observe.map(|[w, h]| RenderSettings::sized(w, h)),
        };
        maze.validate().map_err(|e| bad(&e))?;
        Ok(maze)
    }
}

impl RunSettings for RunConfig {
    type Task = super::Maze;

    fn testset(&self) -> &str {
        &self.testset
    }

    fn seed(&self) -> u64 {
        self.seed
    }

    fn episodes(&self) -> usize {
        self.episodes
    }

    fn shard(&self) -> Option<Shard> {
        self.shard
    }

    fn with_shard(&self, shard: Option<Shard>) -> Self {
        RunConfig { shard, ..self.clone() }
    }

    fn episodes_per_file(&self) -> usize {
        self.episodes_per_file
    }

    fn stream(&self) -> bool {
        self.maze_stream
    }

    fn observe(&self) -> Option<[usize; 2]> {
        self.observe
    }

    fn images(&self) -> bool {
        self.images
    }

    fn image_compression(&self) -> Option<ImageCompression> {
        self.image_compression
    }

    fn encoder(&self) -> Option<&str> {
        self.encoder.as_deref()
    }

    fn external(&self) -> Option<&ExternalRef> {
        self.external.as_ref()
    }

    fn with_encoder(&self, encoder: String) -> Self {
        RunConfig { encoder: Some(encoder), ..self.clone() }
    }

    fn agent_label(&self) -> String {
        crate::task::agent_label(&self.agent, self.policy.as_ref(), self.external.as_ref())
    }
}
