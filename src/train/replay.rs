//! Checking a training run: [`verify_training`] compares its files with the sums its
//! checkpoints list (without re-executing anything); [`replay_training`] re-executes a range of
//! updates from a checkpoint in a scratch folder and compares every update row, every recorded
//! step and every checkpoint on the way with the record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::Serialize;

use super::journal::{first_difference, read_steps};
use super::{
    CheckpointState, TrainError, Trainer, UpdateRow, checkpoint_state, checkpoints, read_manifest, read_updates,
    update_files, updates_sha256,
};
use crate::record::{FileSum, RecordError};

/// What `verify_training` found.
#[derive(Clone, Debug, Serialize)]
pub struct TrainIntegrity {
    /// Updates the configuration asks for.
    pub updates_planned: usize,
    /// Rows in the updates table.
    pub updates_recorded: usize,
    /// Updates up to the latest checkpoint (a resume starts there).
    pub updates_committed: usize,
    /// The checkpoints, by updates done.
    pub checkpoints: Vec<usize>,
    /// Update files checked against their sums, and their bytes.
    pub files: usize,
    /// Bytes of those files.
    pub bytes: u64,
    /// Whether the run records its steps (runs made before vsn did, or with `record_steps =
    /// false`, hold only checkpoints and the updates table).
    pub steps_recorded: bool,
    /// Update files after the latest checkpoint: not yet covered by a sum (a resume redoes them).
    pub provisional: Vec<String>,
    /// Files in `steps/`, `log/` or `episodes/` that no checkpoint lists and that are not
    /// provisional.
    pub extra: Vec<String>,
    /// What is wrong, first problem first.
    pub problems: Vec<String>,
    /// For a golden copy (`goldens/NAME`): the one checkpoint it keeps.
    pub golden: Option<usize>,
}

impl TrainIntegrity {
    /// No problems.
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }

    /// Every planned update is done and checkpointed, or the run is a golden copy (which is
    /// whole as the checkpoint it keeps).
    pub fn complete(&self) -> bool {
        self.golden.is_some() || self.updates_committed == self.updates_planned
    }
}

