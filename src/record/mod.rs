//! Recording runs: a manifest, an MCAP log and Parquet tables per run directory, written
//! episode by episode so an interrupted run keeps every completed episode, resumable, checked
//! byte for byte (`verify_run`), and mergeable from shards (`merge`). Other formats written
//! from runs are the `export` stage's.

mod integrity;
mod layout;
mod manifest;
mod mcap_log;
mod merge;
mod run;
mod tables;

pub use integrity::{IntactRun, IntegrityReport, Problem, check_committed, read_intact_run, verify_run};
pub use layout::{FileLayout, inside_run, is_training_run, read_committed, read_committed_rows};
pub use manifest::{
    DerivedSeed, ExternalRef, FileSum, MANIFEST_SCHEMA, Manifest, PolicyRef, RunConfig, Shard, hold_manifest_writes,
};
pub(crate) use manifest::{GrowingSum, write_atomically};
#[cfg(feature = "train")]
pub(crate) use mcap_log::create_writer as create_mcap_writer;
#[cfg(feature = "rerun")]
pub(crate) use mcap_log::scene_of;
pub(crate) use mcap_log::write_options as mcap_write_options;
pub use mcap_log::{McapContents, McapStep, read_mcap, read_mcap_steps};
pub use merge::merge;
pub(crate) use merge::shard_cover_problem;
pub use run::{
    EXTERNAL_AGENT, EpisodeData, MAX_EPISODES_PER_FILE, Simulation, StepData, content_hash, encoder_sha256,
    external_choices, record, record_external, step_rows,
};
pub(crate) use tables::write_batch;
pub use tables::{
    ActionProbs, EMBEDDINGS_SCHEMA, EPISODES_SCHEMA, EmbeddingRow, EpisodeRow, MAX_ACTIONS, PolicyStep, STEPS_SCHEMA,
    StepRow, episode_file, read_episodes, read_steps, write_embeddings, write_episode,
};
pub(crate) use tables::{column, read_batches};
#[cfg(feature = "train")]
pub(crate) use tables::{hash32, policy_columns, policy_fields, read_policy};

use thiserror::Error;

/// Errors of the record stage: files that are missing, truncated, corrupt or from another version.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A file's content is not what `vsn` writes.
    #[error("{path}: {message}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// A manifest written by an incompatible `vsn`.
    #[error(
        "{path}: manifest schema '{found}' is not supported (accepted: '{expected}'); record the run again with this vsn"
    )]
    Version {
        /// The manifest file.
        path: String,
        /// Its schema.
        found: String,
        /// The schema this build reads.
        expected: String,
    },
    /// A run configuration that cannot be executed.
    #[error("run configuration: {0}")]
    Config(String),
    /// An input that is not what the command reads (the message names it and what is accepted).
    #[error("{0}")]
    Input(String),
    /// A step of the work that failed: an episode's play, an encoder, an export's conversion.
    #[error("{stage}: {message}")]
    Failed {
        /// What was being done, e.g. `Rerun export`.
        stage: &'static str,
        /// What went wrong.
        message: String,
    },
    /// A place to write to that is refused (it exists, or lies inside a run).
    #[error("{path}: {message}")]
    Output {
        /// The file or folder to be written.
        path: String,
        /// Why it is refused, and what is accepted.
        message: String,
    },
}

impl RecordError {
    /// A failure while `stage` was being done.
    pub(crate) fn failed(stage: &'static str, e: impl std::fmt::Display) -> Self {
        RecordError::Failed { stage, message: e.to_string() }
    }

    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        RecordError::Io { path: path.display().to_string(), message: e.to_string() }
    }

    /// `path` is refused as an output: `message` says why.
    pub(crate) fn output(path: &std::path::Path, message: &str) -> Self {
        RecordError::Output { path: path.display().to_string(), message: message.to_string() }
    }

    pub(crate) fn corrupt(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        RecordError::Corrupt { path: path.display().to_string(), message: e.to_string() }
    }
}
