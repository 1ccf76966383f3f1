//! Subcommands, one file each; exit codes: 0 ok, 1 a difference or failed check, 2 bad input,
//! 3 an intact but incomplete run (`verify`, `replay`).

mod bench;
mod common;
mod compare;
mod encode;
mod eval;
mod export;
mod golden;
mod house;
pub mod interrupt;
mod merge;
mod progress;
mod record;
mod render;
mod replay;
mod report;
mod rollout;
#[cfg(feature = "train")]
mod table;
mod testset;
mod throughput;
#[cfg(feature = "train")]
mod train;
mod verify;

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
    /// List a test set's mazes (or houses and episodes) and its fingerprint.
    Testset(testset::Args),
    /// Run an agent on every episode of a test set (mazes or houses) and print its results.
    Eval(eval::Args),
    /// Play one test maze with given actions; print one JSON line per step.
    Rollout(rollout::Args),
    /// Record a run: manifest, MCAP log and Parquet tables, replayable.
    Record(record::Args),
    /// Combine shard runs into the run one machine would have recorded.
    Merge(merge::Args),
    /// Check a recorded run's files without re-executing it.
    Verify(verify::Args),
    /// Re-execute a recorded run and verify every step, or diff it against another.
    Replay(replay::Args),
    /// Write a run's golden summary (per-episode hashes and metrics).
    Golden(golden::Args),
    /// Embed observations or images with an ONNX encoder, to Parquet.
    Encode(encode::Args),
    /// Train the paper's actor-critic with PPO (a TOML config; see configs/).
    #[cfg(feature = "train")]
    Train(train::Args),
    /// The paper's tables (Table II's grid, Table III's rows): training runs' checkpoints
    /// evaluated on a test set, a row per run and mode.
    #[cfg(feature = "train")]
    Table(table::Args),
    /// Compare two evaluations (or groups of training seeds) on the same test episodes: paired
    /// tests and intervals, and a verdict.
    Compare(compare::Args),
    /// An HTML report over runs: the paper's table, per-maze charts, trajectories, manifests.
    Report(report::Args),
    /// Export a run in another tool's format (LeRobot v3.0, Minari, Rerun), or a trained policy
    /// as an ONNX model.
    Export(export::Args),
    /// Write PNGs of the agent's view or the top-down map.
    Render(render::Args),
    /// Measure environment throughput.
    Bench(bench::Args),
    /// What is particular to the indoor ObjectNav task: pictures, frame throughput, imported scenes.
    House(house::Args),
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
    err.downcast_ref::<std::io::Error>().is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
}

/// The exit status of a command that failed with `err`: 1 when it found a damaged run (as
/// `vsn verify` does), 2 for every other bad input.
pub fn failure_status(err: &anyhow::Error) -> u8 {
    use vsn::record::RecordError;
    let damaged = |e: &RecordError| matches!(e, RecordError::Damaged { .. });
    let found = err.chain().any(|e| {
        if let Some(e) = e.downcast_ref::<RecordError>() {
            return damaged(e);
        }
        if let Some(vsn::report::ReportError::Run(e)) = e.downcast_ref() {
            return damaged(e);
        }
        #[cfg(feature = "train")]
        if let Some(vsn::train::TrainError::Record(e)) = e.downcast_ref() {
            return damaged(e);
        }
        false
    });
    if found { 1 } else { 2 }
}

/// The text of a file, or of standard input for `-`.
pub fn read_input(source: &str) -> anyhow::Result<String> {
    use anyhow::Context;
    use std::io::Read;
    if source == "-" {
        let mut text = String::new();
        std::io::stdin().read_to_string(&mut text).context("reading standard input")?;
        Ok(text)
    } else {
        std::fs::read_to_string(source).with_context(|| format!("reading '{source}'"))
    }
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Testset(args) => testset::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Rollout(args) => rollout::run(args),
        Command::Record(args) => record::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Verify(args) => verify::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Golden(args) => golden::run(args),
        Command::Encode(args) => encode::run(args),
        #[cfg(feature = "train")]
        Command::Train(args) => train::run(args),
        #[cfg(feature = "train")]
        Command::Table(args) => table::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Report(args) => report::run(args),
        Command::Export(args) => export::run(args),
        Command::Render(args) => render::run(args),
        Command::Bench(args) => bench::run(args),
        Command::House(args) => house::run(args),
    }
}
