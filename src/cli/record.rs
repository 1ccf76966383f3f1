//! `vsn record`: run an agent on a test set (or a seeded stream of mazes or houses) and write a
//! replayable run directory; `--resume` continues an interrupted one.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::record::{Manifest, open_run, record, resume};
use vsn::task::{RunSettings, Shard, Task};

use super::common::{AgentArgs, Storage, TaskArgs, resolve, with_resolved};
use super::{interrupt, progress};

/// Arguments of `vsn record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: AgentArgs,
    /// Episodes to record: the test set's first N [default: all], or with --mazes the stream's
    /// first N [default: 100].
    #[arg(long)]
    episodes: Option<usize>,
    /// Record a dataset on a seeded stream instead of a test set: mazes of a size (vsn-sSIZE,
    /// maze k from SeedTree(seed)/mazes/sSIZE/k) or house episodes by a house set's goal rule
    /// (house-chair, house-multi: a fresh house each; house-one: random starts in its house;
    /// episode k from SeedTree(seed)/houses/NAME/k); any number.
    #[arg(long, value_name = "NAME", conflicts_with = "testset")]
    mazes: Option<String>,
    /// Episodes per Parquet and MCAP file [default: 1 for a test set, 100 for a stream]; above
    /// 1, the run is stored in parts (steps/part-N.parquet, episodes/part-N.parquet, log/part-N.mcap).
    #[arg(long, value_name = "N")]
    episodes_per_file: Option<usize>,
    /// Store the observation images (PNG) in the steps table and the MCAP file.
    #[arg(long)]
    images: bool,
    /// How the stored images are PNG-compressed, all lossless: fast (fdeflate, the default:
    /// several times faster to write than zlib), balanced (zlib level 6, as runs before this
    /// setting) or small (zlib level 9: the smallest files, the slowest to write).
    #[arg(long, value_name = "LEVEL", requires = "images")]
    image_compression: Option<String>,
    /// Store every observation's embedding by this ONNX encoder (a model file, or
    /// `builtin:tiny`); its SHA-256 goes into the manifest (mazes).
    #[arg(long, value_name = "MODEL")]
    encoder: Option<String>,
    /// Render no observations (faster; replay then checks states only). A maze run renders
    /// 80x60 by default; a house run only with --observe.
    #[arg(long, conflicts_with_all = ["images", "observe", "encoder"])]
    no_observe: bool,
    /// Record only shard K of N (a contiguous block of the episodes), e.g. `0/4`, to merge
    /// with the others by `vsn merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Run directory to write.
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the interrupted run in this directory.
    #[arg(long, value_name = "RUN", conflicts_with = "out")]
    resume: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

impl Args {
    /// What the flags store.
    fn storage(&self) -> anyhow::Result<Storage> {
        Ok(Storage {
            stream: self.mazes.clone(),
            episodes: self.episodes,
            per_file: self.episodes_per_file,
            images: self.images,
            image_compression: self
                .image_compression
                .as_deref()
                .map(vsn::render::ImageCompression::parse)
                .transpose()
                .map_err(anyhow::Error::msg)
                .context("--image-compression")?,
            no_observe: self.no_observe,
            observe_by_default: true,
            encoder: self.encoder.clone(),
            shard: self.shard.as_deref().map(Shard::parse).transpose().context("--shard")?,
        })
    }
}

/// With `--resume`, flags that change the configuration must agree with the run's manifest
/// (a resumed run keeps its configuration); a flag left at its default is no conflict.
fn refuse_conflicting_flags(args: &Args, recorded: &serde_json::Value) -> anyhow::Result<()> {
    #[derive(clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        args: Args,
    }
    let defaults = <Defaults as clap::Parser>::try_parse_from(["record", "--resume", "x"])?.args;
    let config = |a: &Args| -> anyhow::Result<serde_json::Value> {
        with_resolved!(resolve(&a.task, &a.who, &a.storage()?)?, T, (c, _agent) => Ok(serde_json::to_value::<<T as Task>::Config>(c)?))
    };
    let (given, default) = (config(args)?, config(&defaults)?);
    for (key, value) in given.as_object().into_iter().flatten() {
        // The episode count's default is the whole test set; the run's own count stands unless given.
        if key == "episodes" && args.episodes.is_none() {
            continue;
        }
        if Some(value) != default.get(key) && Some(value) != recorded.get(key) {
            anyhow::bail!(
                "--resume: the flags set {key} to {value}, but the run was recorded with {} (drop the flag: a resumed run keeps its manifest's configuration)",
                recorded.get(key).cloned().unwrap_or_default()
            );
        }
    }
    Ok(())
}

