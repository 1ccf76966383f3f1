//! `vsn merge SHARD... --out RUN`: combines shard runs (`vsn record --shard K/N`) of any task
//! into the run one machine would have recorded (same tables, content hash and goldens).

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;
use vsn::record::{Run, merge, open_run};
use vsn::task::{RunSettings, Task};

use super::{interrupt, progress};

/// Arguments of `vsn merge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The shard run directories, in any order.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// The merged run directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// Merges the shards of task `T` (the first one's, `first`; every other is opened as a run of
/// `T`) into `args.out`.
fn merge_runs<T: Task>(args: &Args, first: Run<T>) -> anyhow::Result<ExitCode> {
    let mut shards = vec![first];
    for dir in &args.shards[1..] {
        shards.push(Run::<T>::open(dir)?);
    }
    let total = shards[0].manifest.config.episodes() as u64;
    // Each episode verified in its shard, then written.
    let bar = progress::bar(2 * total, "merge", args.json);
    // An interrupted merge keeps its committed parts; recording the rest gives the merged run.
    interrupt::on_interrupt(interrupt::Kept::Episodes { dir: args.out.clone(), episodes: total as usize }, Some(&bar));
    let manifest = merge::<T>(&shards, &args.out, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let hash = manifest.content_hash.clone().unwrap_or_default();
    if args.json {
        let doc = json!({"run": args.out.display().to_string(), "episodes": manifest.completed_episodes, "content_hash": hash});
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&format!(
            "merged {} shards, {} episodes of {}, into {}\ncontent hash {hash}\n",
            shards.len(),
            manifest.completed_episodes,
            manifest.config.episodes_name(),
            args.out.display()
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    vsn::on_run!(open_run(&args.shards[0])?, first => merge_runs(&args, first), dir => anyhow::bail!(
        "{} is a training run (accepted: shard runs of vsn record --shard K/N)",
        dir.display()
    ))
}
