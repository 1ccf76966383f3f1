//! What a training run records of every update: each env step of its rollout, with the
//! policy's probabilities, the critic's value, ε and whether the action was exploratory, as a
//! Parquet table (`steps/update-NNNNNN.parquet`) and an MCAP log (`log/update-NNNNNN.mcap`,
//! JSON channels `/train/step` and `/train/update`), and each episode's maze and results
//! (`episodes/update-NNNNNN.parquet`). Rows are in the order the rollout gives its episodes
//! (group by group, each in the order it finished them); an episode's steps start with its
//! step 0 (the state after reset, no action).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{FixedSizeBinaryBuilder, Int64Builder};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeBinaryArray, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use mcap::records::{MessageHeader, Metadata};
use serde_json::json;

use super::{TrainError, UpdateRow};
use crate::hash::hex;
use crate::record::{PolicyStep, RecordError};

/// Schema name and version of a training steps table (`vsn.schema` in its metadata).
pub const TRAIN_STEPS_SCHEMA: &str = "vsn.train-steps/1";
/// Schema name and version of a training episodes table.
pub const TRAIN_EPISODES_SCHEMA: &str = "vsn.train-episodes/1";

/// One episode of a training rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainEpisode {
    /// The update whose rollout played it.
    pub update: i64,
    /// The env that played it.
    pub env: i64,
    /// The env's episode, from 0.
    pub episode: i64,
    /// SHA-256 of the maze (as `vsn testset` lists the test mazes').
    pub layout_hash: String,
    /// Results and metrics.
    pub result: crate::env::EpisodeResult,
    /// The last chained state hash, hex.
    pub episode_hash: String,
}

/// Writes a training episodes table.
pub fn write_episodes(path: &Path, rows: &[TrainEpisode]) -> Result<(), TrainError> {
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let i64s = |f: fn(&TrainEpisode) -> i64| Arc::new(rows.iter().map(f).collect::<Int64Array>()) as ArrayRef;
    let f64s = |f: fn(&TrainEpisode) -> f64| Arc::new(rows.iter().map(f).collect::<Float64Array>()) as ArrayRef;
    let bools = |f: fn(&TrainEpisode) -> bool| Arc::new(rows.iter().map(|r| Some(f(r))).collect::<BooleanArray>()) as _;
    let strs = |f: fn(&TrainEpisode) -> &str| Arc::new(rows.iter().map(|r| Some(f(r))).collect::<StringArray>()) as _;
    let batch = RecordBatch::try_from_iter([
        ("update", i64s(|r| r.update)),
        ("env", i64s(|r| r.env)),
        ("episode", i64s(|r| r.episode)),
        ("layout_hash", strs(|r| &r.layout_hash)),
        ("length", i64s(|r| r.result.steps as i64)),
        ("return", f64s(|r| r.result.reward)),
        ("success", bools(|r| r.result.success)),
        ("reached", bools(|r| r.result.reached)),
        ("spl", f64s(|r| r.result.spl)),
        ("dtg", f64s(|r| r.result.dtg)),
        ("path_length", f64s(|r| r.result.path_length)),
        ("shortest_path", f64s(|r| r.result.shortest_path)),
        ("episode_hash", strs(|r| &r.episode_hash)),
    ])
    .map_err(err)?;
    crate::record::write_batch(path, &batch, TRAIN_EPISODES_SCHEMA)?;
    Ok(())
}

/// One env step of a training rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainStep {
    /// The update whose rollout took it.
    pub update: i64,
    /// The env that took it.
    pub env: i64,
    /// The env's episode, from 0 (maze `episode` of the env's maze stream).
    pub episode: i64,
    /// Step within the episode (0: after reset).
    pub frame_index: i64,
    /// Action id (none at step 0).
    pub action: Option<i64>,
    /// What the policy chose the action from: probabilities, value, ε, exploration (none at
    /// step 0).
    pub policy: Option<PolicyStep>,
    /// Reward of the step.
    pub reward: f64,
    /// Episode ended.
    pub done: bool,
    /// The reference's success flag.
    pub success: bool,
    /// Geometric success.
    pub reached: bool,
    /// Pose x, z, heading (a house's yaw).
    pub pose: [f64; 3],
    /// The camera's pitch in radians (houses only).
    pub pitch: Option<f64>,
    /// Chained state hash of the episode after this step (`vsn record`'s in a maze, the
    /// indoor chain `vsn house` records in a house).
    pub state_hash: [u8; 32],
    /// SHA-256 of the observation's pixels.
    pub observation_hash: Option<[u8; 32]>,
}

