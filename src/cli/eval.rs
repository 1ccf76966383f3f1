//! `vsn eval`: an agent on every episode of a test set (a maze's or a house's), with the task's
//! results table (the paper's, with SPL and DTG; Habitat's measures in a house).

use std::process::ExitCode;

use anyhow::Context;
use vsn::eval::{Evaluation, evaluate};
use vsn::record::{Run, record};

use super::common::{AgentArgs, Storage, TaskArgs, resolve, results, with_resolved};
use super::{interrupt, progress};

/// Arguments of `vsn eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: AgentArgs,
    /// Print a JSON summary instead of the table.
    #[arg(long)]
    json: bool,
    /// With --json, also list every episode.
    #[arg(long, requires = "json")]
    per_episode: bool,
    /// Evaluate only shard K of N of the test set's episodes (a contiguous block), e.g. `0/4`;
    /// the metrics are then the shard's (for the whole table, record shards and `vsn merge` them).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Also record the evaluation as a run directory (as `vsn record` writes it: replayable,
    /// verifiable, reportable).
    #[arg(long, value_name = "RUN", conflicts_with = "shard")]
    out: Option<std::path::PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let shard = args.shard.as_deref().map(vsn::task::Shard::parse).transpose().context("--shard")?;
    if let Some(dir) = &args.out
        && dir.join("manifest.json").exists()
    {
        anyhow::bail!("--out: {} already holds a run (accepted: a new folder)", dir.display());
    }
    let storage = Storage { shard, ..Storage::default() };
    let resolved = resolve(&args.task, &args.who, &storage)?;
    let pool = args.who.pool()?;
    with_resolved!(resolved, T, (config, agent) => {
        let bar = progress::bar(vsn::task::RunSettings::episode_range(&config).len() as u64, "eval", args.json);
        let report: Evaluation<T> = match &args.out {
            Some(dir) => {
                let episodes = vsn::task::RunSettings::episode_range(&config).len();
                interrupt::on_interrupt(interrupt::Kept::Episodes { dir: dir.clone(), episodes }, Some(&bar));
                pool.install(|| record::<T>(dir, config, Some(agent), &|| bar.inc(1)))?;
                Evaluation::of_run(&Run::<T>::open(dir)?)?
            }
            None => {
                interrupt::on_interrupt(interrupt::Kept::Nothing, Some(&bar));
                pool.install(|| evaluate::<T>(&config, Some(agent), &|| bar.inc(1)))?
            }
        };
        bar.finish_and_clear();
        if args.json {
            super::emit(&format!("{}\n", report.table_row(args.per_episode)))?;
        } else {
            super::emit(&results::<T>(&report.config, &report.summary(), &report.fingerprint))?;
        }
    });
    Ok(ExitCode::SUCCESS)
}
