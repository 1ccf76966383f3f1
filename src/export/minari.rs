//! A run as a Minari dataset (`vsn export minari RUN OUT`), Farama's offline-RL format, which
//! `minari.load_dataset` reads (Minari 0.5.4 or later, with `pyarrow` and `pillow`: its Parquet
//! data format with `jpeg_encoding` false) and whose `recover_environment()` makes the run's `vsn` Gymnasium env:
//!
//! ```text
//! OUT/data/metadata.json              the dataset: id, spaces, env spec, totals, vsn's run
//! OUT/data/K/metadata.json            episode K: id, total_steps, reset options, vsn's measures
//! OUT/data/K/part-0.parquet           episode K: one row per observation
//! ```
//!
//! The dataset's id is OUT's folder name, which must read `NAME-vN` (as Minari names datasets);
//! with `MINARI_DATASETS_PATH` set to OUT's parent, `minari.load_dataset(NAME-vN)` loads it.
//! Episode K is the run's K-th episode (ids from 0, as Minari numbers them). An episode of `L`
//! steps has `L + 1` rows: row `t` holds observation `t` (the reset's first, as the stored PNG
//! decoded to `uint8` RGB, so lossless: `jpeg_encoding` is false), the action taken there, what
//! it led to (step `t + 1`'s reward, `terminated`, `truncated`, as the env returns them) and
//! the info of observation `t` (the per-step keys the env's info holds: pose, distance,
//! success, the chained state hash, ...); the last row's action, reward and flags are padding,
//! which Minari drops. A house run's observation is the env's dict, `rgb` and `objectgoal`.
//! Episode metadata holds the reset options that replay it (`{"maze": K}`, `{"episode": K}`;
//! a stream run's first episode: its `seed`) and, under `vsn`, the episode's row as
//! `vsn eval --json --per-episode` lists it.
//!
//! A run recorded without `--images` is refused: its frames are not stored, and the same
//! command with `--images` records the same episodes bit for bit, frames included.

use std::io;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BooleanBuilder, Float64Builder, Int64Builder, StringBuilder};
use arrow_array::{ArrayRef, FixedSizeListArray, RecordBatch, StructArray, UInt8Array};
use arrow_schema::{DataType, Field, Fields, Schema};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::env::InfoValue;
use crate::hash::hex;
use crate::house::GOAL_CATEGORIES;
use crate::objectnav::{IndoorAction, ObjectNavConfig};
use crate::on_run;
use crate::record::{Episode, RecordError, Run, inside_run, open_run, read_intact};
use crate::render::Image;
use crate::task::house::{HouseEpisodeRow, HouseRunConfig, HouseStepRow};
use crate::task::maze::{EpisodeRow, RunConfig, StepRow};
use crate::task::{EpisodeRecord, Maze, ObjectNav, ParquetFile, RunSettings, StepRecord, Task};

/// The Minari version the dataset declares (`minari_version`): the first that reads it. Minari
/// 0.5.3 reads the Parquet format too, but takes every image observation of 32x32 or more as
/// JPEG bytes; `jpeg_encoding: false` (raw pixels, lossless) came in 0.5.4.
pub const MINARI_VERSION: &str = "0.5.4";
/// Minari's name of the data format written.
pub const MINARI_DATA_FORMAT: &str = "parquet";
/// Frames decoded and handed to the Parquet writer at a time: a row holds a frame of raw
/// pixels, and the writer's buffers for a whole episode of them took about 850 MB at 224x224.
/// An episode's table stays one row group, since Minari reads each episode's file as one batch.
const FRAMES_PER_WRITE: usize = 16;

/// What `vsn export minari` wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MinariExport {
    /// The dataset's id (OUT's folder name).
    pub dataset_id: String,
    /// Episodes written.
    pub episodes: usize,
    /// Steps written (actions: each episode has one observation more).
    pub steps: usize,
    /// Bytes of every file written.
    pub bytes: u64,
}

