//! Merging shard runs (`vsn record --shard K/N`) of any task into the run one machine would have
//! recorded: the same tables (global step indices renumbered), the same content hash and
//! goldens, MCAP files rebuilt from the rows, and a manifest with every file's checksum; read and
//! written one part at a time, so a large dataset merges in bounded memory.

use std::path::Path;

use super::integrity::verify_run_with;
use super::layout::{FileLayout, read_committed};
use super::manifest::Manifest;
use super::run::{RunWriter, utc_now};
use super::{RecordError, Run};
use crate::task::{RunSettings, Task};

/// Merges complete, intact shard runs covering shards 0..N exactly once into a new run in
/// `out`; refuses shards of different configurations, duplicates and gaps. `on_episode` is
/// called as each shard's episode is verified, and again as each episode is written. Returns
/// the merged manifest.
pub fn merge<T: Task>(
    shards: &[Run<T>],
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest<T::Config>, RecordError> {
    let refuse = |m: String| Err(RecordError::Input(m));
    if shards.is_empty() {
        return refuse("no shard runs to merge".to_string());
    }
    if out.join("manifest.json").exists() {
        return refuse(format!("{} already holds a run; choose another --out", out.display()));
    }
    let mut parts: Vec<(usize, &Run<T>)> = Vec::new();
    for run in shards {
        let report = verify_run_with(run, true, on_episode);
        let dir = run.dir.display();
        if let Some(problem) = report.problems.first() {
            return Err(RecordError::damaged(&run.dir, problem));
        }
        let Some(shard) = run.manifest.config.shard() else {
            return refuse(format!("{dir} is not a shard run (record shards with --shard K/N)"));
        };
        if !report.complete() {
            return refuse(format!(
                "{dir} is incomplete ({} of {} episodes); finish it with vsn record --resume {dir}",
                report.completed, report.episodes
            ));
        }
        parts.push((shard.index, run));
    }
    parts.sort_by_key(|(i, _)| *i);
    let first = &parts[0].1.manifest;
    let base = first.config.with_shard(None);
    let count = first.config.shard().map_or(0, |s| s.count);
    for (_, run) in &parts {
        let m = &run.manifest;
        if m.config.with_shard(None) != base || m.config.shard().map(|s| s.count) != Some(count) {
            return refuse(format!(
                "{} was recorded with another configuration than {} (shards of one run differ only in --shard)",
                run.dir.display(),
                parts[0].1.dir.display()
            ));
        }
        if m.derived_seeds != first.derived_seeds
            || m.testset_fingerprint != first.testset_fingerprint
            || m.encoder_sha256 != first.encoder_sha256
        {
            return refuse(format!(
                "{} disagrees with {} on seeds, test set or encoder",
                run.dir.display(),
                parts[0].1.dir.display()
            ));
        }
    }
    let indices: Vec<usize> = parts.iter().map(|(i, _)| *i).collect();
    if let Some(problem) = shard_cover_problem(&indices, count) {
        return refuse(problem);
    }
    let existed = out.exists();
    let result = write_merged(&parts, base, first, out, on_episode);
    if result.is_err() && !existed {
        let _ = std::fs::remove_dir_all(out);
    }
    result
}

/// What keeps the sorted shard indices `indices` of `count` shards from covering them exactly
/// once: a shard given twice or one missing.
fn shard_cover_problem(indices: &[usize], count: usize) -> Option<String> {
    if let Some(w) = indices.windows(2).find(|w| w[0] == w[1]) {
        return Some(format!("shard {}/{count} is given twice", w[0]));
    }
    let missing = (0..count).find(|i| !indices.contains(i))?;
    Some(format!("shard {missing}/{count} is missing (accepted: every shard 0..{count} once)"))
}

fn write_merged<T: Task>(
    parts: &[(usize, &Run<T>)],
    config: T::Config,
    first: &Manifest<T::Config>,
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Manifest<T::Config>, RecordError> {
    for folder in FileLayout::of(&config).folders() {
        std::fs::create_dir_all(out.join(folder)).map_err(|e| RecordError::io(&out.join(folder), e))?;
    }
    let source = T::source(&config)?;
    let manifest = Manifest {
        config,
        completed_episodes: 0,
        content_hash: None,
        created_at: utc_now(),
        files: Default::default(),
        manifest_sha256: None,
        vsn_version: env!("CARGO_PKG_VERSION").to_string(),
        git_revision: env!("VSN_GIT_REV").to_string(),
        ..first.clone()
    };
    // The writer renumbers the global step index and commits part by part, as a recording does.
    let mut writer = RunWriter::<T>::open(out, manifest, source, false, on_episode)?;
    for (_, run) in parts {
        for episode in read_committed(&run.dir, &run.manifest) {
            let (steps, row) = episode?;
            writer.push(steps, row)?;
        }
    }
    writer.finish()
}
