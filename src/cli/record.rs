//! `vsn record`: run an agent on a test set (or its own seeded maze stream) and write a
//! replayable run directory.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use indicatif::ProgressBar;
use serde_json::json;
use vsn::record::{MAX_EPISODES_PER_FILE, Manifest, RunConfig, Shard, record};
use vsn::world::{MAX_STREAM_MAZES, TESTSET_MAZES};

use super::progress;
use super::task::{AgentArgs, TaskArgs};

/// The run configuration the flags describe. An encoder file is stored by its absolute path,
/// so the run replays from any directory (its SHA-256 goes into the manifest too).
fn config_from(args: &Args) -> anyhow::Result<RunConfig> {
    let (testset, maze) = match &args.mazes {
        Some(name) => args.task.resolve_named(name, "--mazes")?,
        None => args.task.resolve()?,
    };
    let agent = args.who.kind(args.task.observe_size()?)?;
    let maze = args.who.observing(&agent, maze)?;
    let stream = args.mazes.is_some();
    let most = if stream { MAX_STREAM_MAZES } else { TESTSET_MAZES };
    if !(1..=most).contains(&args.episodes) {
        let what = if stream { "a maze stream" } else { "a test set (for more, record a maze stream: --mazes vsn-sN)" };
        anyhow::bail!("--episodes: {} is out of range (accepted: 1 to {most} for {what})", args.episodes);
    }
    let per_file = args.episodes_per_file.unwrap_or(if stream { 100 } else { 1 });
    if !(1..=MAX_EPISODES_PER_FILE).contains(&per_file) {
        anyhow::bail!("--episodes-per-file: {per_file} is out of range (accepted: 1 to {MAX_EPISODES_PER_FILE})");
    }
    let observe = if args.no_observe { None } else { Some(maze.observation.map_or([80, 60], |r| [r.width, r.height])) };
    let encoder = match args.encoder.as_deref() {
        Some(name) if name != vsn::agent::BUILTIN_NAME => Some(
            std::path::Path::new(name)
                .canonicalize()
                .with_context(|| format!("--encoder '{name}': no such model file"))?
                .display()
                .to_string(),
        ),
        other => other.map(str::to_string),
    };
    Ok(RunConfig {
        observe,
        images: args.images,
        episodes: args.episodes,
        encoder,
        shard: args.shard.as_deref().map(Shard::parse).transpose().context("--shard")?,
        maze_stream: stream,
        episodes_per_file: per_file,
        ..args.who.run_config(&agent, testset, &maze)?
    })
}

/// With `--resume`, flags that change the configuration must agree with the run's manifest
/// (a resumed run keeps its configuration); a flag left at its default is no conflict.
fn refuse_conflicting_flags(args: &Args, recorded: &RunConfig) -> anyhow::Result<()> {
    #[derive(clap::Parser)]
    struct Defaults {
        #[command(flatten)]
        args: Args,
    }
    let defaults = <Defaults as clap::Parser>::try_parse_from(["record", "--resume", "x"])?.args;
    let mut defaults_config = config_from(&defaults)?;
    let given = config_from(args)?;
    // The episode count's default is the whole test set; the run's own count stands unless given.
    defaults_config.episodes = TESTSET_MAZES;
    let (given, defaults_config, recorded) =
        (serde_json::to_value(&given)?, serde_json::to_value(&defaults_config)?, serde_json::to_value(recorded)?);
    for (key, value) in given.as_object().into_iter().flatten() {
        if Some(value) != defaults_config.get(key) && Some(value) != recorded.get(key) {
            anyhow::bail!(
                "--resume: the flags set {key} to {value}, but the run was recorded with {} (drop the flag: a resumed run keeps its manifest's configuration)",
                recorded.get(key).cloned().unwrap_or_default()
            );
        }
    }
    Ok(())
}

/// How many episodes the maze run in `dir` has committed.
pub(super) fn committed(dir: &Path) -> usize {
    Manifest::load(&dir.join("manifest.json")).map_or(0, |m| m.completed_episodes)
}

