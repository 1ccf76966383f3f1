//! The Parquet tables: `steps` (one row per step) and `episodes` (one row per episode), one
//! file per episode in `RUN/steps/` and `RUN/episodes/`, written under a temporary name and
//! renamed when complete, so a glob over `*.parquet` never meets a partial file.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{
    BinaryBuilder, BooleanBuilder, FixedSizeBinaryBuilder, Float32Builder, Float64Builder, Int64Builder, ListBuilder,
    StringBuilder,
};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::RecordError;

/// Schema name and version of the steps table, stored in each file's metadata (`vsn.schema`).
pub const STEPS_SCHEMA: &str = "vsn.steps/1";
/// Schema name and version of `vsn encode`'s embeddings table.
pub const EMBEDDINGS_SCHEMA: &str = "vsn.embeddings/1";

/// One embedded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EmbeddingRow {
    /// Where the frame came from (an image file, or `TESTSET/maze/K`).
    pub source: String,
    /// Step of the rollout, for rollout frames.
    pub step: Option<i64>,
    /// SHA-256 of the frame's pixels.
    pub observation_hash: [u8; 32],
    /// The embedding.
    pub embedding: Vec<f32>,
}

/// Writes embeddings (`source`, `step`, `observation.hash`, `embedding` as a fixed-size list
/// of float32) to one Parquet file.
pub fn write_embeddings(path: &Path, rows: &[EmbeddingRow], dim: usize) -> Result<(), RecordError> {
    use arrow_array::FixedSizeListArray;
    let mut source = StringBuilder::new();
    let mut step = Int64Builder::new();
    let mut hash = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut values = Vec::with_capacity(rows.len() * dim);
    for r in rows {
        if r.embedding.len() != dim {
            return Err(RecordError::failed(
                "writing the steps table",
                format!("an embedding has {} values, expected {dim}", r.embedding.len()),
            ));
        }
        source.append_value(&r.source);
        step.append_option(r.step);
        hash.append_value(r.observation_hash).map_err(arrow_err(path))?;
        values.extend_from_slice(&r.embedding);
    }
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let list =
        FixedSizeListArray::try_new(item.clone(), dim as i32, Arc::new(arrow_array::Float32Array::from(values)), None)
            .map_err(arrow_err(path))?;
    let schema = Schema::new(vec![
        Field::new("source", DataType::Utf8, false),
        Field::new("step", DataType::Int64, true),
        Field::new("observation.hash", DataType::FixedSizeBinary(32), false),
        Field::new("embedding", DataType::FixedSizeList(item, dim as i32), false),
    ]);
    let columns: Vec<ArrayRef> =
        vec![Arc::new(source.finish()), Arc::new(step.finish()), Arc::new(hash.finish()), Arc::new(list)];
    let batch = RecordBatch::try_new(Arc::new(schema), columns).map_err(arrow_err(path))?;
    write_batch(path, &batch, EMBEDDINGS_SCHEMA)
}

/// Schema name and version of the episodes table.
pub const EPISODES_SCHEMA: &str = "vsn.episodes/1";

/// One step as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRow {
    /// Episode index in the run.
    pub episode_index: i64,
    /// Step index within the episode (0 = after reset).
    pub frame_index: i64,
    /// Global row index in the run.
    pub index: i64,
    /// Simulation time, seconds (`frame_index` × 0.1).
    pub timestamp: f64,
    /// Action id (none at step 0).
    pub action: Option<i64>,
    /// Reward of the step.
    pub reward: f64,
    /// Episode ended.
    pub done: bool,
    /// Reference success flag.
    pub success: bool,
    /// Geometric success.
    pub reached: bool,
    /// Pose x, z, dir.
    pub pose: [f64; 3],
    /// Straight-line distance to the box (the reference's metric).
    pub distance: f64,
    /// Chained state hash after this step.
    pub state_hash: [u8; 32],
    /// Observation hash.
    pub observation_hash: Option<[u8; 32]>,
    /// Observation as PNG, when images are stored.
    pub image_png: Option<Vec<u8>>,
    /// The observation's embedding, when a run stores embeddings.
    pub embedding: Option<Vec<f32>>,
    /// What a trained policy chose the step's action from (policy runs only).
    pub policy: Option<PolicyStep>,
}

