//! Recorded house evaluations (`vsn house eval --out RUN`): `house.json`, a manifest with the
//! task, the test set's fingerprint and every episode's hash and measures, and
//! `steps.parquet`, every step of every episode. `verify` checks them without re-executing (the
//! table's sum, every row, and each episode's chained hash recomputed from its rows);
//! `replay` re-executes the run and names the first step that differs.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, BinaryArray, BooleanArray, Float64Array, Int64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};

use super::env::{IndoorStep, chain_step};
use super::eval::{HouseEvalReport, IndoorAgent, PolicyOrigin, evaluate};
use super::metrics::HouseEpisodeResult;
use super::{IndoorAction, ObjectNavConfig};
use crate::hash::hex;
use crate::house::{HouseSet, HouseSetName, HouseWorld};
use crate::record::{FileSum, RecordError};

/// The manifest's schema tag.
pub const HOUSE_RUN_SCHEMA: &str = "vsn-house-run-v1";
/// The steps table's schema tag.
const STEPS_SCHEMA: &str = "vsn-house-steps-v1";
/// File names in a run folder.
const MANIFEST: &str = "house.json";
const STEPS: &str = "steps.parquet";

/// One recorded episode in the manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunEpisode {
    /// Its index in the test set.
    pub episode: usize,
    /// Its house.
    pub house: usize,
    /// Its goal category's name.
    pub category: String,
    /// The chained hash of its steps.
    pub episode_hash: String,
    /// Its measures.
    pub result: HouseEpisodeResult,
}

/// A recorded house evaluation's manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HouseRunManifest {
    /// [`HOUSE_RUN_SCHEMA`].
    pub schema: String,
    /// The vsn that recorded it.
    pub vsn_version: String,
    /// The test set's name.
    pub testset: String,
    /// Its fingerprint when recorded.
    pub fingerprint: String,
    /// The agent's name.
    pub agent: String,
    /// The trained policy that acted, when the agent is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyOrigin>,
    /// The run's root seed.
    pub seed: u64,
    /// The task's settings.
    pub config: ObjectNavConfig,
    /// Size and SHA-256 of `steps.parquet`.
    pub steps_file: FileSum,
    /// Every episode.
    pub episodes: Vec<RunEpisode>,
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
    ])
}

/// Checks that `dir` can hold a new run: it does not exist, or is an empty folder.
pub fn check_new_run_dir(dir: &Path) -> Result<(), RecordError> {
    if dir.exists() && std::fs::read_dir(dir).map_err(|e| RecordError::io(dir, e))?.next().is_some() {
        return Err(RecordError::Input(format!(
            "'{}' exists and is not empty (accepted: a new or empty folder)",
            dir.display()
        )));
    }
    Ok(())
}

/// Writes `report` (with its steps) as a run in the new folder `dir`.
pub fn write_house_run(dir: &Path, report: &HouseEvalReport) -> Result<HouseRunManifest, RecordError> {
    check_new_run_dir(dir)?;
    std::fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
    let rule = report.config.stop;
    let rows: Vec<(usize, &IndoorStep)> =
        report.episodes.iter().flat_map(|e| e.steps.iter().map(move |s| (e.episode, s))).collect();
    let i64s = |f: &dyn Fn(&(usize, &IndoorStep)) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from_iter_values(rows.iter().map(f)))
    };
    let f64s = |f: &dyn Fn(&IndoorStep) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| f(r.1))))
    };
    let bools = |f: &dyn Fn(&IndoorStep) -> bool| -> ArrayRef {
        Arc::new(BooleanArray::from_iter(rows.iter().map(|r| Some(f(r.1)))))
    };
    let columns: Vec<ArrayRef> = vec![
        i64s(&|r| r.0 as i64),
        i64s(&|r| r.1.step as i64),
        i64s(&|r| r.1.action.map_or(-1, |a| a.id(rule) as i64)),
        f64s(&|s| s.position[0]),
        f64s(&|s| s.position[1]),
        f64s(&|s| s.yaw),
        f64s(&|s| s.pitch),
        f64s(&|s| s.reward),
        f64s(&|s| s.dtg),
        bools(&|s| s.collided),
        bools(&|s| s.done),
        bools(&|s| s.success),
        Arc::new(BinaryArray::from_iter_values(
            rows.iter().map(|r| r.1.observation_hash.map_or(Vec::new(), |h| h.to_vec())),
        )),
    ];
    let path = dir.join(STEPS);
    let batch = RecordBatch::try_new(Arc::new(steps_schema()), columns)
        .map_err(|e| RecordError::corrupt(&path, format!("building the steps table: {e}")))?;
    crate::record::write_batch(&path, &batch, STEPS_SCHEMA)?;
    let steps_file = FileSum::of(&path, None)?.expect("the whole file");
    let manifest = HouseRunManifest {
        schema: HOUSE_RUN_SCHEMA.to_string(),
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        testset: report.testset.clone(),
        fingerprint: report.fingerprint.clone(),
        agent: report.agent.clone(),
        policy: report.policy.clone(),
        seed: report.seed,
        config: report.config,
        steps_file,
        episodes: report
            .episodes
            .iter()
            .map(|e| RunEpisode {
                episode: e.episode,
                house: e.house,
                category: e.category.name().to_string(),
                episode_hash: e.episode_hash.clone(),
                result: e.result.clone(),
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&manifest).expect("a manifest serialises");
    let mpath = dir.join(MANIFEST);
    std::fs::write(&mpath, text + "\n").map_err(|e| RecordError::io(&mpath, e))?;
    Ok(manifest)
}

/// Reads a run's manifest (bad JSON or an unknown schema is an input error).
pub fn read_house_manifest(dir: &Path) -> Result<HouseRunManifest, RecordError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| RecordError::io(&path, e))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| RecordError::Input(format!("{}: not a house run manifest ({e})", path.display())))?;
    let schema = value.get("schema").and_then(|s| s.as_str()).unwrap_or("(none)");
    if schema != HOUSE_RUN_SCHEMA {
        return Err(RecordError::Version {
            path: path.display().to_string(),
            found: schema.to_string(),
            expected: HOUSE_RUN_SCHEMA.to_string(),
        });
    }
    serde_json::from_value(value).map_err(|e| RecordError::Input(format!("{}: {e}", path.display())))
}

