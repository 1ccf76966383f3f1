//! A house run's tables, with the maze tables' column names where the two tasks share a
//! meaning: `steps` (schema `vsn.house.steps/1`: every step, the reset first, its state hash,
//! the observation as PNG when the run stores images, a policy's outputs when one acted) and
//! `episodes` (schema `vsn.house.episodes/1`: Habitat's measures per episode).

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{BinaryBuilder, FixedSizeBinaryBuilder, Int64Builder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeBinaryArray, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};

use crate::hash::hex;
use crate::task::{
    Difference, EpisodeRecord, ImageCells, Measure, Measures, PolicyStep, RecordError, StepRecord, column, hash32,
    policy_columns, policy_fields, read_batches, read_policy, write_batch,
};

/// Schema name and version of a house run's steps table.
pub const HOUSE_STEPS_SCHEMA: &str = "vsn.house.steps/1";
/// Schema name and version of a house run's episodes table.
pub const HOUSE_EPISODES_SCHEMA: &str = "vsn.house.episodes/1";

/// One stored step of a house run.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseStepRow {
    /// Episode index in the run.
    pub episode_index: i64,
    /// Step within the episode (0 = after the reset).
    pub frame_index: i64,
    /// Global row index in the run.
    pub index: i64,
    /// The action id under the run's stop rule (none at step 0).
    pub action: Option<i64>,
    /// The step's reward.
    pub reward: f64,
    /// The episode ended.
    pub done: bool,
    /// It ended in success (under the stop rule).
    pub success: bool,
    /// A forward step was cut short by contact.
    pub collided: bool,
    /// Position x, z and yaw (radians, accumulated).
    pub pose: [f64; 3],
    /// The camera's pitch, radians.
    pub pitch: f64,
    /// Geodesic distance to the nearest view point of the goal.
    pub dtg: f64,
    /// Chained state hash after this step.
    pub state_hash: [u8; 32],
    /// The observation's SHA-256, when observations are on.
    pub observation_hash: Option<[u8; 32]>,
    /// The observation as PNG, when images are stored.
    pub image_png: Option<bytes::Bytes>,
    /// What a policy chose the step's action from.
    pub policy: Option<PolicyStep>,
}

/// One stored episode of a house run: Habitat's measures.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseEpisodeRow {
    /// Episode index in the run.
    pub episode_index: i64,
    /// Its house in the test set (a stream's episode: its own, 0).
    pub house: i64,
    /// Its goal category's name.
    pub category: String,
    /// SHA-256 of its house (canonical encoding, as the fingerprint uses).
    pub house_hash: String,
    /// The agent's derived seed, hex.
    pub agent_seed: String,
    /// Steps taken (SPE over a set).
    pub length: i64,
    /// Sum of step rewards.
    pub episode_return: f64,
    /// Success under the run's stop rule.
    pub success: bool,
    /// Whether the distance to the goal ever fell to the success distance.
    pub oracle_success: bool,
    /// Habitat's SPL (STOP-based success; 0 under the oracle rule).
    pub spl: f64,
    /// SoftSPL.
    pub soft_spl: f64,
    /// SPL with the oracle's stop (what the paper reports under the oracle rule).
    pub spl_oracle: f64,
    /// Final geodesic distance to the nearest view point (DTG), metres.
    pub dtg: f64,
    /// Length of the path travelled, metres.
    pub path_length: f64,
    /// Geodesic start distance d₀, metres.
    pub geodesic: f64,
    /// Forward steps cut short by contact.
    pub collisions: i64,
    /// Episode hash (the last step's state hash), hex.
    pub episode_hash: String,
}

impl StepRecord for HouseStepRow {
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
        None
    }
    fn policy(&self) -> Option<PolicyStep> {
        self.policy
    }
    fn pose(&self) -> [f64; 3] {
        self.pose
    }
}