/// The most actions a policy chooses among (6: a house with the STOP action).
pub const MAX_ACTIONS: usize = 6;

/// A policy's probabilities of its actions, in action-id order: 3 in a maze, 5 or 6 in a
/// house. Reads as a slice.
#[derive(Clone, Copy, PartialEq)]
pub struct ActionProbs {
    values: [f32; MAX_ACTIONS],
    len: u8,
}

impl ActionProbs {
    /// The probabilities `p`, or `None` when there are more than [`MAX_ACTIONS`].
    pub fn new(p: &[f32]) -> Option<Self> {
        let mut values = [0.0; MAX_ACTIONS];
        values.get_mut(..p.len())?.copy_from_slice(p);
        Some(ActionProbs { values, len: p.len() as u8 })
    }
}

impl std::ops::Deref for ActionProbs {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.values[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for ActionProbs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl serde::Serialize for ActionProbs {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl From<[f32; 3]> for ActionProbs {
    fn from(p: [f32; 3]) -> Self {
        let mut values = [0.0; MAX_ACTIONS];
        values[..3].copy_from_slice(&p);
        ActionProbs { values, len: 3 }
    }
}

/// A policy's view of a step: the columns `policy.probs`, `policy.value`, `policy.epsilon` and
/// `policy.exploratory`, present in the steps tables of runs whose agent is a trained policy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyStep {
    /// Probabilities of the actions, in action-id order.
    pub probs: ActionProbs,
    /// The critic's value of the state.
    pub value: f32,
    /// ε of the selection, when it has one.
    pub epsilon: Option<f64>,
    /// The action was uniform exploration.
    pub exploratory: bool,
}

/// One episode as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    /// Episode index in the run.
    pub episode_index: i64,
    /// Test maze index.
    pub maze_index: i64,
    /// Test-set name.
    pub testset: String,
    /// SHA-256 of the maze layout (canonical encoding, as the test-set fingerprint uses).
    pub layout_hash: String,
    /// The agent's derived seed, hex.
    pub agent_seed: String,
    /// Steps.
    pub length: i64,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Reference success flag.
    pub success: bool,
    /// Geometric success.
    pub reached: bool,
    /// SPL.
    pub spl: f64,
    /// Distance to the success region at the end.
    pub dtg: f64,
    /// Path length travelled.
    pub path_length: f64,
    /// Shortest path to the success region.
    pub shortest_path: f64,
    /// Episode hash (last chained step hash), hex.
    pub episode_hash: String,
}

fn steps_schema(with_policy: bool) -> Schema {
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("index", DataType::Int64, false),
        Field::new("timestamp", DataType::Float64, false),
        Field::new("action", DataType::Int64, true),
        Field::new("next.reward", DataType::Float64, false),
        Field::new("next.done", DataType::Boolean, false),
        Field::new("next.success", DataType::Boolean, false),
        Field::new("next.reached", DataType::Boolean, false),
        Field::new("pose.x", DataType::Float64, false),
        Field::new("pose.z", DataType::Float64, false),
        Field::new("pose.dir", DataType::Float64, false),
        Field::new("distance.euclidean", DataType::Float64, false),
        Field::new("state_hash", DataType::FixedSizeBinary(32), false),
        Field::new("observation.hash", DataType::FixedSizeBinary(32), true),
        Field::new("observation.image", DataType::Binary, true),
        Field::new(
            "observation.embedding",
            DataType::List(Arc::new(Field::new("item", DataType::Float32, false))),
            true,
        ),
    ];
    if with_policy {
        fields.extend(policy_fields(3));
    }
    Schema::new(fields)
}