/// A task as Minari sees it: the registered Gymnasium env that plays its episodes, how a reset
/// picks one, what an observation, a step's ending and an info hold.
trait MinariTask: Task {
    /// The registered env id.
    const ENV_ID: &'static str;
    /// The env's class in `vsn.envs` (`{CLASS}Env`, `{CLASS}VectorEnv`).
    const ENV_CLASS: &'static str;
    /// The reset option that picks a test episode.
    const INDEX_KEY: &'static str;
    /// How many goal categories the observation's `objectgoal` names (none: the observation
    /// is the image alone).
    const GOALS: Option<usize>;
    /// The env's keyword arguments besides `testset` and `size` that make the run's task, or
    /// why the env cannot make it.
    fn env_kwargs(config: &Self::Config) -> Result<Map<String, Value>, String>;
    /// The test episode `reset(options={INDEX_KEY: K})` plays for this episode.
    fn test_index(row: &Self::Episode) -> i64;
    /// The episode's goal category's index (tasks with goals).
    fn goal(row: &Self::Episode) -> Option<i64>;
    /// Whether the step ended the episode in a terminal state (`terminated`) or by the step
    /// limit (`truncated`), as the env says it.
    fn ending(config: &Self::Config, step: &Self::Step) -> (bool, bool);
    /// The env's info at a step (the keys it holds at every step), with `index` the test
    /// episode (-1 for a stream's).
    fn info(row: &Self::Episode, step: &Self::Step, index: i64) -> Vec<(&'static str, InfoValue)>;
}

impl MinariTask for Maze {
    const ENV_ID: &'static str = "vsn/Maze-v0";
    const ENV_CLASS: &'static str = "Maze";
    const INDEX_KEY: &'static str = "maze";
    const GOALS: Option<usize> = None;
    fn env_kwargs(config: &RunConfig) -> Result<Map<String, Value>, String> {
        let mut kwargs = Map::new();
        kwargs.insert("reward".into(), json!(config.reward));
        kwargs.insert("forward_step".into(), json!(config.forward_step));
        kwargs.insert("turn_step".into(), json!(config.turn_step));
        kwargs.insert("max_steps".into(), json!(config.max_steps));
        Ok(kwargs)
    }
    fn test_index(row: &EpisodeRow) -> i64 {
        row.maze_index
    }
    fn goal(_row: &EpisodeRow) -> Option<i64> {
        None
    }
    fn ending(_config: &RunConfig, step: &StepRow) -> (bool, bool) {
        (step.done && step.reached, step.done && !step.reached)
    }
    fn info(_row: &EpisodeRow, s: &StepRow, index: i64) -> Vec<(&'static str, InfoValue)> {
        vec![
            ("step", InfoValue::Int(s.frame_index)),
            ("x", InfoValue::Real(s.pose[0])),
            ("z", InfoValue::Real(s.pose[1])),
            ("dir", InfoValue::Real(s.pose[2])),
            ("distance", InfoValue::Real(s.distance)),
            ("success", InfoValue::Flag(s.success)),
            ("reached", InfoValue::Flag(s.reached)),
            ("state_hash", InfoValue::Text(hex(&s.state_hash))),
            ("maze", InfoValue::Int(index)),
        ]
    }
}

impl MinariTask for ObjectNav {
    const ENV_ID: &'static str = "vsn/ObjectNav-v0";
    const ENV_CLASS: &'static str = "ObjectNav";
    const INDEX_KEY: &'static str = "episode";
    const GOALS: Option<usize> = Some(GOAL_CATEGORIES.len());
    fn env_kwargs(config: &HouseRunConfig) -> Result<Map<String, Value>, String> {
        let (task, paper) = (&config.task, ObjectNavConfig::default());
        // The env takes the stop rule, success distance and step limit; the rest is Habitat's.
        let fixed = [
            ("forward_step", task.forward_step, paper.forward_step),
            ("turn_deg", task.turn_deg, paper.turn_deg),
            ("tilt_deg", task.tilt_deg, paper.tilt_deg),
            ("pitch_limit_deg", task.pitch_limit_deg, paper.pitch_limit_deg),
        ];
        if let Some((name, got, env)) = fixed.iter().find(|(_, got, env)| got != env) {
            return Err(format!(
                "its task's {name} is {got}, which {} cannot set (it plays {env})",
                <Self as MinariTask>::ENV_ID
            ));
        }
        let mut kwargs = Map::new();
        kwargs.insert("stop".into(), json!(task.stop.name()));
        kwargs.insert("success_distance".into(), json!(task.success_distance));
        kwargs.insert("max_steps".into(), json!(task.max_steps));
        Ok(kwargs)
    }
    fn test_index(row: &HouseEpisodeRow) -> i64 {
        row.episode_index
    }
    fn goal(row: &HouseEpisodeRow) -> Option<i64> {
        GOAL_CATEGORIES.iter().position(|c| c.name() == row.category).map(|i| i as i64)
    }
    fn ending(config: &HouseRunConfig, s: &HouseStepRow) -> (bool, bool) {
        let rule = config.task.stop;
        let stopped = s.action.and_then(|a| IndoorAction::from_id(usize::try_from(a).ok()?, rule).ok())
            == Some(IndoorAction::Stop);
        let truncated = s.done && !s.success && !stopped && s.frame_index >= config.task.max_steps as i64;
        (s.done && !truncated, truncated)
    }
    fn info(row: &HouseEpisodeRow, s: &HouseStepRow, index: i64) -> Vec<(&'static str, InfoValue)> {
        vec![
            ("step", InfoValue::Int(s.frame_index)),
            ("x", InfoValue::Real(s.pose[0])),
            ("z", InfoValue::Real(s.pose[1])),
            ("yaw", InfoValue::Real(s.pose[2])),
            ("pitch", InfoValue::Real(s.pitch)),
            ("distance_to_goal", InfoValue::Real(s.dtg)),
            ("collided", InfoValue::Flag(s.collided)),
            ("success", InfoValue::Flag(s.success)),
            ("state_hash", InfoValue::Text(hex(&s.state_hash))),
            ("episode", InfoValue::Int(index)),
            ("category", InfoValue::Text(row.category.clone())),
        ]
    }
}

/// Writes the Minari dataset of the complete, intact run in `dir` (of any task) into `out`,
/// a folder that must not exist yet, named by the dataset's id `NAME-vN`. Nothing is written
/// when the run or `out` is refused.
pub fn export_minari(dir: &Path, out: &Path, on_episode: &(dyn Fn() + Sync)) -> Result<MinariExport, RecordError> {
    on_run!(open_run(dir)?, run => export_run(&run, out, on_episode), dir => Err(RecordError::Input(format!(
        "{} is a training run (accepted: a recorded run; record a policy's episodes with vsn record --checkpoint RUN --images)",
        dir.display()
    ))))
}

/// What the dataset says of its run, checked before anything is written.
struct Plan<'a, T: MinariTask> {
    run: &'a Run<T>,
    size: [usize; 2],
    dataset_id: String,
    env_spec: Value,
}

