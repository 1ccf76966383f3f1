//! Recording a run of any task: episodes played on the thread pool, written in episode order by
//! one writer as they come, committed part by part (a part's tables, its MCAP, then the manifest with every file's sum),
//! so an interrupted run keeps every committed episode and resumes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, PoisonError, mpsc};

use super::RecordError;
use super::layout::{Episode, FileLayout, MAX_EPISODES_PER_FILE, read_committed};
use super::manifest::{FileSum, GrowingSum, MANIFEST_SCHEMA, Manifest};
use super::mcap_log::McapLog;
use crate::task::{EpisodeRecord, RunSettings, StepRecord, StepsTable, Task, content_hash};

/// The SHA-256 of a run's encoder model (hashed, not loaded).
pub fn encoder_sha256(name: &str) -> Result<String, RecordError> {
    crate::agent::model_sha256(name).map_err(|e| RecordError::Config(e.to_string()))
}

/// Checks what every task's configuration must satisfy to be recorded: the episode count
/// against its source and the part size.
fn check_counts<T: Task>(config: &T::Config, source: &T::Source) -> Result<(), RecordError> {
    let capacity = T::capacity(source);
    if config.episodes() == 0 || config.episodes() > capacity {
        let what = if config.stream() { "the most a stream hands out" } else { "the test set's episodes" };
        return Err(RecordError::Config(format!(
            "{} episodes asked (accepted: 1 to {capacity}, {what})",
            config.episodes()
        )));
    }
    if !(1..=MAX_EPISODES_PER_FILE).contains(&config.episodes_per_file()) {
        return Err(RecordError::Config(format!(
            "{} episodes per file (accepted: 1 to {MAX_EPISODES_PER_FILE})",
            config.episodes_per_file()
        )));
    }
    Ok(())
}

/// Records the run of `config` in `dir`, with `agent` (or the agent the configuration names).
/// Everything is checked before anything is created, and a run that fails before its first
/// episode is committed leaves nothing behind. `on_episode` is called as each episode is
/// committed. Returns the final manifest.
pub fn record<T: Task>(
    dir: &Path,
    config: T::Config,
    agent: Option<T::Agent>,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest<T::Config>, RecordError> {
    let manifest_path = dir.join("manifest.json");
    if manifest_path.exists() {
        return Err(RecordError::Output {
            path: dir.display().to_string(),
            message: "already holds a run; continue it (vsn record --resume) or choose another output".to_string(),
        });
    }
    let source = T::source(&config)?;
    check_counts::<T>(&config, &source)?;
    let simulation = T::simulation(&config, &source, agent)?;
    let encoder_hash = config.encoder().map(encoder_sha256).transpose()?;
    let layout = FileLayout::of(&config);
    let made: Vec<PathBuf> =
        std::iter::once(dir.to_path_buf()).chain(layout.folders().iter().map(|f| dir.join(f))).collect();
    let existed: Vec<bool> = made.iter().map(|p| p.exists()).collect();
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_string(),
        task: T::TAG.map(str::to_string),
        table_schemas: [T::TABLES[0], T::TABLES[1], T::STEP_CHANNEL.versioned, T::EVENT_CHANNEL.versioned]
            .map(str::to_string)
            .to_vec(),
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        git_revision: env!("VSN_GIT_REV").to_string(),
        testset_fingerprint: T::fingerprint(&source, &config)?,
        derived_seeds: T::derived_seeds(&config),
        config,
        encoder_sha256: encoder_hash,
        completed_episodes: 0,
        content_hash: None,
        created_at: utc_now(),
        files: BTreeMap::new(),
        manifest_sha256: None,
    };
    let result = made[1..]
        .iter()
        .try_for_each(|folder| std::fs::create_dir_all(folder).map_err(|e| RecordError::io(folder, e)))
        // The log embeds the manifest as created, before its first seal.
        .and_then(|()| manifest.clone().save(&manifest_path))
        .and_then(|()| RunWriter::<T>::open(dir, manifest, source, false, on_episode))
        .and_then(|writer| play_rest(writer, &simulation));
    if result.is_err() && Manifest::<T::Config>::load(&manifest_path).is_ok_and(|m| m.completed_episodes == 0) {
        // Nothing was committed: take back what this call created.
        if !existed[0] {
            let _ = std::fs::remove_dir_all(dir);
        } else {
            for (folder, existed) in made.iter().zip(&existed).skip(1) {
                if !existed {
                    let _ = std::fs::remove_dir_all(folder);
                }
            }
            let _ = std::fs::remove_file(dir.join("run.mcap"));
            let _ = std::fs::remove_file(&manifest_path);
        }
    }
    result
}