/// The four policy columns' fields, for a policy over `actions` actions.
pub(crate) fn policy_fields(actions: usize) -> [Field; 4] {
    let prob = Arc::new(Field::new("item", DataType::Float32, false));
    [
        Field::new("policy.probs", DataType::FixedSizeList(prob, actions as i32), true),
        Field::new("policy.value", DataType::Float32, true),
        Field::new("policy.epsilon", DataType::Float64, true),
        Field::new("policy.exploratory", DataType::Boolean, true),
    ]
}

/// The policy columns of rows with these policy steps, over `actions` actions (a step whose
/// probabilities have another length is an error of the caller's, written as zeros).
pub(crate) fn policy_columns(policies: &[Option<PolicyStep>], actions: usize) -> Vec<ArrayRef> {
    use arrow_array::builder::FixedSizeListBuilder;
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let mut probs = FixedSizeListBuilder::new(Float32Builder::new(), actions as i32).with_field(item);
    let (mut value, mut epsilon, mut explored) = (Float32Builder::new(), Float64Builder::new(), BooleanBuilder::new());
    let zeros = vec![0.0; actions];
    for policy in policies {
        let given = policy.as_ref().map(|p| &p.probs[..]).filter(|p| p.len() == actions);
        probs.values().append_slice(given.unwrap_or(&zeros));
        probs.append(policy.is_some());
        value.append_option(policy.map(|p| p.value));
        epsilon.append_option(policy.and_then(|p| p.epsilon));
        explored.append_option(policy.map(|p| p.exploratory));
    }
    vec![Arc::new(probs.finish()), Arc::new(value.finish()), Arc::new(epsilon.finish()), Arc::new(explored.finish())]
}

fn episodes_schema() -> Schema {
    Schema::new(vec![
        Field::new("episode_index", DataType::Int64, false),
        Field::new("maze_index", DataType::Int64, false),
        Field::new("testset", DataType::Utf8, false),
        Field::new("layout_hash", DataType::Utf8, false),
        Field::new("agent_seed", DataType::Utf8, false),
        Field::new("length", DataType::Int64, false),
        Field::new("return", DataType::Float64, false),
        Field::new("success", DataType::Boolean, false),
        Field::new("reached", DataType::Boolean, false),
        Field::new("spl", DataType::Float64, false),
        Field::new("dtg", DataType::Float64, false),
        Field::new("path_length", DataType::Float64, false),
        Field::new("shortest_path", DataType::Float64, false),
        Field::new("episode_hash", DataType::Utf8, false),
    ])
}

fn arrow_err(path: &Path) -> impl Fn(arrow_schema::ArrowError) -> RecordError + '_ {
    move |e| RecordError::io(path, e)
}

