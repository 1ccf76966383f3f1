//! Where a run's episodes are stored, for any task: one Parquet file per episode per table and
//! one growing `run.mcap` (`episodes_per_file` 1, the default for test sets), or parts of
//! several episodes: `steps/part-NNNNNN.parquet`, `episodes/part-NNNNNN.parquet` and a complete
//! MCAP file `log/part-NNNNNN.mcap` per part, so a large dataset stays a bounded number of
//! bounded files. Part `p` holds episodes `p·E .. (p+1)·E`; a part is the unit a run commits.

use std::collections::VecDeque;
use std::ops::Range;
use std::path::{Path, PathBuf};

use super::RecordError;
use super::manifest::Manifest;
use crate::task::{EpisodeRecord, RunSettings, StepReader, StepRecord, Task};

/// The most episodes one part file may hold.
pub const MAX_EPISODES_PER_FILE: usize = 10_000;

/// How a run groups its episodes into files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileLayout {
    per_file: usize,
    episodes: usize,
}

impl FileLayout {
    /// The layout of a run configuration.
    pub fn of(config: &impl RunSettings) -> Self {
        FileLayout { per_file: config.episodes_per_file().max(1), episodes: config.episodes() }
    }

    /// Whether every part has its own MCAP file (else one `run.mcap` grows episode by episode).
    pub fn rolling(&self) -> bool {
        self.per_file > 1
    }

    /// The part holding episode `k`.
    pub fn part_of(&self, k: usize) -> usize {
        k / self.per_file
    }

    /// Number of parts of the whole run.
    pub fn part_count(&self) -> usize {
        self.episodes.div_ceil(self.per_file)
    }

    /// The episodes of part `p`.
    pub fn part_episodes(&self, p: usize) -> Range<usize> {
        p * self.per_file..((p + 1) * self.per_file).min(self.episodes)
    }

    /// The parts covering `episodes` (which start at a part boundary).
    pub fn parts(&self, episodes: Range<usize>) -> Range<usize> {
        self.part_of(episodes.start)..episodes.end.div_ceil(self.per_file)
    }

    /// The run-relative name of part `p`'s file in `table` (`steps` or `episodes`).
    pub fn table_name(&self, table: &str, p: usize) -> String {
        if self.rolling() { format!("{table}/part-{p:06}.parquet") } else { format!("{table}/episode-{p:06}.parquet") }
    }

    /// The run-relative name of the MCAP file holding part `p`.
    pub fn log_name(&self, p: usize) -> String {
        if self.rolling() { format!("log/part-{p:06}.mcap") } else { "run.mcap".to_string() }
    }

    /// The folders a run of this layout writes into.
    pub fn folders(&self) -> &'static [&'static str] {
        if self.rolling() { &["steps", "episodes", "log"] } else { &["steps", "episodes"] }
    }

    /// Reads part `p` of the run in `dir`, an episode at a time: each of its episodes' step rows
    /// and episode row, in order, checked to be exactly the part's episodes. Its steps table is
    /// read a batch of rows at a time, so memory holds about one episode, not the part.
    pub fn read_part<T: Task>(&self, dir: &Path, p: usize) -> Result<PartReader<T>, RecordError> {
        let (steps_path, rows_path) = (dir.join(self.table_name("steps", p)), dir.join(self.table_name("episodes", p)));
        let rows = T::read_episodes(&rows_path)?;
        let expected: Vec<i64> = self.part_episodes(p).map(|k| k as i64).collect();
        if rows.iter().map(EpisodeRecord::episode_index).collect::<Vec<_>>() != expected {
            return Err(RecordError::corrupt(
                &rows_path,
                format!("holds episodes other than {}..{}", self.part_episodes(p).start, self.part_episodes(p).end),
            ));
        }
        let steps = StepReader::<T>::open(&steps_path)?;
        Ok(PartReader { steps_path, steps, pending: VecDeque::new(), rows: rows.into_iter(), expected, failed: false })
    }
}