/// Continues the interrupted run in `dir` with the configuration and agent its manifest names,
/// after checking every committed file; a complete run is refused.
pub fn resume<T: Task>(dir: &Path, on_episode: &(dyn Fn() + Sync)) -> Result<Manifest<T::Config>, RecordError> {
    let manifest = Manifest::<T::Config>::load(&dir.join("manifest.json"))?;
    let complete = manifest.content_hash.is_some();
    // A complete run's log is checked too: damage is reported before "nothing to resume".
    if let Some(problem) = super::integrity::check_committed(dir, &manifest, complete).into_iter().next() {
        return Err(RecordError::damaged(dir, format!("not resumed: {problem}")));
    }
    if complete {
        return Err(RecordError::Input(format!(
            "{} is complete ({} episodes); nothing to resume",
            dir.display(),
            manifest.completed_episodes
        )));
    }
    let source = T::source(&manifest.config)?;
    let simulation = T::simulation(&manifest.config, &source, None)?;
    let mut writer = RunWriter::<T>::open(dir, manifest.clone(), source, true, on_episode)?;
    for episode in read_committed(dir, &manifest) {
        let (steps, row) = episode?;
        writer.committed(&steps, &row)?;
    }
    play_rest(writer, &simulation)
}

/// Plays the episodes a writer still lacks on the thread pool and commits them in order.
///
/// Every pool thread plays the next unclaimed episode (its frames encoded and hashed there);
/// one writer thread takes them in episode order, so the files are the same on any number of
/// threads. The writer never waits on a frame's encoding, only on the next episode; a player
/// waits only when it is [`EPISODES_IN_FLIGHT_PER_THREAD`] × threads episodes ahead of the
/// writer, which bounds memory. On one thread, the one thread plays and writes in turn (no
/// second busy thread where one core was given).
fn play_rest<T: Task>(
    mut writer: RunWriter<T>,
    simulation: &T::Simulation,
) -> Result<Manifest<T::Config>, RecordError> {
    let end = writer.manifest.config.episode_range().end;
    let first = writer.next_episode();
    let threads = rayon::current_num_threads().max(1);
    if threads == 1 {
        for k in first..end {
            let (steps, row) = T::play(simulation, k)?;
            writer.push(steps, row)?;
        }
        return writer.finish();
    }
    let window = EPISODES_IN_FLIGHT_PER_THREAD * threads;
    let claimed = AtomicUsize::new(first);
    // The next episode the writer needs, and whether it has stopped (done or failed).
    let progress = &(Mutex::new((first, false)), Condvar::new());
    let (played, arrivals) = mpsc::channel::<(usize, Result<Episode<T>, RecordError>)>();
    std::thread::scope(|scope| {
        let writing = scope.spawn(move || {
            let _stop = StopOnDrop(progress);
            write_in_order(writer, first..end, &arrivals, progress)
        });
        rayon::scope(|s| {
            for _ in 0..threads {
                let played = played.clone();
                let claimed = &claimed;
                s.spawn(move |_| {
                    loop {
                        let k = claimed.fetch_add(1, Ordering::Relaxed);
                        if k >= end {
                            return;
                        }
                        let (lock, wake) = progress;
                        let mut state = lock.lock().unwrap_or_else(PoisonError::into_inner);
                        while k >= state.0 + window && !state.1 {
                            state = wake.wait(state).unwrap_or_else(PoisonError::into_inner);
                        }
                        if state.1 {
                            return;
                        }
                        drop(state);
                        // A panic stops the writer and the other players, then goes on.
                        let episode = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| T::play(simulation, k)))
                            .unwrap_or_else(|panic| {
                                drop(StopOnDrop(progress));
                                std::panic::resume_unwind(panic)
                            });
                        if played.send((k, episode)).is_err() {
                            return;
                        }
                    }
                });
            }
        });
        drop(played);
        writing.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// Tells the players of [`play_rest`] to stop when dropped: when the writer is done or has
/// failed, or panics (as a progress callback may).
struct StopOnDrop<'a>(&'a (Mutex<(usize, bool)>, Condvar));

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        let (lock, wake) = self.0;
        lock.lock().unwrap_or_else(PoisonError::into_inner).1 = true;
        wake.notify_all();
    }
}

/// Episodes a recording plays ahead of its writer, per thread.
const EPISODES_IN_FLIGHT_PER_THREAD: usize = 2;

