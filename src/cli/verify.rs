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

/// The human-readable verdict: what was checked, the first problem (and how many more), extra
/// files, and whether the run is incomplete.
pub fn summary(run: &Path, report: &IntegrityReport) -> String {
    let mut out = String::new();
    let _ = match report.problems.first() {
        Some(p) => {
            let more = report.problems.len() - 1;
            let tail = if more > 0 { format!(" (and {more} more problems)") } else { String::new() };
            writeln!(out, "DAMAGED {}: {p}{tail}", run.display())
        }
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
