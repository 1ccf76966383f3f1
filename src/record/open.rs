//! Opening a run folder or a golden file by what its manifest says: the one place that asks
//! which task a run holds ([`AnyRun`], [`AnyGolden`]) — everything after it is generic over the
//! task ([`Run`]). A house run of the format before the one pipeline (`house.json`) is refused
//! by name with the command that records it again.

use std::path::{Path, PathBuf};

use super::RecordError;
use super::golden::{GOLDEN_SCHEMA, Golden};
use super::manifest::{Manifest, read_manifest_json, task_tag};
use crate::task::{Maze, ObjectNav, Task};

/// A recorded run of task `T`: its folder and its manifest.
#[derive(Clone, Debug)]
pub struct Run<T: Task> {
    /// The run folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest<T::Config>,
}

impl<T: Task> Run<T> {
    /// Opens the run of task `T` in `dir`.
    pub fn open(dir: &Path) -> Result<Self, RecordError> {
        Ok(Run { dir: dir.to_path_buf(), manifest: Manifest::<T::Config>::load(&dir.join("manifest.json"))? })
    }
}

/// A run folder of any kind, opened by its manifest's tag.
#[derive(Clone, Debug)]
pub enum AnyRun {
    /// A maze run.
    Maze(Run<Maze>),
    /// A house run.
    House(Run<ObjectNav>),
    /// A training run (`vsn train`): its folder.
    Training(PathBuf),
}

/// Opens `dir` as a run: a recorded run by its manifest's task tag, or a training run;
/// anything else is an error that says what `dir` is and what is accepted.
pub fn open_run(dir: &Path) -> Result<AnyRun, RecordError> {
    let shown = dir.display();
    if !dir.exists() {
        return Err(RecordError::Input(format!("not a run: {shown} does not exist")));
    }
    let manifest = dir.join("manifest.json");
    if manifest.is_file() {
        let value = read_manifest_json(&manifest)?;
        return match task_tag(&value) {
            None => Ok(AnyRun::Maze(Run::open(dir)?)),
            Some(tag) if Some(tag) == ObjectNav::TAG => Ok(AnyRun::House(Run::open(dir)?)),
            Some(tag) => Err(RecordError::corrupt(
                &manifest,
                format!("a run of the task '{tag}', which this vsn does not know (accepted: maze, house)"),
            )),
        };
    }
    if dir.join("house.json").is_file() {
        return Err(earlier_house_run(dir));
    }
    if is_training_run(dir) {
        return Ok(AnyRun::Training(dir.to_path_buf()));
    }
    Err(RecordError::Input(format!(
        "not a run: {shown} holds no manifest.json (accepted: a folder written by vsn record, vsn eval --out or vsn train)"
    )))
}

/// Whether `dir` holds a training run (what `vsn train` writes: `train.json`, `updates.parquet`,
/// `checkpoints/`; any of them, so a run that lost its `train.json` is still named as one) rather
/// than a recorded run (a `manifest.json`).
pub fn is_training_run(dir: &Path) -> bool {
    !dir.join("manifest.json").exists()
        && (dir.join("train.json").is_file()
            || dir.join("updates.parquet").is_file()
            || dir.join("checkpoints").is_dir())
}

/// The refusal of a house run recorded before the one pipeline, with the command that records
/// it again (from what its `house.json` says).
fn earlier_house_run(dir: &Path) -> RecordError {
    let path = dir.join("house.json");
    let old: serde_json::Value =
        std::fs::read(&path).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
    let text = |k: &str| old.get(k).and_then(|v| v.as_str()).map(str::to_string);
    let mut command = format!("vsn record --testset {}", text("testset").unwrap_or_else(|| "house-chair".into()));
    if let Some(agent) = text("agent").filter(|a| !a.starts_with("policy")) {
        command += &format!(" --agent {agent}");
    }
    if let Some(p) = old.get("policy") {
        let field = |k: &str| p.get(k).and_then(|v| v.as_str()).unwrap_or("?").to_string();
        command += &format!(" --checkpoint {} --mode {}", field("checkpoint"), field("selection"));
    }
    if let Some(seed) = old.get("seed").and_then(|v| v.as_u64()) {
        command += &format!(" --seed {seed}");
    }
    if let Some(stop) = old.pointer("/config/stop").and_then(|v| v.as_str()).filter(|s| *s != "oracle") {
        command += &format!(" --stop {stop}");
    }
    if let Some([w, h]) =
        old.pointer("/config/observation").and_then(|v| serde_json::from_value::<[usize; 2]>(v.clone()).ok())
    {
        command += &format!(" --observe {w}x{h}");
    }
    if old.get("images").and_then(|v| v.as_bool()) == Some(true) {
        command += " --images";
    }
    if old.get("stream").and_then(|v| v.as_bool()) == Some(true) {
        let n = old.get("episode_count").and_then(|v| v.as_u64()).unwrap_or(100);
        command = command.replacen("--testset", "--mazes", 1) + &format!(" --episodes {n}");
    }
    RecordError::Schema {
        path: path.display().to_string(),
        found: text("schema").unwrap_or_else(|| "(none)".into()),
        expected: format!("{} in manifest.json", super::MANIFEST_SCHEMA),
        advice: format!("a house run of an earlier vsn; record it again: {command} --out NEW"),
    }
}

