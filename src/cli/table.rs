//! `vsn table RUN...`: the paper's Table II grid from training runs: each run's latest
//! checkpoint (or a given checkpoint) evaluated on the 100 test mazes under its own task (its
//! reward function, steps and step limit), one row per run with its reward function and
//! exploration strategy.

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use serde_json::json;
use vsn::agent::{AgentKind, Selection, TrainedPolicy};
use vsn::eval::{Evaluation, evaluate};
use vsn::record::{Run, record};
use vsn::task::maze::RunConfig;
use vsn::task::{Maze, RunSettings, Summary};
use vsn::train::{TrainConfig, read_manifest, read_updates};
use vsn::world::TestSetName;

use super::progress;

/// Arguments of `vsn table`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Training runs (each evaluated at its latest checkpoint) or checkpoints
    /// (RUN/checkpoints/update-NNNNNN.safetensors).
    #[arg(required = true, value_name = "RUN")]
    runs: Vec<PathBuf>,
    /// Test set [default: paper-sN for a run trained on N×N mazes (N = 3 or 5), else vsn-sN].
    #[arg(long)]
    testset: Option<String>,
    /// How the policies pick actions (the paper's evaluator: egreedy:0.2).
    #[arg(long, default_value = "egreedy:0.2")]
    mode: String,
    /// Root seed of the evaluations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Also record each evaluation as a run, OUT/NAME (NAME: the training run's folder name),
    /// and write the table to OUT/table.md.
    #[arg(long, value_name = "OUT")]
    out: Option<PathBuf>,
    /// Print JSON (one object per row).
    #[arg(long)]
    json: bool,
}

/// One row of the grid.
struct Row {
    name: String,
    config: TrainConfig,
    env_steps: Option<i64>,
    report: Evaluation<Maze>,
    summary: Summary,
}

/// The exploration column: how the run chose actions while training.
fn exploration(config: &TrainConfig) -> String {
    let e = &config.epsilon;
    match config.selection.as_str() {
        "egreedy" => format!("ε-greedy ({} → {})", e.start, e.floor),
        "egreedy-sample" => format!("ε-greedy, sampling ({} → {})", e.start, e.floor),
        "sample" => "No (sampling)".to_string(),
        "argmax" => "No".to_string(),
        other => other.to_string(),
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mode = Selection::parse(&args.mode).context("--mode")?;
    if args.threads > super::common::MAX_THREADS {
        anyhow::bail!("--threads: {} is out of range (accepted: 0 to {})", args.threads, super::common::MAX_THREADS);
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    }
    let mut rows = Vec::new();
    for path in &args.runs {
        let policy = TrainedPolicy::load(path)?;
        let dir = policy.run.clone();
        let config = read_manifest(&dir).with_context(|| format!("{} is not a training run", path.display()))?.config;
        let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string());
        let Some(task) = &config.task else {
            anyhow::bail!(
                "{}: trained on houses; vsn table grids maze runs (accepted: maze training runs; evaluate this one with vsn eval --testset house-chair --checkpoint {})",
                path.display(),
                path.display()
            );
        };
        let testset_name = args.testset.clone().unwrap_or_else(|| {
            let n = task.size;
            if n == 3 || n == 5 { format!("paper-s{n}") } else { format!("vsn-s{n}") }
        });
        let testset = TestSetName::parse(&testset_name).context("--testset")?;
        let maze = config.maze()?;
        if testset.size != maze.size {
            anyhow::bail!(
                "{}: trained on {}x{} mazes, {testset_name} has {}x{}",
                name,
                maze.size,
                maze.size,
                testset.size,
                testset.size
            );
        }
        let updates =
            policy.checkpoint.file_stem().and_then(|s| s.to_str()?.strip_prefix("update-")?.parse::<usize>().ok());
        let env_steps = updates.and_then(|u| {
            let rows = read_updates(&dir.join("updates.parquet")).ok()?;
            Some(rows.get(u.checked_sub(1)?)?.env_steps)
        });
        let agent = AgentKind::Policy(Arc::new(policy), mode);
        let run = RunConfig::of(&agent, args.seed, testset, &maze)?;
        let bar = progress::bar(vsn::world::TESTSET_MAZES as u64, &name, args.json);
        let report = match &args.out {
            Some(out) => {
                let target = out.join(&name);
                pool.install(|| record::<Maze>(&target, run, Some(agent), &|| bar.inc(1)))?;
                Evaluation::of_run(&Run::open(&target)?)?
            }
            None => pool.install(|| evaluate::<Maze>(&run, Some(agent), &|| bar.inc(1)))?,
        };
        bar.finish_and_clear();
        let summary = report.summary();
        rows.push(Row { name, config, env_steps, report, summary });
    }
    let table = markdown(&rows, &args.mode);
    if let Some(out) = &args.out {
        std::fs::write(out.join("table.md"), &table).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        let mut text = String::new();
        for r in &rows {
            let s = &r.summary;
            let stat = |k: &str| json!(s.get(k));
            let doc = json!({
                "run": r.name, "checkpoint": r.report.config.agent_label(), "testset": r.report.config.testset,
                "fingerprint": r.report.fingerprint, "mode": args.mode, "seed": args.seed,
                "reward_function": reward_function(&r.config), "exploration": exploration(&r.config),
                "env_steps": r.env_steps, "episodes": s.episodes, "success": stat("success"), "spe": stat("spe"),
                "reward": stat("reward"), "spl": stat("spl"), "dtg": stat("dtg"),
            });
            writeln!(text, "{doc}")?;
        }
        super::emit(&text)?;
    } else {
        super::emit(&table)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The reward function a maze run trained with.
fn reward_function(config: &TrainConfig) -> &str {
    config.task.as_ref().map_or("-", |t| t.reward.as_str())
}

/// The grid as a Markdown table, Table II's columns first.
fn markdown(rows: &[Row], mode: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| run | reward function | exploration | success | SPE | reward | SPL | DTG | trained env steps |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let stat = |k: &str| r.summary.get(k).map_or_else(|| "-".to_string(), |s| s.display());
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            reward_function(&r.config),
            exploration(&r.config),
            stat("success"),
            stat("spe"),
            stat("reward"),
            stat("spl"),
            stat("dtg"),
            r.env_steps.map_or_else(|| "-".to_string(), |n| n.to_string())
        );
    }
    let testsets: Vec<&str> = rows.iter().map(|r| r.report.config.testset.as_str()).collect();
    let _ = writeln!(
        out,
        "\nEvaluated with {mode} on {} (100 test mazes each, seed {}).",
        testsets.join(", "),
        rows.first().map_or(0, |r| r.report.config.seed)
    );
    out
}
