//! `vsn verify RUN`: a run's integrity without re-executing it, for a recorded run of any task
//! or a training run. Exit 0: complete and intact; 1: something is wrong (the first problem is
//! named); 2: not a readable run; 3: intact so far but incomplete.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use vsn::record::{open_run, verify_run_with};

#[cfg(feature = "train")]
use super::common::training_summary;
use super::common::{exit_code, integrity_summary};
use super::{interrupt, progress};

/// Arguments of `vsn verify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    run: PathBuf,
    /// Leave the stored images encoded: their bytes are still hashed against the manifest and
    /// compared with the log, but their pixels are not matched to the observation hashes (the
    /// quick check of a copy, at the hashing speed; `vsn replay` re-encodes them instead).
    #[arg(long)]
    no_decode: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    vsn::on_run!(open_run(&args.run)?, run => {
        let bar = progress::bar(run.manifest.completed_episodes as u64, "verify", args.json);
        interrupt::on_interrupt(interrupt::Kept::Nothing, Some(&bar));
        let report = verify_run_with(&run, !args.no_decode, &|| bar.inc(1));
        bar.finish_and_clear();
        if args.json {
            let doc = serde_json::json!({"ok": report.ok(), "complete": report.complete(), "report": report});
            super::emit(&format!("{doc}\n"))?;
        } else {
            super::emit(&integrity_summary(&args.run, &report))?;
        }
        Ok(exit_code(report.ok(), report.complete()))
    }, dir => {
        if args.no_decode {
            anyhow::bail!(
                "--no-decode applies to recorded runs, whose stored images it leaves encoded; {} is a training run, which stores none",
                dir.display()
            );
        }
        verify_training_run(&dir, args.json)
    })
}

/// `vsn verify` of a training run (a directory with `train.json`).
#[cfg(feature = "train")]
pub fn verify_training_run(run: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let report = vsn::train::verify_training(run)?;
    if json {
        let doc = serde_json::json!({"ok": report.ok(), "complete": report.complete(), "report": report});
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&training_summary(run, &report))?;
    }
    Ok(exit_code(report.ok(), report.complete()))
}

/// `vsn verify` of a training run in a build without training.
#[cfg(not(feature = "train"))]
pub fn verify_training_run(run: &Path, _json: bool) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{} is a training run; this vsn was built without the 'train' feature", run.display())
}
