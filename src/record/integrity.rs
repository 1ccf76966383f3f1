//! A recorded run's integrity, checked without re-executing it, for any task: the manifest's
//! own SHA-256 and its consistency (seeds, fingerprint, content hash), the size and SHA-256 of
//! every committed file (a complete run's log to its last byte), every Parquet file and the MCAP
//! log decoded completely, the two compared step by step, every stored image decoded to the
//! pixels its row's observation hash names, every stored embedding of one dimension, and the
//! task's own checks of each episode.

use std::collections::{BTreeSet, VecDeque};
use std::ops::Range;
use std::path::Path;

use bytes::Bytes;
use rayon::prelude::*;
use serde::Serialize;

use super::layout::{Episode, FileLayout, committed, read_committed};
use super::manifest::{FileSum, Manifest};
use super::mcap_log::{LogMessage, LogReader, is_camera_message, pose_message};
use super::{RecordError, Run};
use crate::hash::hex;
use crate::render::{Image, distinct_pngs};
use crate::task::{EpisodeRecord, RunSettings, StepReader, StepRecord, Task, agent_node, content_hash};

/// One thing wrong with a run: the file, and where in it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Problem {
    /// The file, relative to the run directory.
    pub file: String,
    /// Episode, when the problem is in one.
    pub episode: Option<i64>,
    /// Step within the episode, when the problem is in one.
    pub step: Option<i64>,
    /// The field, when one is named.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl Problem {
    fn file(file: &str, message: impl Into<String>) -> Problem {
        Problem { file: file.to_string(), episode: None, step: None, field: None, message: message.into() }
    }

    fn at(file: &str, episode: i64, step: Option<i64>, field: &str, message: impl Into<String>) -> Problem {
        Problem {
            file: file.to_string(),
            episode: Some(episode),
            step,
            field: Some(field.to_string()),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(e) = self.episode {
            write!(f, ", episode {e}")?;
        }
        if let Some(s) = self.step {
            write!(f, ", step {s}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ", {field}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// What `vsn verify` found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct IntegrityReport {
    /// Episodes the run is configured for.
    pub episodes: usize,
    /// Episodes committed.
    pub completed: usize,
    /// Files checked.
    pub files: usize,
    /// Bytes checked.
    pub bytes: u64,
    /// Steps checked in both the tables and the log.
    pub steps: usize,
    /// Stored images checked: present where the run stores them and, when
    /// [`IntegrityReport::images_decoded`], decoded and matched to their hashes.
    pub images: usize,
    /// Whether the stored images were decoded to their observation hashes (`vsn verify
    /// --no-decode` and a replay's own check leave them encoded; their bytes are hashed still).
    pub images_decoded: bool,
    /// Stored embeddings checked.
    pub embeddings: usize,
    /// Files in the run directory that the manifest does not list.
    pub extra: Vec<String>,
    /// Everything wrong, the first first.
    pub problems: Vec<Problem>,
}

impl IntegrityReport {
    /// Whether nothing is wrong (an incomplete run can be fine so far).
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }

    /// Whether every configured episode is committed.
    pub fn complete(&self) -> bool {
        self.completed == self.episodes
    }
}

/// The files a run must list: its committed parts' tables and MCAP files (or `run.mcap`).
fn expected_files<C: RunSettings>(manifest: &Manifest<C>) -> BTreeSet<String> {
    let layout = FileLayout::of(&manifest.config);
    let mut names = BTreeSet::new();
    for p in layout.parts(committed(manifest)) {
        names.insert(layout.table_name("steps", p));
        names.insert(layout.table_name("episodes", p));
        names.insert(layout.log_name(p));
    }
    names
}

/// Checks that the manifest lists exactly the files its committed episodes need, and that each
/// is present with its recorded size and SHA-256 (the growing MCAP log of an incomplete run:
/// its first `size` bytes, since it may hold an episode not yet committed; skipped unless
/// `with_log`, as a resumed run rebuilds it).
pub fn check_committed<C: RunSettings>(dir: &Path, manifest: &Manifest<C>, with_log: bool) -> Vec<Problem> {
    let mut problems = Vec::new();
    match manifest.own_sha256() {
        Ok(h) if manifest.manifest_sha256.as_deref() == Some(h.as_str()) => {
            // The seal covers what the manifest says; its bytes must also be the ones vsn
            // wrote, so an edit that reads back the same (a renamed key whose value was null,
            // spacing, a key added) is damage too.
            let written = serde_json::to_string_pretty(manifest).ok();
            if std::fs::read_to_string(dir.join("manifest.json")).ok() != written {
                problems.push(Problem::file(
                    "manifest.json",
                    "changed after vsn wrote it (its bytes are not the ones its content is written as)",
                ));
            }
        }
        _ => problems.push(Problem::file(
            "manifest.json",
            "changed after vsn wrote it (its manifest_sha256 does not match its content)",
        )),
    }
    let expected = expected_files(manifest);
    for name in &expected {
        if !manifest.files.contains_key(name) {
            problems.push(Problem::file(name, "committed but not listed in the manifest's files"));
        }
    }
    let complete = manifest.content_hash.is_some();
    // Every file is hashed on the thread pool; the problems keep the manifest's order.
    let files: Vec<(&String, &FileSum)> = manifest.files.iter().collect();
    let found: Vec<Option<Problem>> = files
        .into_par_iter()
        .map(|(name, recorded)| {
            if !expected.contains(name) {
                return Some(Problem::file(name, "listed in the manifest but not part of a committed episode"));
            }
            if name == "run.mcap" && !with_log {
                return None;
            }
            let limit = (name == "run.mcap" && !complete).then_some(recorded.size);
            file_problem(&dir.join(name), name, recorded, limit)
        })
        .collect();
    problems.extend(found.into_iter().flatten());
    problems
}

/// What is wrong with the committed file `name` at `path` (its first `limit` bytes), recorded
/// as `recorded`.
fn file_problem(path: &Path, name: &str, recorded: &FileSum, limit: Option<u64>) -> Option<Problem> {
    if !path.is_file() {
        return Some(Problem::file(name, "missing"));
    }
    let actual = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let message = match FileSum::of(path, limit) {
        Err(e) => format!("unreadable ({e})"),
        Ok(None) => format!("truncated: {actual} bytes, {} recorded", recorded.size),
        Ok(Some(found)) if found.size < recorded.size => {
            format!("truncated: {} bytes, {} recorded", found.size, recorded.size)
        }
        Ok(Some(found)) if found.size > recorded.size => {
            format!("{} bytes, {} recorded (written to after it was committed)", found.size, recorded.size)
        }
        Ok(Some(found)) if found.sha256 != recorded.sha256 => {
            format!("content changed: SHA-256 {}, {} recorded", found.sha256, recorded.sha256)
        }
        Ok(Some(_)) => return None,
    };
    Some(Problem::file(name, message))
}

/// The committed episodes of the run in `run` after [`verify_run`] finds it complete and
/// undamaged (read one part at a time); otherwise an error that says what is wrong.
/// `on_episode` is called as each episode is verified (see [`verify_run_with`]), and again as
/// each is read.
pub fn read_intact<'a, T: Task>(
    run: &Run<T>,
    on_episode: &'a (dyn Fn() + Sync),
) -> Result<impl Iterator<Item = Result<Episode<T>, RecordError>> + use<'a, T>, RecordError> {
    let report = verify_run_with(run, true, on_episode);
    if let Some(p) = report.problems.first() {
        return Err(RecordError::damaged(&run.dir, p));
    }
    if !report.complete() {
        return Err(RecordError::Input(format!(
            "{} is incomplete ({} of {} episodes); finish it with vsn record --resume {}",
            run.dir.display(),
            report.completed,
            report.episodes,
            run.dir.display()
        )));
    }
    Ok(read_committed(&run.dir, &run.manifest).inspect(|_| on_episode()))
}

