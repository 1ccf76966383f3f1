//! `vsn eval`: an agent on every maze of a test set, the paper's table plus SPL and DTG.

use std::fmt::Write;
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::eval::{EvalSpec, evaluate};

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
    /// Evaluate a trained policy: a training run (its latest checkpoint) or one of its
    /// checkpoints/update-NNNNNN.safetensors, instead of --agent.
    #[cfg(feature = "train")]
    #[arg(long, value_name = "CKPT", conflicts_with_all = ["shard", "agent"])]
    checkpoint: Option<std::path::PathBuf>,
    /// How the policy picks actions: egreedy:EPS, egreedy-sample:EPS, sample, argmax or random.
    #[cfg(feature = "train")]
    #[arg(long, default_value = "egreedy:0.2", requires = "checkpoint")]
    mode: String,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (testset, config) = args.task.resolve()?;
    let shard = args.shard.as_deref().map(vsn::record::Shard::parse).transpose().context("--shard")?;
    let mazes = shard.map(|s| s.range(vsn::world::TESTSET_MAZES, 1));
    let spec = EvalSpec { testset, config, agent: args.who.kind()?, seed: args.who.seed, mazes: mazes.clone() };
    let pool = args.who.pool()?;
    let bar = progress::bar(mazes.map_or(vsn::world::TESTSET_MAZES, |m| m.len()) as u64, "eval", args.json);
    #[cfg(feature = "train")]
    let report = match &args.checkpoint {
        Some(path) => {
            let policy = vsn::train::TrainedPolicy::load(path)?;
            let mode = vsn::train::Selection::parse(&args.mode).context("--mode")?;
            pool.install(|| {
                vsn::train::evaluate_policy(&policy, testset, &spec.config, mode, spec.seed, &|| bar.inc(1))
            })?
        }
        None => pool.install(|| evaluate(&spec, &|| bar.inc(1)))?,
    };
    #[cfg(not(feature = "train"))]
    let report = pool.install(|| evaluate(&spec, &|| bar.inc(1)))?;
    bar.finish_and_clear();
    let s = &report.summary;
    if args.json {
        let mut doc = json!({
            "testset": report.testset,
            "fingerprint": report.fingerprint,
            "agent": report.agent,
            "seed": report.seed,
            "reward_kind": spec.config.reward.name(),
            "forward_step": spec.config.forward_step,
            "turn_step": spec.config.turn_step,
            "max_steps": spec.config.max_steps,
            "episodes": s.episodes,
            "success": s.success,
            "spe": s.spe,
            "reward": s.reward,
            "spl": s.spl,
            "dtg": s.dtg,
        });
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
        writeln!(out, "  success rate        {}", s.success.display())?;
        writeln!(out, "  steps per episode   {}", s.spe.display())?;
        writeln!(out, "  episode reward      {}", s.reward.display())?;
        writeln!(out, "  SPL                 {}", s.spl.display())?;
        writeln!(out, "  DTG (m)             {}", s.dtg.display())?;
        writeln!(out, "test set fingerprint {}", report.fingerprint)?;
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}
