//! `vsn replay RUN [--diff OTHER]`: re-execute and verify a run, or compare two runs.

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use vsn::record::Manifest;
use vsn::replay::{diff, verify};

use super::progress;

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
    /// Skip the integrity check (`vsn verify`) that runs first.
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

/// Runs `vsn verify`'s checks on a run directory; `Some(exit)` when replay must stop there.
fn integrity_first(args: &Args, run: &std::path::Path) -> anyhow::Result<Option<ExitCode>> {
    if args.no_verify || !run.is_dir() {
        return Ok(None);
    }
    let report = vsn::record::verify_run(run)?;
    if report.ok() {
        return Ok(None);
    }
    if args.json {
        super::emit(&format!("{}\n", serde_json::json!({"ok": false, "integrity": report})))?;
    } else {
        super::emit(&super::verify::summary(run, &report))?;
    }
    Ok(Some(ExitCode::from(1)))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let training = vsn::record::is_training_run(&args.run);
    if !training && (args.from_update != 0 || args.updates.is_some()) {
        anyhow::bail!(
            "--from-update and --updates replay part of a training run; {} is not one (no train.json)",
            args.run.display()
        );
    }
    if training {
        return run_training(&args);
    }
    let house = |p: &std::path::Path| vsn::objectnav::is_house_run(p) || vsn::objectnav::is_house_golden(p);
    if let Some(other) = &args.diff
        && house(&args.run) != house(other)
    {
        anyhow::bail!(
            "--diff: {} and {} are not both house runs (or house goldens) or both maze ones",
            args.run.display(),
            other.display()
        );
    }
    if vsn::objectnav::is_house_run(&args.run) {
        if args.encoder.is_some() || args.tolerance != 0.0 {
            anyhow::bail!(
                "--encoder and --tolerance apply to recorded maze runs; {} is a house run (accepted: vsn replay RUN [--diff OTHER] [--no-verify] [--json])",
                args.run.display()
            );
        }
        return match &args.diff {
            Some(other) => {
                for side in [&args.run, other].into_iter().filter(|p| p.is_dir() && !args.no_verify) {
                    if let Some(problem) = vsn::objectnav::verify_house_run(side)?.first() {
                        eprintln!("{}: not intact: {problem}", side.display());
                        return Ok(ExitCode::from(1));
                    }
                }
                print_diff(args.json, &vsn::objectnav::diff_house(&args.run, other)?)
            }
            None if args.no_verify => {
                anyhow::bail!("--no-verify: a house run's replay always verifies it first (accepted with --diff)")
            }
            None => super::house::replay_run(&args.run, args.json),
        };
    }
    for side in std::iter::once(&args.run).chain(&args.diff) {
        if let Some(code) = integrity_first(&args, side)? {
            return Ok(code);
        }
    }
    match &args.diff {
        Some(other) => run_diff(&args, other),
        None => run_verify(&args),
    }
}

fn run_verify(args: &Args) -> anyhow::Result<ExitCode> {
    let manifest = Manifest::load(&args.run.join("manifest.json"))?;
    let bar = progress::bar(manifest.completed_episodes as u64, "replay", args.json);
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        anyhow::bail!("--tolerance: {} is not a finite number of at least 0", args.tolerance);
    }
    let report = verify(&args.run, args.encoder.as_deref(), args.tolerance, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let hash_ok = report.recorded_content_hash.as_ref().is_none_or(|h| *h == report.replayed_content_hash);
    let ok = report.divergence.is_none() && hash_ok;
    let incomplete = manifest.completed_episodes < manifest.config.episode_range().len();
    if args.json {
        super::emit(&format!("{}\n", serde_json::json!({"ok": ok, "complete": !incomplete, "report": report})))?;
    } else {
        let mut out = String::new();
        if let Some(external) = &manifest.config.external {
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
        if incomplete {
            writeln!(
                out,
                "incomplete: {} of {} episodes (finish it with vsn record --resume {})",
                manifest.completed_episodes,
                manifest.config.episode_range().len(),
                args.run.display()
            )?;
        }
        super::emit(&out)?;
    }
    Ok(if !ok {
        ExitCode::from(1)
    } else if incomplete {
        ExitCode::from(super::verify::INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    })
}

fn run_diff(args: &Args, other: &std::path::Path) -> anyhow::Result<ExitCode> {
    print_diff(args.json, &diff(&args.run, other)?)
}

/// Prints a diff's verdict (JSON with `json`); exit 0 when identical, else 1.
fn print_diff(json: bool, report: &vsn::replay::DiffReport) -> anyhow::Result<ExitCode> {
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
            if let Some([r, l, s, spl, dtg]) = e.deltas {
                write!(out, " (Δreturn {r:+.4}, Δsteps {l:+}, Δsuccess {s:+}, ΔSPL {spl:+.4}, ΔDTG {dtg:+.4})")?;
            }
            writeln!(out)?;
        }
        super::emit(&out)?;
    }
    Ok(if report.identical { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// Replays a training run: its integrity first, then updates re-executed from a checkpoint.
#[cfg(feature = "train")]
fn run_training(args: &Args) -> anyhow::Result<ExitCode> {
    if args.diff.is_some() || args.encoder.is_some() {
        anyhow::bail!("--diff and --encoder apply to recorded runs; {} is a training run", args.run.display());
    }
    if !args.no_verify {
        let integrity = vsn::train::verify_training(&args.run)?;
        if !integrity.ok() {
            if args.json {
                super::emit(&format!("{}\n", serde_json::json!({"ok": false, "integrity": integrity})))?;
            } else {
                super::emit(&super::verify::training_summary(&args.run, &integrity))?;
            }
            return Ok(ExitCode::from(1));
        }
    }
    let recorded = vsn::train::read_updates(&args.run.join("updates.parquet"))?.len();
    let total = args.updates.unwrap_or(recorded.saturating_sub(args.from_update));
    let bar = progress::bar(total as u64, "replay", args.json);
    let report = vsn::train::replay_training(&args.run, args.from_update, args.updates, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let ok = report.divergence.is_none();
    let planned = vsn::train::read_manifest(&args.run)?.config.updates;
    let committed = vsn::train::checkpoints(&args.run)?.last().copied().unwrap_or(0);
    let complete = committed == planned;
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
                args.run.display()
            )?;
        }
        super::emit(&out)?;
    }
    Ok(if !ok {
        ExitCode::from(1)
    } else if !complete {
        ExitCode::from(super::verify::INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    })
}

/// Replaying a training run needs the training feature.
#[cfg(not(feature = "train"))]
fn run_training(args: &Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{} is a training run; this vsn was built without the 'train' feature", args.run.display())
}
