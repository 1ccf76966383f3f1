//! A maze run's tables: `steps` (one row per step, LeRobot-style column names) and
//! `episodes` (one row per episode), schemas `vsn.steps/1` and `vsn.episodes/1`.

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{
    BinaryBuilder, BooleanBuilder, FixedSizeBinaryBuilder, Float32Builder, Float64Builder, Int64Builder, ListBuilder,
    StringBuilder,
};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeBinaryArray, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};

use crate::hash::hex;
use crate::task::{
    Difference, EpisodeRecord, ImageCells, Measure, Measures, PolicyStep, RecordError, StepRecord, column, hash32,
    policy_columns, policy_fields, read_batches, read_policy, write_batch,
};

/// Schema name and version of the steps table, stored in each file's metadata (`vsn.schema`).
pub const STEPS_SCHEMA: &str = "vsn.steps/1";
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
    pub image_png: Option<bytes::Bytes>,
    /// The observation's embedding, when a run stores embeddings.
    pub embedding: Option<Vec<f32>>,
    /// What a trained policy chose the step's action from (policy runs only).
    pub policy: Option<PolicyStep>,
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

impl StepRecord for StepRow {
    fn episode_index(&self) -> i64 {
        self.episode_index
    }
    fn frame_index(&self) -> i64 {
        self.frame_index
    }
    fn index(&self) -> i64 {
        self.index
    }
    fn set_index(&mut self, index: i64) {
        self.index = index;
    }
    fn action(&self) -> Option<i64> {
        self.action
    }
    fn reward(&self) -> f64 {
        self.reward
    }
    fn done(&self) -> bool {
        self.done
    }
    fn success(&self) -> bool {
        self.success
    }
    fn state_hash(&self) -> [u8; 32] {
        self.state_hash
    }
    fn observation_hash(&self) -> Option<[u8; 32]> {
        self.observation_hash
    }
    fn image_png(&self) -> Option<&[u8]> {
        self.image_png.as_deref()
    }
    fn embedding(&self) -> Option<&[f32]> {
        self.embedding.as_deref()
    }
    fn policy(&self) -> Option<PolicyStep> {
        self.policy
    }
    fn pose(&self) -> [f64; 3] {
        self.pose
    }
}

impl EpisodeRecord for EpisodeRow {
    fn episode_index(&self) -> i64 {
        self.episode_index
    }
    fn length(&self) -> i64 {
        self.length
    }
    fn episode_hash(&self) -> &str {
        &self.episode_hash
    }
    fn agent_seed(&self) -> &str {
        &self.agent_seed
    }
    fn success(&self) -> bool {
        self.success
    }
    fn measures(&self) -> Measures {
        Measures::of([
            ("length", Measure::Count(self.length)),
            ("return", Measure::Real(self.episode_return)),
            ("success", Measure::Flag(self.success)),
            ("spl", Measure::Real(self.spl)),
            ("dtg", Measure::Real(self.dtg)),
        ])
    }
}

/// The first field in which two steps differ (embeddings and policy outputs aside), formatting
/// only that field.
pub(super) fn first_difference(a: &StepRow, b: &StepRow) -> Option<Difference> {
    let real = |x: f64, y: f64| x.to_bits() != y.to_bits();
    let differs: [(&str, bool); 13] = [
        ("action", a.action != b.action),
        ("pose.x", real(a.pose[0], b.pose[0])),
        ("pose.z", real(a.pose[1], b.pose[1])),
        ("pose.dir", real(a.pose[2], b.pose[2])),
        ("next.reward", real(a.reward, b.reward)),
        ("next.done", a.done != b.done),
        ("next.success", a.success != b.success),
        ("next.reached", a.reached != b.reached),
        ("distance.euclidean", real(a.distance, b.distance)),
        ("observation.hash", a.observation_hash != b.observation_hash),
        ("state_hash", a.state_hash != b.state_hash),
        ("frame_index", a.frame_index != b.frame_index),
        ("observation.image", a.image_png != b.image_png),
    ];
    let (field, _) = differs.into_iter().find(|(_, d)| *d)?;
    let show = |r: &StepRow| match field {
        "action" => r.action.map_or("none".to_string(), |a| a.to_string()),
        "pose.x" => format!("{:?}", r.pose[0]),
        "pose.z" => format!("{:?}", r.pose[1]),
        "pose.dir" => format!("{:?}", r.pose[2]),
        "next.reward" => format!("{:?}", r.reward),
        "next.done" => r.done.to_string(),
        "next.success" => r.success.to_string(),
        "next.reached" => r.reached.to_string(),
        "distance.euclidean" => format!("{:?}", r.distance),
        "observation.hash" => r.observation_hash.map_or("none".to_string(), |h| hex(&h)),
        "state_hash" => hex(&r.state_hash),
        "frame_index" => r.frame_index.to_string(),
        _ => crate::task::image_text(r.image_png.as_deref()),
    };
    Some(Difference { field: field.to_string(), expected: show(a), got: show(b) })
}

