//! Recording a run: episodes simulated in parallel batches, written in episode order, each
//! flushed to Parquet and MCAP as it completes; `resume` continues an interrupted run.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;

use super::RecordError;
use super::manifest::{DerivedSeed, FileSum, GrowingSum, MANIFEST_SCHEMA, Manifest, RunConfig};
use super::mcap_log::McapLog;
use super::tables::{EpisodeRow, StepRow, episode_file, read_episodes, read_steps, write_episode};
use crate::agent::{AgentKind, BUILTIN_NAME, EmbeddingCache, Encoder, EncoderOptions};
use crate::env::{EpisodeResult, MazeConfig, MazeEnv, RewardKind, StepOutcome};
use crate::eval::play_episode;
use crate::hash::{CanonicalHasher, hex};
use crate::render::RenderSettings;
use crate::seed::SeedTree;
use crate::sim::reference_distance;
use crate::world::{TestSet, TestSetName};

/// One simulated step, with what the tables store besides the outcome.
#[derive(Clone, Debug)]
pub struct StepData {
    /// The step.
    pub outcome: StepOutcome,
    /// Chained state hash after it.
    pub state_hash: [u8; 32],
    /// Straight-line distance to the box.
    pub distance: f64,
    /// The observation as PNG, when images are stored.
    pub image_png: Option<Vec<u8>>,
    /// The observation's embedding, when the run has an encoder.
    pub embedding: Option<Vec<f32>>,
}

/// One simulated episode.
#[derive(Clone, Debug)]
pub struct EpisodeData {
    /// Episode index (= test maze index).
    pub index: usize,
    /// Its steps, step 0 first.
    pub steps: Vec<StepData>,
    /// Results and metrics.
    pub result: EpisodeResult,
    /// Hash of the maze.
    pub layout_hash: String,
    /// The agent's derived seed.
    pub agent_seed: DerivedSeed,
}

impl EpisodeData {
    /// The episode hash (the last chained step hash).
    pub fn hash(&self) -> [u8; 32] {
        self.steps.last().map_or([0; 32], |s| s.state_hash)
    }
}

/// The task and agent a run configuration describes.
pub(crate) fn resolve(config: &RunConfig) -> Result<(TestSetName, MazeConfig, AgentKind), RecordError> {
    let bad = |e: &dyn std::fmt::Display| RecordError::Config(e.to_string());
    let testset = TestSetName::parse(&config.testset).map_err(|e| bad(&e))?;
    let maze = MazeConfig {
        size: testset.size,
        forward_step: config.forward_step,
        turn_step: config.turn_step,
        max_steps: config.max_steps,
        reward: RewardKind::parse(&config.reward).map_err(|e| bad(&e))?,
        observation: config.observe.map(|[w, h]| RenderSettings::sized(w, h)),
    };
    maze.validate().map_err(|e| bad(&e))?;
    if config.encoder.is_some() && config.observe.is_none() {
        return Err(RecordError::Config("storing embeddings needs observations (--observe WxH)".to_string()));
    }
    if config.images && config.observe.is_none() {
        return Err(RecordError::Config("storing images needs observations (--observe WxH)".to_string()));
    }
    Ok((testset, maze, AgentKind::parse(&config.agent).map_err(|e| bad(&e))?))
}

