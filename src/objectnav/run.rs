//! Recorded house runs (`vsn house record`, `vsn record --testset house-...`, `vsn house eval
//! --out`): `house.json`, a manifest with the task, the test set's fingerprint, every committed
//! episode's hash and measures and every file's size and SHA-256; per episode a steps and an
//! episodes table (`super::tables`); and once the run is complete `run.mcap`, the MCAP log
//! built from the tables (`super::log`). `verify` checks them without re-executing (the sums,
//! every row, each episode's chained hash recomputed from its rows, the log rebuilt from the
//! rows); `replay` re-executes the run and names the first step that differs.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;

use super::env::{IndoorStep, chain_step};
use super::eval::{HouseEpisodeRecord, HouseEvalReport, IndoorAgent, PolicyOrigin};
use super::metrics::{HouseEpisodeResult, HouseSummary};
use super::source::HouseSource;
use super::tables::{HouseStepRow, read_episodes, read_steps};
use super::{ObjectNavConfig, record};
use crate::hash::hex;
use crate::house::{Category, HouseSetName, HouseWorld};
use crate::record::{FileSum, GrowingSum, RecordError, Shard, content_hash, episode_file, write_atomically};

/// The manifest's schema tag.
pub const HOUSE_RUN_SCHEMA: &str = "vsn-house-run-v2";
/// The manifest's file name in a run folder.
pub(super) const MANIFEST: &str = "house.json";
/// The MCAP log's file name in a run folder.
pub(super) const LOG: &str = "run.mcap";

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

/// What a house run records: which episodes of which test set, by which agent, under which
/// task. Shards of one run differ only in `shard`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HouseRunConfig {
    /// The test set's name.
    pub testset: String,
    /// The agent's name.
    pub agent: String,
    /// The trained policy that acts, when the agent is one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyOrigin>,
    /// The run's root seed.
    pub seed: u64,
    /// The task's settings.
    pub config: ObjectNavConfig,
    /// The run covers the test set's episodes `0..episode_count`.
    pub episode_count: usize,
    /// Only this shard of them (a contiguous block), to merge with the others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// Whether every observation is stored as PNG (steps tables and the log's `/vsn/camera`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub images: bool,
    /// The episodes are a stream of fresh houses drawn by `testset`'s goal rule
    /// ([`HouseSource::Stream`]), not the test set's.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stream: bool,
}

impl HouseRunConfig {
    /// The run of `agent` from root seed `seed` on the first `episode_count` episodes of
    /// `testset` under `config`, without images, unsharded. A policy's checkpoint is named by
    /// its absolute path, so the run replays from any directory.
    pub fn new(
        testset: HouseSetName,
        agent: &IndoorAgent,
        seed: u64,
        config: ObjectNavConfig,
        episode_count: usize,
    ) -> Self {
        let policy = agent.origin().map(|mut o| {
            if let Ok(path) = Path::new(&o.checkpoint).canonicalize() {
                o.checkpoint = path.display().to_string();
            }
            o
        });
        HouseRunConfig {
            testset: testset.name().to_string(),
            agent: agent.name(),
            policy,
            seed,
            config,
            episode_count,
            shard: None,
            images: false,
            stream: false,
        }
    }

    /// The source of the run's episodes (a test set generated, or a stream).
    pub fn source(&self) -> Result<HouseSource, RecordError> {
        let name = HouseSetName::parse(&self.testset).map_err(|e| RecordError::Input(e.to_string()))?;
        Ok(HouseSource::new(name, self.stream, self.seed))
    }

    /// Where the episodes come from, for people: the test set's name, or `NAME stream`.
    pub fn episodes_name(&self) -> String {
        if self.stream { format!("{} stream", self.testset) } else { self.testset.clone() }
    }

    /// The episodes this run (or shard) records.
    pub fn episode_range(&self) -> Range<usize> {
        self.shard.map_or(0..self.episode_count, |s| s.range(self.episode_count, 1))
    }

    /// Checks the configuration against the source of its episodes.
    pub(super) fn check(&self, source: &HouseSource) -> Result<(), RecordError> {
        let bad = |m: String| Err(RecordError::Config(m));
        self.config.validate().map_err(|e| RecordError::Config(e.to_string()))?;
        if !(1..=source.capacity()).contains(&self.episode_count) {
            let what = if self.stream { "the most a house stream records" } else { "the test set's episodes" };
            return bad(format!(
                "{} episodes asked (accepted: 1 to {}, {what})",
                self.episode_count,
                source.capacity()
            ));
        }
        if self.images && self.config.observation.is_none() {
            return bad("storing images needs observations (accepted: --observe WxH with --images)".to_string());
        }
        Ok(())
    }
}

