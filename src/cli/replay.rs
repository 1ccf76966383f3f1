//! `vsn replay RUN [--diff OTHER]`: re-execute and verify a run of any task (or a training
//! run), or compare two runs (or a run and a golden file).

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use vsn::record::{IntegrityReport, Run, Side, open_run, open_side, verify_run_beside, verify_run_with};
use vsn::replay::{DiffReport, diff, replay};
use vsn::task::{RunSettings, Task};

use super::common::{exit_code, incomplete_line, integrity_summary};
use super::{interrupt, progress};

/// Arguments of `vsn replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The run directory.
    run: PathBuf,
    /// Compare with another run directory or a golden file instead of re-executing.
    #[arg(long, value_name = "OTHER")]
    diff: Option<PathBuf>,
    /// The encoder to re-encode with, for runs recorded with one (default: the manifest's).
    #[arg(long, value_name = "MODEL")]
    encoder: Option<String>,
    /// Largest accepted difference in embedding values and in a policy's probabilities and
    /// values (0: bit for bit).
    #[arg(long, default_value_t = 0.0)]
    tolerance: f32,
    /// Skip the integrity check (`vsn verify`) that runs first (for a run of episodes, beside the replay).
    #[arg(long)]
    no_verify: bool,
    /// For a training run: re-execute from this update (0, or one with a checkpoint).
    #[arg(long, value_name = "K", default_value_t = 0)]
    from_update: usize,
    /// For a training run: re-execute this many updates [default: every recorded one after
    /// --from-update].
    #[arg(long, value_name = "N")]
    updates: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `vsn verify`'s checks on a run; `Some(exit)` when the replay must stop there.
fn integrity_first<T: Task>(args: &Args, run: &Run<T>, decode_images: bool) -> anyhow::Result<Option<ExitCode>> {
    if args.no_verify {
        return Ok(None);
    }
    let bar = progress::bar(run.manifest.completed_episodes as u64, "verify", args.json);
    interrupt::on_interrupt(interrupt::Kept::Nothing, Some(&bar));
    let report = verify_run_with(run, decode_images, &|| bar.inc(1));
    bar.finish_and_clear();
    if report.ok() {
        return Ok(None);
    }
    integrity_failed(args, run, &report).map(Some)
}

/// Prints what the integrity check found (JSON with `--json`); exit 1.
fn integrity_failed<T: Task>(args: &Args, run: &Run<T>, report: &IntegrityReport) -> anyhow::Result<ExitCode> {
    if args.json {
        super::emit(&format!("{}\n", serde_json::json!({"ok": false, "integrity": report})))?;
    } else {
        super::emit(&integrity_summary(&run.dir, report))?;
    }
    Ok(ExitCode::from(1))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        anyhow::bail!("--tolerance: {} is not a finite number of at least 0", args.tolerance);
    }
    if let Some(other) = &args.diff {
        return vsn::on_side!(open_side(&args.run)?, left => {
            let right = Side::open(other)?;
            for side in [&left, &right] {
                if let Side::Run(run) = side
                    && let Some(code) = integrity_first(&args, run, true)?
                {
                    return Ok(code);
                }
            }
            print_diff(args.json, &diff(&left, &right)?)
        });
    }
    vsn::on_run!(open_run(&args.run)?, run => {
        if args.from_update != 0 || args.updates.is_some() {
            anyhow::bail!(
                "--from-update and --updates replay part of a training run; {} is not one (no train.json)",
                args.run.display()
            );
        }
        replay_run(&args, &run)
    }, dir => run_training(&args, &dir))
}

/// Re-executes `run` and prints the verdict. Unless `--no-verify`, `vsn verify`'s checks run
/// beside it once the files' hashes hold, and their verdict comes first. They leave the stored
/// images encoded: the replay re-encodes every frame it renders and compares the bytes with the
/// stored ones, which checks what decoding them would.
fn replay_run<T: Task>(args: &Args, run: &Run<T>) -> anyhow::Result<ExitCode> {
    let manifest = &run.manifest;
    let bar = progress::bar(manifest.completed_episodes as u64, "replay", args.json);
    interrupt::on_interrupt(interrupt::Kept::Nothing, Some(&bar));
    let replayed = || replay(run, args.encoder.as_deref(), args.tolerance, &|| bar.inc(1));
    let report = if args.no_verify {
        replayed()?
    } else {
        match verify_run_beside(run, false, &|| (), replayed) {
            (integrity, Some(replayed)) if integrity.ok() => replayed?,
            (integrity, _) => {
                bar.finish_and_clear();
                return integrity_failed(args, run, &integrity);
            }
        }
    };
    bar.finish_and_clear();
    let hash_ok = report.recorded_content_hash.as_ref().is_none_or(|h| *h == report.replayed_content_hash);
    let ok = report.divergence.is_none() && hash_ok;
    let episodes = manifest.config.episode_range().len();
    let complete = manifest.completed_episodes == episodes;
    if args.json {
        super::emit(&format!("{}\n", serde_json::json!({"ok": ok, "complete": complete, "report": report})))?;
    } else {
        let mut out = String::new();
        if let Some(external) = manifest.config.external() {
            writeln!(
                out,
                "actions from the record: the external agent {} {} is not re-run; the world is re-executed from its actions",
                external.name, external.version
            )?;
        }
        match &report.divergence {
            None => writeln!(out, "replayed {} episodes, {} steps: all match", report.episodes, report.steps)?,
            Some(d) => writeln!(out, "DIVERGED at {d}")?,
        }
        if !hash_ok {
            writeln!(
                out,
                "content hash differs: recorded {} replayed {}",
                report.recorded_content_hash.as_deref().unwrap_or("-"),
                report.replayed_content_hash
            )?;
        }
        if !complete {
            writeln!(out, "{}", incomplete_line(&args.run, manifest.completed_episodes, episodes))?;
        }
        super::emit(&out)?;
    }
    Ok(exit_code(ok, complete))
}