/// Verifies `run` without re-executing it (see the module documentation): everything wrong is
/// a [`Problem`] in the report.
pub fn verify_run<T: Task>(run: &Run<T>) -> IntegrityReport {
    verify_run_with(run, true, &|| ())
}

/// [`verify_run`], decoding the stored images to their observation hashes only with
/// `decode_images` (every byte is still hashed and compared with the log). A replay passes
/// false: it re-encodes every frame it renders and compares the bytes, which checks the same.
/// `on_episode` is called (from any thread) as each committed episode's rows and messages have
/// been checked, once an episode.
pub fn verify_run_with<T: Task>(run: &Run<T>, decode_images: bool, on_episode: &(dyn Fn() + Sync)) -> IntegrityReport {
    verify_run_beside(run, decode_images, on_episode, || ()).0
}

/// [`verify_run_with`], running `beside` (a replay) on the thread pool while the tables and the
/// log are decoded and compared, once every file has the size and SHA-256 the manifest names
/// and the manifest itself holds: a damaged file never reaches `beside`. `None`: those first
/// checks failed, and `beside` did not run.
pub fn verify_run_beside<T: Task, R: Send>(
    run: &Run<T>,
    decode_images: bool,
    on_episode: &(dyn Fn() + Sync),
    beside: impl FnOnce() -> R + Send,
) -> (IntegrityReport, Option<R>) {
    let (dir, manifest) = (&run.dir, &run.manifest);
    let config = &manifest.config;
    let mut report = IntegrityReport {
        episodes: config.episode_range().len(),
        completed: manifest.completed_episodes,
        images_decoded: decode_images,
        ..Default::default()
    };
    report.extra = extra_files(dir, manifest);
    report.problems = check_committed(dir, manifest, true);
    report.files = manifest.files.len();
    report.bytes = manifest.files.values().map(|f| f.size).sum();
    if !report.problems.is_empty() {
        return (report, None);
    }
    let m = "manifest.json";
    let source = match T::source(config) {
        Ok(source) => source,
        Err(e) => {
            report.problems.push(Problem::file(m, format!("its configuration does not run ({e})")));
            return (report, None);
        }
    };
    if manifest.derived_seeds != T::derived_seeds(config) {
        report.problems.push(Problem::file(m, "derived_seeds are not the seeds its root seed derives"));
    }
    match T::fingerprint(&source, config) {
        Ok(f) if f == manifest.testset_fingerprint => {}
        _ => report.problems.push(Problem::file(m, format!("testset_fingerprint is not {}'s", config.episodes_name()))),
    }
    if manifest.completed_episodes > config.episode_range().len() {
        report.problems.push(Problem::file(m, "more episodes completed than configured"));
    }
    if config.encoder().is_some() != manifest.encoder_sha256.is_some() {
        report.problems.push(Problem::file(m, "encoder and encoder_sha256 disagree"));
    }
    let (hashes, beside) = if report.problems.is_empty() {
        let (hashes, result) =
            rayon::join(|| check_tables_and_log::<T>(dir, manifest, decode_images, on_episode, &mut report), beside);
        (hashes, Some(result))
    } else {
        (check_tables_and_log::<T>(dir, manifest, decode_images, on_episode, &mut report), None)
    };
    let complete = manifest.completed_episodes == config.episode_range().len();
    match (&manifest.content_hash, complete) {
        (Some(h), true) if *h != content_hash(&hashes) => report.problems.push(Problem::file(
            m,
            format!("content_hash {h} is not the hash of its episodes ({})", content_hash(&hashes)),
        )),
        (None, true) => report.problems.push(Problem::file(m, "a complete run without a content_hash")),
        (Some(_), false) => report.problems.push(Problem::file(m, "an incomplete run with a content_hash")),
        _ => {}
    }
    (report, beside)
}