/// A recorded house run's manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HouseRunManifest {
    /// [`HOUSE_RUN_SCHEMA`].
    pub schema: String,
    /// The vsn that recorded it.
    pub vsn_version: String,
    /// The test set's fingerprint when recorded.
    pub fingerprint: String,
    /// What the run records.
    #[serde(flatten)]
    pub run: HouseRunConfig,
    /// Every committed file (run-relative path) with its size and SHA-256.
    pub files: BTreeMap<String, FileSum>,
    /// Every committed episode, in order.
    pub episodes: Vec<RunEpisode>,
    /// SHA-256 chained over the episodes' hashes (as a maze run's), once every episode is in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub content_hash: Option<String>,
}

impl HouseRunManifest {
    /// Whether every episode of the run's range is committed and the run closed.
    pub fn complete(&self) -> bool {
        self.content_hash.is_some()
    }

    /// Writes the manifest to `dir/house.json` (through a temporary file and a rename, so an
    /// interrupted write leaves the last committed manifest).
    pub(super) fn save(&self, dir: &Path) -> Result<(), RecordError> {
        let path = dir.join(MANIFEST);
        let text = serde_json::to_string_pretty(self).map_err(|e| RecordError::io(&path, e))?;
        write_atomically(&path, (text + "\n").as_bytes())
    }
}

