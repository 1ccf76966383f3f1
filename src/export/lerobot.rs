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

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, BooleanBuilder, Float32Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{ArrayRef, FixedSizeListArray, Float32Array, RecordBatch, StructArray};
use arrow_schema::{DataType, Field, Fields, Schema};
use serde_json::{Value, json};

use crate::record::{EpisodeRow, Manifest, RecordError, StepRow, inside_run, read_intact_run, write_batch};
use crate::render::Image;

/// The LeRobot format version written.
pub const LEROBOT_VERSION: &str = "v3.0";
/// Frames per second (vsn's step tick is 0.1 s).
const FPS: u32 = 10;
/// LeRobot's default data file size cap.
const DATA_FILE_MB: usize = 100;
/// The one task of a maze run.
const TASK: &str = "navigate to the red box";

/// Where one episode's frames are: its data file and its global frame range.
struct Span<'a> {
    row: &'a EpisodeRow,
    file: usize,
    from: i64,
    to: i64,
}

/// One exported frame.
struct Frame<'a> {
    now: &'a StepRow,
    next: &'a StepRow,
    index: i64,
}

/// Writes the LeRobot v3.0 dataset of the complete, intact run in `dir` into `out` (which must
/// not exist yet). Returns the number of episodes and frames.
pub fn export_lerobot(dir: &Path, out: &Path) -> Result<(usize, usize), RecordError> {
    let run = read_intact_run(dir)?;
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new folder)"));
    }
    if inside_run(dir, out) {
        return Err(RecordError::output(out, "is inside the run (accepted: a folder outside it)"));
    }
    let result = write_dataset(&run.manifest, &run.episodes, out);
    if result.is_err() {
        let _ = std::fs::remove_dir_all(out);
    }
    result
}

fn write_dataset(
    manifest: &Manifest,
    episodes: &[(Vec<StepRow>, EpisodeRow)],
    out: &Path,
) -> Result<(usize, usize), RecordError> {
    let mkdir = |p: &Path| std::fs::create_dir_all(p).map_err(|e| RecordError::io(p, e));
    mkdir(&out.join("data/chunk-000"))?;
    mkdir(&out.join("meta/episodes/chunk-000"))?;
    let images = manifest.config.images;
    let dim = episodes.iter().flat_map(|(s, _)| s.iter()).find_map(|s| s.embedding.as_ref().map(Vec::len));
    // Frames, split into data files of at most ~100 MB.
    let mut files: Vec<Vec<Frame>> = vec![Vec::new()];
    let mut bytes = 0usize;
    let mut spans = Vec::new();
    let mut index = 0i64;
    for (steps, row) in episodes {
        let from = index;
        let size: usize = steps.iter().map(|s| s.image_png.as_ref().map_or(64, |p| p.len() + 64)).sum();
        if bytes > 0 && bytes + size > DATA_FILE_MB << 20 {
            files.push(Vec::new());
            bytes = 0;
        }
        bytes += size;
        let file = files.len() - 1;
        for pair in steps.windows(2) {
            files[file].push(Frame { now: &pair[0], next: &pair[1], index });
            index += 1;
        }
        spans.push(Span { row, file, from, to: index });
    }
    for (i, frames) in files.iter().enumerate() {
        let path = out.join(format!("data/chunk-000/file-{i:03}.parquet"));
        write_batch(&path, &frames_batch(frames, images, dim, &path)?, "lerobot/v3.0/data")?;
    }
    let path = out.join("meta/episodes/chunk-000/file-000.parquet");
    write_batch(&path, &episodes_batch(&spans, &path)?, "lerobot/v3.0/episodes")?;
    let path = out.join("meta/tasks.parquet");
    let tasks = RecordBatch::try_from_iter([
        ("task_index", Arc::new(arrow_array::Int64Array::from(vec![0i64])) as ArrayRef),
        ("task", Arc::new(arrow_array::StringArray::from(vec![TASK])) as ArrayRef),
    ])
    .map_err(|e| RecordError::io(&path, e))?;
    write_batch(&path, &tasks, "lerobot/v3.0/tasks")?;
    let frames: Vec<&Frame> = files.iter().flatten().collect();
    let info = info_json(manifest, episodes.len(), frames.len(), images, dim);
    write_json(&out.join("meta/info.json"), &info)?;
    write_json(&out.join("meta/stats.json"), &stats_json(&frames, images)?)?;
    Ok((episodes.len(), frames.len()))
}

