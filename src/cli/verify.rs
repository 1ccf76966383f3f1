//! `vsn verify RUN`: a recorded run's integrity without re-executing it. Exit 0: complete and
//! intact; 1: something is wrong (the first problem is named); 2: not a readable run;
//! 3: intact so far but incomplete.

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use vsn::record::{IntegrityReport, verify_run};

/// Arguments of `vsn verify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    run: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Exit status of an intact but incomplete run.
pub const INCOMPLETE: u8 = 3;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if vsn::record::is_training_run(&args.run) {
        return verify_training_run(&args.run, args.json);
    }
    if vsn::objectnav::is_house_run(&args.run) {
        return super::house::verify_run(&args.run, args.json);
    }
    let report = verify_run(&args.run)?;
    if args.json {
        let doc = serde_json::json!({"ok": report.ok(), "complete": report.complete(), "report": report});
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&summary(&args.run, &report))?;
    }
    Ok(exit_code(&report))
}

/// The exit status a report calls for.
pub fn exit_code(report: &IntegrityReport) -> ExitCode {
    if !report.ok() {
        ExitCode::from(1)
    } else if !report.complete() {
        ExitCode::from(INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    }
}

/// `DAMAGED RUN: the first problem (and N more problems)`, when there are problems.
fn damaged(run: &Path, problems: &[impl std::fmt::Display]) -> Option<String> {
    let first = problems.first()?;
    let more = problems.len() - 1;
    let tail = if more > 0 { format!(" (and {more} more problems)") } else { String::new() };
    Some(format!("DAMAGED {}: {first}{tail}", run.display()))
}

/// The human-readable verdict: what was checked, the first problem (and how many more), extra
/// files, and whether the run is incomplete.
pub fn summary(run: &Path, report: &IntegrityReport) -> String {
    let mut out = String::new();
    let _ = match damaged(run, &report.problems) {
        Some(line) => writeln!(out, "{line}"),
        None => writeln!(
            out,
            "verified {}: {} files ({} bytes), {} episodes, {} steps, {} images, {} embeddings",
            run.display(),
            report.files,
            report.bytes,
            report.completed,
            report.steps,
            report.images,
            report.embeddings
        ),
    };
    for extra in &report.extra {
        let _ = writeln!(out, "extra file not part of the run: {extra}");
    }
    if report.ok() && !report.complete() {
        let _ = writeln!(
            out,
            "incomplete: {} of {} episodes (finish it with vsn record --resume {})",
            report.completed,
            report.episodes,
            run.display()
        );
    }
    out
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
    Ok(if !report.ok() {
        ExitCode::from(1)
    } else if !report.complete() {
        ExitCode::from(INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    })
}

/// `vsn verify` of a training run in a build without training.
#[cfg(not(feature = "train"))]
pub fn verify_training_run(run: &Path, _json: bool) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{} is a training run; this vsn was built without the 'train' feature", run.display())
}

/// The human-readable verdict on a training run.
#[cfg(feature = "train")]
pub fn training_summary(run: &Path, report: &vsn::train::TrainIntegrity) -> String {
    let mut out = String::new();
    let _ = match damaged(run, &report.problems) {
        Some(line) => writeln!(out, "{line}"),
        None => writeln!(
            out,
            "verified training run {}: {} updates recorded, {} checkpointed ({} checkpoints), {} update files ({} bytes){}",
            run.display(),
            report.updates_recorded,
            report.updates_committed,
            report.checkpoints.len(),
            report.files,
            report.bytes,
            if report.steps_recorded { "" } else { "; no step records (checkpoints and updates only)" }
        ),
    };
    if !report.provisional.is_empty() {
        let _ = writeln!(
            out,
            "{} update files after the last checkpoint are provisional (a resume redoes them)",
            report.provisional.len()
        );
    }
    for extra in &report.extra {
        let _ = writeln!(out, "extra file not part of the run: {extra}");
    }
    if report.ok() && !report.complete() {
        let _ = writeln!(
            out,
            "incomplete: {} of {} updates (continue it with vsn train --resume {})",
            report.updates_committed,
            report.updates_planned,
            run.display()
        );
    }
    out
}
