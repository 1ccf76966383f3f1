//! `vsn merge SHARD... --out RUN`: combines shard runs (`vsn record --shard K/N`) into the run
//! one machine would have recorded (same tables, content hash and goldens).

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::progress;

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

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let shards: Vec<&std::path::Path> = args.shards.iter().map(PathBuf::as_path).collect();
    if shards.first().is_some_and(|d| vsn::objectnav::is_house_run(d)) {
        return super::house_record::merge(&shards, &args.out, args.json);
    }
    let total = shards
        .first()
        .and_then(|d| vsn::record::Manifest::load(&d.join("manifest.json")).ok())
        .map_or(0, |m| m.config.episodes as u64);
    let bar = progress::bar(total, "merge", args.json);
    let manifest = vsn::record::merge(&shards, &args.out, &|| bar.inc(1))?;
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
            manifest.config.testset,
            args.out.display()
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}
