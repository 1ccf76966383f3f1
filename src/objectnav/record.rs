//! Recording house runs: episodes played in parallel batches and committed in order, each
//! episode's tables written and then the manifest with their sums, so an interrupted run keeps
//! every committed episode and `resume_house` continues it; once every episode is in, the MCAP
//! log is built from the tables and the content hash closes the run. Shard runs merge
//! (`merge_house`) into the files one machine records, byte for byte.

use std::path::Path;

use rayon::prelude::*;

use super::eval::{HouseEpisodeRecord, IndoorAgent, evaluate_episode};
use super::run::{
    HOUSE_RUN_SCHEMA, HouseRunConfig, HouseRunManifest, LOG, MANIFEST, RunEpisode, check_new_run_dir,
    house_episode_rows, read_house_manifest, recorded_agent, recorded_source, table_names, verify_house_run,
};
use super::source::HouseSource;
use super::tables::{write_episode, write_steps};
use crate::record::{FileSum, RecordError, content_hash};

/// An episode played for a run: its record, and its observations as PNG when the run stores
/// images.
pub(super) struct RecordedEpisode {
    /// The episode.
    pub(super) record: HouseEpisodeRecord,
    /// One PNG per step, step 0 first.
    pub(super) images: Option<Vec<Vec<u8>>>,
}

/// Plays episode `k` of `source` as the run `run` does.
pub(super) fn record_episode(
    source: &HouseSource,
    run: &HouseRunConfig,
    agent: &IndoorAgent,
    k: usize,
) -> Result<RecordedEpisode, RecordError> {
    let mut images = run.images.then(Vec::new);
    let mut failure = None;
    let record = evaluate_episode(source.episode(k)?, &run.config, agent, run.seed, k, &mut |env| {
        if let Some(images) = images.as_mut() {
            match env.frame().map(|f| f.image.to_png()) {
                Some(Ok(png)) => images.push(png),
                Some(Err(e)) => failure = Some(e.to_string()),
                None => failure = Some("the env rendered no observation".to_string()),
            }
        }
    })
    .map_err(|e| RecordError::failed("playing", format!("episode {k}: {e}")))?;
    if let Some(message) = failure {
        return Err(RecordError::failed("storing an observation", format!("episode {k}: {message}")));
    }
    Ok(RecordedEpisode { record, images })
}

