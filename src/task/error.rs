//! The error of every stage that reads or writes a run: files that are missing, truncated,
//! corrupt or from another version, configurations that do not run, outputs refused.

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
    /// A file of a format this build does not read, with what to do about it.
    #[error("{path}: schema '{found}' is not supported (accepted: '{expected}'); {advice}")]
    Schema {
        /// The file.
        path: String,
        /// Its schema.
        found: String,
        /// The schema this build reads.
        expected: String,
        /// What to do instead.
        advice: String,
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
    /// A run whose files fail `vsn verify`'s checks: never read as complete or resumable.
    #[error("{run} is damaged: {problem} (run `vsn verify {run}` for every problem)")]
    Damaged {
        /// The run folder.
        run: String,
        /// The first problem found.
        problem: String,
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
    /// The run in `dir` is damaged: `problem` is the first thing wrong.
    pub fn damaged(dir: &std::path::Path, problem: impl std::fmt::Display) -> Self {
        RecordError::Damaged { run: dir.display().to_string(), problem: problem.to_string() }
    }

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