/// Checks the training run in `dir` against the sums and hashes its checkpoints hold.
pub fn verify_training(dir: &Path) -> Result<TrainIntegrity, TrainError> {
    let manifest = read_manifest(dir)?;
    let config = manifest.config;
    let mut problems = Vec::new();
    let rows = read_updates(&dir.join("updates.parquet")).unwrap_or_else(|e| {
        problems.push(e.to_string());
        Vec::new()
    });
    if let Some((i, r)) = rows.iter().enumerate().find(|(i, r)| r.update != *i as i64) {
        problems.push(format!("{}: row {i} is update {}", dir.join("updates.parquet").display(), r.update));
    }
    let found = checkpoints(dir)?;
    let mut listed: BTreeMap<String, FileSum> = BTreeMap::new();
    let mut any_lists_files = false;
    let mut golden = None;
    for &u in &found {
        let state = match checkpoint_state(dir, u) {
            Ok(s) => s,
            Err(e) => {
                problems.push(e.to_string());
                continue;
            }
        };
        if let Some(copy) = &state.golden {
            golden = Some(u);
            let updates = dir.join("updates.parquet");
            if copy.updates_table && !updates.exists() {
                problems.push(format!("{}: missing (the golden copy keeps its updates table)", updates.display()));
            }
            if found.len() > 1 {
                problems.push(format!(
                    "{}: a golden copy keeps one checkpoint, this folder has {}",
                    dir.display(),
                    found.len()
                ));
            }
            if state.state_sha256.is_none() {
                problems.push(format!(
                    "{}: a golden copy's state has no seal (edited)",
                    dir.join(super::checkpoint_name(u, "json")).display()
                ));
            }
        }
        problems.extend(check_checkpoint(dir, u, &state, &rows, found.last() == Some(&u)));
        for (name, sum) in &state.files {
            if listed.get(name).is_some_and(|s| s != sum) {
                problems.push(format!("{name}: checkpoint {u} lists another sum than an earlier checkpoint"));
            }
            listed.insert(name.clone(), sum.clone());
        }
        any_lists_files |= !state.files.is_empty();
        // Every update before a checkpoint has its steps listed (its other files too, in runs
        // made since vsn wrote them); a checkpoint that lists none is a copy without step records
        // (as in goldens/).
        if config.record_steps
            && !state.files.is_empty()
            && let Some(missing) = (0..u).map(|u| update_files(u)[0].clone()).find(|n| !state.files.contains_key(n))
        {
            let json = dir.join(super::checkpoint_name(u, "json"));
            problems.push(format!("{}: {missing} is not listed", json.display()));
        }
    }
    let (mut files, mut bytes) = (0, 0);
    for (name, sum) in &listed {
        let path = dir.join(name);
        match FileSum::of(&path, None) {
            Err(_) => problems.push(format!("{}: missing", path.display())),
            Ok(Some(s)) if s == *sum => {
                files += 1;
                bytes += s.size;
            }
            Ok(Some(s)) if s.size != sum.size => problems.push(format!(
                "{}: {} bytes, {} recorded (truncated or altered)",
                path.display(),
                s.size,
                sum.size
            )),
            Ok(_) => problems.push(format!("{}: content differs from its recorded SHA-256", path.display())),
        }
    }
    let committed = found.last().copied().unwrap_or(0);
    // A checkpoint is written every `checkpoint_every` updates (and after the last).
    let every = config.checkpoint_every.max(1);
    // A golden copy keeps its one checkpoint only, on purpose.
    for u in (every..committed).step_by(every).filter(|u| golden.is_none() && !found.contains(u)) {
        let json = dir.join(super::checkpoint_name(u, "json"));
        problems.push(format!("{}: missing (a checkpoint every {every} updates)", json.display()));
    }
    // A run that records steps writes an update's files before its row, so every update after
    // the last checkpoint (not yet covered by a sum) has its files too.
    let steps_recorded = holds_step_records(config.record_steps, found.is_empty(), any_lists_files);
    if steps_recorded {
        for u in committed..rows.len() {
            for name in update_files(u).iter().filter(|n| !dir.join(n).exists()) {
                problems.push(format!("{}: missing (update {u} is in updates.parquet)", dir.join(name).display()));
            }
        }
    }
    let (mut provisional, mut extra) = (Vec::new(), Vec::new());
    for folder in ["steps", "log", "episodes"] {
        let Ok(entries) = std::fs::read_dir(dir.join(folder)) else { continue };
        let mut names: Vec<String> =
            entries.filter_map(|e| e.ok()).map(|e| format!("{folder}/{}", e.file_name().to_string_lossy())).collect();
        names.sort();
        for name in names.into_iter().filter(|n| !listed.contains_key(n)) {
            let update = name.split_once("update-").and_then(|(_, r)| r.get(..6)?.parse::<usize>().ok());
            match update {
                Some(u) if u >= committed && u < rows.len() && !name.ends_with(".tmp") => provisional.push(name),
                _ => extra.push(name),
            }
        }
    }
    Ok(TrainIntegrity {
        updates_planned: config.updates,
        updates_recorded: rows.len(),
        updates_committed: committed,
        checkpoints: found,
        files,
        bytes,
        steps_recorded,
        provisional,
        extra,
        problems,
        golden,
    })
}

/// Whether a run holds step records: it records steps, and it has no checkpoint yet or one that
/// lists update files (copies without step records, as in goldens/, keep checkpoints that list
/// none).
fn holds_step_records(record_steps: bool, no_checkpoint: bool, a_checkpoint_lists_files: bool) -> bool {
    record_steps && (no_checkpoint || a_checkpoint_lists_files)
}