/// Simulates episode `index` of a run: the code path both recording and replay use.
pub fn simulate_episode(config: &RunConfig, index: usize) -> Result<EpisodeData, RecordError> {
    let (testset, maze, agent) = resolve(config)?;
    let seeds = SeedTree::new(config.seed).child("agent").index(index as u64);
    let env = MazeEnv::new(maze, testset.stream(index)).map_err(|e| RecordError::Config(e.to_string()))?;
    let layout_hash = env_layout_hash(testset, index);
    let mut encoder = config.encoder.as_deref().map(open_encoder).transpose()?;
    // The encoder is frozen: a view seen again in the episode is not encoded again.
    let mut cache = EmbeddingCache::default();
    let mut steps = Vec::new();
    let mut failure = None;
    let (result, _) = play_episode(env, agent, &seeds, &mut |outcome, env, chain| {
        let scene = env.scene();
        let distance =
            scene.map_or(f64::NAN, |s| reference_distance(s.goal.x - outcome.pose.x, s.goal.z - outcome.pose.z));
        let image_png = if config.images {
            env.observation().and_then(|img| match img.to_png() {
                Ok(png) => Some(png),
                Err(e) => {
                    failure = Some(e.to_string());
                    None
                }
            })
        } else {
            None
        };
        let embedding = match (&mut encoder, env.observation(), &outcome.observation_hash) {
            (Some(enc), Some(img), Some(hash)) => match cache.embed(enc, &[(hash, img)]) {
                Ok(mut e) => e.pop(),
                Err(e) => {
                    failure = Some(e.to_string());
                    None
                }
            },
            _ => None,
        };
        steps.push(StepData { outcome: *outcome, state_hash: chain.digest(), distance, image_png, embedding });
    });
    if let Some(message) = failure {
        return Err(RecordError::Config(format!("encoding an observation: {message}")));
    }
    Ok(EpisodeData { index, steps, result, layout_hash, agent_seed: DerivedSeed::of(&seeds) })
}

/// Opens a run's encoder: a model file, or the built-in one.
fn open_encoder(name: &str) -> Result<Encoder, RecordError> {
    let options = EncoderOptions::default();
    let enc = if name == BUILTIN_NAME { Encoder::builtin(options) } else { Encoder::load(Path::new(name), options) };
    enc.map_err(|e| RecordError::Config(e.to_string()))
}

/// The SHA-256 of a run's encoder model (hashed, not loaded).
pub fn encoder_sha256(name: &str) -> Result<String, RecordError> {
    crate::agent::model_sha256(name).map_err(|e| RecordError::Config(e.to_string()))
}

fn env_layout_hash(testset: TestSetName, index: usize) -> String {
    TestSet::maze_hash(&testset.stream(index).next_maze())
}

/// The step rows of an episode; `first_index` is the global index of its step 0.
pub fn step_rows(ep: &EpisodeData, first_index: i64) -> Vec<StepRow> {
    ep.steps
        .iter()
        .enumerate()
        .map(|(k, s)| StepRow {
            episode_index: ep.index as i64,
            frame_index: s.outcome.step as i64,
            index: first_index + k as i64,
            timestamp: s.outcome.step as f64 * 0.1,
            action: s.outcome.action.map(|a| i64::from(a.id())),
            reward: s.outcome.reward,
            done: s.outcome.done,
            success: s.outcome.success,
            reached: s.outcome.reached,
            pose: [s.outcome.pose.x, s.outcome.pose.z, s.outcome.pose.dir],
            distance: s.distance,
            state_hash: s.state_hash,
            observation_hash: s.outcome.observation_hash,
            image_png: s.image_png.clone(),
            embedding: s.embedding.clone(),
        })
        .collect()
}

/// The rows an episode is stored as; `first_index` is the global index of its step 0.
fn rows(ep: &EpisodeData, testset: &str, first_index: i64) -> (Vec<StepRow>, EpisodeRow) {
    let steps = step_rows(ep, first_index);
    let r = &ep.result;
    let row = EpisodeRow {
        episode_index: ep.index as i64,
        maze_index: ep.index as i64,
        testset: testset.to_string(),
        layout_hash: ep.layout_hash.clone(),
        agent_seed: ep.agent_seed.sha256.clone(),
        length: r.steps as i64,
        episode_return: r.reward,
        success: r.success,
        reached: r.reached,
        spl: r.spl,
        dtg: r.dtg,
        path_length: r.path_length,
        shortest_path: r.shortest_path,
        episode_hash: hex(&ep.hash()),
    };
    (steps, row)
}

