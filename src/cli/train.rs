//! `vsn train --config FILE --out RUN` / `vsn train --resume RUN`: PPO training of the
//! paper's actor-critic, update by update, with a progress line per update.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::train::{TrainConfig, Trainer, UpdateRow};

use super::progress;

/// Arguments of `vsn train`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Training configuration (TOML; see configs/).
    #[arg(long, required_unless_present = "resume", conflicts_with = "resume")]
    config: Option<PathBuf>,
    /// Run directory to write.
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this directory from its latest checkpoint.
    #[arg(long, value_name = "RUN", conflicts_with = "out")]
    resume: Option<PathBuf>,
    /// Stop after this many updates in this call (the run continues with --resume).
    #[arg(long)]
    stop_after: Option<usize>,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print one JSON line per update.
    #[arg(long)]
    json: bool,
}

/// A `--json` line: the update's row, then what it cost.
#[derive(serde::Serialize)]
struct ProgressRow<'a> {
    #[serde(flatten)]
    row: &'a UpdateRow,
    /// The update's env steps per wall-clock second (rollout, PPO and records).
    env_steps_per_s: f64,
    /// PPO's share of the update's wall clock.
    ppo_share: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.threads > super::common::MAX_THREADS {
        anyhow::bail!("--threads: {} is out of range (accepted: 0 to {})", args.threads, super::common::MAX_THREADS);
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build()?;
    pool.install(|| {
        let mut trainer = match (&args.resume, &args.config, &args.out) {
            (Some(dir), _, _) => Trainer::resume(dir)?,
            (None, Some(config), Some(out)) => {
                let text =
                    std::fs::read_to_string(config).with_context(|| format!("reading '{}'", config.display()))?;
                let mut parsed = TrainConfig::from_toml(&text, &config.display().to_string())?;
                // An encoder file is stored by its absolute path, so the run resumes and its
                // checkpoints evaluate from any directory.
                if let Some(model) = parsed.features.strip_prefix("encoder:")
                    && model != vsn::agent::BUILTIN_NAME
                {
                    let path = std::path::Path::new(model)
                        .canonicalize()
                        .with_context(|| format!("features = 'encoder:{model}': no such model file"))?;
                    parsed.features = format!("encoder:{}", path.display());
                }
                Trainer::create(out, parsed)?
            }
            _ => anyhow::bail!("give --config FILE and --out RUN, or --resume RUN"),
        };
        let total = trainer.config().updates;
        let end = args.stop_after.map_or(total, |n| (trainer.updates_done() + n).min(total));
        let bar = progress::bar(total as u64, "train", args.json);
        bar.set_position(trainer.updates_done() as u64);
        bar.set_message(format!("train: update {} of {total} running", trainer.updates_done() + 1));
        let mut before = trainer.env_steps();
        while trainer.updates_done() < end {
            let row = trainer.step()?.clone();
            // This update's wall clock (rollout, PPO, records): shown, never written to the run.
            let seconds = trainer.last_seconds();
            let wall = seconds.iter().sum::<f64>().max(1e-9);
            let rate = (row.env_steps - before) as f64 / wall;
            let ppo_share = seconds[1] / wall;
            before = row.env_steps;
            if args.json {
                let line = ProgressRow { row: &row, env_steps_per_s: rate, ppo_share };
                super::emit(&format!("{}\n", serde_json::to_string(&line)?))?;
            } else {
                bar.set_message(format!(
                    "train: {} of {total} updates · {} env steps · success {:.2} · SPE {:.0} · return {:.2} · ε {:.2} · {:.0} env steps/s, PPO {:.0}% of the time",
                    row.update + 1,
                    row.env_steps,
                    row.success,
                    row.steps_per_episode,
                    row.episode_return,
                    row.epsilon,
                    rate,
                    100.0 * ppo_share
                ));
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        if !args.json {
            super::emit(&format!(
                "trained {} of {} updates; parameters {}\n",
                trainer.updates_done(),
                total,
                trainer.net().params_sha256()?
            ))?;
        }
        Ok(ExitCode::SUCCESS)
    })
}
