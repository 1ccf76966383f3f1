//! `vsn house record`: an agent's episodes on a house test set recorded into a run folder
//! (also reached as `vsn record --testset house-...`, `vsn record --resume` of a house run and
//! `vsn merge` of house shards).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::house::HouseSetName;
use vsn::objectnav::{
    HouseRunConfig, HouseRunManifest, HouseSource, IndoorAgent, ObjectNavConfig, read_house_manifest,
};
use vsn::record::Shard;

use super::house::{HouseAgentArgs, TaskArgs, pool};
use super::progress;
use super::record::say_what_is_committed_on_interrupt;

/// Arguments of `vsn house record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: HouseAgentArgs,
    /// Record the test set's first N episodes [default: all of them]; with --stream, N
    /// episodes of the stream.
    #[arg(long, value_name = "N", required_if_eq("stream", "true"))]
    episodes: Option<usize>,
    /// Record a dataset on a stream of fresh houses instead of the test set: episode k in house
    /// SeedTree(seed)/houses/TESTSET/k, drawn by the test set's goal rule (chair, or multi).
    #[arg(long)]
    stream: bool,
    /// Store every observation as PNG, in the steps tables and on the log's /vsn/camera
    /// (needs --observe).
    #[arg(long)]
    images: bool,
    /// Record only shard K of N (a contiguous block of the episodes), e.g. `0/4`, to merge
    /// with the others by `vsn merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Run folder to write (new or empty).
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the interrupted run in this folder (it keeps its manifest's configuration).
    #[arg(long, value_name = "RUN", conflicts_with_all = ["out", "episodes", "images", "shard", "stream"])]
    resume: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// A house recording the flags describe.
pub(super) struct Recording {
    /// The test set.
    pub(super) name: HouseSetName,
    /// The task.
    pub(super) config: ObjectNavConfig,
    /// Who acts.
    pub(super) agent: IndoorAgent,
    /// The root seed.
    pub(super) seed: u64,
    /// The first N episodes, or all.
    pub(super) episodes: Option<usize>,
    /// A stream of fresh houses instead of the test set.
    pub(super) stream: bool,
    /// Store observations as PNG.
    pub(super) images: bool,
    /// `--shard K/N`.
    pub(super) shard: Option<String>,
    /// The run folder.
    pub(super) out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(dir) = &args.resume {
        return resume(dir, args.who.threads, args.json);
    }
    let (name, config) = args.task.resolve()?;
    let (agent, config) = args.who.resolve(config)?;
    let recording = Recording {
        name,
        config,
        agent,
        seed: args.who.seed,
        episodes: args.episodes,
        stream: args.stream,
        images: args.images,
        shard: args.shard,
        out: args.out.context("--out")?,
    };
    record(recording, args.who.threads, args.json)
}

/// Records `r` on `threads` workers.
pub(super) fn record(r: Recording, threads: usize, json: bool) -> anyhow::Result<ExitCode> {
    vsn::objectnav::check_new_run_dir(&r.out).context("--out")?;
    let pool = pool(threads)?;
    // The source is generated once, by the recording; its size is known without it.
    let capacity = HouseSource::capacity_of(r.stream);
    let count = r.episodes.unwrap_or(capacity);
    if !(1..=capacity).contains(&count) {
        let what = if r.stream { "the most a house stream records" } else { "the test set's episodes" };
        anyhow::bail!("--episodes: {count} is out of range (accepted: 1 to {capacity}, {what})");
    }
    if r.images && r.config.observation.is_none() {
        anyhow::bail!("--images: storing images needs observations (accepted: --observe WxH with it, e.g. 224x224)");
    }
    let run = HouseRunConfig {
        shard: r.shard.as_deref().map(Shard::parse).transpose().context("--shard")?,
        images: r.images,
        stream: r.stream,
        ..HouseRunConfig::new(r.name, &r.agent, r.seed, r.config, count)
    };
    let bar = progress::bar(run.episode_range().len() as u64, "house record", json);
    say_what_is_committed_on_interrupt(&r.out, run.episode_range().len(), &bar, committed);
    let manifest = pool.install(|| vsn::objectnav::record_house(&r.out, run, &r.agent, &|| bar.inc(1)))?;
    bar.finish_and_clear();
    summarise("recorded", &r.out, &manifest, json)
}

/// How many episodes the house run in `dir` has committed.
pub(super) fn committed(dir: &Path) -> usize {
    read_house_manifest(dir).map_or(0, |m| m.episodes.len())
}

/// Continues the interrupted house run in `dir` on `threads` workers.
pub(super) fn resume(dir: &Path, threads: usize, json: bool) -> anyhow::Result<ExitCode> {
    let manifest = read_house_manifest(dir)?;
    let pool = pool(threads)?;
    let bar = progress::bar(manifest.run.episode_range().len() as u64, "house record", json);
    bar.inc(manifest.episodes.len() as u64);
    say_what_is_committed_on_interrupt(dir, manifest.run.episode_range().len(), &bar, committed);
    let manifest = pool.install(|| vsn::objectnav::resume_house(dir, &|| bar.inc(1)))?;
    bar.finish_and_clear();
    summarise("recorded", dir, &manifest, json)
}

/// Merges house shard runs into `out`.
pub(super) fn merge(shards: &[&Path], out: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let total = shards.first().and_then(|d| read_house_manifest(d).ok()).map_or(0, |m| m.run.episode_count);
    let bar = progress::bar(total as u64, "merge", json);
    let manifest = vsn::objectnav::merge_house(shards, out, &|| bar.inc(1))?;
    bar.finish_and_clear();
    summarise(&format!("merged {} shards,", shards.len()), out, &manifest, json)
}

/// Prints what a recording or merge wrote.
fn summarise(what: &str, dir: &Path, manifest: &HouseRunManifest, json: bool) -> anyhow::Result<ExitCode> {
    let hash = manifest.content_hash.clone().unwrap_or_default();
    if json {
        let doc = json!({"run": dir.display().to_string(), "episodes": manifest.episodes.len(), "content_hash": hash});
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&format!(
            "{what} {} episodes of {} to {}\ncontent hash {hash}\n",
            manifest.episodes.len(),
            manifest.run.episodes_name(),
            dir.display()
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}