/// The run's content hash: SHA-256 chained over its episodes' indices and hashes, in order.
pub fn content_hash(episode_hashes: &[String]) -> String {
    let mut h = CanonicalHasher::new("vsn-run-v1");
    for (i, e) in episode_hashes.iter().enumerate() {
        h.u64(i as u64).bytes(e.as_bytes());
    }
    hex(&h.finish())
}

/// The committed episodes `episodes` of a run directory whose step and episode files both read.
fn completed_rows(dir: &Path, episodes: std::ops::Range<usize>) -> Vec<(Vec<StepRow>, EpisodeRow)> {
    episodes
        .map_while(|k| {
            let steps = read_steps(&episode_file(dir, "steps", k)).ok()?;
            let row = read_episodes(&episode_file(dir, "episodes", k)).ok()?.into_iter().next()?;
            Some((steps, row))
        })
        .collect()
}

/// Records (or, with `resume`, continues) the run in `dir`; a resumed run's `config` must be
/// its manifest's, and its committed files must pass their checksums. Everything a fresh run
/// needs is checked before anything is created, and a fresh run that fails before its first
/// episode is committed leaves nothing behind. `on_episode` is called as each episode is
/// written. Returns the final manifest.
pub fn record(
    dir: &Path,
    config: RunConfig,
    resume: bool,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest, RecordError> {
    let manifest_path = dir.join("manifest.json");
    if resume {
        let manifest = Manifest::load(&manifest_path)?;
        if manifest.config != config {
            return Err(RecordError::Config(format!(
                "{} was recorded with another configuration; resume it with its manifest's",
                dir.display()
            )));
        }
        if let Some(problem) = super::integrity::check_committed(dir, &manifest, false).into_iter().next() {
            return Err(RecordError::Config(format!(
                "{} is damaged, so it is not resumed: {problem} (run `vsn verify {}`)",
                dir.display(),
                dir.display()
            )));
        }
        let start = manifest.config.episode_range().start;
        let done = completed_rows(dir, start..start + manifest.completed_episodes);
        return write_run(dir, manifest, done, true, on_episode);
    }
    if manifest_path.exists() {
        return Err(RecordError::Config(format!(
            "{} already holds a run; continue it with --resume or choose another --out",
            dir.display()
        )));
    }
    let (testset, _, _) = resolve(&config)?;
    if config.episodes > crate::world::TESTSET_MAZES {
        return Err(RecordError::Config(format!(
            "{} episodes asked, a test set has {} mazes",
            config.episodes,
            crate::world::TESTSET_MAZES
        )));
    }
    let encoder_hash = config.encoder.as_deref().map(encoder_sha256).transpose()?;
    if let Some(name) = config.encoder.as_deref() {
        open_encoder(name)?; // checks the model against the encoder contract
    }
    let existed: Vec<bool> =
        [dir.to_path_buf(), dir.join("steps"), dir.join("episodes")].iter().map(|p| p.exists()).collect();
    for table in ["steps", "episodes"] {
        std::fs::create_dir_all(dir.join(table)).map_err(|e| RecordError::io(&dir.join(table), e))?;
    }
    let derived_seeds = config.derived_seeds();
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_string(),
        table_schemas: vec![
            super::tables::STEPS_SCHEMA.to_string(),
            super::tables::EPISODES_SCHEMA.to_string(),
            "vsn.Step/1".to_string(),
            "vsn.EpisodeEvent/1".to_string(),
        ],
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        git_revision: env!("VSN_GIT_REV").to_string(),
        testset_fingerprint: TestSet::generate(testset).fingerprint(),
        config,
        derived_seeds,
        encoder_sha256: encoder_hash,
        completed_episodes: 0,
        content_hash: None,
        created_at: utc_now(),
        files: BTreeMap::new(),
        manifest_sha256: None,
    };
    let result = manifest.save(&manifest_path).and_then(|()| write_run(dir, manifest, Vec::new(), false, on_episode));
    if result.is_err() && Manifest::load(&manifest_path).is_ok_and(|m| m.completed_episodes == 0) {
        // Nothing was committed: take back what this call created.
        if !existed[0] {
            let _ = std::fs::remove_dir_all(dir);
        } else {
            for (name, existed) in [("steps", existed[1]), ("episodes", existed[2])] {
                if !existed {
                    let _ = std::fs::remove_dir_all(dir.join(name));
                }
            }
            let _ = std::fs::remove_file(dir.join("run.mcap"));
            let _ = std::fs::remove_file(&manifest_path);
        }
    }
    result
}

