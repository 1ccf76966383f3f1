//! The Parquet tables of a recorded house run, one file of each per episode:
//! `steps/episode-NNNNNN.parquet` (every step, the reset first, with the observation as PNG
//! when the run stores images) and `episodes/episode-NNNNNN.parquet` (the episode's measures),
//! so DuckDB, polars or pandas read a whole run as `steps/*.parquet`.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, BinaryArray, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};

use super::env::IndoorStep;
use super::metrics::HouseEpisodeResult;
use super::run::RunEpisode;
use super::{IndoorAction, StopRule};
use crate::record::{RecordError, column, read_batches, write_batch};

/// The steps table's schema tag.
pub const HOUSE_STEPS_SCHEMA: &str = "vsn-house-steps-v2";
/// The episodes table's schema tag.
pub const HOUSE_EPISODES_SCHEMA: &str = "vsn-house-episodes-v1";

/// One stored step.
#[derive(Clone, Debug, PartialEq)]
pub struct HouseStepRow {
    /// The episode's index in the test set.
    pub episode: usize,
    /// The step.
    pub step: IndoorStep,
    /// The observation after it as PNG, when the run stores images.
    pub image_png: Option<Vec<u8>>,
}

fn steps_schema() -> Schema {
    let f = |n: &str, t: DataType| Field::new(n, t, false);
    Schema::new(vec![
        f("episode", DataType::Int64),
        f("step", DataType::Int64),
        f("action", DataType::Int64),
        f("x", DataType::Float64),
        f("z", DataType::Float64),
        f("yaw", DataType::Float64),
        f("pitch", DataType::Float64),
        f("reward", DataType::Float64),
        f("dtg", DataType::Float64),
        f("collided", DataType::Boolean),
        f("done", DataType::Boolean),
        f("success", DataType::Boolean),
        f("observation_hash", DataType::Binary),
        Field::new("image_png", DataType::Binary, true),
    ])
}