/// The problems of checkpoint `u` of `dir`: its own seal, its weights file, `train.json`, its
/// hash of the updates rows, and (for the `latest` checkpoint when no update followed it) the
/// updates table's bytes.
fn check_checkpoint(dir: &Path, u: usize, state: &CheckpointState, rows: &[UpdateRow], latest: bool) -> Vec<String> {
    let mut problems = Vec::new();
    let json = dir.join(super::checkpoint_name(u, "json"));
    if state.state_sha256.as_ref().is_some_and(|h| state.own_sha256().ok().as_ref() != Some(h)) {
        problems.push(format!("{}: content differs from its own SHA-256 (edited)", json.display()));
    }
    if state.updates_done != u {
        problems.push(format!("{}: says {} updates done", json.display(), state.updates_done));
    }
    let recorded = [
        (dir.join("train.json"), state.train_json.as_ref()),
        (dir.join("updates.parquet"), state.updates_file.as_ref().filter(|_| latest && rows.len() == u)),
    ];
    for (path, sum) in recorded.iter().filter_map(|(p, s)| Some((p, (*s)?))) {
        if FileSum::of(path, None).ok().flatten().as_ref() != Some(sum) {
            problems.push(format!("{}: differs from what checkpoint {u} recorded (altered)", path.display()));
        }
    }
    let weights = dir.join(super::checkpoint_name(u, "safetensors"));
    match FileSum::of(&weights, None) {
        Ok(Some(s)) if s == state.weights => {}
        Ok(_) => problems.push(format!("{}: does not match its checkpoint record (damaged)", weights.display())),
        Err(_) => problems.push(format!("{}: missing", weights.display())),
    }
    match &state.updates_sha256 {
        Some(_) if rows.len() < u => problems.push(format!(
            "{}: {} rows, checkpoint {u} needs {u} (truncated)",
            dir.join("updates.parquet").display(),
            rows.len()
        )),
        Some(h) if *h != updates_sha256(&rows[..u]) => problems.push(format!(
            "{}: rows before update {u} differ from what checkpoint {u} recorded",
            dir.join("updates.parquet").display()
        )),
        _ => {}
    }
    problems
}

/// What `replay_training` compared.
#[derive(Clone, Debug, Serialize)]
pub struct TrainReplay {
    /// The first update re-executed.
    pub from: usize,
    /// One past the last.
    pub to: usize,
    /// Updates whose every step was compared (runs without step records compare rows only).
    pub updates_with_steps: usize,
    /// Env steps re-executed.
    pub steps: u64,
    /// Checkpoints compared (parameters, optimiser state file, env positions).
    pub checkpoints: Vec<usize>,
    /// The first difference, if any.
    pub divergence: Option<String>,
}