fn export_run<T: MinariTask>(
    run: &Run<T>,
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<MinariExport, RecordError> {
    let (config, shown) = (&run.manifest.config, run.dir.display());
    let size = config.observe().ok_or_else(|| {
        RecordError::Input(format!(
            "{shown} renders no observations (recorded with --no-observe, or a house run without --observe); a Minari dataset holds them: record it again with --observe WxH --images"
        ))
    })?;
    if !config.images() {
        return Err(RecordError::Input(format!(
            "{shown} stores no observation images (recorded without --images); record it again with the same options and --images (the same episodes, bit for bit, with their frames), then export that run"
        )));
    }
    let kwargs = T::env_kwargs(config)
        .map_err(|e| RecordError::Input(format!("{shown}: {e}, so no Minari dataset can name its env")))?;
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new folder)"));
    }
    if inside_run(&run.dir, out) {
        return Err(RecordError::output(out, "is inside the run (accepted: a folder outside it)"));
    }
    let dataset_id = out.file_name().map(|n| n.to_string_lossy().to_string()).filter(|n| is_dataset_id(n)).ok_or_else(
        || {
            RecordError::output(
                out,
                "is not named as a Minari dataset id NAME-vVERSION, which the folder's name is (accepted: e.g. paper-s3-v0; letters, digits, '-' and '_' before -vN)",
            )
        },
    )?;
    // The run's files checked last of all, so that what the manifest alone refuses is said at once.
    let episodes = read_intact(run, on_episode)?;
    let plan = Plan { run, size, dataset_id, env_spec: env_spec::<T>(config, size, kwargs) };
    crate::output::write_whole(out, |partial| write_dataset(&plan, episodes, partial), RecordError::io)
}