fn steps_batch(rows: &[StepRow], path: &Path) -> Result<RecordBatch, RecordError> {
    let i64s = |f: fn(&StepRow) -> i64| Arc::new(rows.iter().map(f).collect::<arrow_array::Int64Array>()) as ArrayRef;
    let f64s = |f: fn(&StepRow) -> f64| {
        let mut b = Float64Builder::with_capacity(rows.len());
        rows.iter().for_each(|r| b.append_value(f(r)));
        Arc::new(b.finish()) as ArrayRef
    };
    let bools = |f: fn(&StepRow) -> bool| {
        let mut b = BooleanBuilder::with_capacity(rows.len());
        rows.iter().for_each(|r| b.append_value(f(r)));
        Arc::new(b.finish()) as ArrayRef
    };
    let mut action = Int64Builder::with_capacity(rows.len());
    let mut state = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut obs = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut image = BinaryBuilder::new();
    let mut embedding =
        ListBuilder::new(Float32Builder::new()).with_field(Arc::new(Field::new("item", DataType::Float32, false)));
    for r in rows {
        match &r.embedding {
            Some(e) => {
                embedding.values().append_slice(e);
                embedding.append(true);
            }
            None => embedding.append(false),
        }
        action.append_option(r.action);
        state.append_value(r.state_hash).map_err(arrow_err(path))?;
        match &r.observation_hash {
            Some(h) => obs.append_value(h).map_err(arrow_err(path))?,
            None => obs.append_null(),
        }
        image.append_option(r.image_png.as_deref());
    }
    let mut columns: Vec<ArrayRef> = vec![
        i64s(|r| r.episode_index),
        i64s(|r| r.frame_index),
        i64s(|r| r.index),
        f64s(|r| r.timestamp),
        Arc::new(action.finish()),
        f64s(|r| r.reward),
        bools(|r| r.done),
        bools(|r| r.success),
        bools(|r| r.reached),
        f64s(|r| r.pose[0]),
        f64s(|r| r.pose[1]),
        f64s(|r| r.pose[2]),
        f64s(|r| r.distance),
        Arc::new(state.finish()),
        Arc::new(obs.finish()),
        Arc::new(image.finish()),
        Arc::new(embedding.finish()),
    ];
    // Runs of agents without a policy keep the table they always had.
    let with_policy = rows.iter().any(|r| r.policy.is_some());
    if with_policy {
        columns.extend(policy_columns(&rows.iter().map(|r| r.policy).collect::<Vec<_>>(), 3));
    }
    RecordBatch::try_new(Arc::new(steps_schema(with_policy)), columns).map_err(arrow_err(path))
}

fn episodes_batch(rows: &[EpisodeRow], path: &Path) -> Result<RecordBatch, RecordError> {
    let i64s =
        |f: fn(&EpisodeRow) -> i64| Arc::new(rows.iter().map(f).collect::<arrow_array::Int64Array>()) as ArrayRef;
    let f64s =
        |f: fn(&EpisodeRow) -> f64| Arc::new(rows.iter().map(f).collect::<arrow_array::Float64Array>()) as ArrayRef;
    let bools = |f: fn(&EpisodeRow) -> bool| {
        Arc::new(rows.iter().map(|r| Some(f(r))).collect::<arrow_array::BooleanArray>()) as ArrayRef
    };
    let strs = |f: fn(&EpisodeRow) -> &str| {
        let mut b = StringBuilder::new();
        rows.iter().for_each(|r| b.append_value(f(r)));
        Arc::new(b.finish()) as ArrayRef
    };
    let columns: Vec<ArrayRef> = vec![
        i64s(|r| r.episode_index),
        i64s(|r| r.maze_index),
        strs(|r| &r.testset),
        strs(|r| &r.layout_hash),
        strs(|r| &r.agent_seed),
        i64s(|r| r.length),
        f64s(|r| r.episode_return),
        bools(|r| r.success),
        bools(|r| r.reached),
        f64s(|r| r.spl),
        f64s(|r| r.dtg),
        f64s(|r| r.path_length),
        f64s(|r| r.shortest_path),
        strs(|r| &r.episode_hash),
    ];
    RecordBatch::try_new(Arc::new(episodes_schema()), columns).map_err(arrow_err(path))
}

/// Writes one batch to `path` (zstd, schema name in the metadata) through a temporary file.
pub(crate) fn write_batch(path: &Path, batch: &RecordBatch, schema_name: &str) -> Result<(), RecordError> {
    let tmp = path.with_extension("parquet.tmp");
    let file = File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .set_created_by(format!("vsn {}", env!("CARGO_PKG_VERSION")))
        .set_key_value_metadata(Some(vec![KeyValue::new("vsn.schema".to_string(), schema_name.to_string())]))
        .build();
    let pq = |e: parquet::errors::ParquetError| RecordError::io(&tmp, e);
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(pq)?;
    writer.write(batch).map_err(pq)?;
    let file = writer.into_inner().map_err(pq)?;
    file.sync_all().map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}