fn write_json(path: &Path, value: &Value) -> Result<(), RecordError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| RecordError::io(path, e))?;
    std::fs::write(path, text + "\n").map_err(|e| RecordError::io(path, e))
}

fn frames_batch(frames: &[Frame], images: bool, dim: Option<usize>, path: &Path) -> Result<RecordBatch, RecordError> {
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
            png.append_option(f.now.image_png.as_deref());
            paths.append_null();
        }
        let fields =
            Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)]);
        let image =
            StructArray::try_new(fields, vec![Arc::new(png.finish()), Arc::new(paths.finish())], None).map_err(err)?;
        columns.push(("observation.images.ego", Arc::new(image)));
    }
    let state: Vec<f32> = frames.iter().flat_map(|f| f.now.pose.map(|v| v as f32)).collect();
    columns.push(("observation.state", f32_list(state, 3)?));
    if let Some(d) = dim {
        let emb: Vec<f32> =
            frames.iter().flat_map(|f| f.now.embedding.clone().unwrap_or_else(|| vec![f32::NAN; d])).collect();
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
    columns.push(("action", ints(&|f| f.next.action.unwrap_or(-1))));
    columns.push(("next.reward", floats(&|f| f.next.reward as f32)));
    columns.push(("next.done", bools(&|f| f.next.done)));
    columns.push(("next.success", bools(&|f| f.next.success)));
    columns.push(("timestamp", floats(&|f| f.now.frame_index as f32 / FPS as f32)));
    columns.push(("frame_index", ints(&|f| f.now.frame_index)));
    columns.push(("episode_index", ints(&|f| f.now.episode_index)));
    columns.push(("index", ints(&|f| f.index)));
    columns.push(("task_index", ints(&|_| 0)));
    let schema =
        Schema::new(columns.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), true)).collect::<Vec<_>>());
    RecordBatch::try_new(Arc::new(schema), columns.into_iter().map(|(_, a)| a).collect()).map_err(err)
}

fn episodes_batch(spans: &[Span], path: &Path) -> Result<RecordBatch, RecordError> {
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let int = |f: &dyn Fn(&Span) -> i64| {
        Arc::new(arrow_array::Int64Array::from(spans.iter().map(f).collect::<Vec<_>>())) as ArrayRef
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for _ in spans {
        tasks.values().append_value(TASK);
        tasks.append(true);
    }
    RecordBatch::try_from_iter([
        ("episode_index", int(&|s| s.row.episode_index)),
        ("tasks", Arc::new(tasks.finish()) as ArrayRef),
        ("length", int(&|s| s.to - s.from)),
        ("data/chunk_index", int(&|_| 0)),
        ("data/file_index", int(&|s| s.file as i64)),
        ("dataset_from_index", int(&|s| s.from)),
        ("dataset_to_index", int(&|s| s.to)),
        ("meta/episodes/chunk_index", int(&|_| 0)),
        ("meta/episodes/file_index", int(&|_| 0)),
        ("vsn/maze_index", int(&|s| s.row.maze_index)),
        (
            "vsn/success",
            Arc::new(arrow_array::BooleanArray::from(spans.iter().map(|s| s.row.success).collect::<Vec<_>>()))
                as ArrayRef,
        ),
        (
            "vsn/spl",
            Arc::new(arrow_array::Float64Array::from(spans.iter().map(|s| s.row.spl).collect::<Vec<_>>())) as ArrayRef,
        ),
        (
            "vsn/episode_hash",
            Arc::new(arrow_array::StringArray::from(
                spans.iter().map(|s| s.row.episode_hash.clone()).collect::<Vec<_>>(),
            )) as ArrayRef,
        ),
    ])
    .map_err(err)
}

fn info_json(manifest: &Manifest, episodes: usize, frames: usize, images: bool, dim: Option<usize>) -> Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let mut features = serde_json::Map::new();
    if images {
        let [w, h] = manifest.config.observe.unwrap_or([80, 60]);
        features.insert(
            "observation.images.ego".into(),
            json!({"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]}),
        );
    }
    features
        .insert("observation.state".into(), json!({"dtype": "float32", "shape": [3], "names": ["x", "z", "heading"]}));
    if let Some(d) = dim {
        features.insert("observation.embedding".into(), json!({"dtype": "float32", "shape": [d], "names": null}));
    }
    features.insert(
        "action".into(),
        json!({"dtype": "int64", "shape": [1], "names": ["0 turn_left, 1 turn_right, 2 move_forward"]}),
    );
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
        "robot_type": "vsn-maze-agent",
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
        "vsn": {"testset": manifest.config.testset, "seed": manifest.config.seed, "content_hash": manifest.content_hash},
    })
}