/// Whether `name` is a Minari dataset name with its version, `NAME-vN` (no namespace).
fn is_dataset_id(name: &str) -> bool {
    let Some((stem, version)) = name.rsplit_once("-v") else { return false };
    !stem.is_empty()
        && stem.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        && !version.is_empty()
        && version.chars().all(|c| c.is_ascii_digit())
}

/// The env spec Gymnasium's `EnvSpec.to_json` writes for the run's env.
fn env_spec<T: MinariTask>(config: &T::Config, [w, h]: [usize; 2], kwargs: Map<String, Value>) -> Value {
    let mut all = Map::new();
    all.insert("testset".into(), json!(config.testset()));
    all.insert("size".into(), json!([w, h]));
    all.extend(kwargs);
    json!({
        "id": T::ENV_ID,
        "entry_point": format!("vsn.envs:{}Env", T::ENV_CLASS),
        "reward_threshold": null,
        "nondeterministic": false,
        "max_episode_steps": null,
        "order_enforce": true,
        "disable_env_checker": false,
        "kwargs": all,
        "additional_wrappers": [],
        "vector_entry_point": format!("vsn.envs:{}VectorEnv", T::ENV_CLASS),
    })
}

/// The env's observation space as Minari serializes it: `Box(0, 255, (H, W, 3), uint8)`, in
/// a dict with `objectgoal` (`Discrete(GOALS)`) when the task has goals.
fn observation_space<T: MinariTask>([w, h]: [usize; 2]) -> Value {
    let filled = |v: u8| Value::Array(vec![Value::Array(vec![json!([v, v, v]); w]); h]);
    let rgb = json!({"type": "Box", "dtype": "uint8", "shape": [h, w, 3], "low": filled(0), "high": filled(255)});
    match T::GOALS {
        None => rgb,
        Some(n) => json!({"type": "Dict", "subspaces": {"objectgoal": discrete(n), "rgb": rgb}}),
    }
}

/// `Discrete(n)` as Minari serializes it.
fn discrete(n: usize) -> Value {
    json!({"type": "Discrete", "dtype": "int64", "start": 0, "n": n})
}

fn write_dataset<T: MinariTask>(
    plan: &Plan<T>,
    episodes: impl Iterator<Item = Result<Episode<T>, RecordError>>,
    out: &Path,
) -> Result<MinariExport, RecordError> {
    let data = out.join("data");
    std::fs::create_dir_all(&data).map_err(|e| RecordError::io(&data, e))?;
    let (mut written, mut steps, mut bytes) = (0usize, 0usize, 0u64);
    // Two episodes at a time, each written to its own folder on a thread of the pool, its
    // frames decoded a slice ahead: the Parquet writer of an episode's pixel column is most of
    // the work and one thread's. An episode of 224x224 frames is about 45 MB of raw
    // observations, decoded a slice at a time; sixteen episodes at a time held 2 GB.
    let write = |id: usize, (rows, row): Episode<T>| write_episode(plan, &data.join(id.to_string()), id, &rows, &row);
    let mut episodes = episodes.enumerate();
    while let Some((id, first)) = episodes.next() {
        let first = first?;
        let second = episodes.next();
        let (a, b) = rayon::join(|| write(id, first), || second.map(|(id, e)| e.and_then(|e| write(id, e))));
        for (n, b) in std::iter::once(a).chain(b).collect::<Result<Vec<_>, _>>()? {
            written += 1;
            steps += n;
            bytes += b;
        }
    }
    let config = &plan.run.manifest.config;
    let manifest = &plan.run.manifest;
    let mut metadata = json!({
        "total_episodes": written,
        "total_steps": steps,
        "data_format": MINARI_DATA_FORMAT,
        "jpeg_encoding": false,
        "observation_space": py_json(&observation_space::<T>(plan.size)),
        "action_space": py_json(&discrete(T::actions(config))),
        "env_spec": py_json(&plan.env_spec),
        "dataset_id": plan.dataset_id,
        "algorithm_name": config.agent_label(),
        "description": format!(
            "{written} episodes of {} by the {} agent (seed {}), recorded by vsn; run content hash {}",
            config.episodes_name(),
            config.agent_label(),
            config.seed(),
            manifest.content_hash.as_deref().unwrap_or("none"),
        ),
        "requirements": [format!("vsn=={}", env!("CARGO_PKG_VERSION"))],
        "minari_version": MINARI_VERSION,
        "vsn": {
            "task": T::NAME, "testset": config.testset(), "stream": config.stream(), "seed": config.seed(),
            "agent": config.agent_label(), "content_hash": manifest.content_hash,
        },
        "dataset_size": 0.0,
    });
    // Minari's dataset_size: megabytes of the dataset, this file included.
    let mut text = py_json(&metadata);
    for _ in 0..2 {
        metadata["dataset_size"] = json!(megabytes(bytes + text.len() as u64));
        text = py_json(&metadata);
    }
    let path = data.join("metadata.json");
    std::fs::write(&path, &text).map_err(|e| RecordError::io(&path, e))?;
    Ok(MinariExport { dataset_id: plan.dataset_id.clone(), episodes: written, steps, bytes: bytes + text.len() as u64 })
}