/// The test set a house run was recorded on, regenerated; an error naming both fingerprints
/// when it no longer matches the recorded one.
pub fn recorded_testset(dir: &Path, manifest: &HouseRunManifest) -> Result<HouseSet, RecordError> {
    let name = HouseSetName::parse(&manifest.testset).map_err(|e| RecordError::Input(e.to_string()))?;
    let set = HouseSet::generate(name);
    let found = set.fingerprint();
    if found != manifest.fingerprint {
        return Err(RecordError::Input(format!(
            "{}: test set {} has fingerprint {found} here, the run recorded {}",
            dir.display(),
            manifest.testset,
            manifest.fingerprint
        )));
    }
    Ok(set)
}

/// The house of recorded episode `e` in `set` (the run's regenerated test set).
pub fn recorded_house<'a>(set: &'a HouseSet, dir: &Path, e: &RunEpisode) -> Result<&'a HouseWorld, RecordError> {
    set.houses
        .get(e.house)
        .map(|w| &**w)
        .ok_or_else(|| RecordError::Input(format!("{}: episode {} names house {}", dir.display(), e.episode, e.house)))
}

/// Each recorded episode's steps, step 0 first, by episode index.
pub fn house_run_steps(
    dir: &Path,
    manifest: &HouseRunManifest,
) -> Result<std::collections::BTreeMap<usize, Vec<IndoorStep>>, RecordError> {
    let mut steps = std::collections::BTreeMap::<usize, Vec<IndoorStep>>::new();
    for row in read_rows(&dir.join(STEPS), manifest)? {
        steps.entry(row.episode).or_default().push(row.step);
    }
    Ok(steps)
}

/// A recorded step as the table holds it.
#[derive(Clone, Debug, PartialEq)]
struct Row {
    episode: usize,
    step: IndoorStep,
}