/// Files under the run directory (two levels) that the manifest does not list.
fn extra_files<C: RunSettings>(dir: &Path, manifest: &Manifest<C>) -> Vec<String> {
    let mut extra = Vec::new();
    let mut visit = |rel: String, path: &Path| {
        if rel != "manifest.json" && !manifest.files.contains_key(&rel) {
            extra.push(if path.is_dir() { format!("{rel}/") } else { rel });
        }
    };
    let Ok(top) = std::fs::read_dir(dir) else { return extra };
    let mut entries: Vec<_> = top.flatten().map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        if path.is_dir() && matches!(name.as_str(), "steps" | "episodes" | "log") {
            let mut inner: Vec<_> =
                std::fs::read_dir(&path).into_iter().flatten().flatten().map(|e| e.path()).collect();
            inner.sort();
            for p in inner {
                let file = p.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
                visit(format!("{name}/{file}"), &p);
            }
        } else {
            visit(name, &path);
        }
    }
    extra
}

/// Decodes every committed table part by part and each part an episode at a time, checks its
/// rows, and compares them with the MCAP log read alongside (each part's own file, or the one
/// `run.mcap`); returns the episode hashes in order. Memory holds about one episode's rows and
/// messages a part, whatever the part size. The parts of a run in parts are checked side by
/// side on the thread pool (see [`check_parts_side_by_side`]); the report is the one checking
/// them in order gives. `on_episode` is called once for each committed episode checked.
fn check_tables_and_log<T: Task>(
    dir: &Path,
    manifest: &Manifest<T::Config>,
    decode_images: bool,
    on_episode: &(dyn Fn() + Sync),
    report: &mut IntegrityReport,
) -> Vec<String> {
    let config = &manifest.config;
    let layout = FileLayout::of(config);
    let committed = committed(manifest);
    let episode_range = committed.start as i64..committed.end as i64;
    let mut state = TableState { next_index: 0, dim: None, hashes: Vec::new(), decode_images };
    let mut parts = layout.parts(committed.clone());
    // Parts checked side by side again in order (a run with problems) were counted once.
    let mut counted: &(dyn Fn() + Sync) = on_episode;
    if layout.rolling() {
        let all = parts.clone();
        parts = check_parts_side_by_side::<T>(dir, manifest, parts, on_episode, &mut state, report);
        if parts != all {
            counted = &|| ();
        }
    }
    let mut growing = (!layout.rolling() && !committed.is_empty()).then(|| {
        let complete = manifest.completed_episodes == config.episode_range().len();
        let limit = manifest.files.get("run.mcap").map(|f| f.size);
        LogCheck::open(dir, "run.mcap", (limit, complete), report)
    });
    for p in parts {
        check_part::<T>(dir, manifest, p, growing.as_mut(), counted, &mut state, report);
    }
    if let Some(log) = growing {
        log.finish(episode_range, report);
    }
    state.hashes
}

