//! A run as a LeRobot v3.0 dataset (`vsn export lerobot RUN OUT`), so LeRobot tooling and
//! Rerun's LeRobot loader open it:
//!
//! ```text
//! meta/info.json  meta/stats.json  meta/tasks.parquet  meta/episodes/chunk-000/file-000.parquet
//! data/chunk-000/file-000.parquet (file-001, ... past 100 MB)
//! ```
//!
//! Frame `t` of an episode is vsn's step row `t` (its observation and pose) with the action
//! taken there and what it led to (row `t + 1`'s action, reward, done and success), so an
//! episode of `L` steps has `L` frames and its terminal observation is dropped, as LeRobot
//! datasets expect an action on every frame. `timestamp = frame_index / 10` (vsn's 0.1 s tick).
//! A house run's state is `[x, z, yaw, pitch]`, its action the stop rule's id, and its tasks
//! `find a CATEGORY`, one per goal category.

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, BooleanBuilder, Float32Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{ArrayRef, FixedSizeListArray, Float32Array, RecordBatch, StructArray};
use arrow_schema::{DataType, Field, Fields, Schema};
use serde_json::{Value, json};

use crate::objectnav::StopRule;
use crate::on_run;
use crate::record::{Episode, RecordError, Run, inside_run, open_run, read_committed_rows, read_intact};
use crate::render::{Image, ImageCompression, distinct_pngs};
use crate::task::house::{HouseEpisodeRow, HouseRunConfig, HouseStepRow};
use crate::task::maze::{EpisodeRow, RunConfig, StepRow};
use crate::task::{EpisodeRecord, Maze, ObjectNav, ParquetFile, RunSettings, StepRecord, Task, write_batch};

/// The LeRobot format version written.
pub const LEROBOT_VERSION: &str = "v3.0";
/// Frames per second (vsn's step tick is 0.1 s).
const FPS: u32 = 10;
/// LeRobot's default data file size cap.
const DATA_FILE_MB: usize = 100;

/// One exported frame: the state and observation at step `t` of an episode, the action taken
/// there and what it led to (step `t + 1`'s reward, done and success).
struct Frame<'a> {
    episode: i64,
    frame: i64,
    index: i64,
    /// The state, as the run stores it (the data file holds it as float32).
    state: Vec<f64>,
    action: i64,
    reward: f64,
    done: bool,
    success: bool,
    task: i64,
    image: Option<&'a [u8]>,
    embedding: Option<&'a [f32]>,
}

/// One exported episode's metadata.
struct EpisodeMeta {
    index: i64,
    task: i64,
    /// Its maze (maze runs) or house (house runs).
    place: i64,
    success: bool,
    spl: f64,
    hash: String,
}

/// What a dataset holds, in LeRobot's terms: the run's kind, its state and action names, its
/// tasks, its images' size.
struct Description {
    robot_type: &'static str,
    state_names: &'static [&'static str],
    action_names: &'static str,
    /// The episodes metadata column naming an episode's maze or house.
    place_column: &'static str,
    tasks: Vec<String>,
    image_size: Option<[usize; 2]>,
    /// The stored images' PNG level (data files holding frames close row groups as they fill).
    image_level: Option<ImageCompression>,
    embedding_dim: Option<usize>,
    vsn: Value,
}

/// Where one episode's frames are: its data file and its global frame range.
struct Span {
    meta: EpisodeMeta,
    file: usize,
    from: i64,
    to: i64,
}

/// A task as LeRobot sees it: its robot, its state and action names, an episode's task text.
trait LeRobotTask: Task {
    /// The dataset's `robot_type`.
    const ROBOT: &'static str;
    /// The names of `observation.state`'s values.
    const STATE: &'static [&'static str];
    /// The names of the action ids under `config`.
    fn action_names(config: &Self::Config) -> &'static str;
    /// An episode's task, as LeRobot's `tasks` name it.
    fn task_text(row: &Self::Episode) -> String;
    /// A step's state.
    fn state(step: &Self::Step) -> Vec<f64>;
}

impl LeRobotTask for Maze {
    const ROBOT: &'static str = "vsn-maze-agent";
    const STATE: &'static [&'static str] = &["x", "z", "heading"];
    fn action_names(_config: &RunConfig) -> &'static str {
        "0 turn_left, 1 turn_right, 2 move_forward"
    }
    fn task_text(_row: &EpisodeRow) -> String {
        "navigate to the red box".to_string()
    }
    fn state(step: &StepRow) -> Vec<f64> {
        step.pose.to_vec()
    }
}

