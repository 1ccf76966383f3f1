//! `vsn golden RUN --out FILE`: a run's compact golden summary (per-episode hashes and
//! metrics), for `vsn replay NEW --diff FILE` in CI.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::replay::golden_of;

/// Arguments of `vsn golden`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    run: PathBuf,
    /// Golden file to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let golden = golden_of(&args.run)?;
    let text = serde_json::to_string_pretty(&golden)?;
    std::fs::write(&args.out, text + "\n").with_context(|| format!("writing '{}'", args.out.display()))?;
    Ok(ExitCode::SUCCESS)
}