/// Reads the steps table.
fn read_rows(path: &Path, manifest: &HouseRunManifest) -> Result<Vec<Row>, RecordError> {
    use crate::record::{column, read_batches};
    let rule = manifest.config.stop;
    let mut rows = Vec::new();
    for b in read_batches(path, STEPS_SCHEMA)? {
        let i = |n| column::<Int64Array>(&b, n, path);
        let f = |n| column::<Float64Array>(&b, n, path);
        let t = |n| column::<BooleanArray>(&b, n, path);
        let (ep, st, ac) = (i("episode")?, i("step")?, i("action")?);
        let (x, z, yaw, pitch, reward, dtg) = (f("x")?, f("z")?, f("yaw")?, f("pitch")?, f("reward")?, f("dtg")?);
        let (collided, done, success) = (t("collided")?, t("done")?, t("success")?);
        let obs = column::<BinaryArray>(&b, "observation_hash", path)?;
        for r in 0..b.num_rows() {
            let action = match ac.value(r) {
                -1 => None,
                id => Some(
                    usize::try_from(id)
                        .ok()
                        .and_then(|id| IndoorAction::from_id(id, rule).ok())
                        .ok_or_else(|| RecordError::corrupt(path, format!("row {r}: action {id} is not an action")))?,
                ),
            };
            let observation_hash = match obs.value(r) {
                [] => None,
                h => Some(
                    h.try_into().map_err(|_| RecordError::corrupt(path, format!("row {r}: a hash is not 32 bytes")))?,
                ),
            };
            rows.push(Row {
                episode: usize::try_from(ep.value(r))
                    .map_err(|_| RecordError::corrupt(path, format!("row {r}: episode")))?,
                step: IndoorStep {
                    step: usize::try_from(st.value(r))
                        .map_err(|_| RecordError::corrupt(path, format!("row {r}: step")))?,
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
            });
        }
    }
    Ok(rows)
}

/// Checks a run without re-executing it: the steps table's size and SHA-256, its rows, and
/// each episode's chained hash and final measures against the manifest. Returns the problems
/// found (empty: intact).
pub fn verify_house_run(dir: &Path) -> Result<Vec<String>, RecordError> {
    let manifest = read_house_manifest(dir)?;
    let path = dir.join(STEPS);
    let mut problems = Vec::new();
    match FileSum::of(&path, None) {
        Ok(Some(sum)) if sum == manifest.steps_file => {}
        Ok(_) => problems.push(format!("{}: size or SHA-256 differs from the manifest's", path.display())),
        Err(e) => problems.push(e.to_string()),
    }
    if !problems.is_empty() {
        return Ok(problems);
    }
    let rows = match read_rows(&path, &manifest) {
        Ok(rows) => rows,
        Err(e) => return Ok(vec![e.to_string()]),
    };
    let mut at = 0;
    for e in &manifest.episodes {
        let mut chain = [0u8; 32];
        let mut last: Option<&IndoorStep> = None;
        while at < rows.len() && rows[at].episode == e.episode {
            chain = chain_step(&chain, &rows[at].step, manifest.config.stop);
            last = Some(&rows[at].step);
            at += 1;
        }
        let Some(last) = last else {
            problems.push(format!("episode {}: no steps in {STEPS}", e.episode));
            continue;
        };
        if hex(&chain) != e.episode_hash {
            problems.push(format!(
                "episode {}: its rows chain to {} but the manifest says {}",
                e.episode,
                hex(&chain),
                e.episode_hash
            ));
        }
        if last.step != e.result.steps || last.dtg != e.result.dtg || last.success != e.result.success || !last.done {
            problems.push(format!("episode {}: its last row disagrees with the manifest's measures", e.episode));
        }
    }
    if at != rows.len() {
        problems.push(format!("{STEPS}: {} rows belong to no episode of the manifest", rows.len() - at));
    }
    Ok(problems)
}

/// The agent a run recorded: a named one, or its trained policy loaded again from the
/// checkpoint it names (refused when its parameters no longer hash as recorded).
fn recorded_agent(manifest: &HouseRunManifest) -> Result<IndoorAgent, RecordError> {
    let Some(origin) = &manifest.policy else {
        return IndoorAgent::parse(&manifest.agent).map_err(|e| RecordError::Input(e.to_string()));
    };
    #[cfg(feature = "train")]
    {
        let policy = crate::agent::TrainedPolicy::load_house(Path::new(&origin.checkpoint))
            .map_err(|e| RecordError::Input(e.to_string()))?;
        if policy.params_sha256 != origin.params_sha256 {
            return Err(RecordError::Input(format!(
                "{}: its parameters hash to {}, the run recorded {}",
                origin.checkpoint, policy.params_sha256, origin.params_sha256
            )));
        }
        let selection =
            crate::agent::Selection::parse(&origin.selection).map_err(|e| RecordError::Input(e.to_string()))?;
        Ok(IndoorAgent::Policy(Arc::new(policy), selection))
    }
    #[cfg(not(feature = "train"))]
    Err(RecordError::Input(format!(
        "the run's agent is the trained policy {}; this vsn was built without training (accepted: a build with the train feature)",
        origin.checkpoint
    )))
}

/// The first difference between a run and its re-execution, if any.
pub fn replay_house_run(dir: &Path) -> Result<Option<String>, RecordError> {
    let manifest = read_house_manifest(dir)?;
    let name = HouseSetName::parse(&manifest.testset).map_err(|e| RecordError::Input(e.to_string()))?;
    let agent = recorded_agent(&manifest)?;
    let set = HouseSet::generate(name);
    if set.fingerprint() != manifest.fingerprint {
        return Ok(Some(format!(
            "test set {} has fingerprint {} here, the run recorded {}",
            manifest.testset,
            set.fingerprint(),
            manifest.fingerprint
        )));
    }
    let report = evaluate(&set, &manifest.config, &agent, manifest.seed, &|| {})
        .map_err(|e| RecordError::failed("replay", e.to_string()))?;
    let rows = read_rows(&dir.join(STEPS), &manifest)?;
    let mut at = 0;
    for (e, recorded) in report.episodes.iter().zip(&manifest.episodes) {
        for s in &e.steps {
            match rows.get(at) {
                Some(r) if r.episode == e.episode && r.step == *s => at += 1,
                Some(r) => {
                    return Ok(Some(format!(
                        "episode {} step {}: replayed {:?}, recorded {:?} (episode {})",
                        e.episode, s.step, s, r.step, r.episode
                    )));
                }
                None => return Ok(Some(format!("episode {} step {}: not recorded", e.episode, s.step))),
            }
        }
        if e.episode_hash != recorded.episode_hash {
            return Ok(Some(format!(
                "episode {}: hash {} replayed, {} recorded",
                e.episode, e.episode_hash, recorded.episode_hash
            )));
        }
    }
    Ok(None)
}