/// min, max, mean, std and count of values (population std, as LeRobot computes it).
fn summary(values: &[f64]) -> (f64, f64, f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (min, max, mean, var.sqrt())
}

fn stats_json(frames: &[&Frame], images: bool) -> Result<Value, RecordError> {
    let count = frames.len();
    let per_channel = |columns: Vec<Vec<f64>>, nest: bool| {
        let s: Vec<_> = columns.iter().map(|c| summary(c)).collect();
        let wrap = |v: f64| if nest { json!([[v]]) } else { json!(v) };
        json!({
            "min": s.iter().map(|x| wrap(x.0)).collect::<Vec<_>>(),
            "max": s.iter().map(|x| wrap(x.1)).collect::<Vec<_>>(),
            "mean": s.iter().map(|x| wrap(x.2)).collect::<Vec<_>>(),
            "std": s.iter().map(|x| wrap(x.3)).collect::<Vec<_>>(),
            "count": [count],
        })
    };
    let column = |f: &dyn Fn(&Frame) -> f64| vec![frames.iter().map(|x| f(x)).collect::<Vec<f64>>()];
    let mut stats = serde_json::Map::new();
    stats.insert(
        "observation.state".into(),
        per_channel((0..3).map(|i| frames.iter().map(|f| f.now.pose[i]).collect()).collect(), false),
    );
    stats.insert("action".into(), per_channel(column(&|f| f.next.action.unwrap_or(-1) as f64), false));
    stats.insert("next.reward".into(), per_channel(column(&|f| f.next.reward), false));
    stats.insert("timestamp".into(), per_channel(column(&|f| f.now.frame_index as f64 / f64::from(FPS)), false));
    stats.insert("frame_index".into(), per_channel(column(&|f| f.now.frame_index as f64), false));
    stats.insert("episode_index".into(), per_channel(column(&|f| f.now.episode_index as f64), false));
    stats.insert("index".into(), per_channel(column(&|f| f.index as f64), false));
    if let Some(d) = frames.iter().find_map(|f| f.now.embedding.as_ref().map(Vec::len)) {
        let value = |f: &Frame, i: usize| f.now.embedding.as_ref().map_or(f64::NAN, |e| f64::from(e[i]));
        stats.insert(
            "observation.embedding".into(),
            per_channel((0..d).map(|i| frames.iter().map(|f| value(f, i)).collect()).collect(), false),
        );
    }
    if images {
        // Per channel over every pixel of every frame, in 0..1, shaped [3, 1, 1] as LeRobot's.
        let mut channels = vec![Vec::new(), Vec::new(), Vec::new()];
        for f in frames {
            let Some(png) = &f.now.image_png else { continue };
            let img = Image::from_png(png)
                .map_err(|e| RecordError::failed("LeRobot export", format!("a stored image does not decode ({e})")))?;
            for px in img.rgb.chunks_exact(3) {
                for c in 0..3 {
                    channels[c].push(f64::from(px[c]) / 255.0);
                }
            }
        }
        stats.insert("observation.images.ego".into(), per_channel(channels, true));
    }
    Ok(Value::Object(stats))
}
