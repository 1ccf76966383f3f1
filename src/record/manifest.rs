//! `manifest.json`: everything needed to re-execute a run, and its identity.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::RecordError;

/// Schema of the manifest this build writes and reads.
pub const MANIFEST_SCHEMA: &str = "vsn.manifest/1";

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
}

/// A derived seed a run used: its `SeedTree` path and the SHA-256 it derives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DerivedSeed {
    /// Path below the root, e.g. `/agent/3`.
    pub path: String,
    /// The derived seed, hex.
    pub sha256: String,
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
    /// Episodes completed so far.
    pub completed_episodes: usize,
    /// The run's content hash (chained episode hashes), once complete.
    pub content_hash: Option<String>,
    /// When the run was created (the only wall-clock field; never hashed or compared).
    pub created_at: String,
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

    /// Writes the manifest atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), RecordError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| RecordError::io(path, e))?;
        write_atomically(path, text.as_bytes())
    }
}

/// Writes `bytes` to `path` through `path.tmp` and a rename, so readers never see half a file.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}