/// Records the run `run` of `agent` (whose name and policy `run` gives) in the new or empty
/// folder `dir`. Everything is checked before anything is created; a run that fails before its
/// first episode is committed leaves nothing behind. `on_episode` is called as each episode is
/// committed. Returns the final manifest.
pub fn record_house(
    dir: &Path,
    run: HouseRunConfig,
    agent: &IndoorAgent,
    on_episode: &(dyn Fn() + Sync),
) -> Result<HouseRunManifest, RecordError> {
    check_new_run_dir(dir)?;
    if run.agent != agent.name()
        || run.policy.as_ref().map(|p| &p.params_sha256) != agent.origin().as_ref().map(|p| &p.params_sha256)
    {
        return Err(RecordError::Config(format!(
            "the run names agent '{}', the agent given is '{}'",
            run.agent,
            agent.name()
        )));
    }
    let source = run.source().map_err(|e| RecordError::Config(e.to_string()))?;
    run.check(&source)?;
    #[cfg(feature = "train")]
    if let IndoorAgent::Policy(policy, _) = agent {
        super::check_policy_task(policy, &run.config).map_err(|e| RecordError::Config(e.to_string()))?;
    }
    let manifest = HouseRunManifest {
        schema: HOUSE_RUN_SCHEMA.to_string(),
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        fingerprint: source.fingerprint()?,
        run,
        files: Default::default(),
        episodes: Vec::new(),
        content_hash: None,
    };
    let existed = dir.exists();
    let result = create_folders(dir).and_then(|()| {
        manifest.save(dir)?;
        continue_run(dir, manifest, &source, agent, on_episode)
    });
    if result.is_err() && read_house_manifest(dir).is_ok_and(|m| m.episodes.is_empty()) {
        // Nothing was committed: take back what this call created.
        if existed {
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let path = entry.path();
                let _ = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
            }
        } else {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
    result
}

fn create_folders(dir: &Path) -> Result<(), RecordError> {
    for table in ["steps", "episodes"] {
        let folder = dir.join(table);
        std::fs::create_dir_all(&folder).map_err(|e| RecordError::io(&folder, e))?;
    }
    Ok(())
}

/// Continues the interrupted run in `dir` with the agent and configuration its manifest
/// names, after checking what it committed; a complete run is refused.
pub fn resume_house(dir: &Path, on_episode: &(dyn Fn() + Sync)) -> Result<HouseRunManifest, RecordError> {
    let manifest = read_house_manifest(dir)?;
    if manifest.complete() {
        return Err(RecordError::Input(format!(
            "{} is complete ({} episodes); nothing to resume",
            dir.display(),
            manifest.episodes.len()
        )));
    }
    if let Some(problem) = verify_house_run(dir)?.first() {
        return Err(RecordError::Input(format!(
            "{} is damaged, so it is not resumed: {problem} (run `vsn verify {}`)",
            dir.display(),
            dir.display()
        )));
    }
    let source = recorded_source(dir, &manifest)?;
    let agent = recorded_agent(&manifest.run)?;
    continue_run(dir, manifest, &source, &agent, on_episode)
}

/// Plays the episodes `manifest` still lacks in parallel batches and writes their tables in
/// order, committing them (the manifest with their sums) every 1 % of the run or batch,
/// whichever is larger, so a long run writes its growing manifest about a hundred times; then
/// closes the run.
fn continue_run(
    dir: &Path,
    mut manifest: HouseRunManifest,
    source: &HouseSource,
    agent: &IndoorAgent,
    on_episode: &(dyn Fn() + Sync),
) -> Result<HouseRunManifest, RecordError> {
    let range = manifest.run.episode_range();
    let batch = 2 * rayon::current_num_threads().max(1);
    let commit_every = batch.max(range.len().div_ceil(100));
    let mut k = range.start + manifest.episodes.len();
    let mut pending = 0;
    while k < range.end {
        let upto = (k + batch).min(range.end);
        let played = (k..upto)
            .into_par_iter()
            .map(|i| record_episode(source, &manifest.run, agent, i))
            .collect::<Result<Vec<_>, _>>()?;
        for episode in &played {
            write_episode_tables(dir, &mut manifest, episode)?;
            on_episode();
        }
        pending += played.len();
        k = upto;
        if pending >= commit_every || k == range.end {
            manifest.save(dir)?;
            pending = 0;
        }
    }
    close_run(dir, &mut manifest, source)?;
    Ok(manifest)
}

/// Writes an episode's tables and lists them, with the episode, in `manifest` (committed when
/// the manifest is next saved).
fn write_episode_tables(
    dir: &Path,
    manifest: &mut HouseRunManifest,
    episode: &RecordedEpisode,
) -> Result<(), RecordError> {
    let e = &episode.record;
    let entry = RunEpisode {
        episode: e.episode,
        house: e.house,
        category: e.category.name().to_string(),
        episode_hash: e.episode_hash.clone(),
        result: e.result.clone(),
    };
    let [steps, episodes] = table_names(e.episode);
    write_steps(&dir.join(&steps), e.episode, &e.steps, episode.images.as_deref(), manifest.run.config.stop)?;
    write_episode(&dir.join(&episodes), &entry)?;
    for name in [steps, episodes] {
        manifest.files.insert(name.clone(), whole_sum(&dir.join(name))?);
    }
    manifest.episodes.push(entry);
    Ok(())
}

/// Closes a run whose every episode is committed: its log built from the tables (one episode
/// at a time), its content hash.
fn close_run(dir: &Path, manifest: &mut HouseRunManifest, source: &HouseSource) -> Result<(), RecordError> {
    let path = dir.join(LOG);
    let tmp = path.with_extension("mcap.tmp");
    let file = std::fs::File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
    let written = super::log::write_house_log(std::io::BufWriter::new(file), manifest, source, &mut |e| {
        house_episode_rows(dir, manifest, e)
    })?;
    written
        .into_inner()
        .map_err(|e| RecordError::io(&tmp, e.error()))?
        .sync_all()
        .map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| RecordError::io(&path, e))?;
    manifest.files.insert(LOG.to_string(), whole_sum(&path)?);
    let hashes: Vec<String> = manifest.episodes.iter().map(|e| e.episode_hash.clone()).collect();
    manifest.content_hash = Some(content_hash(&hashes));
    manifest.save(dir)
}