/// The run-relative names of episode `k`'s steps and episodes tables.
pub(super) fn table_names(k: usize) -> [String; 2] {
    ["steps", "episodes"].map(|t| episode_file(Path::new(""), t, k).display().to_string())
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

/// Whether `dir` holds a recorded house run (its `house.json`).
pub fn is_house_run(dir: &Path) -> bool {
    dir.join(MANIFEST).is_file()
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

/// The episodes a house run was recorded on (its test set regenerated, or its stream); an
/// error naming both fingerprints when they no longer match the recorded one.
pub fn recorded_source(dir: &Path, manifest: &HouseRunManifest) -> Result<HouseSource, RecordError> {
    let source = manifest.run.source()?;
    let found = source.fingerprint()?;
    if found != manifest.fingerprint {
        let what = if manifest.run.stream { "the house stream of" } else { "test set" };
        return Err(RecordError::Input(format!(
            "{}: {what} {} has fingerprint {found} here, the run recorded {}",
            dir.display(),
            manifest.run.testset,
            manifest.fingerprint
        )));
    }
    Ok(source)
}

/// The house of recorded episode `e` (from the run's source), checked to be the one recorded.
pub fn recorded_house(source: &HouseSource, dir: &Path, e: &RunEpisode) -> Result<Arc<HouseWorld>, RecordError> {
    let (world, episode) = source.episode(e.episode)?;
    if episode.house != e.house {
        return Err(RecordError::Input(format!(
            "{}: episode {} names house {}, its source house {}",
            dir.display(),
            e.episode,
            e.house,
            episode.house
        )));
    }
    Ok(world)
}

/// The stored rows of committed episode `e` (with their images), checked to be its own.
pub fn house_episode_rows(
    dir: &Path,
    manifest: &HouseRunManifest,
    e: &RunEpisode,
) -> Result<Vec<HouseStepRow>, RecordError> {
    let path = dir.join(&table_names(e.episode)[0]);
    let rows = read_steps(&path, manifest.run.config.stop)?;
    if let Some(r) = rows.iter().find(|r| r.episode != e.episode) {
        return Err(RecordError::corrupt(
            &path,
            format!("holds a row of episode {} (accepted: {})", r.episode, e.episode),
        ));
    }
    Ok(rows)
}

/// Each committed episode's steps, step 0 first, by episode index.
pub fn house_run_steps(
    dir: &Path,
    manifest: &HouseRunManifest,
) -> Result<BTreeMap<usize, Vec<IndoorStep>>, RecordError> {
    manifest
        .episodes
        .iter()
        .map(|e| Ok((e.episode, house_episode_rows(dir, manifest, e)?.into_iter().map(|r| r.step).collect())))
        .collect()
}

/// The files a manifest must list: each committed episode's tables, and the log once complete.
fn expected_files(manifest: &HouseRunManifest) -> Vec<String> {
    let mut files: Vec<String> = manifest.episodes.iter().flat_map(|e| table_names(e.episode)).collect();
    if manifest.complete() {
        files.push(LOG.to_string());
    }
    files
}

/// Checks a run without re-executing it: the committed episodes are the run's next ones in
/// order; every file the manifest lists has its size and SHA-256 and no other is listed; each
/// episode's rows chain to its hash and end in its measures, its episodes row is the
/// manifest's; and once complete, the content hash and the log rebuilt from the rows. Returns
/// the problems found (empty: intact).
pub fn verify_house_run(dir: &Path) -> Result<Vec<String>, RecordError> {
    let manifest = read_house_manifest(dir)?;
    let range = manifest.run.episode_range();
    let committed: Vec<usize> = manifest.episodes.iter().map(|e| e.episode).collect();
    let mut problems = Vec::new();
    if committed.iter().copied().ne(range.start..range.start + committed.len()) || committed.len() > range.len() {
        problems.push(format!(
            "{MANIFEST}: its episodes are not the run's episodes {}..{} in order",
            range.start, range.end
        ));
        return Ok(problems);
    }
    // Every episode committed without a content hash is a run stopped before it was closed
    // (resumable); a content hash before every episode is in is damage.
    if manifest.complete() && committed.len() != range.len() {
        problems.push(format!("{MANIFEST}: a content hash, but only {} of {} episodes", committed.len(), range.len()));
    }
    let expected = expected_files(&manifest);
    for name in manifest.files.keys().filter(|n| !expected.contains(n)) {
        problems.push(format!("{MANIFEST}: lists {name}, which is not part of the run"));
    }
    for name in &expected {
        let path = dir.join(name);
        match (manifest.files.get(name), FileSum::of(&path, None)) {
            (None, _) => problems.push(format!("{MANIFEST}: has no size and SHA-256 of {name}")),
            (Some(sum), Ok(Some(found))) if found == *sum => {}
            (Some(_), Ok(_)) => {
                problems.push(format!("{}: size or SHA-256 differs from the manifest's", path.display()))
            }
            (Some(_), Err(e)) => problems.push(e.to_string()),
        }
    }
    if !problems.is_empty() {
        return Ok(problems);
    }
    for e in &manifest.episodes {
        if let Err(problem) = check_episode(dir, &manifest, e) {
            problems.push(problem);
        }
    }
    if !problems.is_empty() || !manifest.complete() {
        return Ok(problems);
    }
    let hashes: Vec<String> = manifest.episodes.iter().map(|e| e.episode_hash.clone()).collect();
    if manifest.content_hash.as_deref() != Some(content_hash(&hashes).as_str()) {
        problems.push(format!("{MANIFEST}: the content hash is not the one its episodes' hashes chain to"));
    }
    let source = match recorded_source(dir, &manifest) {
        Ok(source) => source,
        Err(e) => return Ok(vec![e.to_string()]),
    };
    // The log rebuilt into a sum: the file's sum is the manifest's (checked above), so equal
    // sums are equal bytes.
    let rebuilt = super::log::write_house_log(GrowingSum::default(), &manifest, &source, &mut |e| {
        house_episode_rows(dir, &manifest, e)
    })?;
    if Some(&rebuilt.sum()) != manifest.files.get(LOG) {
        problems.push(format!("{LOG}: not the log of the run's tables (rebuilt from them, its bytes differ)"));
    }
    for table in ["steps", "episodes"] {
        for name in listed(&dir.join(table)).into_iter().filter(|n| !expected.contains(&format!("{table}/{n}"))) {
            problems.push(format!("{table}/{name}: not part of the run (the manifest does not list it)"));
        }
    }
    Ok(problems)
}

/// The names of the files in folder `dir` (none when it cannot be read), in order.
fn listed(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    names.sort();
    names
}

/// Checks one committed episode's rows: they chain to its hash, the last ends the episode with
/// its measures, and its episodes row is the manifest's.
fn check_episode(dir: &Path, manifest: &HouseRunManifest, e: &RunEpisode) -> Result<(), String> {
    let rows = house_episode_rows(dir, manifest, e).map_err(|err| err.to_string())?;
    let k = e.episode;
    let Some(last) = rows.last().map(|r| &r.step) else {
        return Err(format!("episode {k}: no steps in {}", table_names(k)[0]));
    };
    let chain = rows.iter().fold([0u8; 32], |c, r| chain_step(&c, &r.step, manifest.run.config.stop));
    if hex(&chain) != e.episode_hash {
        return Err(format!("episode {k}: its rows chain to {} but the manifest says {}", hex(&chain), e.episode_hash));
    }
    let r = &e.result;
    if last.step != r.steps || last.dtg != r.dtg || last.success != r.success || !last.done {
        return Err(format!("episode {k}: its last row disagrees with the manifest's measures"));
    }
    let stored = rows.iter().filter(|r| r.image_png.is_some()).count();
    if stored != if manifest.run.images { rows.len() } else { 0 } {
        return Err(format!(
            "episode {k}: its images are not what the manifest says (images: {})",
            manifest.run.images
        ));
    }
    let table = dir.join(&table_names(k)[1]);
    if read_episodes(&table).map_err(|err| err.to_string())? != [e.clone()] {
        return Err(format!("{}: not the manifest's measures of episode {k}", table.display()));
    }
    Ok(())
}

/// The agent a run recorded: a named one, or its trained policy loaded again from the
/// checkpoint it names (refused when its parameters no longer hash as recorded).
pub(super) fn recorded_agent(run: &HouseRunConfig) -> Result<IndoorAgent, RecordError> {
    let Some(origin) = &run.policy else {
        return IndoorAgent::parse(&run.agent).map_err(|e| RecordError::Input(e.to_string()));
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

/// The first difference between a run's committed episodes and their re-execution, if any
/// (images compared byte for byte too).
pub fn replay_house_run(dir: &Path) -> Result<Option<String>, RecordError> {
    let manifest = read_house_manifest(dir)?;
    let agent = recorded_agent(&manifest.run)?;
    let source = match recorded_source(dir, &manifest) {
        Ok(source) => source,
        Err(e) => return Ok(Some(e.to_string())),
    };
    let batch = 2 * rayon::current_num_threads().max(1);
    for chunk in manifest.episodes.chunks(batch) {
        let replayed = chunk
            .par_iter()
            .map(|e| record::record_episode(&source, &manifest.run, &agent, e.episode))
            .collect::<Result<Vec<_>, _>>()?;
        for (e, again) in chunk.iter().zip(replayed) {
            let rows = house_episode_rows(dir, &manifest, e)?;
            let images = again.images.unwrap_or_default();
            for (n, s) in again.record.steps.iter().enumerate() {
                match rows.get(n) {
                    Some(r) if r.step != *s => {
                        return Ok(Some(format!(
                            "episode {} step {}: replayed {s:?}, recorded {:?}",
                            e.episode, s.step, r.step
                        )));
                    }
                    Some(r) if r.image_png.as_deref() != images.get(n).map(Vec::as_slice) => {
                        return Ok(Some(format!("episode {} step {}: the image differs", e.episode, s.step)));
                    }
                    Some(_) => {}
                    None => return Ok(Some(format!("episode {} step {}: not recorded", e.episode, s.step))),
                }
            }
            if rows.len() > again.record.steps.len() {
                return Ok(Some(format!(
                    "episode {}: {} steps recorded, {} replayed",
                    e.episode,
                    rows.len(),
                    again.record.steps.len()
                )));
            }
            if again.record.episode_hash != e.episode_hash {
                return Ok(Some(format!(
                    "episode {}: hash {} replayed, {} recorded",
                    e.episode, again.record.episode_hash, e.episode_hash
                )));
            }
        }
    }
    Ok(None)
}

impl HouseEvalReport {
    /// The evaluation a recorded run holds: its committed episodes' measures and hashes (their
    /// steps are in the run's tables) and their summary.
    pub fn of_run(m: &HouseRunManifest) -> Result<Self, RecordError> {
        let episodes = m
            .episodes
            .iter()
            .map(|e| {
                Ok(HouseEpisodeRecord {
                    episode: e.episode,
                    house: e.house,
                    category: Category::parse_goal(&e.category).map_err(|err| RecordError::Input(err.to_string()))?,
                    result: e.result.clone(),
                    episode_hash: e.episode_hash.clone(),
                    steps: Vec::new(),
                })
            })
            .collect::<Result<Vec<_>, RecordError>>()?;
        let results: Vec<HouseEpisodeResult> = m.episodes.iter().map(|e| e.result.clone()).collect();
        Ok(HouseEvalReport {
            testset: m.run.testset.clone(),
            fingerprint: m.fingerprint.clone(),
            agent: m.run.agent.clone(),
            seed: m.run.seed,
            config: m.run.config,
            policy: m.run.policy.clone(),
            summary: HouseSummary::of(&results),
            episodes,
        })
    }
}