/// Checks the parts `parts` of a run in parts on the thread pool, each from the step index its
/// earlier parts' episode rows give, and takes what each found in part order into `state` and
/// `report`. Returns the parts left to check in order: from the first whose start was not the
/// steps stored before it (only a run with problems: its later findings would differ), or all
/// of them where a part's episodes do not read, where the run stores embeddings (whose
/// dimension is the run's first one's) or images (a part in flight holds a row group of frames:
/// one part a thread would make memory grow with the thread count).
fn check_parts_side_by_side<T: Task>(
    dir: &Path,
    manifest: &Manifest<T::Config>,
    parts: Range<usize>,
    on_episode: &(dyn Fn() + Sync),
    state: &mut TableState,
    report: &mut IntegrityReport,
) -> Range<usize> {
    let layout = FileLayout::of(&manifest.config);
    if parts.len() < 2 || manifest.config.encoder().is_some() || manifest.config.images() {
        return parts;
    }
    let mut starts = vec![state.next_index];
    for p in parts.clone().take(parts.len() - 1) {
        let Ok(rows) = T::read_episodes(&dir.join(layout.table_name("episodes", p))) else { return parts };
        let stored: i64 = rows.iter().map(|r| r.length() + 1).sum();
        starts.push(starts[starts.len() - 1] + stored);
    }
    let checked: Vec<(IntegrityReport, TableState)> = parts
        .clone()
        .into_par_iter()
        .zip(starts.clone())
        .map(|(p, next_index)| {
            let mut found = IntegrityReport::default();
            let mut mine = TableState { next_index, dim: None, hashes: Vec::new(), decode_images: state.decode_images };
            check_part::<T>(dir, manifest, p, None, on_episode, &mut mine, &mut found);
            (found, mine)
        })
        .collect();
    for ((p, start), (found, mine)) in parts.clone().zip(starts).zip(checked) {
        if start != state.next_index {
            return p..parts.end;
        }
        report.problems.extend(found.problems);
        report.steps += found.steps;
        report.images += found.images;
        report.embeddings += found.embeddings;
        state.hashes.extend(mine.hashes);
        state.next_index = mine.next_index;
    }
    parts.end..parts.end
}

/// Checks part `p`'s tables and log (its own, or `growing`, the run's one log, read on),
/// calling `on_episode` after each of its episodes.
fn check_part<T: Task>(
    dir: &Path,
    manifest: &Manifest<T::Config>,
    p: usize,
    growing: Option<&mut LogCheck>,
    on_episode: &(dyn Fn() + Sync),
    state: &mut TableState,
    report: &mut IntegrityReport,
) {
    let config = &manifest.config;
    let layout = FileLayout::of(config);
    let committed = committed(manifest);
    let (sname, ename) = (layout.table_name("steps", p), layout.table_name("episodes", p));
    let episodes: Vec<usize> = layout.part_episodes(p).filter(|k| committed.contains(k)).collect();
    let mut steps = match StepReader::<T>::open(&dir.join(&sname)) {
        Ok(steps) => PartSteps { reader: steps, pending: VecDeque::new() },
        Err(e) => {
            report.problems.push(Problem::file(&sname, format!("does not decode ({e})")));
            return;
        }
    };
    let rows: Vec<Option<T::Episode>> = match T::read_episodes(&dir.join(&ename)) {
        Ok(rows) if rows.len() == episodes.len() => rows.into_iter().map(Some).collect(),
        Ok(rows) => {
            report.problems.push(Problem::file(&ename, format!("{} rows, {} expected", rows.len(), episodes.len())));
            vec![None; episodes.len()]
        }
        Err(e) => {
            report.problems.push(Problem::file(&ename, format!("does not decode ({e})")));
            vec![None; episodes.len()]
        }
    };
    let mut own = layout.rolling().then(|| LogCheck::open(dir, &layout.log_name(p), (None, true), report));
    let mut log = own.as_mut().or(growing);
    let log_name = log.as_ref().map(|l| l.name.clone()).unwrap_or_default();
    let mut whole = true;
    // Each episode's rows are the next run of its index; the part's last takes the rest.
    // The next episode's rows and log messages are read, each on its own thread, while this
    // one's are checked and compared.
    let mut take = |at: usize, log: &mut Option<&mut LogCheck>| {
        episodes.get(at).map(|&k| {
            rayon::join(
                || steps.take(k as i64, at + 1 == episodes.len()),
                || log.as_mut().and_then(|l| l.read(k as i64)),
            )
        })
    };
    let mut next = take(0, &mut log);
    for (i, (&k, row)) in episodes.iter().zip(rows).enumerate() {
        let (mine, messages) = match next.take() {
            Some((Ok(mine), messages)) => (mine, messages),
            Some((Err(e), _)) => {
                report.problems.push(Problem::file(&sname, format!("does not decode ({e})")));
                whole = false;
                break;
            }
            None => break,
        };
        let (state, found) = (&mut *state, &mut *report);
        let check = || {
            check_episode::<T>(config, k, (&sname, &ename), &mine, row, state, found);
            match messages? {
                Ok(messages) => compare_log::<T>(&log_name, k as i64, &mine, &messages),
                Err(problem) => Some(problem),
            }
        };
        let (ahead, log_problem) = rayon::join(|| take(i + 1, &mut log), check);
        next = ahead;
        on_episode();
        // After the log's first problem the rest of it is not compared.
        if let Some(problem) = log_problem {
            report.problems.push(problem);
            if let Some(l) = log.as_mut() {
                l.reader = None;
            }
            if let Some((_, messages)) = next.as_mut() {
                *messages = None;
            }
        }
    }
    if let (Some(log), true) = (own, whole) {
        log.finish(committed.start as i64..committed.end as i64, report);
    }
}