impl EpisodeRecord for HouseEpisodeRow {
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
            ("oracle_success", Measure::Flag(self.oracle_success)),
            ("spl", Measure::Real(self.spl)),
            ("soft_spl", Measure::Real(self.soft_spl)),
            ("spl_oracle", Measure::Real(self.spl_oracle)),
            ("dtg", Measure::Real(self.dtg)),
            ("path_length", Measure::Real(self.path_length)),
            ("geodesic", Measure::Real(self.geodesic)),
            ("collisions", Measure::Count(self.collisions)),
        ])
    }
}

/// The first field in which two steps differ (policy outputs aside), formatting only that field.
pub(super) fn first_difference(a: &HouseStepRow, b: &HouseStepRow) -> Option<Difference> {
    let real = |x: f64, y: f64| x.to_bits() != y.to_bits();
    let differs: [(&str, bool); 13] = [
        ("action", a.action != b.action),
        ("pose.x", real(a.pose[0], b.pose[0])),
        ("pose.z", real(a.pose[1], b.pose[1])),
        ("pose.yaw", real(a.pose[2], b.pose[2])),
        ("pose.pitch", real(a.pitch, b.pitch)),
        ("next.reward", real(a.reward, b.reward)),
        ("next.done", a.done != b.done),
        ("next.success", a.success != b.success),
        ("next.collided", a.collided != b.collided),
        ("distance.geodesic", real(a.dtg, b.dtg)),
        ("observation.hash", a.observation_hash != b.observation_hash),
        ("state_hash", a.state_hash != b.state_hash),
        ("observation.image", a.image_png != b.image_png),
    ];
    let (field, _) = differs.into_iter().find(|(_, d)| *d)?;
    let show = |r: &HouseStepRow| match field {
        "action" => r.action.map_or("none".to_string(), |a| a.to_string()),
        "pose.x" => format!("{:?}", r.pose[0]),
        "pose.z" => format!("{:?}", r.pose[1]),
        "pose.yaw" => format!("{:?}", r.pose[2]),
        "pose.pitch" => format!("{:?}", r.pitch),
        "next.reward" => format!("{:?}", r.reward),
        "next.done" => r.done.to_string(),
        "next.success" => r.success.to_string(),
        "next.collided" => r.collided.to_string(),
        "distance.geodesic" => format!("{:?}", r.dtg),
        "observation.hash" => r.observation_hash.map_or("none".to_string(), |h| hex(&h)),
        "state_hash" => hex(&r.state_hash),
        _ => crate::task::image_text(r.image_png.as_deref()),
    };
    Some(Difference { field: field.to_string(), expected: show(a), got: show(b) })
}

fn steps_schema(policy_actions: Option<usize>) -> Schema {
    let f = |n: &str, t: DataType| Field::new(n, t, false);
    let mut fields = vec![
        f("episode_index", DataType::Int64),
        f("frame_index", DataType::Int64),
        f("index", DataType::Int64),
        f("timestamp", DataType::Float64),
        Field::new("action", DataType::Int64, true),
        f("next.reward", DataType::Float64),
        f("next.done", DataType::Boolean),
        f("next.success", DataType::Boolean),
        f("next.collided", DataType::Boolean),
        f("pose.x", DataType::Float64),
        f("pose.z", DataType::Float64),
        f("pose.yaw", DataType::Float64),
        f("pose.pitch", DataType::Float64),
        f("distance.geodesic", DataType::Float64),
        f("state_hash", DataType::FixedSizeBinary(32)),
        Field::new("observation.hash", DataType::FixedSizeBinary(32), true),
        Field::new("observation.image", DataType::Binary, true),
    ];
    if let Some(actions) = policy_actions {
        fields.extend(policy_fields(actions));
    }
    Schema::new(fields)
}

fn episodes_schema() -> Schema {
    let f = |n: &str, t: DataType| Field::new(n, t, false);
    let (int, float, flag, text) = (DataType::Int64, DataType::Float64, DataType::Boolean, DataType::Utf8);
    Schema::new(vec![
        f("episode_index", int.clone()),
        f("house", int.clone()),
        f("category", text.clone()),
        f("house_hash", text.clone()),
        f("agent_seed", text.clone()),
        f("length", int.clone()),
        f("return", float.clone()),
        f("success", flag.clone()),
        f("oracle_success", flag),
        f("spl", float.clone()),
        f("soft_spl", float.clone()),
        f("spl_oracle", float.clone()),
        f("dtg", float.clone()),
        f("path_length", float.clone()),
        f("geodesic", float),
        f("collisions", int),
        f("episode_hash", text),
    ])
}