/// The run-relative name of episode `k`'s file in `table`.
pub(crate) fn episode_name(table: &str, k: usize) -> String {
    format!("{table}/episode-{k:06}.parquet")
}

/// Writes the MCAP log (from the stored rows of `done`, then new episodes) and the episodes
/// not yet recorded, committing each: its files' sums go into the manifest, which is saved.
pub(crate) fn write_run(
    dir: &Path,
    mut manifest: Manifest,
    done: Vec<(Vec<StepRow>, EpisodeRow)>,
    resume: bool,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest, RecordError> {
    let manifest_path = dir.join("manifest.json");
    let config = manifest.config.clone();
    resolve(&config)?;
    let manifest_text = serde_json::to_string(&manifest).map_err(|e| RecordError::io(&manifest_path, e))?;
    // A resumed run rewrites its MCAP from the stored rows, then continues it; until the new
    // log replaces the old, the manifest keeps the old log's sum.
    let mcap_path = dir.join("run.mcap");
    let writing = if resume { dir.join("run.mcap.resume") } else { mcap_path.clone() };
    let mut log = McapLog::create(&writing, &manifest_text)?;
    let mut log_sum = GrowingSum::default();
    let mut hashes = Vec::with_capacity(config.episodes);
    let mut next_index = 0i64;
    for (steps, row) in &done {
        log.write_episode(steps, row, &writing)?;
        hashes.push(row.episode_hash.clone());
        next_index += steps.len() as i64;
        on_episode();
    }
    let range = config.episode_range();
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut k = range.start + done.len();
    while k < range.end {
        let upto = (k + batch).min(range.end);
        let episodes =
            (k..upto).into_par_iter().map(|i| simulate_episode(&config, i)).collect::<Result<Vec<_>, _>>()?;
        for ep in &episodes {
            let (steps, row) = rows(ep, &config.testset, next_index);
            write_episode(dir, ep.index, &steps, &row)?;
            log.write_episode(&steps, &row, &writing)?;
            next_index += steps.len() as i64;
            hashes.push(row.episode_hash.clone());
            for table in ["steps", "episodes"] {
                manifest.files.insert(episode_name(table, ep.index), sum(&episode_file(dir, table, ep.index))?);
            }
            if !resume {
                manifest.files.insert("run.mcap".to_string(), log_sum.update(&writing)?);
            }
            manifest.completed_episodes = ep.index + 1 - range.start;
            manifest.save(&manifest_path)?;
            on_episode();
        }
        k = upto;
    }
    log.finish(&writing)?;
    let log_final = log_sum.update(&writing)?;
    if resume {
        std::fs::rename(&writing, &mcap_path).map_err(|e| RecordError::io(&mcap_path, e))?;
    }
    manifest.files.insert("run.mcap".to_string(), log_final);
    manifest.completed_episodes = range.len();
    manifest.content_hash = Some(content_hash(&hashes));
    manifest.save(&manifest_path)?;
    Ok(manifest)
}

/// The size and SHA-256 of a whole file just written.
pub(crate) fn sum(path: &Path) -> Result<FileSum, RecordError> {
    FileSum::of(path, None)?.ok_or_else(|| RecordError::io(path, "the file shrank while being read"))
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ` (only for the manifest's `created_at`).
pub(crate) fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}
