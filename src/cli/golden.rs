//! `vsn golden RUN --out FILE`: a run's compact golden summary (per-episode hashes and
//! measures), for `vsn replay NEW --diff FILE` in CI; `vsn golden TRAINING_RUN --out DIR`: a
//! golden copy of a training run (one checkpoint, its train.json and updates table), which
//! `vsn verify` passes as such.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::record::{golden_of, open_run, verify_run_with};

use super::common::integrity_summary;

/// Arguments of `vsn golden`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    run: PathBuf,
    /// Golden file to write (a new file, outside the run directory); for a training run, the
    /// golden copy's folder (a new one).
    #[arg(long)]
    out: PathBuf,
    /// For a training run: the checkpoint to keep, by its update count [default: the latest].
    #[arg(long, value_name = "N")]
    checkpoint: Option<usize>,
    /// For a training run: keep the parameters alone, without Adam's moments (a third of the
    /// weights file; evaluation and replay from update 0 need no more).
    #[arg(long)]
    parameters_only: bool,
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
    if (args.checkpoint.is_some() || args.parameters_only) && !vsn::record::is_training_run(&args.run) {
        anyhow::bail!(
            "--checkpoint and --parameters-only are for a training run's golden copy; {} is a recorded run",
            args.run.display()
        );
    }
    let (text, episodes) = vsn::on_run!(open_run(&args.run)?, run => {
        // A golden is what later runs are judged by: it is only made from a run that verifies.
        if !args.no_verify {
            let bar = super::progress::bar(run.manifest.completed_episodes as u64, "verify", false);
            let report = verify_run_with(&run, true, &|| bar.inc(1));
            bar.finish_and_clear();
            if !report.ok() {
                super::emit(&integrity_summary(&args.run, &report))?;
                eprintln!("vsn: no golden written: {} does not verify (or give --no-verify)", args.run.display());
                return Ok(ExitCode::from(1));
            }
        }
        let golden = golden_of(&run)?;
        (serde_json::to_string_pretty(&golden)?, golden.episodes.len())
    }, dir => return training_copy(&args, &dir));
    std::fs::write(&args.out, text + "\n").with_context(|| format!("writing '{}'", args.out.display()))?;
    super::emit(&format!("wrote golden {} ({episodes} episodes of {})\n", args.out.display(), args.run.display()))?;
    Ok(ExitCode::SUCCESS)
}

/// The golden copy of a training run.
#[cfg(feature = "train")]
fn training_copy(args: &Args, dir: &std::path::Path) -> anyhow::Result<ExitCode> {
    if args.force || args.no_verify {
        anyhow::bail!(
            "--force and --no-verify are for recorded runs' golden files; a golden copy is always a new, checked folder"
        );
    }
    super::interrupt::on_interrupt(super::interrupt::Kept::Output(args.out.clone()), None);
    let state = vsn::train::write_golden_copy(dir, args.checkpoint, &args.out, args.parameters_only)?;
    super::emit(&format!(
        "wrote golden copy {} of {}: checkpoint {} (parameters {})\n",
        args.out.display(),
        dir.display(),
        state.updates_done,
        state.params_sha256
    ))?;
    Ok(ExitCode::SUCCESS)
}

/// Golden copies of training runs need the training feature.
#[cfg(not(feature = "train"))]
fn training_copy(_args: &Args, dir: &std::path::Path) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{} is a training run; this vsn was built without the 'train' feature", dir.display())
}