/// The episodes of one part, read as they are needed ([`FileLayout::read_part`]); after the
/// first error it yields nothing more.
pub struct PartReader<T: Task> {
    steps_path: PathBuf,
    steps: StepReader<T>,
    /// Rows read from the steps table and not yet handed out.
    pending: VecDeque<T::Step>,
    rows: std::vec::IntoIter<T::Episode>,
    expected: Vec<i64>,
    failed: bool,
}

impl<T: Task> PartReader<T> {
    /// Moves the next batch of the steps table into `pending`; false at its end.
    fn fill(&mut self) -> Result<bool, RecordError> {
        match self.steps.next() {
            Some(batch) => {
                self.pending.extend(batch?);
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn next_episode(&mut self) -> Result<Option<Episode<T>>, RecordError> {
        let Some(row) = self.rows.next() else {
            // Past the last episode, a step row is out of place.
            while self.pending.is_empty() && self.fill()? {}
            return match self.pending.front() {
                None => Ok(None),
                Some(s) => Err(RecordError::corrupt(
                    &self.steps_path,
                    format!(
                        "step rows of episode {} out of place (episodes {:?} in order expected)",
                        s.episode_index(),
                        self.expected
                    ),
                )),
            };
        };
        let mut mine = Vec::new();
        loop {
            while let Some(s) = self.pending.pop_front() {
                if s.episode_index() != row.episode_index() {
                    self.pending.push_front(s);
                    return Ok(Some((mine, row)));
                }
                mine.push(s);
            }
            if !self.fill()? {
                return Ok(Some((mine, row)));
            }
        }
    }
}

impl<T: Task> Iterator for PartReader<T> {
    type Item = Result<Episode<T>, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let next = self.next_episode();
        self.failed = next.is_err();
        next.transpose()
    }
}

/// One stored episode of task `T`: its step rows, step 0 first, and its episode row.
pub type Episode<T> = (Vec<<T as Task>::Step>, <T as Task>::Episode);

/// The episodes a manifest has committed.
pub(crate) fn committed<C: RunSettings>(manifest: &Manifest<C>) -> Range<usize> {
    let start = manifest.config.episode_range().start;
    start..start + manifest.completed_episodes
}

/// A run's committed episodes in order, read one part at a time and each part an episode at a
/// time: each episode's step rows and its episode row.
pub fn read_committed<C: RunSettings>(
    dir: &Path,
    manifest: &Manifest<C>,
) -> impl Iterator<Item = Result<Episode<C::Task>, RecordError>> + use<C> {
    let layout = FileLayout::of(&manifest.config);
    let dir = dir.to_path_buf();
    layout.parts(committed(manifest)).flat_map(move |p| {
        let (reader, failure) = match layout.read_part::<C::Task>(&dir, p) {
            Ok(reader) => (Some(reader), None),
            Err(e) => (None, Some(Err(e))),
        };
        reader.into_iter().flatten().chain(failure)
    })
}

/// The episode rows of a run's committed episodes, in order (the steps are not read).
pub fn read_committed_rows<C: RunSettings>(
    dir: &Path,
    manifest: &Manifest<C>,
) -> Result<Vec<<C::Task as Task>::Episode>, RecordError> {
    let layout = FileLayout::of(&manifest.config);
    let mut rows = Vec::with_capacity(manifest.completed_episodes);
    for p in layout.parts(committed(manifest)) {
        rows.extend(C::Task::read_episodes(&dir.join(layout.table_name("episodes", p)))?);
    }
    Ok(rows)
}

/// Whether `path` (a file or folder to be written, which need not exist yet) lies inside the run
/// directory `run`: outputs never go there, since `vsn verify` would then find files that are not
/// part of the run.
pub fn inside_run(run: &Path, path: &Path) -> bool {
    let parent = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    match (parent.canonicalize(), run.canonicalize()) {
        (Ok(a), Ok(b)) => a.starts_with(b),
        _ => false,
    }
}