fn episodes_schema() -> Schema {
    let f = |n: &str, t: DataType| Field::new(n, t, false);
    let (int, float, flag) = (DataType::Int64, DataType::Float64, DataType::Boolean);
    Schema::new(vec![
        f("episode", int.clone()),
        f("house", int.clone()),
        f("category", DataType::Utf8),
        f("steps", int.clone()),
        f("reward", float.clone()),
        f("success", flag.clone()),
        f("oracle_success", flag),
        f("spl", float.clone()),
        f("soft_spl", float.clone()),
        f("spl_oracle", float.clone()),
        f("dtg", float.clone()),
        f("path_length", float.clone()),
        f("geodesic", float),
        f("collisions", int),
        f("episode_hash", DataType::Utf8),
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

fn batch(path: &Path, schema: Schema, columns: Vec<ArrayRef>) -> Result<RecordBatch, RecordError> {
    RecordBatch::try_new(Arc::new(schema), columns)
        .map_err(|e| RecordError::corrupt(path, format!("building the table: {e}")))
}

/// Writes episode `episode`'s steps (and their images, one per step, when given) to `path`.
pub(super) fn write_steps(
    path: &Path,
    episode: usize,
    steps: &[IndoorStep],
    images: Option<&[Vec<u8>]>,
    rule: StopRule,
) -> Result<(), RecordError> {
    if images.is_some_and(|i| i.len() != steps.len()) {
        return Err(RecordError::failed("storing images", "not one image per step"));
    }
    let columns: Vec<ArrayRef> = vec![
        ints(steps.iter().map(|_| episode as i64)),
        ints(steps.iter().map(|s| s.step as i64)),
        ints(steps.iter().map(|s| s.action.map_or(-1, |a| a.id(rule) as i64))),
        floats(steps.iter().map(|s| s.position[0])),
        floats(steps.iter().map(|s| s.position[1])),
        floats(steps.iter().map(|s| s.yaw)),
        floats(steps.iter().map(|s| s.pitch)),
        floats(steps.iter().map(|s| s.reward)),
        floats(steps.iter().map(|s| s.dtg)),
        flags(steps.iter().map(|s| s.collided)),
        flags(steps.iter().map(|s| s.done)),
        flags(steps.iter().map(|s| s.success)),
        Arc::new(BinaryArray::from_iter_values(
            steps.iter().map(|s| s.observation_hash.map_or(Vec::new(), |h| h.to_vec())),
        )),
        Arc::new(match images {
            Some(images) => BinaryArray::from_iter(images.iter().map(|png| Some(png.as_slice()))),
            None => BinaryArray::from_iter(steps.iter().map(|_| None::<&[u8]>)),
        }),
    ];
    write_batch(path, &batch(path, steps_schema(), columns)?, HOUSE_STEPS_SCHEMA)
}

/// Reads a steps table written under `rule`.
pub(super) fn read_steps(path: &Path, rule: StopRule) -> Result<Vec<HouseStepRow>, RecordError> {
    let mut rows = Vec::new();
    for b in read_batches(path, HOUSE_STEPS_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let (ep, st, ac) = (i("episode")?, i("step")?, i("action")?);
        let (x, z, yaw, pitch, reward, dtg) = (f("x")?, f("z")?, f("yaw")?, f("pitch")?, f("reward")?, f("dtg")?);
        let (collided, done, success) = (t("collided")?, t("done")?, t("success")?);
        let (obs, images) =
            (column::<BinaryArray>(&b, "observation_hash", path)?, column::<BinaryArray>(&b, "image_png", path)?);
        let bad = |r: usize, what: &str| RecordError::corrupt(path, format!("row {r}: {what}"));
        for r in 0..b.num_rows() {
            let action = match ac.value(r) {
                -1 => None,
                id => Some(usize::try_from(id).ok().and_then(|id| IndoorAction::from_id(id, rule).ok()).ok_or_else(
                    || bad(r, &format!("action {id} is not an action of the {} stop rule", rule.name())),
                )?),
            };
            let observation_hash = match obs.value(r) {
                [] => None,
                h => Some(h.try_into().map_err(|_| bad(r, "an observation hash is not 32 bytes"))?),
            };
            rows.push(HouseStepRow {
                episode: usize::try_from(ep.value(r)).map_err(|_| bad(r, "a negative episode"))?,
                step: IndoorStep {
                    step: usize::try_from(st.value(r)).map_err(|_| bad(r, "a negative step"))?,
                    action,
                    position: [x.value(r), z.value(r)],
                    yaw: yaw.value(r),
                    pitch: pitch.value(r),
                    reward: reward.value(r),
                    dtg: dtg.value(r),
                    collided: collided.value(r),
                    done: done.value(r),
                    success: success.value(r),
                    observation_hash,
                },
                image_png: images.is_valid(r).then(|| images.value(r).to_vec()),
            });
        }
    }
    Ok(rows)
}

/// Writes an episode's measures to `path`.
pub(super) fn write_episode(path: &Path, e: &RunEpisode) -> Result<(), RecordError> {
    let r = &e.result;
    let columns: Vec<ArrayRef> = vec![
        ints([e.episode as i64].into_iter()),
        ints([e.house as i64].into_iter()),
        Arc::new(StringArray::from(vec![e.category.as_str()])),
        ints([r.steps as i64].into_iter()),
        floats([r.reward].into_iter()),
        flags([r.success].into_iter()),
        flags([r.oracle_success].into_iter()),
        floats([r.spl].into_iter()),
        floats([r.soft_spl].into_iter()),
        floats([r.spl_oracle].into_iter()),
        floats([r.dtg].into_iter()),
        floats([r.path_length].into_iter()),
        floats([r.geodesic].into_iter()),
        ints([r.collisions as i64].into_iter()),
        Arc::new(StringArray::from(vec![e.episode_hash.as_str()])),
    ];
    write_batch(path, &batch(path, episodes_schema(), columns)?, HOUSE_EPISODES_SCHEMA)
}

/// Reads an episodes table.
pub(super) fn read_episodes(path: &Path) -> Result<Vec<RunEpisode>, RecordError> {
    let mut rows = Vec::new();
    for b in read_batches(path, HOUSE_EPISODES_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let s = |n| column::<StringArray>(&b, n, path);
        let (episode, house, steps, collisions) = (i("episode")?, i("house")?, i("steps")?, i("collisions")?);
        let (category, hash) = (s("category")?, s("episode_hash")?);
        let (success, oracle) = (t("success")?, t("oracle_success")?);
        let count = |a: &Int64Array, r: usize| {
            usize::try_from(a.value(r)).map_err(|_| RecordError::corrupt(path, format!("row {r}: a negative count")))
        };
        for r in 0..b.num_rows() {
            rows.push(RunEpisode {
                episode: count(episode, r)?,
                house: count(house, r)?,
                category: category.value(r).to_string(),
                episode_hash: hash.value(r).to_string(),
                result: HouseEpisodeResult {
                    steps: count(steps, r)?,
                    reward: f("reward")?.value(r),
                    success: success.value(r),
                    oracle_success: oracle.value(r),
                    spl: f("spl")?.value(r),
                    soft_spl: f("soft_spl")?.value(r),
                    spl_oracle: f("spl_oracle")?.value(r),
                    dtg: f("dtg")?.value(r),
                    path_length: f("path_length")?.value(r),
                    geodesic: f("geodesic")?.value(r),
                    collisions: count(collisions, r)?,
                },
            });
        }
    }
    Ok(rows)
}
