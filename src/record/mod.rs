//! Recording runs of any task ([`crate::task::Task`]): a manifest, an MCAP log and Parquet
//! tables per run folder, written part by part so an interrupted run keeps every committed
//! episode, resumable, checked byte for byte ([`verify_run`]), mergeable from shards
//! ([`merge`]), summarised as goldens ([`golden_of`]); a folder is opened once by its manifest's
//! tag ([`open_run`]). Other formats written from runs are the `export` stage's.

mod camera;
mod golden;
mod integrity;
mod layout;
mod manifest;
mod mcap_log;
mod merge;
mod open;
mod run;
mod tables;

pub use camera::CompressedImage;
pub use golden::{GOLDEN_SCHEMA, Golden, GoldenEpisode, golden_of};
pub use integrity::{
    IntegrityReport, Problem, check_committed, read_intact, verify_run, verify_run_beside, verify_run_with,
};
pub use layout::{
    Episode, FileLayout, MAX_EPISODES_PER_FILE, PartReader, inside_run, read_committed, read_committed_rows,
};
pub use manifest::{FileSum, MANIFEST_SCHEMA, Manifest, ManifestOf, hold_manifest_writes};
#[cfg(feature = "train")]
pub(crate) use mcap_log::create_writer as create_mcap_writer;
pub use mcap_log::{LogMessage, LogReader, read_mcap_steps};
pub use merge::merge;
pub use open::{AnyGolden, AnyRun, AnySide, Run, Side, is_training_run, open_golden, open_run, open_side};
pub use run::{encoder_sha256, record, resume};
pub use tables::{EMBEDDINGS_SCHEMA, EmbeddingRow, write_embeddings};

pub use crate::agent::{ActionProbs, MAX_ACTIONS};
pub use crate::task::RecordError;
pub use crate::task::maze::{EPISODES_SCHEMA, EpisodeRow, RunConfig, STEPS_SCHEMA, StepRow, read_episodes, read_steps};
pub use crate::task::{
    DerivedSeed, EXTERNAL_AGENT, ExternalRef, PolicyRef, PolicyStep, Shard, content_hash, episode_file,
};
#[cfg(feature = "train")]
pub(crate) use crate::task::{column, hash32, policy_columns, policy_fields, read_batches, read_policy, write_batch};