/// The file of episode `episode` in a table folder.
pub fn episode_file(dir: &Path, table: &str, episode: usize) -> PathBuf {
    dir.join(table).join(format!("episode-{episode:06}.parquet"))
}

/// Writes one episode's steps and its episodes row (the one-file-per-episode layout).
pub fn write_episode(dir: &Path, episode: usize, steps: &[StepRow], row: &EpisodeRow) -> Result<(), RecordError> {
    let paths = (episode_file(dir, "steps", episode), episode_file(dir, "episodes", episode));
    write_tables(&paths.0, &paths.1, steps, std::slice::from_ref(row))
}

/// Writes a steps file and an episodes file.
pub(crate) fn write_tables(
    steps_path: &Path,
    rows_path: &Path,
    steps: &[StepRow],
    rows: &[EpisodeRow],
) -> Result<(), RecordError> {
    write_batch(steps_path, &steps_batch(steps, steps_path)?, STEPS_SCHEMA)?;
    write_batch(rows_path, &episodes_batch(rows, rows_path)?, EPISODES_SCHEMA)
}

/// Reads all record batches of a file, checking its schema tag.
pub(crate) fn read_batches(path: &Path, schema_name: &str) -> Result<Vec<RecordBatch>, RecordError> {
    let file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let corrupt =
        |e: parquet::errors::ParquetError| RecordError::corrupt(path, format!("not a readable Parquet file ({e})"));
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(corrupt)?;
    let tag = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == "vsn.schema").and_then(|k| k.value.clone()));
    if tag.as_deref() != Some(schema_name) {
        return Err(RecordError::corrupt(
            path,
            format!("table schema {} is not supported (accepted: {schema_name})", tag.as_deref().unwrap_or("(none)")),
        ));
    }
    let reader = builder.build().map_err(corrupt)?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|e| RecordError::corrupt(path, format!("unreadable rows ({e})")))
}

/// Column `name` of `batch` as array type `T`, or an error naming it.
pub(crate) fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, RecordError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| RecordError::corrupt(path, format!("column '{name}' is missing or has the wrong type")))
}

/// A 32-byte hash from a table cell.
pub(crate) fn hash32(bytes: &[u8], path: &Path) -> Result<[u8; 32], RecordError> {
    bytes.try_into().map_err(|_| RecordError::corrupt(path, "a hash is not 32 bytes"))
}

/// Reads one episode's steps.
pub fn read_steps(path: &Path) -> Result<Vec<StepRow>, RecordError> {
    use arrow_array::{BinaryArray, BooleanArray, FixedSizeBinaryArray, Float64Array, Int64Array};
    let mut rows = Vec::new();
    for b in read_batches(path, STEPS_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let (ep, fr, ix, act) = (i("episode_index")?, i("frame_index")?, i("index")?, i("action")?);
        let (ts, rw, px, pz, pd, dist) =
            (f("timestamp")?, f("next.reward")?, f("pose.x")?, f("pose.z")?, f("pose.dir")?, f("distance.euclidean")?);
        let (dn, sc, rc) = (t("next.done")?, t("next.success")?, t("next.reached")?);
        let sh = column::<FixedSizeBinaryArray>(&b, "state_hash", path)?;
        let oh = column::<FixedSizeBinaryArray>(&b, "observation.hash", path)?;
        let im = column::<BinaryArray>(&b, "observation.image", path)?;
        let em = column::<arrow_array::ListArray>(&b, "observation.embedding", path)?;
        let policy = read_policy(&b, path)?;
        for k in 0..b.num_rows() {
            rows.push(StepRow {
                episode_index: ep.value(k),
                frame_index: fr.value(k),
                index: ix.value(k),
                timestamp: ts.value(k),
                action: act.is_valid(k).then(|| act.value(k)),
                reward: rw.value(k),
                done: dn.value(k),
                success: sc.value(k),
                reached: rc.value(k),
                pose: [px.value(k), pz.value(k), pd.value(k)],
                distance: dist.value(k),
                state_hash: hash32(sh.value(k), path)?,
                observation_hash: if oh.is_valid(k) { Some(hash32(oh.value(k), path)?) } else { None },
                image_png: im.is_valid(k).then(|| im.value(k).to_vec()),
                embedding: if em.is_valid(k) {
                    let v = em.value(k);
                    let f = v
                        .as_any()
                        .downcast_ref::<arrow_array::Float32Array>()
                        .ok_or_else(|| RecordError::corrupt(path, "observation.embedding is not float32"))?;
                    Some(f.values().to_vec())
                } else {
                    None
                },
                policy: policy.as_ref().and_then(|p| p(k)),
            });
        }
    }
    Ok(rows)
}

