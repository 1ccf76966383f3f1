//! `vsn golden RUN --out FILE`: a run's compact golden summary (per-episode hashes and
//! measures), for `vsn replay NEW --diff FILE` in CI.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::record::{golden_of, open_run, verify_run};

use super::common::integrity_summary;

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
    /// Skip the integrity check (`vsn verify`) that runs first.
    #[arg(long)]
    no_verify: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if vsn::record::inside_run(&args.run, &args.out) {
        anyhow::bail!("--out '{}' is inside the run directory; write the golden file elsewhere", args.out.display());
    }
    if args.out.exists() && !args.force {
        anyhow::bail!(
            "--out '{}' already exists (accepted: a new file, or --force to overwrite it)",
            args.out.display()
        );
    }
    let (text, episodes) = vsn::on_run!(open_run(&args.run)?, run => {
        // A golden is what later runs are judged by: it is only made from a run that verifies.
        let report = verify_run(&run);
        if !args.no_verify && !report.ok() {
            super::emit(&integrity_summary(&args.run, &report))?;
            eprintln!("vsn: no golden written: {} does not verify (or give --no-verify)", args.run.display());
            return Ok(ExitCode::from(1));
        }
        let golden = golden_of(&run)?;
        (serde_json::to_string_pretty(&golden)?, golden.episodes.len())
    }, dir => anyhow::bail!("{} is a training run (accepted: a recorded run)", dir.display()));
    std::fs::write(&args.out, text + "\n").with_context(|| format!("writing '{}'", args.out.display()))?;
    super::emit(&format!("wrote golden {} ({episodes} episodes of {})\n", args.out.display(), args.run.display()))?;
    Ok(ExitCode::SUCCESS)
}
