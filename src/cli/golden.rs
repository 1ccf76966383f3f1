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
    /// Skip the integrity check (`vsn verify`) that runs first.
    #[arg(long)]
    no_verify: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let house = vsn::objectnav::is_house_run(&args.run);
    // A golden is what later runs are judged by: it is only made from a run that verifies.
    if !args.no_verify {
        let intact = if house {
            let problems = vsn::objectnav::verify_house_run(&args.run)?;
            problems.iter().for_each(|p| eprintln!("{}: {p}", args.run.display()));
            problems.is_empty()
        } else {
            let report = vsn::record::verify_run(&args.run)?;
            if !report.ok() {
                super::emit(&super::verify::summary(&args.run, &report))?;
            }
            report.ok()
        };
        if !intact {
            eprintln!("vsn: no golden written: {} does not verify (or give --no-verify)", args.run.display());
            return Ok(ExitCode::from(1));
        }
    }
    let text = if house {
        serde_json::to_string_pretty(&vsn::objectnav::house_golden_of(&args.run)?)?
    } else {
        serde_json::to_string_pretty(&golden_of(&args.run)?)?
    };
    if vsn::record::inside_run(&args.run, &args.out) {
        anyhow::bail!("--out '{}' is inside the run directory; write the golden file elsewhere", args.out.display());
    }
    if args.out.exists() && !args.force {
        anyhow::bail!(
            "--out '{}' already exists (accepted: a new file, or --force to overwrite it)",
            args.out.display()
        );
    }
    std::fs::write(&args.out, text + "\n").with_context(|| format!("writing '{}'", args.out.display()))?;
    Ok(ExitCode::SUCCESS)
}