/// On Ctrl-C (SIGINT), says how many episodes of the run in `dir` are committed (`committed`
/// reads its manifest) and how to continue it, then exits 130 as an interrupted command does;
/// what was committed stays (a run is committed episode file by episode file, the manifest
/// last).
pub(super) fn say_what_is_committed_on_interrupt(
    dir: &Path,
    episodes: usize,
    bar: &ProgressBar,
    committed: fn(&Path) -> usize,
) {
    let (dir, bar) = (dir.to_path_buf(), bar.clone());
    // Only one handler per process; a second call (none in vsn) would leave the first in place.
    let _ = ctrlc::set_handler(move || {
        let _no_more_commits = vsn::record::hold_manifest_writes();
        bar.finish_and_clear();
        let committed = committed(&dir);
        eprintln!(
            "interrupted: {committed} of {episodes} episodes committed to {}; continue with vsn record --resume {}",
            dir.display(),
            dir.display()
        );
        std::process::exit(130);
    });
}

/// Arguments of `vsn record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: AgentArgs,
    /// Episodes to record: test mazes 0..N, or with --mazes the first N mazes of the stream.
    #[arg(long, default_value_t = TESTSET_MAZES)]
    episodes: usize,
    /// Record a dataset on the run's own seeded maze stream of this size instead of a test set
    /// (vsn-sSIZE, e.g. vsn-s5): maze k comes from SeedTree(seed)/mazes/sSIZE/k, any number of them;
    /// or on a stream of fresh houses (house-chair, house-multi: `vsn house record --stream`).
    #[arg(long, value_name = "NAME", conflicts_with = "testset")]
    mazes: Option<String>,
    /// Episodes per Parquet and MCAP file [default: 1 for a test set, 100 for a maze stream];
    /// above 1, the run is stored in parts (steps/part-N.parquet, episodes/part-N.parquet, log/part-N.mcap).
    #[arg(long, value_name = "N")]
    episodes_per_file: Option<usize>,
    /// Store the observation images (PNG) in the steps table and the MCAP file.
    #[arg(long)]
    images: bool,
    /// Store every observation's embedding by this ONNX encoder (a model file, or
    /// `builtin:tiny`); its SHA-256 goes into the manifest.
    #[arg(long, value_name = "MODEL")]
    encoder: Option<String>,
    /// Render no observations (faster; replay then checks states only).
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

/// The house recording `vsn record --testset house-...` describes: the flags a house run
/// shares with a maze run; the maze-only ones are refused.
fn house_recording(args: &Args) -> anyhow::Result<super::house_record::Recording> {
    let maze_only = [
        ("--episodes-per-file", args.episodes_per_file.is_some()),
        ("--encoder", args.encoder.is_some()),
        ("--no-observe", args.no_observe),
    ];
    super::task::refuse_maze_only(&maze_only)?;
    let (name, config) = args.task.house_task(args.mazes.as_deref())?;
    let (agent, config) = args.who.house_agent(config)?;
    Ok(super::house_record::Recording {
        name,
        config,
        agent,
        seed: args.who.seed,
        // A stream records the episodes asked (100 by default, as a maze stream's first 100).
        episodes: (args.mazes.is_some() || args.episodes != TESTSET_MAZES).then_some(args.episodes),
        stream: args.mazes.is_some(),
        images: args.images,
        shard: args.shard.clone(),
        out: args.out.clone().context("--out")?,
    })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match &args.resume {
        Some(dir) if vsn::objectnav::is_house_run(dir) => {
            return super::house_record::resume(dir, args.who.threads, args.json);
        }
        None if std::iter::once(&args.task.testset)
            .chain(&args.mazes)
            .any(|name| vsn::house::HouseSetName::is_house_name(name)) =>
        {
            return super::house_record::record(house_recording(&args)?, args.who.threads, args.json);
        }
        _ => {}
    }
    let (dir, config, resume) = match &args.resume {
        Some(dir) => {
            let manifest = Manifest::load(&dir.join("manifest.json"))?;
            refuse_conflicting_flags(&args, &manifest.config)?;
            (dir.clone(), manifest.config, true)
        }
        None => (args.out.clone().context("--out")?, config_from(&args)?, false),
    };
    let pool = args.who.pool()?;
    let bar = progress::bar(config.episodes as u64, "record", args.json);
    say_what_is_committed_on_interrupt(&dir, config.episode_range().len(), &bar, committed);
    let manifest = pool.install(|| record(&dir, config, resume, &|| bar.inc(1)))?;
    bar.finish_and_clear();
    let hash = manifest.content_hash.clone().unwrap_or_default();
    if args.json {
        let doc =
            json!({"run": dir.display().to_string(), "episodes": manifest.completed_episodes, "content_hash": hash});
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&format!(
            "recorded {} episodes of {} to {}\ncontent hash {hash}\n",
            manifest.completed_episodes,
            manifest.config.testset,
            dir.display()
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}
