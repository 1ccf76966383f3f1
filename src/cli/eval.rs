//! `vsn eval`: an agent on every maze of a test set, the paper's table plus SPL and DTG.

use std::fmt::Write;
use std::process::ExitCode;

use anyhow::Context;
use vsn::eval::{EpisodeRecord, EvalReport, EvalSpec, evaluate};

use super::progress;
use super::task::{AgentArgs, TaskArgs};

/// Arguments of `vsn eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: AgentArgs,
    /// Print a JSON summary instead of the table.
    #[arg(long)]
    json: bool,
    /// With --json, also list every episode.
    #[arg(long, requires = "json")]
    per_episode: bool,
    /// Evaluate only shard K of N of the test mazes (a contiguous block), e.g. `0/4`; the
    /// metrics are then the shard's (for the whole table, record shards and `vsn merge` them).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Also record the evaluation as a run directory (as `vsn record` writes it: replayable,
    /// verifiable, reportable).
    #[arg(long, value_name = "RUN", conflicts_with = "shard")]
    out: Option<std::path::PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if vsn::house::HouseSetName::is_house_name(&args.task.testset) {
        return evaluate_houses(&args);
    }
    let (testset, config) = args.task.resolve()?;
    let shard = args.shard.as_deref().map(vsn::record::Shard::parse).transpose().context("--shard")?;
    let mazes = shard.map(|s| s.range(vsn::world::TESTSET_MAZES, 1));
    let agent = args.who.kind(args.task.observe_size()?)?;
    let config = args.who.observing(&agent, config)?;
    let spec = EvalSpec { testset, config, agent, seed: args.who.seed, mazes: mazes.clone() };
    let pool = args.who.pool()?;
    let bar = progress::bar(mazes.map_or(vsn::world::TESTSET_MAZES, |m| m.len()) as u64, "eval", args.json);
    let report = match &args.out {
        Some(dir) => {
            let run = args.who.run_config(&spec.agent, testset, &spec.config)?;
            super::record::say_what_is_committed_on_interrupt(
                dir,
                run.episode_range().len(),
                &bar,
                super::record::committed,
            );
            pool.install(|| vsn::record::record(dir, run, false, &|| bar.inc(1)))?;
            recorded_report(dir, &spec)?
        }
        None => pool.install(|| evaluate(&spec, &|| bar.inc(1)))?,
    };
    bar.finish_and_clear();
    let s = &report.summary;
    if args.json {
        let mut doc = report.table_row(&spec.config);
        if args.per_episode {
            doc["per_episode"] = serde_json::to_value(&report.episodes)?;
        }
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "{} · agent {} · seed {} · {} episodes · {} reward · {} m / {}° · max {} steps",
            report.testset,
            report.agent,
            report.seed,
            s.episodes,
            spec.config.reward.name(),
            spec.config.forward_step,
            spec.config.turn_step,
            spec.config.max_steps
        )?;
        metric_lines(
            &mut out,
            &[
                ("success rate", s.success),
                ("steps per episode", s.spe),
                ("episode reward", s.reward),
                ("SPL", s.spl),
                ("DTG (m)", s.dtg),
            ],
        );
        writeln!(out, "test set fingerprint {}", report.fingerprint)?;
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `vsn eval --testset house-...`: the house evaluation of `vsn house eval` with the flags the
/// two share (the maze-only ones refused).
fn evaluate_houses(args: &Args) -> anyhow::Result<ExitCode> {
    if args.shard.is_some() {
        anyhow::bail!(
            "--shard: a house evaluation is not sharded (accepted: vsn record --testset {} --shard K/N, then vsn merge)",
            args.task.testset
        );
    }
    let (name, config) = args.task.house_task(None)?;
    let (agent, config) = args.who.house_agent(config)?;
    super::house::evaluate_houses(super::house::HouseEvaluation {
        name,
        config,
        agent,
        seed: args.who.seed,
        threads: args.who.threads,
        json: args.json,
        per_episode: args.per_episode,
        out: args.out.clone(),
    })
}

/// A metric table's rows: each name padded to 20 columns, then `mean ± std`.
pub(super) fn metric_lines(out: &mut String, rows: &[(&str, vsn::env::Stat)]) {
    for (name, stat) in rows {
        out.push_str(&format!("  {name:<20}{}\n", stat.display()));
    }
}

/// The evaluation report of the run just recorded in `dir` (the same numbers `evaluate` gives).
pub(super) fn recorded_report(dir: &std::path::Path, spec: &EvalSpec) -> anyhow::Result<EvalReport> {
    let manifest = vsn::record::Manifest::load(&dir.join("manifest.json"))?;
    let rows = vsn::record::read_committed_rows(dir, &manifest)?;
    let episodes: Vec<EpisodeRecord> = rows
        .iter()
        .map(|r| EpisodeRecord {
            maze: r.maze_index as usize,
            result: vsn::env::EpisodeResult {
                steps: r.length as usize,
                reward: r.episode_return,
                success: r.success,
                reached: r.reached,
                path_length: r.path_length,
                shortest_path: r.shortest_path,
                spl: r.spl,
                dtg: r.dtg,
            },
            episode_hash: r.episode_hash.clone(),
        })
        .collect();
    let results: Vec<_> = episodes.iter().map(|e| e.result.clone()).collect();
    Ok(EvalReport {
        testset: spec.testset.name(),
        fingerprint: manifest.testset_fingerprint,
        agent: spec.agent.name(),
        seed: spec.seed,
        summary: vsn::env::Summary::of(&results),
        episodes,
    })
}