fn ints(values: impl Iterator<Item = i64>) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(values))
}

fn floats(values: impl Iterator<Item = f64>) -> ArrayRef {
    Arc::new(Float64Array::from_iter_values(values))
}

fn flags(values: impl Iterator<Item = bool>) -> ArrayRef {
    Arc::new(BooleanArray::from_iter(values.map(Some)))
}

fn texts<'a>(values: impl Iterator<Item = &'a str>) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(values))
}

fn batch(path: &Path, schema: Schema, columns: Vec<ArrayRef>) -> Result<RecordBatch, RecordError> {
    RecordBatch::try_new(Arc::new(schema), columns)
        .map_err(|e| RecordError::corrupt(path, format!("building the table: {e}")))
}

/// The steps table's batch of `rows` (with the policy columns over `policy` actions).
pub(super) fn steps_batch(rows: &[HouseStepRow], policy: Option<usize>) -> Result<RecordBatch, RecordError> {
    let path = Path::new("(steps table)");
    let arrow = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let mut action = Int64Builder::with_capacity(rows.len());
    let mut state = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut obs = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut image = BinaryBuilder::new();
    for r in rows {
        action.append_option(r.action);
        state.append_value(r.state_hash).map_err(arrow)?;
        match &r.observation_hash {
            Some(h) => obs.append_value(h).map_err(arrow)?,
            None => obs.append_null(),
        }
        image.append_option(r.image_png.as_deref());
    }
    let mut columns: Vec<ArrayRef> = vec![
        ints(rows.iter().map(|r| r.episode_index)),
        ints(rows.iter().map(|r| r.frame_index)),
        ints(rows.iter().map(|r| r.index)),
        floats(rows.iter().map(|r| r.frame_index as f64 * 0.1)),
        Arc::new(action.finish()),
        floats(rows.iter().map(|r| r.reward)),
        flags(rows.iter().map(|r| r.done)),
        flags(rows.iter().map(|r| r.success)),
        flags(rows.iter().map(|r| r.collided)),
        floats(rows.iter().map(|r| r.pose[0])),
        floats(rows.iter().map(|r| r.pose[1])),
        floats(rows.iter().map(|r| r.pose[2])),
        floats(rows.iter().map(|r| r.pitch)),
        floats(rows.iter().map(|r| r.dtg)),
        Arc::new(state.finish()),
        Arc::new(obs.finish()),
        Arc::new(image.finish()),
    ];
    // The policy columns, as wide as the policy's actions, when a policy acted.
    if let Some(n) = policy {
        columns.extend(policy_columns(&rows.iter().map(|r| r.policy).collect::<Vec<_>>(), n));
    }
    batch(path, steps_schema(policy), columns)
}