/// Resumes the run of task `T` in `dir`.
fn resume_run<T: Task>(args: &Args, run: vsn::record::Run<T>) -> anyhow::Result<Manifest<T::Config>> {
    refuse_conflicting_flags(args, &serde_json::to_value(&run.manifest.config)?)?;
    let range = run.manifest.config.episode_range();
    let bar = progress::bar(range.len() as u64, "record", args.json);
    interrupt::on_interrupt(interrupt::Kept::Episodes { dir: run.dir.clone(), episodes: range.len() }, Some(&bar));
    let manifest = args.who.pool()?.install(|| resume::<T>(&run.dir, &|| bar.inc(1)))?;
    bar.finish_and_clear();
    Ok(manifest)
}

/// Records a new run of task `T` with `config` and `agent` into `dir`.
fn record_run<T: Task>(
    args: &Args,
    dir: &Path,
    config: T::Config,
    agent: T::Agent,
) -> anyhow::Result<Manifest<T::Config>> {
    let bar = progress::bar(config.episode_range().len() as u64, "record", args.json);
    let kept = interrupt::Kept::Episodes { dir: dir.to_path_buf(), episodes: config.episode_range().len() };
    interrupt::on_interrupt(kept, Some(&bar));
    let manifest = args.who.pool()?.install(|| record::<T>(dir, config, Some(agent), &|| bar.inc(1)))?;
    bar.finish_and_clear();
    Ok(manifest)
}

/// Prints what was recorded.
fn summarise<C: RunSettings>(args: &Args, dir: &Path, manifest: &Manifest<C>) -> anyhow::Result<()> {
    let hash = manifest.content_hash.clone().unwrap_or_default();
    if args.json {
        let doc =
            json!({"run": dir.display().to_string(), "episodes": manifest.completed_episodes, "content_hash": hash});
        super::emit(&format!("{doc}\n"))
    } else {
        super::emit(&format!(
            "recorded {} episodes of {} to {}\ncontent hash {hash}\n",
            manifest.completed_episodes,
            manifest.config.episodes_name(),
            dir.display()
        ))
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match &args.resume {
        Some(dir) => vsn::on_run!(open_run(dir)?, run => {
            if run.manifest.content_hash.is_some() {
                // As `vsn train --resume` of a finished run: nothing to do, once it verifies.
                refuse_conflicting_flags(&args, &serde_json::to_value(&run.manifest.config)?)?;
                if let Some(problem) = vsn::record::verify_run(&run).problems.first() {
                    return Err(vsn::record::RecordError::damaged(dir, problem).into());
                }
                let done = run.manifest.completed_episodes;
                if args.json {
                    summarise(&args, dir, &run.manifest)?;
                } else {
                    super::emit(&format!("{} is complete ({done} of {done} episodes); nothing to resume\n", dir.display()))?;
                }
                return Ok(ExitCode::SUCCESS);
            }
            let manifest = resume_run(&args, run)?;
            summarise(&args, dir, &manifest)?;
        }, training => anyhow::bail!(
            "--resume: {} is a training run (continue it with vsn train --resume {})",
            training.display(),
            training.display()
        )),
        None => {
            let dir = args.out.clone().context("--out")?;
            if dir.join("manifest.json").exists() {
                anyhow::bail!(
                    "{}: already holds a run; continue it with --resume or choose another --out",
                    dir.display()
                );
            }
            let resolved = resolve(&args.task, &args.who, &args.storage()?)?;
            with_resolved!(resolved, T, (config, agent) => {
                let manifest = record_run::<T>(&args, &dir, config, agent)?;
                summarise(&args, &dir, &manifest)?;
            });
        }
    }
    Ok(ExitCode::SUCCESS)
}