/// A part's steps table as verify reads it: a batch of rows at a time.
struct PartSteps<T: Task> {
    reader: StepReader<T>,
    pending: VecDeque<T::Step>,
}

impl<T: Task> PartSteps<T> {
    /// The next rows of episode `k` (with `rest`, every row left).
    fn take(&mut self, k: i64, rest: bool) -> Result<Vec<T::Step>, RecordError> {
        let mut mine = Vec::new();
        loop {
            while let Some(s) = self.pending.pop_front() {
                if !rest && s.episode_index() != k {
                    self.pending.push_front(s);
                    return Ok(mine);
                }
                mine.push(s);
            }
            match self.reader.next() {
                Some(batch) => self.pending.extend(batch?),
                None => return Ok(mine),
            }
        }
    }
}

/// An MCAP log compared with the tables as both are read, episode by episode. After its first
/// problem the rest of the file is not compared.
struct LogCheck {
    name: String,
    reader: Option<LogReader>,
}

impl LogCheck {
    /// Opens the log `name` (its first `limit` bytes; with its summary when `complete`).
    fn open(dir: &Path, name: &str, (limit, complete): (Option<u64>, bool), report: &mut IntegrityReport) -> Self {
        let reader = match LogReader::open(&dir.join(name), limit, complete) {
            Ok(reader) => Some(reader),
            Err(e) => {
                report.problems.push(Problem::file(name, format!("does not decode ({e})")));
                None
            }
        };
        LogCheck { name: name.to_string(), reader }
    }

    fn fail(&mut self, report: &mut IntegrityReport, problem: Problem) {
        report.problems.push(problem);
        self.reader = None;
    }

    /// Reads episode `k`'s messages, up to its end marker (`None` after the log's first
    /// problem; a problem stops the reading).
    fn read(&mut self, k: i64) -> Option<Result<EpisodeMessages, Problem>> {
        let reader = self.reader.as_mut()?;
        let mut read = EpisodeMessages { steps: Vec::new(), poses: Vec::new(), images: Vec::new(), ended: false };
        let problem = loop {
            match reader.next_message() {
                Err(e) => break format!("does not decode ({e})"),
                Ok(None) => return Some(Ok(read)),
                Ok(Some(LogMessage::Step(e, data))) => read.steps.push((e, data)),
                Ok(Some(LogMessage::Camera(t, encoding, data))) => read.images.push((t, encoding, data)),
                Ok(Some(LogMessage::Pose(t, data))) => read.poses.push((t, data)),
                Ok(Some(LogMessage::End(e))) if e == k => {
                    read.ended = true;
                    return Some(Ok(read));
                }
                Ok(Some(LogMessage::End(e))) => {
                    break format!("the end marker of episode {e} where episode {k}'s belongs");
                }
                Ok(Some(LogMessage::Other)) => {}
            }
        };
        self.reader = None;
        Some(Err(Problem::file(&self.name, problem)))
    }

    /// After the last committed episode of the file: no message of a committed episode may
    /// follow (the growing log of an incomplete run may hold uncommitted ones).
    fn finish(mut self, committed: std::ops::Range<i64>, report: &mut IntegrityReport) {
        let Some(reader) = &mut self.reader else { return };
        loop {
            match reader.next_message() {
                Err(e) => return self.fail(report, Problem::file(&self.name, format!("does not decode ({e})"))),
                Ok(None) => return,
                Ok(Some(LogMessage::Step(e, _) | LogMessage::End(e))) if committed.contains(&e) => {
                    let message = format!("messages of episode {e} after its end marker");
                    return self.fail(report, Problem::file(&self.name, message));
                }
                Ok(Some(_)) => {}
            }
        }
    }
}

/// One episode's messages in an MCAP log: its step messages (episode index, bytes), its pose
/// messages (tick, bytes), its camera messages (tick, encoding, bytes), and whether its end
/// marker was found.
struct EpisodeMessages {
    steps: Vec<(i64, Bytes)>,
    poses: Vec<(u64, Bytes)>,
    images: Vec<(u64, String, Bytes)>,
    ended: bool,
}