impl LeRobotTask for ObjectNav {
    const ROBOT: &'static str = "vsn-house-agent";
    const STATE: &'static [&'static str] = &["x", "z", "yaw", "pitch"];
    fn action_names(config: &HouseRunConfig) -> &'static str {
        match config.task.stop {
            StopRule::Oracle => "0 move_forward, 1 turn_left, 2 turn_right, 3 look_up, 4 look_down",
            StopRule::Action => "0 stop, 1 move_forward, 2 turn_left, 3 turn_right, 4 look_up, 5 look_down",
        }
    }
    fn task_text(row: &HouseEpisodeRow) -> String {
        format!("find a {}", row.category)
    }
    fn state(step: &HouseStepRow) -> Vec<f64> {
        vec![step.pose[0], step.pose[1], step.pose[2], step.pitch]
    }
}

/// Writes the LeRobot v3.0 dataset of the complete, intact run in `dir` (of any task) into
/// `out` (which must not exist yet). Returns the number of episodes and frames.
pub fn export_lerobot(dir: &Path, out: &Path, on_episode: &(dyn Fn() + Sync)) -> Result<(usize, usize), RecordError> {
    on_run!(open_run(dir)?, run => export_run(&run, out, on_episode), dir => Err(RecordError::Input(format!(
        "{} is a training run (accepted: a recorded run; record a policy's episodes with vsn record --checkpoint RUN)",
        dir.display()
    ))))
}

/// The dataset of `run`, written as its episodes are read: one episode's steps and frames in
/// memory at a time (and the data file's row group being filled), whatever the run's size.
fn export_run<T: LeRobotTask>(
    run: &Run<T>,
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<(usize, usize), RecordError> {
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new folder)"));
    }
    if inside_run(&run.dir, out) {
        return Err(RecordError::output(out, "is inside the run (accepted: a folder outside it)"));
    }
    let config = &run.manifest.config;
    // The run's files checked first (a damaged run is refused as damaged), then one task per
    // distinct text, in name order, from the episodes tables alone.
    let mut episodes = read_intact(run, on_episode)?.peekable();
    let mut tasks: Vec<String> = read_committed_rows(&run.dir, &run.manifest)?.iter().map(T::task_text).collect();
    tasks.sort();
    tasks.dedup();
    let dim = match episodes.peek() {
        Some(Ok((steps, _))) => steps.iter().find_map(|s| s.embedding().map(<[f32]>::len)),
        _ => None,
    };
    let description = Description {
        robot_type: T::ROBOT,
        state_names: T::STATE,
        action_names: T::action_names(config),
        place_column: if T::PLACE == "house" { "vsn/house" } else { "vsn/maze_index" },
        image_size: config.images().then(|| config.observe()).flatten(),
        image_level: config.images().then(|| config.png_compression()),
        embedding_dim: dim,
        vsn: json!({
            "task": T::NAME, "testset": config.testset(), "stream": config.stream(), "seed": config.seed(),
            "content_hash": run.manifest.content_hash,
        }),
        tasks,
    };
    crate::output::write_whole(out, |partial| write_dataset::<T>(&description, episodes, partial), RecordError::io)
}

/// The frames of one episode (`L` steps: `L − 1` frames), numbered from global index `first`.
fn frames_of<'a, T: LeRobotTask>(steps: &'a [T::Step], task: i64, first: i64) -> Vec<Frame<'a>> {
    steps
        .windows(2)
        .zip(first..)
        .map(|(pair, index)| {
            let (now, next) = (&pair[0], &pair[1]);
            Frame {
                episode: now.episode_index(),
                frame: now.frame_index(),
                index,
                state: T::state(now),
                action: next.action().unwrap_or(-1),
                reward: next.reward(),
                done: next.done(),
                success: next.success(),
                task,
                image: now.image_png(),
                embedding: now.embedding(),
            }
        })
        .collect()
}