/// Prints a diff's verdict (JSON with `json`); exit 0 when identical, else 1.
fn print_diff(json: bool, report: &DiffReport) -> anyhow::Result<ExitCode> {
    if json {
        super::emit(&format!("{}\n", serde_json::to_string(report)?))?;
    } else {
        let mut out = String::new();
        for c in &report.config_differences {
            writeln!(out, "config {c}")?;
        }
        let same = report.episodes.iter().filter(|e| e.verdict == "same").count();
        writeln!(out, "{} episodes: {same} same, {} differ", report.episodes.len(), report.episodes.len() - same)?;
        for e in report.episodes.iter().filter(|e| e.verdict != "same") {
            write!(out, "  episode {}: {}", e.episode, e.verdict)?;
            if let Some(d) = &e.divergence {
                match d.step {
                    Some(s) => write!(out, " at step {s}, {}: {} vs {}", d.field, d.expected, d.got)?,
                    None => write!(out, ", {}: {} vs {}", d.field, d.expected, d.got)?,
                }
            }
            if let Some(deltas) = &e.deltas {
                let shown: Vec<String> =
                    deltas.iter().filter(|(_, d)| *d != 0.0).map(|(n, d)| format!("Δ{n} {d:+.4}")).collect();
                if !shown.is_empty() {
                    write!(out, " ({})", shown.join(", "))?;
                }
            }
            writeln!(out)?;
        }
        super::emit(&out)?;
    }
    Ok(if report.identical { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// Replays a training run: its integrity first, then updates re-executed from a checkpoint.
#[cfg(feature = "train")]
fn run_training(args: &Args, dir: &Path) -> anyhow::Result<ExitCode> {
    if args.encoder.is_some() {
        anyhow::bail!("--encoder applies to recorded runs; {} is a training run", dir.display());
    }
    let integrity = vsn::train::verify_training(dir)?;
    if !args.no_verify && !integrity.ok() {
        if args.json {
            super::emit(&format!("{}\n", serde_json::json!({"ok": false, "integrity": integrity})))?;
        } else {
            super::emit(&super::common::training_summary(dir, &integrity))?;
        }
        return Ok(ExitCode::from(1));
    }
    let recorded = vsn::train::read_updates(&dir.join("updates.parquet"))?.len();
    if let (Some(u), 0) = (integrity.golden, recorded) {
        // A golden copy made without its run's updates table: its files verify, and there is no
        // row to re-execute against.
        if args.json {
            super::emit(&format!("{}\n", serde_json::json!({"ok": true, "complete": true, "integrity": integrity})))?;
        } else {
            super::emit(&format!(
                "{}: a golden: checkpoint {u} only, without its updates table; its files verify and there is nothing to re-execute\n",
                dir.display()
            ))?;
        }
        return Ok(ExitCode::SUCCESS);
    }
    let total = args.updates.unwrap_or(recorded.saturating_sub(args.from_update));
    let bar = progress::bar(total as u64, "replay", args.json);
    interrupt::on_interrupt(interrupt::Kept::Nothing, Some(&bar));
    let report = vsn::train::replay_training(dir, args.from_update, args.updates, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let ok = report.divergence.is_none();
    let (planned, committed) = (integrity.updates_planned, integrity.updates_committed);
    let complete = integrity.complete();
    if args.json {
        super::emit(&format!("{}\n", serde_json::json!({"ok": ok, "complete": complete, "report": report})))?;
    } else {
        let mut out = String::new();
        match &report.divergence {
            None => writeln!(
                out,
                "replayed updates {}..{} ({} env steps): every update row{}{} matches",
                report.from,
                report.to,
                report.steps,
                if report.updates_with_steps > 0 {
                    format!(", every step of {} updates", report.updates_with_steps)
                } else {
                    String::new()
                },
                if report.checkpoints.is_empty() {
                    String::new()
                } else {
                    format!(" and checkpoints {:?}", report.checkpoints)
                }
            )?,
            Some(d) => writeln!(out, "DIVERGED at {d}")?,
        }
        if ok && !complete {
            writeln!(
                out,
                "incomplete: {committed} of {planned} updates (continue it with vsn train --resume {})",
                dir.display()
            )?;
        }
        super::emit(&out)?;
    }
    Ok(exit_code(ok, complete))
}

/// Replaying a training run needs the training feature.
#[cfg(not(feature = "train"))]
fn run_training(_args: &Args, dir: &Path) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{} is a training run; this vsn was built without the 'train' feature", dir.display())
}