/// `bytes` in megabytes (10⁶ bytes) to one decimal, as Minari's `dataset_size`.
fn megabytes(bytes: u64) -> f64 {
    (bytes as f64 / 1e5).round() / 10.0
}

/// Writes episode `id` (steps `rows`, episode row `row`) into the folder `dir`: its Parquet
/// table and metadata. Returns its steps and bytes written.
fn write_episode<T: MinariTask>(
    plan: &Plan<T>,
    dir: &Path,
    id: usize,
    rows: &[T::Step],
    row: &T::Episode,
) -> Result<(usize, u64), RecordError> {
    std::fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
    let config = &plan.run.manifest.config;
    let table = dir.join("part-0.parquet");
    let rest = episode_columns(plan, rows, row, &table)?;
    let goal = match T::GOALS {
        None => None,
        Some(_) => Some(T::goal(row).ok_or_else(|| {
            RecordError::Input(format!(
                "{}: episode {}: its goal is not one of the env's categories",
                plan.run.dir.display(),
                row.episode_index()
            ))
        })?),
    };
    // The frames are decoded a few at a time, the next slice on the thread pool while this one
    // is written (an empty episode is one empty slice).
    let slices: Vec<&[T::Step]> = if rows.is_empty() { vec![rows] } else { rows.chunks(FRAMES_PER_WRITE).collect() };
    let decode = |i: usize| slices.get(i).map(|slice| observations(plan, slice, goal, &table));
    let (mut file, mut next, mut start) = (None::<ParquetFile>, decode(0), 0);
    for (i, slice) in slices.iter().enumerate() {
        let Some(decoded) = next.take() else { break };
        let mut columns = vec![("observations", decoded?)];
        columns.extend(rest.iter().map(|(name, column)| (*name, column.slice(start, slice.len()))));
        start += slice.len();
        let write = |file: &mut Option<ParquetFile>| -> Result<(), RecordError> {
            let batch = record_batch(columns, &table)?;
            let file = match file {
                Some(file) => file,
                None => file.insert(ParquetFile::create(&table, batch.schema(), "vsn.minari.episode/1", None)?),
            };
            file.write(&batch)
        };
        let (written, ahead) = rayon::join(|| write(&mut file), || decode(i + 1));
        written?;
        next = ahead;
    }
    if let Some(file) = file {
        file.finish()?;
    }
    let steps = rows.len().saturating_sub(1);
    let mut described = T::episode_json(row);
    described["episode_index"] = json!(row.episode_index());
    let mut metadata = json!({"id": id, "total_steps": steps, "vsn": described});
    if !config.stream() {
        metadata["options"] = json!({T::INDEX_KEY: T::test_index(row)});
    } else if row.episode_index() == 0 {
        // A stream's episode e is the e-th reset after reset(seed=SEED).
        metadata["seed"] = json!(config.seed());
    }
    let path = dir.join("metadata.json");
    let text = py_json(&metadata);
    std::fs::write(&path, &text).map_err(|e| RecordError::io(&path, e))?;
    let size = std::fs::metadata(&table).map_err(|e| RecordError::io(&table, e))?.len();
    Ok((steps, size + text.len() as u64))
}