/// A lookup of a batch's policy columns by row.
pub(crate) type PolicyLookup<'a> = Box<dyn Fn(usize) -> Option<PolicyStep> + 'a>;

/// The policy columns of a steps batch, when it has them, as a lookup by row.
pub(crate) fn read_policy<'a>(b: &'a RecordBatch, path: &Path) -> Result<Option<PolicyLookup<'a>>, RecordError> {
    use arrow_array::{BooleanArray, FixedSizeListArray, Float32Array, Float64Array};
    if b.column_by_name("policy.probs").is_none() {
        return Ok(None);
    }
    let probs = column::<FixedSizeListArray>(b, "policy.probs", path)?;
    let values = probs
        .values()
        .as_any()
        .downcast_ref::<Float32Array>()
        .ok_or_else(|| RecordError::corrupt(path, "column 'policy.probs' does not hold float32 values"))?;
    let value = column::<Float32Array>(b, "policy.value", path)?;
    let epsilon = column::<Float64Array>(b, "policy.epsilon", path)?;
    let explored = column::<BooleanArray>(b, "policy.exploratory", path)?;
    let n = probs.value_length() as usize;
    if !(1..=MAX_ACTIONS).contains(&n) {
        return Err(RecordError::corrupt(
            path,
            format!("column 'policy.probs' holds {n} probabilities per row (accepted: 1 to {MAX_ACTIONS})"),
        ));
    }
    Ok(Some(Box::new(move |k| {
        probs.is_valid(k).then(|| {
            let p = &values.values()[n * k..n * k + n];
            PolicyStep {
                probs: ActionProbs::new(p).unwrap_or(ActionProbs::from([0.0; 3])),
                value: value.value(k),
                epsilon: epsilon.is_valid(k).then(|| epsilon.value(k)),
                exploratory: explored.value(k),
            }
        })
    })))
}

/// Reads one episode's row.
pub fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>, RecordError> {
    use arrow_array::{BooleanArray, Float64Array, Int64Array, StringArray};
    let mut rows = Vec::new();
    for b in read_batches(path, EPISODES_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let s = |n| column::<StringArray>(&b, n, path);
        let (ep, mz, len) = (i("episode_index")?, i("maze_index")?, i("length")?);
        let (ret, spl, dtg, pl, sp) = (f("return")?, f("spl")?, f("dtg")?, f("path_length")?, f("shortest_path")?);
        let (sc, rc) = (t("success")?, t("reached")?);
        let (ts, lh, ag, eh) = (s("testset")?, s("layout_hash")?, s("agent_seed")?, s("episode_hash")?);
        for k in 0..b.num_rows() {
            rows.push(EpisodeRow {
                episode_index: ep.value(k),
                maze_index: mz.value(k),
                testset: ts.value(k).to_string(),
                layout_hash: lh.value(k).to_string(),
                agent_seed: ag.value(k).to_string(),
                length: len.value(k),
                episode_return: ret.value(k),
                success: sc.value(k),
                reached: rc.value(k),
                spl: spl.value(k),
                dtg: dtg.value(k),
                path_length: pl.value(k),
                shortest_path: sp.value(k),
                episode_hash: eh.value(k).to_string(),
            });
        }
    }
    Ok(rows)
}