/// The writer's side of [`play_rest`]: takes played episodes as they arrive, in any order, and
/// pushes them in episode order, telling the players how far it has come.
fn write_in_order<T: Task>(
    mut writer: RunWriter<T>,
    episodes: std::ops::Range<usize>,
    arrivals: &mpsc::Receiver<(usize, Result<Episode<T>, RecordError>)>,
    (lock, wake): &(Mutex<(usize, bool)>, Condvar),
) -> Result<Manifest<T::Config>, RecordError> {
    let mut waiting = BTreeMap::new();
    for k in episodes {
        let episode = loop {
            if let Some(episode) = waiting.remove(&k) {
                break episode;
            }
            let (i, episode) = arrivals
                .recv()
                .map_err(|_| RecordError::failed("recording", format!("episode {k} was never played")))?;
            waiting.insert(i, episode);
        };
        let (steps, row) = episode?;
        writer.push(steps, row)?;
        lock.lock().unwrap_or_else(PoisonError::into_inner).0 = k + 1;
        wake.notify_all();
    }
    writer.finish()
}

/// The part a [`RunWriter`] is writing: its steps table and MCAP file as they grow, and its
/// episode rows so far.
struct OpenPart<T: Task> {
    part: usize,
    steps: StepsTable<T>,
    rows: Vec<T::Episode>,
    /// The part's own MCAP file and its temporary path (parts of several episodes); the
    /// one-file-per-episode layout appends to the growing `run.mcap` instead.
    log: Option<(McapLog<T>, PathBuf)>,
}

/// Writes a run's episodes in order, committing part by part: a part's tables, its MCAP (its
/// own file, or its episodes appended to the growing `run.mcap`), then the manifest with every
/// file's sum. Each episode goes to the part's files as it comes (a steps table streams its
/// rows, the log closes a chunk per episode), so memory holds a few rows, never a part.
/// Recording, resuming and merging all write through it.
pub(crate) struct RunWriter<'a, T: Task> {
    dir: PathBuf,
    manifest: Manifest<T::Config>,
    layout: FileLayout,
    source: T::Source,
    /// The manifest as created, embedded in every MCAP file.
    manifest_text: String,
    /// The growing `run.mcap` of the one-file-per-episode layout: its writer, running sum and
    /// the path written (`run.mcap.resume` while a resumed run rebuilds it).
    growing: Option<(McapLog<T>, GrowingSum, PathBuf)>,
    resume: bool,
    open: Option<OpenPart<T>>,
    next_index: i64,
    hashes: Vec<String>,
    on_episode: &'a (dyn Fn() + Sync),
}