/// The observations of `rows` (a slice of an episode whose goal is `goal`, for a task with
/// goals): each stored image decoded, checked against its step's observation hash, as raw RGB.
fn observations<T: MinariTask>(
    plan: &Plan<T>,
    rows: &[T::Step],
    goal: Option<i64>,
    path: &Path,
) -> Result<ArrayRef, RecordError> {
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let [w, h] = plan.size;
    let frame = w * h * 3;
    let decode = |s: &T::Step| -> Result<Image, RecordError> {
        let bad = |what: String| {
            RecordError::Input(format!(
                "{}: episode {} step {}: {what}",
                plan.run.dir.display(),
                s.episode_index(),
                s.frame_index()
            ))
        };
        let png = s.image_png().ok_or_else(|| bad("no stored image".into()))?;
        let image = Image::from_png(png).map_err(|e| bad(format!("the stored image does not decode ({e})")))?;
        if [image.width, image.height] != plan.size {
            return Err(bad(format!(
                "the stored image is {}x{} (the run observes {w}x{h})",
                image.width, image.height
            )));
        }
        if Some(image.sha256()) != s.observation_hash() {
            return Err(bad("the stored image is not the observation the step hashed".into()));
        }
        Ok(image)
    };
    let images: Vec<Image> = rows.par_iter().map(decode).collect::<Result<_, _>>()?;
    let mut pixels = Vec::with_capacity(rows.len() * frame);
    for image in &images {
        pixels.extend_from_slice(&image.rgb);
    }
    let item = Arc::new(Field::new("item", DataType::UInt8, false));
    let rgb: ArrayRef = Arc::new(
        FixedSizeListArray::try_new(item, frame as i32, Arc::new(UInt8Array::from(pixels)), None).map_err(err)?,
    );
    Ok(match goal {
        None => rgb,
        Some(goal) => {
            let goals: ArrayRef = Arc::new(arrow_array::Int64Array::from(vec![goal; rows.len()]));
            let fields = Fields::from(vec![
                Field::new("rgb", rgb.data_type().clone(), false),
                Field::new("objectgoal", DataType::Int64, false),
            ]);
            Arc::new(StructArray::try_new(fields, vec![rgb, goals], None).map_err(err)?)
        }
    })
}

/// An episode's columns after its observations: the action taken at observation `t` and what
/// it led to, and the info at `t`.
fn episode_columns<T: MinariTask>(
    plan: &Plan<T>,
    rows: &[T::Step],
    row: &T::Episode,
    path: &Path,
) -> Result<Vec<(&'static str, ArrayRef)>, RecordError> {
    let config = &plan.run.manifest.config;
    // Row t holds what step t + 1 did; the last row is padding.
    let next = |t: usize| rows.get(t + 1);
    let (mut actions, mut rewards) = (Int64Builder::new(), Float64Builder::new());
    let (mut terminations, mut truncations) = (BooleanBuilder::new(), BooleanBuilder::new());
    for t in 0..rows.len() {
        let (terminated, truncated) = next(t).map_or((false, false), |s| T::ending(config, s));
        actions.append_value(next(t).and_then(StepRecord::action).unwrap_or(0));
        rewards.append_value(next(t).map_or(0.0, StepRecord::reward));
        terminations.append_value(terminated);
        truncations.append_value(truncated);
    }
    let index = if config.stream() { -1 } else { T::test_index(row) };
    let infos = infos_array(&rows.iter().map(|s| T::info(row, s, index)).collect::<Vec<_>>(), path)?;
    Ok(vec![
        ("actions", Arc::new(actions.finish())),
        ("rewards", Arc::new(rewards.finish())),
        ("terminations", Arc::new(terminations.finish())),
        ("truncations", Arc::new(truncations.finish())),
        ("infos", infos),
    ])
}

