//! A house run's configuration, as its manifest records it (`config`): the test set (or
//! stream of fresh houses), the agent and seed, Habitat's task settings, what is stored.

use serde::{Deserialize, Serialize};

use crate::objectnav::ObjectNavConfig;
use crate::render::ImageCompression;
use crate::task::{ExternalRef, PolicyRef, RunSettings, Shard};

/// The resolved configuration of a house run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HouseRunConfig {
    /// The test set's name (a stream's: the set whose goal rule it draws by).
    pub testset: String,
    /// The agent's name (`random`, `follower`, `policy`, `external`).
    pub agent: String,
    /// The run's root seed.
    pub seed: u64,
    /// Habitat's task settings (steps, turns, stop rule, observations).
    pub task: ObjectNavConfig,
    /// Episodes of the whole run (`0..episodes` of the test set or stream).
    pub episodes: usize,
    /// Only this shard of them (a contiguous block), to merge with the others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The episodes are a stream of fresh houses drawn by `testset`'s goal rule, not the
    /// test set's.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stream: bool,
    /// Episodes per Parquet and MCAP file (1: a file per episode and one growing `run.mcap`).
    #[serde(default = "one_per_file", skip_serializing_if = "is_one_per_file")]
    pub episodes_per_file: usize,
    /// Whether every observation is stored as PNG (steps tables and the log's `/vsn/camera`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub images: bool,
    /// How the stored images are PNG-compressed; none when no images are stored (a manifest of
    /// an image run without it means [`ImageCompression::Balanced`], what vsn wrote before the
    /// level was a setting).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_compression: Option<ImageCompression>,
    /// The trained or ONNX policy that acts, when `agent` is `policy`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyRef>,
    /// The external agent whose recorded actions the run holds, when `agent` is `external`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalRef>,
}

fn one_per_file() -> usize {
    1
}

fn is_one_per_file(n: &usize) -> bool {
    *n == 1
}

impl RunSettings for HouseRunConfig {
    type Task = super::ObjectNav;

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
        HouseRunConfig { shard, ..self.clone() }
    }

    fn episodes_per_file(&self) -> usize {
        self.episodes_per_file
    }

    fn stream(&self) -> bool {
        self.stream
    }

    fn observe(&self) -> Option<[usize; 2]> {
        self.task.observation
    }

    fn images(&self) -> bool {
        self.images
    }

    fn image_compression(&self) -> Option<ImageCompression> {
        self.image_compression
    }

    fn encoder(&self) -> Option<&str> {
        None
    }

    fn external(&self) -> Option<&ExternalRef> {
        self.external.as_ref()
    }

    fn agent_label(&self) -> String {
        crate::task::agent_label(&self.agent, self.policy.as_ref(), self.external.as_ref())
    }

    fn with_encoder(&self, _encoder: String) -> Self {
        self.clone()
    }
}