fn whole_sum(path: &Path) -> Result<FileSum, RecordError> {
    FileSum::of(path, None)?.ok_or_else(|| RecordError::io(path, "the file shrank while being read"))
}

/// Merges complete, intact shard runs covering shards 0..N exactly once into a new run in
/// `out`: the episodes' tables copied, the manifest and log those of the run one machine
/// records (so the files are the same bytes). Refuses shards of different runs, duplicates and
/// gaps. Returns the merged manifest.
pub fn merge_house(
    shards: &[&Path],
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<HouseRunManifest, RecordError> {
    let refuse = |m: String| Err(RecordError::Input(m));
    check_new_run_dir(out)?;
    let mut parts = Vec::new();
    for &dir in shards {
        if let Some(problem) = verify_house_run(dir)?.first() {
            return refuse(format!("{} is damaged: {problem}", dir.display()));
        }
        let manifest = read_house_manifest(dir)?;
        let Some(shard) = manifest.run.shard else {
            return refuse(format!("{} is not a shard run (record shards with --shard K/N)", dir.display()));
        };
        if !manifest.complete() {
            return refuse(format!(
                "{} is incomplete ({} of {} episodes); finish it with vsn record --resume",
                dir.display(),
                manifest.episodes.len(),
                manifest.run.episode_range().len()
            ));
        }
        parts.push((shard, dir, manifest));
    }
    parts.sort_by_key(|(s, _, _)| s.index);
    let Some((first_shard, first_dir, first)) = parts.first() else {
        return refuse("no shard runs to merge".to_string());
    };
    let unsharded = |m: &HouseRunManifest| HouseRunConfig { shard: None, ..m.run.clone() };
    for (shard, dir, m) in &parts {
        if unsharded(m) != unsharded(first) || shard.count != first_shard.count || m.fingerprint != first.fingerprint {
            return refuse(format!(
                "{} was recorded with another configuration than {} (shards of one run differ only in --shard)",
                dir.display(),
                first_dir.display()
            ));
        }
    }
    let indices: Vec<usize> = parts.iter().map(|(s, _, _)| s.index).collect();
    if let Some(problem) = crate::record::shard_cover_problem(&indices, first_shard.count) {
        return refuse(problem);
    }
    let source = first.run.source()?;
    let mut manifest = HouseRunManifest {
        run: unsharded(first),
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        files: Default::default(),
        episodes: Vec::new(),
        content_hash: None,
        ..first.clone()
    };
    let existed = out.exists();
    let result = create_folders(out).and_then(|()| {
        for (_, dir, m) in &parts {
            for e in &m.episodes {
                for name in table_names(e.episode) {
                    std::fs::copy(dir.join(&name), out.join(&name))
                        .map_err(|err| RecordError::io(&out.join(&name), err))?;
                    let sum = m.files.get(&name).cloned().ok_or_else(|| {
                        RecordError::Input(format!("{}: the manifest has no sum of {name}", dir.display()))
                    })?;
                    manifest.files.insert(name.clone(), sum);
                }
                manifest.episodes.push(e.clone());
                on_episode();
            }
        }
        close_run(out, &mut manifest, &source)?;
        Ok(manifest)
    });
    if result.is_err() {
        if existed {
            let _ = ["steps", "episodes"].map(|t| std::fs::remove_dir_all(out.join(t)));
            let _ = [MANIFEST, LOG].map(|f| std::fs::remove_file(out.join(f)));
        } else {
            let _ = std::fs::remove_dir_all(out);
        }
    }
    result
}