/// A folder removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> Result<Self, TrainError> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("vsn-replay-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| RecordError::io(&dir, e))?;
        Ok(Scratch(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Re-executes updates `from .. from + count` of the run in `dir` (`from`: 0 or a
/// checkpoint's update count; `count`: default, every recorded update after `from`) and
/// compares them with the record; stops at the first difference. `on_update` is called after
/// each update.
pub fn replay_training(
    dir: &Path,
    from: usize,
    count: Option<usize>,
    on_update: &dyn Fn(),
) -> Result<TrainReplay, TrainError> {
    let rows = read_updates(&dir.join("updates.parquet"))?;
    let to = count.map_or(rows.len(), |n| from + n);
    if to > rows.len() || to <= from {
        return Err(TrainError::Config(format!(
            "{} records {} updates: cannot replay updates {from}..{to} (accepted: --from-update 0 or a checkpoint, --updates 1 to {})",
            dir.display(),
            rows.len(),
            rows.len().saturating_sub(from)
        )));
    }
    let scratch = Scratch::new()?;
    let mut trainer = Trainer::open_at(dir, from, &scratch.0)?;
    let have = checkpoints(dir)?;
    let mut any_lists_files = false;
    for &u in &have {
        any_lists_files |= !checkpoint_state(dir, u)?.files.is_empty();
    }
    let holds_steps = holds_step_records(trainer.config().record_steps, have.is_empty(), any_lists_files);
    let mut report =
        TrainReplay { from, to, updates_with_steps: 0, steps: 0, checkpoints: Vec::new(), divergence: None };
    for (u, recorded) in rows.iter().enumerate().take(to).skip(from) {
        let before = trainer.env_steps;
        let row = trainer.step()?.clone();
        report.steps += (row.env_steps - before) as u64;
        report.divergence = row_difference(u, recorded, &row);
        if report.divergence.is_none() {
            report.divergence = steps_difference(dir, &scratch.0, u, holds_steps, &mut report.updates_with_steps)?;
        }
        if report.divergence.is_none() && have.contains(&(u + 1)) {
            report.checkpoints.push(u + 1);
            let (recorded, replayed) = (checkpoint_state(dir, u + 1)?, checkpoint_state(&scratch.0, u + 1)?);
            report.divergence = checkpoint_difference(u + 1, &recorded, &replayed);
        }
        on_update();
        if report.divergence.is_some() {
            report.to = u + 1;
            break;
        }
    }
    Ok(report)
}

/// The first field in which update `u`'s replayed row differs from the recorded one.
fn row_difference(u: usize, recorded: &UpdateRow, replayed: &UpdateRow) -> Option<String> {
    let (a, b) = (serde_json::to_value(recorded).ok()?, serde_json::to_value(replayed).ok()?);
    let (a, b) = (a.as_object()?, b.as_object()?);
    a.iter().find(|(k, v)| b.get(*k) != Some(v)).map(|(k, v)| {
        format!("update {u}: {k} recorded {v}, replayed {}", b.get(k).unwrap_or(&serde_json::Value::Null))
    })
}

/// Compares update `u`'s step files in `run` with the replay's in `scratch` (when the run
/// recorded them: `holds_steps`, and then a missing one is a difference), naming the first
/// differing step; removes the replay's files.
fn steps_difference(
    run: &Path,
    scratch: &Path,
    u: usize,
    holds_steps: bool,
    compared: &mut usize,
) -> Result<Option<String>, TrainError> {
    let names = update_files(u);
    let [steps, log, episodes] = [&names[0], &names[1], &names[2]].map(|n| (run.join(n), scratch.join(n)));
    let read = |p: &Path| std::fs::read(p).map_err(|e| TrainError::from(RecordError::io(p, e)));
    let mut found = None;
    let missing = [&steps, &log, &episodes]
        .into_iter()
        .zip(&names)
        .find(|((recorded, replayed), _)| holds_steps && replayed.exists() && !recorded.exists());
    if let Some((_, name)) = missing {
        found = Some(format!("update {u}: {name} is missing from the run (it records every update's files)"));
    } else if steps.0.exists() && steps.1.exists() {
        *compared += 1;
        if read(&steps.0)? != read(&steps.1)? {
            let (recorded, replayed) = (read_steps(&steps.0)?, read_steps(&steps.1)?);
            found = Some(
                match recorded
                    .iter()
                    .zip(&replayed)
                    .enumerate()
                    .find_map(|(i, (a, b))| first_difference(a, b).map(|d| (i, a, d)))
                {
                    Some((i, s, (field, a, b))) => format!(
                        "update {u}, row {i} (env {}, episode {}, step {}): {field} recorded {a}, replayed {b}",
                        s.env, s.episode, s.frame_index
                    ),
                    None if recorded.len() != replayed.len() => {
                        format!("update {u}: {} steps recorded, {} replayed", recorded.len(), replayed.len())
                    }
                    None => format!("update {u}: {} differs in bytes, not in its steps", names[0]),
                },
            );
        } else if let Some(name) = [(&log, &names[1]), (&episodes, &names[2])]
            .into_iter()
            .find(|((recorded, replayed), _)| recorded.exists() && read(recorded).ok() != read(replayed).ok())
            .map(|(_, name)| name)
        {
            found = Some(format!("update {u}: {name} differs from its replay"));
        }
    }
    for (_, replayed) in [steps, log, episodes] {
        let _ = std::fs::remove_file(replayed);
    }
    Ok(found)
}

/// What differs between a recorded and a replayed checkpoint after `u` updates (a golden copy
/// that keeps the parameters alone has another weights file: its parameters are compared).
fn checkpoint_difference(u: usize, recorded: &CheckpointState, replayed: &CheckpointState) -> Option<String> {
    let same_file = recorded.golden.as_ref().is_none_or(|g| g.moments);
    let weights = |s: &CheckpointState| if same_file { s.weights.sha256.clone() } else { "(not kept)".to_string() };
    let fields = [
        ("parameters' SHA-256", recorded.params_sha256.clone(), replayed.params_sha256.clone()),
        ("weights file SHA-256", weights(recorded), weights(replayed)),
        ("env positions", format!("{:?}", recorded.env_episodes), format!("{:?}", replayed.env_episodes)),
        ("Adam steps", format!("{:?}", recorded.adam_steps), format!("{:?}", replayed.adam_steps)),
    ];
    fields
        .into_iter()
        .find(|(_, a, b)| a != b)
        .map(|(what, a, b)| format!("checkpoint {u}: {what} recorded {a}, replayed {b}"))
}