/// The step rows of one batch of a steps table (read from `path`).
pub(super) fn steps_of_batch(b: &RecordBatch, path: &Path) -> Result<Vec<HouseStepRow>, RecordError> {
    let mut rows = Vec::with_capacity(b.num_rows());
    let i = |n| column::<Int64Array>(b, n, path);
    let f = |n| column::<Float64Array>(b, n, path);
    let t = |n| column::<BooleanArray>(b, n, path);
    let (ep, fr, ix, ac) = (i("episode_index")?, i("frame_index")?, i("index")?, i("action")?);
    let (rw, x, z, yaw, pitch, dtg) =
        (f("next.reward")?, f("pose.x")?, f("pose.z")?, f("pose.yaw")?, f("pose.pitch")?, f("distance.geodesic")?);
    let (done, success, collided) = (t("next.done")?, t("next.success")?, t("next.collided")?);
    let sh = column::<FixedSizeBinaryArray>(b, "state_hash", path)?;
    let oh = column::<FixedSizeBinaryArray>(b, "observation.hash", path)?;
    let im = ImageCells::of(b, path)?;
    let policy = read_policy(b, path)?;
    for r in 0..b.num_rows() {
        rows.push(HouseStepRow {
            episode_index: ep.value(r),
            frame_index: fr.value(r),
            index: ix.value(r),
            action: ac.is_valid(r).then(|| ac.value(r)),
            reward: rw.value(r),
            done: done.value(r),
            success: success.value(r),
            collided: collided.value(r),
            pose: [x.value(r), z.value(r), yaw.value(r)],
            pitch: pitch.value(r),
            dtg: dtg.value(r),
            state_hash: hash32(sh.value(r), path)?,
            observation_hash: if oh.is_valid(r) { Some(hash32(oh.value(r), path)?) } else { None },
            image_png: im.get(r, path)?,
            policy: policy.as_ref().and_then(|p| p(r)),
        });
    }
    Ok(rows)
}

/// Writes an episodes table.
pub(super) fn write_episodes(path: &Path, rows: &[HouseEpisodeRow]) -> Result<(), RecordError> {
    let columns: Vec<ArrayRef> = vec![
        ints(rows.iter().map(|r| r.episode_index)),
        ints(rows.iter().map(|r| r.house)),
        texts(rows.iter().map(|r| r.category.as_str())),
        texts(rows.iter().map(|r| r.house_hash.as_str())),
        texts(rows.iter().map(|r| r.agent_seed.as_str())),
        ints(rows.iter().map(|r| r.length)),
        floats(rows.iter().map(|r| r.episode_return)),
        flags(rows.iter().map(|r| r.success)),
        flags(rows.iter().map(|r| r.oracle_success)),
        floats(rows.iter().map(|r| r.spl)),
        floats(rows.iter().map(|r| r.soft_spl)),
        floats(rows.iter().map(|r| r.spl_oracle)),
        floats(rows.iter().map(|r| r.dtg)),
        floats(rows.iter().map(|r| r.path_length)),
        floats(rows.iter().map(|r| r.geodesic)),
        ints(rows.iter().map(|r| r.collisions)),
        texts(rows.iter().map(|r| r.episode_hash.as_str())),
    ];
    write_batch(path, &batch(path, episodes_schema(), columns)?, HOUSE_EPISODES_SCHEMA)
}

/// Reads an episodes table.
pub(super) fn read_episodes(path: &Path) -> Result<Vec<HouseEpisodeRow>, RecordError> {
    let mut rows = Vec::new();
    for b in read_batches(path, HOUSE_EPISODES_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let s = |n| column::<StringArray>(&b, n, path);
        let (episode, house, length, collisions) = (i("episode_index")?, i("house")?, i("length")?, i("collisions")?);
        let (category, house_hash, agent_seed, hash) =
            (s("category")?, s("house_hash")?, s("agent_seed")?, s("episode_hash")?);
        let (success, oracle) = (t("success")?, t("oracle_success")?);
        let (ret, spl, soft, spl_oracle, dtg, path_length, geodesic) =
            (f("return")?, f("spl")?, f("soft_spl")?, f("spl_oracle")?, f("dtg")?, f("path_length")?, f("geodesic")?);
        for r in 0..b.num_rows() {
            rows.push(HouseEpisodeRow {
                episode_index: episode.value(r),
                house: house.value(r),
                category: category.value(r).to_string(),
                house_hash: house_hash.value(r).to_string(),
                agent_seed: agent_seed.value(r).to_string(),
                length: length.value(r),
                episode_return: ret.value(r),
                success: success.value(r),
                oracle_success: oracle.value(r),
                spl: spl.value(r),
                soft_spl: soft.value(r),
                spl_oracle: spl_oracle.value(r),
                dtg: dtg.value(r),
                path_length: path_length.value(r),
                geodesic: geodesic.value(r),
                collisions: collisions.value(r),
                episode_hash: hash.value(r).to_string(),
            });
        }
    }
    Ok(rows)
}