/// The steps table's schema for a policy over `actions` actions, with the `pose.pitch` column
/// when `pitch` (houses).
fn schema(actions: usize, pitch: bool) -> Schema {
    let mut fields = vec![
        Field::new("update", DataType::Int64, false),
        Field::new("env", DataType::Int64, false),
        Field::new("episode", DataType::Int64, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("action", DataType::Int64, true),
    ];
    fields.extend(crate::record::policy_fields(actions));
    fields.extend([
        Field::new("next.reward", DataType::Float64, false),
        Field::new("next.done", DataType::Boolean, false),
        Field::new("next.success", DataType::Boolean, false),
        Field::new("next.reached", DataType::Boolean, false),
        Field::new("pose.x", DataType::Float64, false),
        Field::new("pose.z", DataType::Float64, false),
        Field::new("pose.dir", DataType::Float64, false),
    ]);
    if pitch {
        fields.push(Field::new("pose.pitch", DataType::Float64, false));
    }
    fields.extend([
        Field::new("state_hash", DataType::FixedSizeBinary(32), false),
        Field::new("observation.hash", DataType::FixedSizeBinary(32), true),
    ]);
    Schema::new(fields)
}

/// Writes a training steps table of a policy over `actions` actions (a house run's rows carry
/// the camera's pitch, and the table its `pose.pitch` column).
pub fn write_steps(path: &Path, rows: &[TrainStep], actions: usize) -> Result<(), TrainError> {
    let err = |e: arrow_schema::ArrowError| RecordError::io(path, e);
    let i64s = |f: fn(&TrainStep) -> i64| Arc::new(rows.iter().map(f).collect::<Int64Array>()) as ArrayRef;
    let f64s = |f: fn(&TrainStep) -> f64| Arc::new(rows.iter().map(f).collect::<Float64Array>()) as ArrayRef;
    let bools = |f: fn(&TrainStep) -> bool| Arc::new(rows.iter().map(|r| Some(f(r))).collect::<BooleanArray>()) as _;
    let mut action = Int64Builder::new();
    let mut state = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut obs = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    for r in rows {
        action.append_option(r.action);
        state.append_value(r.state_hash).map_err(err)?;
        match &r.observation_hash {
            Some(h) => obs.append_value(h).map_err(err)?,
            None => obs.append_null(),
        }
    }
    let mut columns: Vec<ArrayRef> = vec![
        i64s(|r| r.update),
        i64s(|r| r.env),
        i64s(|r| r.episode),
        i64s(|r| r.frame_index),
        Arc::new(action.finish()),
    ];
    columns.extend(crate::record::policy_columns(&rows.iter().map(|r| r.policy).collect::<Vec<_>>(), actions));
    columns.extend([
        f64s(|r| r.reward),
        bools(|r| r.done),
        bools(|r| r.success),
        bools(|r| r.reached),
        f64s(|r| r.pose[0]),
        f64s(|r| r.pose[1]),
        f64s(|r| r.pose[2]),
    ]);
    let pitch = rows.iter().any(|r| r.pitch.is_some());
    if pitch {
        columns.push(f64s(|r| r.pitch.unwrap_or(f64::NAN)));
    }
    columns.extend([Arc::new(state.finish()) as ArrayRef, Arc::new(obs.finish())]);
    let batch = RecordBatch::try_new(Arc::new(schema(actions, pitch)), columns).map_err(err)?;
    crate::record::write_batch(path, &batch, TRAIN_STEPS_SCHEMA)?;
    Ok(())
}

/// Reads a training steps table.
pub fn read_steps(path: &Path) -> Result<Vec<TrainStep>, TrainError> {
    let mut rows = Vec::new();
    for b in crate::record::read_batches(path, TRAIN_STEPS_SCHEMA)? {
        use crate::record::column;
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let h = |n| column::<FixedSizeBinaryArray>(&b, n, path);
        let (update, env, episode, frame, action) =
            (i("update")?, i("env")?, i("episode")?, i("frame_index")?, i("action")?);
        let policy = crate::record::read_policy(&b, path)?
            .ok_or_else(|| RecordError::corrupt(path, "the policy columns are missing"))?;
        let (reward, x, z, dir) = (f("next.reward")?, f("pose.x")?, f("pose.z")?, f("pose.dir")?);
        let (done, success, reached) = (t("next.done")?, t("next.success")?, t("next.reached")?);
        let pitch = b.column_by_name("pose.pitch").is_some().then(|| f("pose.pitch")).transpose()?;
        let (state, obs) = (h("state_hash")?, h("observation.hash")?);
        let hash = |a: &FixedSizeBinaryArray, i: usize| crate::record::hash32(a.value(i), path);
        for k in 0..b.num_rows() {
            rows.push(TrainStep {
                update: update.value(k),
                env: env.value(k),
                episode: episode.value(k),
                frame_index: frame.value(k),
                action: action.is_valid(k).then(|| action.value(k)),
                policy: policy(k),
                reward: reward.value(k),
                done: done.value(k),
                success: success.value(k),
                reached: reached.value(k),
                pose: [x.value(k), z.value(k), dir.value(k)],
                pitch: pitch.map(|p| p.value(k)),
                state_hash: hash(state, k)?,
                observation_hash: if obs.is_valid(k) { Some(hash(obs, k)?) } else { None },
            });
        }
    }
    Ok(rows)
}

/// The first field in which two steps differ, as `(name, recorded, replayed)`.
pub fn first_difference(recorded: &TrainStep, replayed: &TrainStep) -> Option<(&'static str, String, String)> {
    let bits =
        |p: Option<crate::record::PolicyStep>| p.map(|p| p.probs.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
    let fields: [(&'static str, String, String); 13] = [
        ("env", recorded.env.to_string(), replayed.env.to_string()),
        ("episode", recorded.episode.to_string(), replayed.episode.to_string()),
        ("frame_index", recorded.frame_index.to_string(), replayed.frame_index.to_string()),
        ("observation.hash", recorded.observation_hash.map(|h| hex(&h)).unwrap_or_default(), {
            replayed.observation_hash.map(|h| hex(&h)).unwrap_or_default()
        }),
        ("policy.probs", format!("{:?}", bits(recorded.policy)), format!("{:?}", bits(replayed.policy))),
        ("policy.value", format!("{:?}", recorded.policy.map(|p| p.value.to_bits())), {
            format!("{:?}", replayed.policy.map(|p| p.value.to_bits()))
        }),
        ("policy.exploratory", format!("{:?}", recorded.policy.map(|p| p.exploratory)), {
            format!("{:?}", replayed.policy.map(|p| p.exploratory))
        }),
        ("action", format!("{:?}", recorded.action), format!("{:?}", replayed.action)),
        ("pose", format!("{:?}", recorded.pose.map(f64::to_bits)), format!("{:?}", replayed.pose.map(f64::to_bits))),
        (
            "pose.pitch",
            format!("{:?}", recorded.pitch.map(f64::to_bits)),
            format!("{:?}", replayed.pitch.map(f64::to_bits)),
        ),
        ("next.reward", recorded.reward.to_bits().to_string(), replayed.reward.to_bits().to_string()),
        ("next.done", recorded.done.to_string(), replayed.done.to_string()),
        ("state_hash", hex(&recorded.state_hash), hex(&replayed.state_hash)),
    ];
    fields.into_iter().find(|(_, a, b)| a != b)
}

/// Writes an update's MCAP log: the run's `train.json` as metadata, every step on
/// `/train/step`, the update's row on `/train/update`. Log time is the step's index in the
/// update × 0.1 s (simulation time, no wall clock).
pub fn write_log(path: &Path, train_json: &str, steps: &[TrainStep], row: &UpdateRow) -> Result<(), TrainError> {
    let io = |e: mcap::McapError| TrainError::from(RecordError::io(path, e));
    let tmp = path.with_extension("mcap.tmp");
    let mut writer = crate::record::create_mcap_writer(&tmp, false)?;
    let none = BTreeMap::new();
    let step_schema = writer
        .add_schema("vsn.TrainStep", "jsonschema", include_str!("../../schemas/vsn.TrainStep.json").as_bytes())
        .map_err(io)?;
    let update_schema = writer
        .add_schema("vsn.Update", "jsonschema", include_str!("../../schemas/vsn.Update.json").as_bytes())
        .map_err(io)?;
    let step_channel = writer.add_channel(step_schema, "/train/step", "json", &none).map_err(io)?;
    let update_channel = writer.add_channel(update_schema, "/train/update", "json", &none).map_err(io)?;
    let metadata = Metadata {
        name: "vsn.train".to_string(),
        metadata: BTreeMap::from([("train".to_string(), train_json.to_string())]),
    };
    writer.write_metadata(&metadata).map_err(io)?;
    const TICK_NS: u64 = 100_000_000;
    for (i, s) in steps.iter().enumerate() {
        let mut msg = json!({
            "update": s.update, "env": s.env, "episode": s.episode, "frame_index": s.frame_index,
            "action": s.action, "probs": s.policy.map(|p| p.probs), "value": s.policy.map(|p| p.value),
            "epsilon": s.policy.and_then(|p| p.epsilon), "exploratory": s.policy.map(|p| p.exploratory), "reward": s.reward, "done": s.done, "success": s.success,
            "reached": s.reached, "x": s.pose[0], "z": s.pose[1], "dir": s.pose[2],
            "state_hash": hex(&s.state_hash), "observation_hash": s.observation_hash.map(|h| hex(&h)),
        });
        if let Some(pitch) = s.pitch {
            msg["pitch"] = json!(pitch);
        }
        let t = i as u64 * TICK_NS;
        let header = MessageHeader { channel_id: step_channel, sequence: i as u32, log_time: t, publish_time: t };
        writer.write_to_known_channel(&header, msg.to_string().as_bytes()).map_err(io)?;
    }
    let t = steps.len() as u64 * TICK_NS;
    let header =
        MessageHeader { channel_id: update_channel, sequence: steps.len() as u32, log_time: t, publish_time: t };
    let data = serde_json::to_vec(row).map_err(|e| RecordError::io(path, e))?;
    writer.write_to_known_channel(&header, &data).map_err(io)?;
    writer.finish().map_err(io)?;
    drop(writer);
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))?;
    Ok(())
}