/// Named columns as one batch.
fn record_batch(columns: Vec<(&str, ArrayRef)>, path: &Path) -> Result<RecordBatch, RecordError> {
    let schema =
        Schema::new(columns.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), false)).collect::<Vec<_>>());
    RecordBatch::try_new(Arc::new(schema), columns.into_iter().map(|(_, a)| a).collect())
        .map_err(|e| RecordError::io(path, e))
}

/// The infos of an episode's rows as Minari stores them: a struct of one column per key, each
/// of the value's type (a flat column, which Minari reads back as a 1-D array).
fn infos_array(infos: &[Vec<(&'static str, InfoValue)>], path: &Path) -> Result<ArrayRef, RecordError> {
    let first = infos.first().cloned().unwrap_or_default();
    let mut fields = Vec::with_capacity(first.len());
    let mut columns: Vec<ArrayRef> = Vec::with_capacity(first.len());
    for (j, (key, kind)) in first.iter().enumerate() {
        let values = infos.iter().map(|info| info.get(j).filter(|(k, _)| k == key).map(|(_, v)| v));
        let mismatch =
            || RecordError::failed("Minari export", format!("info '{key}' changes its type within an episode"));
        let column: ArrayRef = match kind {
            InfoValue::Int(_) => {
                let mut b = Int64Builder::new();
                for v in values {
                    let InfoValue::Int(x) = v.ok_or_else(mismatch)? else { return Err(mismatch()) };
                    b.append_value(*x);
                }
                Arc::new(b.finish())
            }
            InfoValue::Real(_) => {
                let mut b = Float64Builder::new();
                for v in values {
                    let InfoValue::Real(x) = v.ok_or_else(mismatch)? else { return Err(mismatch()) };
                    b.append_value(*x);
                }
                Arc::new(b.finish())
            }
            InfoValue::Flag(_) => {
                let mut b = BooleanBuilder::new();
                for v in values {
                    let InfoValue::Flag(x) = v.ok_or_else(mismatch)? else { return Err(mismatch()) };
                    b.append_value(*x);
                }
                Arc::new(b.finish())
            }
            InfoValue::Text(_) => {
                let mut b = StringBuilder::new();
                for v in values {
                    let InfoValue::Text(x) = v.ok_or_else(mismatch)? else { return Err(mismatch()) };
                    b.append_value(x);
                }
                Arc::new(b.finish())
            }
        };
        fields.push(Field::new(*key, column.data_type().clone(), false));
        columns.push(column);
    }
    let infos = StructArray::try_new(Fields::from(fields), columns, None).map_err(|e| RecordError::io(path, e))?;
    Ok(Arc::new(infos))
}

/// JSON as Python's `json.dumps` writes it (`", "` and `": "` between items), as Minari and
/// Gymnasium write their metadata and specs.
fn py_json(value: &Value) -> String {
    let mut bytes = Vec::new();
    let mut writer = serde_json::Serializer::with_formatter(&mut bytes, PyFormatter);
    // Writing a `Value` into memory cannot fail.
    let _ = value.serialize(&mut writer);
    String::from_utf8(bytes).unwrap_or_default()
}

/// serde_json's compact format with Python's separators.
struct PyFormatter;

impl serde_json::ser::Formatter for PyFormatter {
    fn begin_array_value<W: ?Sized + io::Write>(&mut self, writer: &mut W, first: bool) -> io::Result<()> {
        if first { Ok(()) } else { writer.write_all(b", ") }
    }

    fn begin_object_key<W: ?Sized + io::Write>(&mut self, writer: &mut W, first: bool) -> io::Result<()> {
        if first { Ok(()) } else { writer.write_all(b", ") }
    }

    fn begin_object_value<W: ?Sized + io::Write>(&mut self, writer: &mut W) -> io::Result<()> {
        writer.write_all(b": ")
    }
}