fn write_dataset<T: LeRobotTask>(
    description: &Description,
    episodes: impl Iterator<Item = Result<Episode<T>, RecordError>>,
    out: &Path,
) -> Result<(usize, usize), RecordError> {
    let mkdir = |p: &Path| std::fs::create_dir_all(p).map_err(|e| RecordError::io(p, e));
    mkdir(&out.join("data/chunk-000"))?;
    mkdir(&out.join("meta/episodes/chunk-000"))?;
    let data_path = |file: usize| out.join(format!("data/chunk-000/file-{file:03}.parquet"));
    let mut stats = Stats::new(description);
    let mut spans: Vec<Span> = Vec::new();
    // The data file being written, its number and the bytes it holds; a new one past ~100 MB.
    let (mut data, mut file, mut bytes) = (None::<ParquetFile>, 0usize, 0usize);
    let mut index = 0i64;
    for episode in episodes {
        let (steps, row) = episode?;
        let task = description.tasks.iter().position(|t| *t == T::task_text(&row)).unwrap_or(0) as i64;
        let frames = frames_of::<T>(&steps, task, index);
        let size: usize = frames.iter().map(|f| f.image.map_or(64, |p| p.len() + 64)).sum();
        if bytes > 0 && bytes + size > DATA_FILE_MB << 20 {
            if let Some(full) = data.take() {
                full.finish()?;
            }
            (file, bytes) = (file + 1, 0);
        }
        bytes += size;
        let path = data_path(file);
        let batch = frames_batch(&frames, description, &path)?;
        let writer = match &mut data {
            Some(writer) => writer,
            None => {
                data.insert(ParquetFile::create(&path, batch.schema(), "lerobot/v3.0/data", description.image_level)?)
            }
        };
        writer.write(&batch)?;
        stats.add(&frames)?;
        let measures = row.measures();
        let meta = EpisodeMeta {
            index: row.episode_index(),
            task,
            place: T::place(&row),
            success: row.success(),
            spl: measures.get("spl").map_or(f64::NAN, |m| m.as_f64()),
            hash: row.episode_hash().to_string(),
        };
        spans.push(Span { meta, file, from: index, to: index + frames.len() as i64 });
        index += frames.len() as i64;
    }
    match data {
        Some(d) => drop(d.finish()?),
        // No frames at all: an empty data file, as LeRobot's layout has one.
        None => {
            let path = data_path(0);
            write_batch(&path, &frames_batch(&[], description, &path)?, "lerobot/v3.0/data")?;
        }
    }
    let path = out.join("meta/episodes/chunk-000/file-000.parquet");
    write_batch(&path, &episodes_batch(&spans, description, &path)?, "lerobot/v3.0/episodes")?;
    let path = out.join("meta/tasks.parquet");
    let tasks = RecordBatch::try_from_iter([
        (
            "task_index",
            Arc::new(arrow_array::Int64Array::from_iter_values(0..description.tasks.len() as i64)) as ArrayRef,
        ),
        ("task", Arc::new(arrow_array::StringArray::from(description.tasks.clone())) as ArrayRef),
    ])
    .map_err(|e| RecordError::io(&path, e))?;
    write_batch(&path, &tasks, "lerobot/v3.0/tasks")?;
    let info = info_json(description, spans.len(), index as usize);
    write_json(&out.join("meta/info.json"), &info)?;
    write_json(&out.join("meta/stats.json"), &stats.to_json())?;
    Ok((spans.len(), index as usize))
}

fn write_json(path: &Path, value: &Value) -> Result<(), RecordError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RecordError::io(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| RecordError::io(path, e))
}