/// A golden file of any task, opened by its tag.
#[derive(Clone, Debug)]
pub enum AnyGolden {
    /// A maze run's golden.
    Maze(Golden<<Maze as Task>::Config>),
    /// A house run's golden.
    House(Golden<<ObjectNav as Task>::Config>),
}

/// Loads a golden file (`vsn golden RUN --out FILE`).
pub fn open_golden(path: &Path) -> Result<AnyGolden, RecordError> {
    let (text, tag) = golden_text(path)?;
    match tag.as_deref() {
        None => Ok(AnyGolden::Maze(parse_golden(path, &text)?)),
        Some(tag) if Some(tag) == ObjectNav::TAG => Ok(AnyGolden::House(parse_golden(path, &text)?)),
        Some(tag) => Err(RecordError::corrupt(path, format!("a golden of the unknown task '{tag}'"))),
    }
}

/// A golden file's text and task tag, its schema checked.
fn golden_text(path: &Path) -> Result<(String, Option<String>), RecordError> {
    let text = std::fs::read_to_string(path).map_err(|e| RecordError::io(path, e))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| RecordError::corrupt(path, format!("not a vsn golden file ({e})")))?;
    let schema = value.get("schema").and_then(|s| s.as_str()).unwrap_or("(none)");
    if schema != GOLDEN_SCHEMA {
        return Err(RecordError::Schema {
            path: path.display().to_string(),
            found: schema.to_string(),
            expected: GOLDEN_SCHEMA.to_string(),
            advice: "make the golden again from its run (vsn golden RUN --out FILE)".to_string(),
        });
    }
    Ok((text, task_tag(&value).map(str::to_string)))
}

/// A golden file's text as the golden of a run whose configuration is `C`.
fn parse_golden<C: crate::task::RunSettings>(path: &Path, text: &str) -> Result<Golden<C>, RecordError> {
    serde_json::from_str(text).map_err(|e| RecordError::corrupt(path, format!("not a vsn golden file ({e})")))
}

/// A side of a diff: a run, or a golden file.
#[derive(Clone, Debug)]
pub enum Side<T: Task> {
    /// A run folder (compared step by step with another run).
    Run(Run<T>),
    /// A golden file (compared episode by episode).
    Golden(Golden<T::Config>),
}

impl<T: Task> Side<T> {
    /// Opens `path` as a side of a diff of task `T`: a folder as a run, a file as a golden.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        if path.is_dir() {
            return Run::open(path).map(Side::Run);
        }
        let (text, tag) = golden_text(path)?;
        if tag.as_deref() != T::TAG {
            return Err(RecordError::Input(format!(
                "{}: a golden of another task than the {} run it is compared with",
                path.display(),
                T::NAME
            )));
        }
        parse_golden(path, &text).map(Side::Golden)
    }
}

/// A side of a diff of any task.
#[derive(Clone, Debug)]
pub enum AnySide {
    /// A maze run or golden.
    Maze(Side<Maze>),
    /// A house run or golden.
    House(Side<ObjectNav>),
}

/// Opens `path` as a side of a diff: a folder as a recorded run, a file as a golden.
pub fn open_side(path: &Path) -> Result<AnySide, RecordError> {
    if !path.is_dir() {
        return Ok(match open_golden(path)? {
            AnyGolden::Maze(g) => AnySide::Maze(Side::Golden(g)),
            AnyGolden::House(g) => AnySide::House(Side::Golden(g)),
        });
    }
    match open_run(path)? {
        AnyRun::Maze(r) => Ok(AnySide::Maze(Side::Run(r))),
        AnyRun::House(r) => Ok(AnySide::House(Side::Run(r))),
        AnyRun::Training(_) => Err(RecordError::Input(format!(
            "{} is a training run (accepted: a recorded run or a golden file)",
            path.display()
        ))),
    }
}

/// Runs `$body` with `$side` bound to the [`Side`] of whichever task an [`AnySide`] holds.
#[macro_export]
macro_rules! on_side {
    ($any:expr, $side:ident => $body:expr) => {
        match $any {
            $crate::record::AnySide::Maze($side) => $body,
            $crate::record::AnySide::House($side) => $body,
        }
    };
}

/// Runs `$body` with `$run` bound to the [`Run`] of whichever task an [`AnyRun`] holds (the
/// body is generic code, compiled once per task), or `$training` with the folder of a training
/// run.
#[macro_export]
macro_rules! on_run {
    ($any:expr, $run:ident => $body:expr, $dir:ident => $training:expr) => {
        match $any {
            $crate::record::AnyRun::Maze($run) => $body,
            $crate::record::AnyRun::House($run) => $body,
            $crate::record::AnyRun::Training($dir) => $training,
        }
    };
}