fn steps_schema(policy: Option<usize>) -> Schema {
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
    if let Some(n) = policy {
        fields.extend(policy_fields(n));
    }
    Schema::new(fields)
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

/// The steps table's batch of `rows` (with the policy columns over `policy` actions).
pub(super) fn steps_batch(rows: &[StepRow], policy: Option<usize>) -> Result<RecordBatch, RecordError> {
    let path = Path::new("(steps table)");
    let i64s = |f: fn(&StepRow) -> i64| Arc::new(rows.iter().map(f).collect::<Int64Array>()) as ArrayRef;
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
    if let Some(n) = policy {
        columns.extend(policy_columns(&rows.iter().map(|r| r.policy).collect::<Vec<_>>(), n));
    }
    RecordBatch::try_new(Arc::new(steps_schema(policy)), columns).map_err(arrow_err(path))
}

/// Writes an episodes table.
pub(super) fn write_episodes(path: &Path, rows: &[EpisodeRow]) -> Result<(), RecordError> {
    let i64s = |f: fn(&EpisodeRow) -> i64| Arc::new(rows.iter().map(f).collect::<Int64Array>()) as ArrayRef;
    let f64s = |f: fn(&EpisodeRow) -> f64| Arc::new(rows.iter().map(f).collect::<Float64Array>()) as ArrayRef;
    let bools =
        |f: fn(&EpisodeRow) -> bool| Arc::new(rows.iter().map(|r| Some(f(r))).collect::<BooleanArray>()) as ArrayRef;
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
    let batch = RecordBatch::try_new(Arc::new(episodes_schema()), columns).map_err(arrow_err(path))?;
    write_batch(path, &batch, EPISODES_SCHEMA)
}

/// Reads a steps table.
pub fn read_steps(path: &Path) -> Result<Vec<StepRow>, RecordError> {
    crate::task::read_all_steps::<super::Maze>(path)
}

/// The step rows of one batch of a steps table (read from `path`).
pub(super) fn steps_of_batch(b: &RecordBatch, path: &Path) -> Result<Vec<StepRow>, RecordError> {
    let mut rows = Vec::with_capacity(b.num_rows());
    let i = |n| column::<Int64Array>(b, n, path);
    let f = |n| column::<Float64Array>(b, n, path);
    let t = |n| column::<BooleanArray>(b, n, path);
    let (ep, fr, ix, act) = (i("episode_index")?, i("frame_index")?, i("index")?, i("action")?);
    let (ts, rw, px, pz, pd, dist) =
        (f("timestamp")?, f("next.reward")?, f("pose.x")?, f("pose.z")?, f("pose.dir")?, f("distance.euclidean")?);
    let (dn, sc, rc) = (t("next.done")?, t("next.success")?, t("next.reached")?);
    let sh = column::<FixedSizeBinaryArray>(b, "state_hash", path)?;
    let oh = column::<FixedSizeBinaryArray>(b, "observation.hash", path)?;
    let im = ImageCells::of(b, path)?;
    let em = column::<arrow_array::ListArray>(b, "observation.embedding", path)?;
    let policy = read_policy(b, path)?;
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
            image_png: im.get(k, path)?,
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
    Ok(rows)
}

/// Reads an episodes table.
pub fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>, RecordError> {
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
