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
    /// Golden file to write (a new file, outside the run directory).
    #[arg(long)]
    out: PathBuf,
    /// Overwrite `--out` if it exists (never a file of the run itself).
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let golden = golden_of(&args.run)?;
    let inside = |p: &std::path::Path| {
        let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        match (parent.canonicalize(), args.run.canonicalize()) {
            (Ok(a), Ok(b)) => a.starts_with(b),
            _ => false,
        }
    };
    if inside(&args.out) {
        anyhow::bail!("--out '{}' is inside the run directory; write the golden file elsewhere", args.out.display());
    }
    if args.out.exists() && !args.force {
        anyhow::bail!(
            "--out '{}' already exists (accepted: a new file, or --force to overwrite it)",
            args.out.display()
        );
    }
    let text = serde_json::to_string_pretty(&golden)?;
    std::fs::write(&args.out, text + "\n").with_context(|| format!("writing '{}'", args.out.display()))?;
    Ok(ExitCode::SUCCESS)
}