fn frames_batch(frames: &[Frame], description: &Description, path: &Path) -> Result<RecordBatch, RecordError> {
    let (images, dim) = (description.image_size.is_some(), description.embedding_dim);
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let f32_list = |values: Vec<f32>, n: usize| -> Result<ArrayRef, RecordError> {
        let item = Arc::new(Field::new("item", DataType::Float32, false));
        let array =
            FixedSizeListArray::try_new(item, n as i32, Arc::new(Float32Array::from(values)), None).map_err(err)?;
        Ok(Arc::new(array))
    };
    let mut columns: Vec<(&str, ArrayRef)> = Vec::new();
    if images {
        let mut png = BinaryBuilder::new();
        let mut paths = StringBuilder::new();
        for f in frames {
            png.append_option(f.image);
            paths.append_null();
        }
        let fields =
            Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)]);
        let image =
            StructArray::try_new(fields, vec![Arc::new(png.finish()), Arc::new(paths.finish())], None).map_err(err)?;
        columns.push(("observation.images.ego", Arc::new(image)));
    }
    let state: Vec<f32> = frames.iter().flat_map(|f| f.state.iter().map(|&v| v as f32)).collect();
    columns.push(("observation.state", f32_list(state, description.state_names.len())?));
    if let Some(d) = dim {
        let emb: Vec<f32> =
            frames.iter().flat_map(|f| f.embedding.map_or_else(|| vec![f32::NAN; d], <[f32]>::to_vec)).collect();
        columns.push(("observation.embedding", f32_list(emb, d)?));
    }
    let ints = |f: &dyn Fn(&Frame) -> i64| {
        let mut b = Int64Builder::new();
        frames.iter().for_each(|x| b.append_value(f(x)));
        Arc::new(b.finish()) as ArrayRef
    };
    let bools = |f: &dyn Fn(&Frame) -> bool| {
        let mut b = BooleanBuilder::new();
        frames.iter().for_each(|x| b.append_value(f(x)));
        Arc::new(b.finish()) as ArrayRef
    };
    let floats = |f: &dyn Fn(&Frame) -> f32| {
        let mut b = Float32Builder::new();
        frames.iter().for_each(|x| b.append_value(f(x)));
        Arc::new(b.finish()) as ArrayRef
    };
    columns.push(("action", ints(&|f| f.action)));
    columns.push(("next.reward", floats(&|f| f.reward as f32)));
    columns.push(("next.done", bools(&|f| f.done)));
    columns.push(("next.success", bools(&|f| f.success)));
    columns.push(("timestamp", floats(&|f| f.frame as f32 / FPS as f32)));
    columns.push(("frame_index", ints(&|f| f.frame)));
    columns.push(("episode_index", ints(&|f| f.episode)));
    columns.push(("index", ints(&|f| f.index)));
    columns.push(("task_index", ints(&|f| f.task)));
    let schema =
        Schema::new(columns.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), true)).collect::<Vec<_>>());
    RecordBatch::try_new(Arc::new(schema), columns.into_iter().map(|(_, a)| a).collect()).map_err(err)
}