/// The first disagreement between episode `k`'s rows and its messages in the log `name`: every
/// step, pose and camera message byte for byte with the one its row is written as.
fn compare_log<T: Task>(name: &str, k: i64, rows: &[T::Step], read: &EpisodeMessages) -> Option<Problem> {
    let disagree = |step: Option<i64>, field: &str, what: String| {
        Problem::at(name, k, step, field, format!("the log and the steps table disagree{what}"))
    };
    let steps = &read.steps;
    if steps.len() != rows.len() || steps.iter().any(|(e, _)| *e != k) {
        return Some(disagree(None, "steps", format!(": {} step messages, {} rows", steps.len(), rows.len())));
    }
    // Only a mismatch is decoded, to name the field.
    let mismatch = rows.par_iter().zip(steps).find_first(|(r, (_, l))| T::step_message(r)[..] != l[..]);
    if let Some((r, (_, l))) = mismatch {
        let expected: serde_json::Value = serde_json::from_slice(&T::step_message(r)).unwrap_or_default();
        let found: serde_json::Value = serde_json::from_slice(l).unwrap_or_default();
        let field = first_json_difference(&expected, &found).unwrap_or_else(|| "message".to_string());
        return Some(disagree(Some(r.frame_index()), &field, String::new()));
    }
    if read.poses.len() != rows.len() {
        return Some(disagree(None, "pose", format!(": {} pose messages, {} rows", read.poses.len(), rows.len())));
    }
    let pose_at =
        |r: &T::Step, (t, data): &(u64, Bytes)| *t == r.index().max(0) as u64 && pose_message::<T>(r)[..] == data[..];
    if let Some((r, _)) = rows.par_iter().zip(&read.poses).find_first(|(r, pose)| !pose_at(r, pose)) {
        return Some(disagree(Some(r.frame_index()), "pose", String::new()));
    }
    let framed: Vec<&T::Step> = rows.iter().filter(|r| r.image_png().is_some()).collect();
    let same_images = framed.len() == read.images.len()
        && framed.par_iter().zip(&read.images).all(|(r, (t, encoding, data))| {
            *t == r.index().max(0) as u64
                && r.image_png().is_some_and(|png| is_camera_message(encoding, r.index(), png, data))
        });
    if !same_images {
        return Some(Problem::file(name, format!("episode {k}: its camera images are not the steps table's")));
    }
    (!read.ended).then(|| Problem::file(name, format!("no end marker for episode {k}")))
}

/// What checking the tables carries from episode to episode.
struct TableState {
    hashes: Vec<String>,
    dim: Option<usize>,
    next_index: i64,
    /// Whether stored images are decoded to their observation hashes.
    decode_images: bool,
}

/// Whether each step's stored image decodes to the pixels its observation hash names (`None`
/// where the step stores none; `Ok(true)` for every image when `decode` is off). PNG decoding
/// is a function of the bytes, so an episode's images with the same bytes (a view seen again:
/// a blocked move, a turn undone) are decoded once, each distinct one on the thread pool, and
/// every step compares that image's hash with its own.
fn image_checks<S: StepRecord>(steps: &[S], decode: bool) -> Vec<Option<Result<bool, String>>> {
    if !decode {
        return steps.iter().map(|s| s.image_png().map(|_| Ok(true))).collect();
    }
    let (distinct, slots) = distinct_pngs(steps.iter().filter_map(|s| s.image_png()));
    let hashes: Vec<Result<[u8; 32], String>> =
        distinct.par_iter().map(|png| Image::from_png(png).map(|img| img.sha256())).collect();
    let mut slots = slots.into_iter();
    steps
        .iter()
        .map(|s| {
            let slot = s.image_png().and_then(|_| slots.next());
            slot.map(|k| hashes[k].clone().map(|hash| Some(hash) == s.observation_hash()))
        })
        .collect()
}

