//! `manifest.json`: everything needed to re-execute a run of any task, and its identity. The
//! task's section is `config` (its [`crate::task::RunSettings`]); a house run's manifest says
//! `"task": "house"`, a maze run's says nothing (as before there was a second task). Every
//! manifest is sealed by its own SHA-256.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::RecordError;
use crate::hash::hex;
use crate::task::{DerivedSeed, Task};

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

/// The run manifest of a run of a task whose configuration is `C`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "C: crate::task::RunSettings")]
pub struct Manifest<C> {
    /// Manifest schema ([`MANIFEST_SCHEMA`]).
    pub schema: String,
    /// The task's tag (none for a maze run: see [`Task::TAG`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    /// Schemas of the Parquet tables and MCAP channels.
    pub table_schemas: Vec<String>,
    /// `vsn` version that wrote the run.
    pub vsn_version: String,
    /// Git revision of that build.
    pub git_revision: String,
    /// The configuration: the task's section.
    pub config: C,
    /// Test-set fingerprint.
    pub testset_fingerprint: String,
    /// Derived seeds, in episode order.
    pub derived_seeds: Vec<DerivedSeed>,
    /// SHA-256 of the encoder file, when an encoder is used.
    pub encoder_sha256: Option<String>,
    /// Episodes completed so far (the first of the configuration's episode range).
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

/// A manifest's JSON, read and checked for its schema: what it says before its task is known.
pub(crate) fn read_manifest_json(path: &Path) -> Result<serde_json::Value, RecordError> {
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
    Ok(value)
}

/// The task tag a manifest's JSON names (`None`: a maze run's).
pub(crate) fn task_tag(value: &serde_json::Value) -> Option<&str> {
    value.get("task").and_then(|t| t.as_str())
}

impl<C: crate::task::RunSettings> Manifest<C> {
    /// Reads and checks the manifest of a run of `C`'s task.
    pub fn load(path: &Path) -> Result<Self, RecordError> {
        type T<C> = <C as crate::task::RunSettings>::Task;
        let value = read_manifest_json(path)?;
        if task_tag(&value) != T::<C>::TAG {
            return Err(RecordError::corrupt(
                path,
                format!("a {} run's manifest, not a {} run's", task_tag(&value).unwrap_or("maze"), T::<C>::NAME),
            ));
        }
        serde_json::from_value(value).map_err(|e| RecordError::corrupt(path, format!("not a vsn manifest ({e})")))
    }

    /// Seals the manifest with its own SHA-256 and writes it atomically (temporary file, then
    /// rename).
    pub fn save(&mut self, path: &Path) -> Result<(), RecordError> {
        self.manifest_sha256 = Some(self.own_sha256().map_err(|e| RecordError::io(path, e))?);
        let text = serde_json::to_string_pretty(self).map_err(|e| RecordError::io(path, e))?;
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

/// The manifest of a run of task `T`.
pub type ManifestOf<T> = Manifest<<T as Task>::Config>;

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
