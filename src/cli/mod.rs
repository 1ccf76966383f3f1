//! Subcommands, one file each; exit codes: 0 ok, 1 a difference or failed check, 2 bad input.

mod bench;
mod eval;
mod progress;
mod rollout;
mod task;
mod testset;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Reproducible visual semantic navigation: the paper's maze benchmark, deterministic.
#[derive(Debug, Parser)]
#[command(name = "vsn", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List a test set's mazes and its fingerprint.
    Testset(testset::Args),
    /// Run an agent on every maze of a test set and print the paper's metrics.
    Eval(eval::Args),
    /// Play one test maze with given actions; print one JSON line per step.
    Rollout(rollout::Args),
    /// Measure environment throughput.
    Bench(bench::Args),
}

/// Writes text to standard output, returning an error (not panicking) if it is closed.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// Whether an error is a closed standard output (`vsn testset paper-s5 | head`), which ends
/// the command normally.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.downcast_ref::<std::io::Error>()
        .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Testset(args) => testset::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Rollout(args) => rollout::run(args),
        Command::Bench(args) => bench::run(args),
    }
}