/// Checks episode `k`'s step rows and episode row (from the files `names`).
fn check_episode<T: Task>(
    config: &T::Config,
    k: usize,
    (sname, ename): (&str, &str),
    steps: &[T::Step],
    row: Option<T::Episode>,
    state: &mut TableState,
    report: &mut IntegrityReport,
) {
    let (dim, next_index) = (&mut state.dim, state.next_index);
    let ki = k as i64;
    // Decoding the frames is most of the work: it runs on the thread pool (a replay leaves it
    // to its own comparison of the re-encoded bytes).
    let decoded = image_checks(steps, state.decode_images);
    for ((n, s), decoded) in steps.iter().enumerate().zip(decoded) {
        let at = |field: &str, message: String| Problem::at(sname, ki, Some(n as i64), field, message);
        if s.episode_index() != ki || s.frame_index() != n as i64 || s.index() != next_index + n as i64 {
            report.problems.push(at(
                "index",
                format!("episode {} frame {} index {} out of order", s.episode_index(), s.frame_index(), s.index()),
            ));
        }
        if config.observe().is_some() != s.observation_hash().is_some() {
            report.problems.push(at("observation.hash", "present exactly when observations are on".into()));
        }
        match (decoded, config.images()) {
            (Some(Ok(true)), true) => report.images += 1,
            (Some(Ok(false)), true) => report.problems.push(at(
                "observation.image",
                "decodes to pixels whose SHA-256 is not the row's observation.hash".into(),
            )),
            (Some(Err(e)), true) => report.problems.push(at("observation.image", e)),
            (None, false) => {}
            (Some(_), false) => report.problems.push(at("observation.image", "stored, but the run stores none".into())),
            (None, true) => report.problems.push(at("observation.image", "missing".into())),
        }
        match (s.embedding(), config.encoder().is_some()) {
            (Some(e), true) => {
                let d = *dim.get_or_insert(e.len());
                if e.len() != d || d == 0 || e.iter().any(|v| !v.is_finite()) {
                    report
                        .problems
                        .push(at("observation.embedding", format!("{} values, not {d} finite ones", e.len())));
                } else {
                    report.embeddings += 1;
                }
            }
            (None, false) => {}
            (Some(_), false) => {
                report.problems.push(at("observation.embedding", "stored, but the run has no encoder".into()))
            }
            (None, true) => report.problems.push(at("observation.embedding", "missing".into())),
        }
    }
    let last_hash = steps.last().map(|s| hex(&s.state_hash())).unwrap_or_default();
    if let Some(r) = row {
        let at = |field: &str, message: String| Problem::at(ename, ki, None, field, message);
        if r.episode_index() != ki {
            report.problems.push(at("episode_index", format!("{}, not {k}", r.episode_index())));
        }
        if r.length() + 1 != steps.len() as i64 {
            report.problems.push(at("length", format!("{}, but {} steps are stored", r.length(), steps.len())));
        }
        if r.episode_hash() != last_hash {
            report.problems.push(at("episode_hash", "is not the last step's state_hash".into()));
        }
        if r.agent_seed() != agent_node(config.seed(), k).seed_hex() {
            report.problems.push(at("agent_seed", "is not the seed the run's root seed derives".into()));
        }
        for (field, message) in T::check_episode(config, k, steps, &r) {
            report.problems.push(at(field, message));
        }
        state.hashes.push(r.episode_hash().to_string());
    }
    report.steps += steps.len();
    state.next_index += steps.len() as i64;
}