fn episodes_batch(spans: &[Span], description: &Description, path: &Path) -> Result<RecordBatch, RecordError> {
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let int = |f: &dyn Fn(&Span) -> i64| {
        Arc::new(arrow_array::Int64Array::from(spans.iter().map(f).collect::<Vec<_>>())) as ArrayRef
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for s in spans {
        tasks.values().append_value(&description.tasks[s.meta.task as usize]);
        tasks.append(true);
    }
    RecordBatch::try_from_iter([
        ("episode_index", int(&|s| s.meta.index)),
        ("tasks", Arc::new(tasks.finish()) as ArrayRef),
        ("length", int(&|s| s.to - s.from)),
        ("data/chunk_index", int(&|_| 0)),
        ("data/file_index", int(&|s| s.file as i64)),
        ("dataset_from_index", int(&|s| s.from)),
        ("dataset_to_index", int(&|s| s.to)),
        ("meta/episodes/chunk_index", int(&|_| 0)),
        ("meta/episodes/file_index", int(&|_| 0)),
        (description.place_column, int(&|s| s.meta.place)),
        (
            "vsn/success",
            Arc::new(arrow_array::BooleanArray::from(spans.iter().map(|s| s.meta.success).collect::<Vec<_>>()))
                as ArrayRef,
        ),
        (
            "vsn/spl",
            Arc::new(arrow_array::Float64Array::from(spans.iter().map(|s| s.meta.spl).collect::<Vec<_>>())) as ArrayRef,
        ),
        (
            "vsn/episode_hash",
            Arc::new(arrow_array::StringArray::from(spans.iter().map(|s| s.meta.hash.clone()).collect::<Vec<_>>()))
                as ArrayRef,
        ),
    ])
    .map_err(err)
}

fn info_json(description: &Description, episodes: usize, frames: usize) -> Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let mut features = serde_json::Map::new();
    if let Some([w, h]) = description.image_size {
        features.insert(
            "observation.images.ego".into(),
            json!({"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]}),
        );
    }
    let names = description.state_names;
    features.insert("observation.state".into(), json!({"dtype": "float32", "shape": [names.len()], "names": names}));
    if let Some(d) = description.embedding_dim {
        features.insert("observation.embedding".into(), json!({"dtype": "float32", "shape": [d], "names": null}));
    }
    features.insert("action".into(), json!({"dtype": "int64", "shape": [1], "names": [description.action_names]}));
    features.insert("next.reward".into(), scalar("float32"));
    features.insert("next.done".into(), scalar("bool"));
    features.insert("next.success".into(), scalar("bool"));
    for (name, dtype) in [
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ] {
        features.insert(name.into(), scalar(dtype));
    }
    json!({
        "codebase_version": LEROBOT_VERSION,
        "robot_type": description.robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": description.tasks.len(),
        "chunks_size": 1000,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
        "vsn": description.vsn,
    })
}

/// Running min, max, mean and spread of one channel's values (Welford's update, in the order
/// the values come, so the same run gives the same bits on any thread count).
#[derive(Clone, Copy, Debug)]
struct Moments {
    count: f64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    const EMPTY: Moments = Moments { count: 0.0, mean: 0.0, m2: 0.0, min: f64::INFINITY, max: f64::NEG_INFINITY };

    fn add(&mut self, value: f64) {
        self.count += 1.0;
        let delta = value - self.mean;
        self.mean += delta / self.count;
        self.m2 += delta * (value - self.mean);
        self.min = self.min.min(value);
        self.max = self.max.max(value);
    }

    /// Both sets of values as one (Chan et al.'s pairwise combination).
    fn merge(&mut self, other: &Moments) {
        if other.count == 0.0 {
            return;
        }
        let count = self.count + other.count;
        let delta = other.mean - self.mean;
        self.mean += delta * other.count / count;
        self.m2 += other.m2 + delta * delta * self.count * other.count / count;
        self.count = count;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
    }

    /// Population standard deviation, as LeRobot computes it (0 for no values).
    fn std(&self) -> f64 {
        if self.count == 0.0 { 0.0 } else { (self.m2 / self.count).sqrt() }
    }
}

/// Per colour channel, the moments of an RGB8 frame's values in 0..1, from the channel's
/// histogram: the mean and spread from exact integer sums (one rounding each), whatever the
/// order of the pixels.
fn pixel_moments(rgb: &[u8]) -> [Moments; 3] {
    let mut counts = [[0u64; 256]; 3];
    for px in rgb.chunks_exact(3) {
        for (channel, &v) in counts.iter_mut().zip(px) {
            channel[usize::from(v)] += 1;
        }
    }
    counts.map(|counts| {
        let (mut n, mut sum, mut squares) = (0u128, 0u128, 0u128);
        for (v, &c) in counts.iter().enumerate() {
            let (v, c) = (v as u128, u128::from(c));
            n += c;
            sum += c * v;
            squares += c * v * v;
        }
        if n == 0 {
            return Moments::EMPTY;
        }
        let value = |v: usize| v as f64 / 255.0;
        Moments {
            count: n as f64,
            mean: sum as f64 / (n * 255) as f64,
            // Σ (v/255 - mean)² = (n Σv² - (Σv)²) / (n · 255²), the numerator exact.
            m2: (n * squares - sum * sum) as f64 / (n * 255 * 255) as f64,
            min: counts.iter().position(|&c| c > 0).map_or(f64::INFINITY, value),
            max: counts.iter().rposition(|&c| c > 0).map_or(f64::NEG_INFINITY, value),
        }
    })
}

/// `stats.json` as it accumulates, frame by frame: per feature, per channel.
struct Stats {
    frames: usize,
    state: Vec<Moments>,
    scalars: [Moments; 6],
    embedding: Option<Vec<Moments>>,
    /// Per colour channel over every pixel, in 0..1; none when the run has no images.
    image: Option<[Moments; 3]>,
}

/// The scalar features `stats.json` lists, in [`Stats::scalars`]' order.
const SCALARS: [&str; 6] = ["action", "next.reward", "timestamp", "frame_index", "episode_index", "index"];

impl Stats {
    fn new(description: &Description) -> Stats {
        Stats {
            frames: 0,
            state: vec![Moments::EMPTY; description.state_names.len()],
            scalars: [Moments::EMPTY; 6],
            embedding: description.embedding_dim.map(|d| vec![Moments::EMPTY; d]),
            image: description.image_size.map(|_| [Moments::EMPTY; 3]),
        }
    }

    /// Adds one episode's frames (its images decoded in parallel, merged in frame order).
    fn add(&mut self, frames: &[Frame]) -> Result<(), RecordError> {
        use rayon::prelude::*;
        for f in frames {
            self.frames += 1;
            for (m, v) in self.state.iter_mut().zip(&f.state) {
                m.add(*v);
            }
            let values = [
                f.action as f64,
                f.reward,
                f.frame as f64 / f64::from(FPS),
                f.frame as f64,
                f.episode as f64,
                f.index as f64,
            ];
            for (m, v) in self.scalars.iter_mut().zip(values) {
                m.add(v);
            }
            if let Some(channels) = &mut self.embedding {
                for (i, m) in channels.iter_mut().enumerate() {
                    m.add(f.embedding.map_or(f64::NAN, |e| f64::from(e[i])));
                }
            }
        }
        if let Some(total) = &mut self.image {
            // A view shown again has the same PNG and so the same pixels: each distinct PNG of
            // the episode is decoded once, on the thread pool, and every frame merges its moments.
            let (distinct, slots) = distinct_pngs(frames.iter().filter_map(|f| f.image));
            let moments: Vec<[Moments; 3]> = distinct
                .par_iter()
                .map(|png| {
                    let img = Image::from_png(png).map_err(|e| {
                        RecordError::failed("LeRobot export", format!("a stored image does not decode ({e})"))
                    })?;
                    Ok(pixel_moments(&img.rgb))
                })
                .collect::<Result<_, RecordError>>()?;
            for &slot in &slots {
                for (m, f) in total.iter_mut().zip(&moments[slot]) {
                    m.merge(f);
                }
            }
        }
        Ok(())
    }

    fn to_json(&self) -> Value {
        let count = self.frames;
        let per_channel = |channels: &[Moments], nest: bool| {
            let wrap = |v: f64| if nest { json!([[v]]) } else { json!(v) };
            json!({
                "min": channels.iter().map(|m| wrap(m.min)).collect::<Vec<_>>(),
                "max": channels.iter().map(|m| wrap(m.max)).collect::<Vec<_>>(),
                "mean": channels.iter().map(|m| wrap(m.mean)).collect::<Vec<_>>(),
                "std": channels.iter().map(|m| wrap(m.std())).collect::<Vec<_>>(),
                "count": [count],
            })
        };
        let mut stats = serde_json::Map::new();
        stats.insert("observation.state".into(), per_channel(&self.state, false));
        for (name, m) in SCALARS.iter().zip(&self.scalars) {
            stats.insert((*name).into(), per_channel(std::slice::from_ref(m), false));
        }
        if let Some(channels) = &self.embedding {
            stats.insert("observation.embedding".into(), per_channel(channels, false));
        }
        if let Some(channels) = &self.image {
            // Shaped [3, 1, 1] as LeRobot's.
            stats.insert("observation.images.ego".into(), per_channel(channels, true));
        }
        Value::Object(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame's moments from its histogram are the two-pass moments of its values in 0..1, and
    /// do not depend on the order of its pixels.
    #[test]
    fn a_frames_moments_from_its_histogram_are_its_values_moments() {
        let rgb: Vec<u8> = (0..97 * 3).map(|i: u32| (i * i * 37 % 251) as u8).collect();
        let moments = pixel_moments(&rgb);
        for (c, m) in moments.iter().enumerate() {
            let values: Vec<f64> = rgb.iter().skip(c).step_by(3).map(|&v| f64::from(v) / 255.0).collect();
            let n = values.len() as f64;
            let mean = values.iter().sum::<f64>() / n;
            let m2: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
            assert_eq!(m.count, n);
            assert!((m.mean - mean).abs() < 1e-14 && (m.m2 - m2).abs() < 1e-12 * m2.max(1.0), "{m:?} {mean} {m2}");
            assert_eq!(
                (m.min, m.max),
                values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)))
            );
        }
        let mut reversed: Vec<u8> = rgb.chunks_exact(3).rev().flatten().copied().collect();
        let again = pixel_moments(&reversed);
        assert!(moments.iter().zip(&again).all(|(a, b)| a.mean == b.mean && a.m2 == b.m2));
        reversed.clear();
        assert_eq!(pixel_moments(&reversed)[0].count, 0.0);
    }
}