impl<'a, T: Task> RunWriter<'a, T> {
    /// Starts writing the run in `dir` (whose folders exist) described by `manifest`, its
    /// episodes from `source`; with `resume`, the committed episodes are then handed in by
    /// [`RunWriter::committed`].
    pub(crate) fn open(
        dir: &Path,
        manifest: Manifest<T::Config>,
        source: T::Source,
        resume: bool,
        on_episode: &'a (dyn Fn() + Sync),
    ) -> Result<Self, RecordError> {
        let layout = FileLayout::of(&manifest.config);
        let manifest_path = dir.join("manifest.json");
        let manifest_text = serde_json::to_string(&manifest).map_err(|e| RecordError::io(&manifest_path, e))?;
        let growing = if layout.rolling() {
            None
        } else {
            // A resumed run rewrites its MCAP from the stored rows, then continues it; until the
            // new log replaces the old, the manifest keeps the old log's sum.
            let writing = dir.join(if resume { "run.mcap.resume" } else { "run.mcap" });
            let images = manifest.config.images();
            Some((McapLog::create(&writing, &manifest_text, images)?, GrowingSum::default(), writing))
        };
        let hashes = Vec::with_capacity(manifest.config.episode_range().len().min(1 << 20));
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            manifest,
            layout,
            source,
            manifest_text,
            growing,
            resume,
            open: None,
            next_index: 0,
            hashes,
            on_episode,
        })
    }

    /// The next episode the run needs.
    pub(crate) fn next_episode(&self) -> usize {
        self.manifest.config.episode_range().start + self.hashes.len() + self.open.as_ref().map_or(0, |o| o.rows.len())
    }

    /// Takes in an episode a resumed run has committed: its hash and length, and in the
    /// one-file-per-episode layout its part of the rebuilt `run.mcap`.
    pub(crate) fn committed(&mut self, steps: &[T::Step], row: &T::Episode) -> Result<(), RecordError> {
        if let Some((log, _, writing)) = &mut self.growing {
            log.write_episode(steps, row, &self.source, writing)?;
        }
        self.hashes.push(row.episode_hash().to_string());
        self.next_index += steps.len() as i64;
        (self.on_episode)();
        Ok(())
    }

    /// Starts part `part`'s files.
    fn open_part(&self, part: usize) -> Result<OpenPart<T>, RecordError> {
        let config = &self.manifest.config;
        let images = config.images().then(|| config.png_compression());
        let steps = StepsTable::create(&self.dir.join(self.layout.table_name("steps", part)), images);
        let log = if self.layout.rolling() {
            let tmp = self.dir.join(self.layout.log_name(part)).with_extension("mcap.tmp");
            Some((McapLog::create(&tmp, &self.manifest_text, config.images())?, tmp))
        } else {
            None
        };
        Ok(OpenPart { part, steps, rows: Vec::new(), log })
    }

    /// Adds the next episode (its steps get the run's next global indices) to its part's files;
    /// commits the part once it is whole.
    pub(crate) fn push(&mut self, mut steps: Vec<T::Step>, row: T::Episode) -> Result<(), RecordError> {
        let k = self.next_episode();
        if row.episode_index() != k as i64 {
            return Err(RecordError::Input(format!(
                "episode {} written where episode {k} belongs",
                row.episode_index()
            )));
        }
        for (n, s) in steps.iter_mut().enumerate() {
            s.set_index(self.next_index + n as i64);
        }
        self.next_index += steps.len() as i64;
        let part = self.layout.part_of(k);
        let mut open = match self.open.take() {
            Some(open) => open,
            None => self.open_part(part)?,
        };
        match (&mut open.log, &mut self.growing) {
            (Some((log, tmp)), _) => log.write_episode(&steps, &row, &self.source, tmp)?,
            (None, Some((log, _, writing))) => log.write_episode(&steps, &row, &self.source, writing)?,
            (None, None) => {}
        }
        open.steps.push(steps)?;
        open.rows.push(row);
        if k + 1 == self.layout.part_episodes(part).end {
            self.commit_part(open)
        } else {
            self.open = Some(open);
            Ok(())
        }
    }

    /// Closes a whole part's files and commits its episodes in the manifest.
    fn commit_part(&mut self, open: OpenPart<T>) -> Result<(), RecordError> {
        let OpenPart { part, steps, rows, log } = open;
        let dir = &self.dir;
        self.manifest.files.insert(self.layout.table_name("steps", part), steps.finish()?);
        let episodes = self.layout.table_name("episodes", part);
        T::write_episodes(&dir.join(&episodes), &rows)?;
        self.manifest.files.insert(episodes.clone(), sum(&dir.join(&episodes))?);
        match (log, &mut self.growing) {
            (Some((log, tmp)), _) => {
                let name = self.layout.log_name(part);
                let path = dir.join(&name);
                log.finish(&tmp)?;
                std::fs::rename(&tmp, &path).map_err(|e| RecordError::io(&path, e))?;
                self.manifest.files.insert(name, sum(&path)?);
            }
            (None, Some((_, log_sum, writing))) if !self.resume => {
                self.manifest.files.insert("run.mcap".to_string(), log_sum.update(writing)?);
            }
            (None, _) => {}
        }
        self.hashes.extend(rows.iter().map(|r| r.episode_hash().to_string()));
        self.manifest.completed_episodes = self.hashes.len();
        self.manifest.save(&self.dir.join("manifest.json"))?;
        for _ in &rows {
            (self.on_episode)();
        }
        Ok(())
    }

    /// Closes the run once every episode is in: the MCAP summary, the content hash.
    pub(crate) fn finish(mut self) -> Result<Manifest<T::Config>, RecordError> {
        let range = self.manifest.config.episode_range();
        if self.hashes.len() != range.len() || self.open.is_some() {
            return Err(RecordError::Input(format!(
                "the run ends after {} of its {} episodes",
                self.next_episode() - range.start,
                range.len()
            )));
        }
        if let Some((log, mut log_sum, writing)) = self.growing.take() {
            log.finish(&writing)?;
            let log_final = log_sum.update(&writing)?;
            let mcap_path = self.dir.join("run.mcap");
            if self.resume {
                std::fs::rename(&writing, &mcap_path).map_err(|e| RecordError::io(&mcap_path, e))?;
            }
            self.manifest.files.insert("run.mcap".to_string(), log_final);
        }
        self.manifest.completed_episodes = range.len();
        self.manifest.content_hash = Some(content_hash(&self.hashes));
        self.manifest.save(&self.dir.join("manifest.json"))?;
        Ok(self.manifest)
    }
}

/// The size and SHA-256 of a whole file just written.
pub(crate) fn sum(path: &Path) -> Result<FileSum, RecordError> {
    FileSum::of(path, None)?.ok_or_else(|| RecordError::io(path, "the file shrank while being read"))
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ` (only for the manifest's `created_at`).
pub(crate) fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}