/// The first field in which two JSON objects differ (a missing one included), by name.
fn first_json_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        return (a != b).then(|| "message".to_string());
    };
    a.keys().chain(b.keys()).find(|k| a.get(*k) != b.get(*k)).cloned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::maze::StepRow;

    fn step(frame: i64, image: &Image, png: Vec<u8>) -> StepRow {
        StepRow {
            episode_index: 0,
            frame_index: frame,
            index: frame,
            timestamp: 0.1 * frame as f64,
            action: None,
            reward: 0.0,
            done: false,
            success: false,
            reached: false,
            pose: [0.0; 3],
            distance: 0.0,
            state_hash: [0; 32],
            observation_hash: Some(image.sha256()),
            image_png: Some(png.into()),
            embedding: None,
            policy: None,
        }
    }

    #[test]
    fn repeated_images_are_decoded_once_and_checked_against_every_rows_hash() {
        let (grey, red) = (Image::filled(6, 4, [90, 90, 90]), Image::filled(6, 4, [200, 0, 0]));
        let (grey_png, red_png) = (grey.to_png().unwrap(), red.to_png().unwrap());
        let mut steps = vec![
            step(0, &grey, grey_png.clone()),
            step(1, &red, red_png.clone()),
            step(2, &grey, grey_png.clone()),
            // The grey view's bytes again, under the red view's hash: not its row's image.
            step(3, &red, grey_png.clone()),
            step(4, &grey, b"not a png".to_vec()),
            step(5, &grey, b"not a png".to_vec()),
        ];
        steps.push(StepRow { image_png: None, ..step(6, &grey, Vec::new()) });
        let checks = image_checks(&steps, true);
        let verdicts: Vec<Option<bool>> =
            checks.iter().map(|c| c.as_ref().map(|r| r.as_ref().is_ok_and(|&ok| ok))).collect();
        assert_eq!(verdicts, [Some(true), Some(true), Some(true), Some(false), Some(false), Some(false), None]);
        assert!(checks[4].as_ref().unwrap().is_err() && checks[5].as_ref().unwrap().is_err());
        assert_eq!(checks[3].as_ref().unwrap(), &Ok(false));
        // Without decoding, every stored image passes this check.
        let unchecked = image_checks(&steps, false);
        assert!(unchecked[..6].iter().all(|c| c == &Some(Ok(true))) && unchecked[6].is_none());
    }

    /// An episode's log messages are compared with its rows: its step and pose messages byte
    /// for byte with the ones the rows are written as, each at its row's step.
    #[test]
    fn a_pose_message_that_is_not_its_rows_is_named() {
        use crate::task::{Maze, Task};
        let grey = Image::filled(6, 4, [90, 90, 90]);
        let rows: Vec<StepRow> = (0..4)
            .map(|n| StepRow { image_png: None, pose: [n as f64 * 0.5, 1.0, 0.25], ..step(n, &grey, Vec::new()) })
            .collect();
        let read = |poses: Vec<(u64, Bytes)>| EpisodeMessages {
            steps: rows.iter().map(|r| (0, Maze::step_message(r).into())).collect(),
            poses,
            images: Vec::new(),
            ended: true,
        };
        let written: Vec<(u64, Bytes)> =
            rows.iter().map(|r| (r.index as u64, pose_message::<Maze>(r).into())).collect();
        assert_eq!(compare_log::<Maze>("run.mcap", 0, &rows, &read(written.clone())), None);
        let named = |poses: Vec<(u64, Bytes)>| {
            let problem = compare_log::<Maze>("run.mcap", 0, &rows, &read(poses)).expect("a problem");
            (problem.step, problem.field, problem.message)
        };
        let disagree = "the log and the steps table disagree".to_string();
        // Another step's pose, valid JSON as it is.
        let mut swapped = written.clone();
        swapped[2].1 = written[1].1.clone();
        assert_eq!(named(swapped), (Some(2), Some("pose".into()), disagree.clone()));
        // The right pose at another step's time.
        let mut late = written.clone();
        late[1].0 = 2;
        assert_eq!(named(late), (Some(1), Some("pose".into()), disagree.clone()));
        // One pose message missing.
        let fewer = (None, Some("pose".into()), format!("{disagree}: 3 pose messages, 4 rows"));
        assert_eq!(named(written[..3].to_vec()), fewer);
    }

    /// A maze stream in parts without images has its parts checked side by side; what that
    /// finds is what checking them in order finds, on one thread and on several: intact, with
    /// two parts' logs or steps tables swapped (each part starts where the episodes tables say),
    /// and with a part's steps table taken from a run of shorter episodes (the next part then
    /// starts elsewhere than they say: it and the rest are checked in order).
    #[test]
    fn parts_checked_side_by_side_find_what_checking_them_in_order_finds() {
        use crate::record::{RunConfig, record};
        use crate::task::Maze;
        let dir = std::env::temp_dir().join(format!("vsn-integrity-parts-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let config = RunConfig {
            testset: "vsn-s3".to_string(),
            agent: "random".to_string(),
            seed: 3,
            reward: "distance".to_string(),
            forward_step: 0.7,
            turn_step: 45.0,
            max_steps: 40,
            observe: None,
            images: false,
            image_compression: None,
            episodes: 7,
            encoder: None,
            shard: None,
            maze_stream: true,
            episodes_per_file: 2,
            policy: None,
            external: None,
        };
        let shorter = dir.with_extension("shorter");
        let _ = std::fs::remove_dir_all(&shorter);
        record::<Maze>(&shorter, RunConfig { max_steps: 20, ..config.clone() }, None, &|| {}).unwrap();
        let manifest = record::<Maze>(&dir, config, None, &|| {}).unwrap();
        let in_order = || {
            let (mut report, mut state) = (
                IntegrityReport::default(),
                TableState { next_index: 0, dim: None, hashes: Vec::new(), decode_images: true },
            );
            for p in FileLayout::of(&manifest.config).parts(committed(&manifest)) {
                check_part::<Maze>(&dir, &manifest, p, None, &|| (), &mut state, &mut report);
            }
            (report.problems, report.steps, state.hashes)
        };
        let side_by_side = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut report = IntegrityReport::default();
            let checked = std::sync::atomic::AtomicUsize::new(0);
            let count = || {
                checked.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            };
            let hashes = pool.install(|| check_tables_and_log::<Maze>(&dir, &manifest, true, &count, &mut report));
            // Each episode is counted once, parts checked again in order among them.
            assert_eq!(checked.into_inner(), 7, "episodes counted as checked");
            (report.problems, report.steps, hashes)
        };
        let swap = |(a, b): (&Path, &Path)| {
            let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
            std::fs::write(a, y).unwrap();
            std::fs::write(b, x).unwrap();
        };
        let intact = side_by_side(2);
        assert!(intact.0.is_empty() && intact.1 > 0 && intact.2.len() == 7, "{:?}", intact.0);
        assert_eq!(intact, in_order());
        assert_eq!(side_by_side(1), intact);
        let steps1 = "steps/part-000001.parquet";
        for (a, b) in [
            (dir.join("log/part-000001.mcap"), dir.join("log/part-000002.mcap")),
            (dir.join(steps1), dir.join("steps/part-000002.parquet")),
            (dir.join(steps1), shorter.join(steps1)),
        ] {
            swap((&a, &b));
            let found = side_by_side(2);
            assert!(!found.0.is_empty(), "{a:?} and {b:?} swapped");
            assert_eq!(found, in_order(), "{a:?} and {b:?} swapped");
            assert_eq!(side_by_side(1), found, "{a:?} and {b:?} swapped");
            swap((&a, &b));
        }
        let _ = (std::fs::remove_dir_all(&dir), std::fs::remove_dir_all(&shorter));
    }
}
