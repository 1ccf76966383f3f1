//! `vsn train --config FILE --out RUN` / `vsn train --resume RUN`: PPO training of the
//! paper's actor-critic, update by update, with a progress line per update.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::train::{TrainConfig, Trainer, UpdateRow};

use super::{interrupt, progress};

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
    let pool = super::common::pool(args.threads)?;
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
        let dir = args.resume.as_ref().or(args.out.as_ref()).context("--out")?.clone();
        let total = trainer.config().updates;
        if args.resume.is_some() && trainer.updates_done() == total {
            // As `vsn record --resume` of a complete run: nothing to do, and that is no error.
            if !args.json {
                super::emit(&format!(
                    "{} is complete ({total} of {total} updates); nothing to resume\n",
                    dir.display()
                ))?;
            }
            return Ok(ExitCode::SUCCESS);
        }
        let end = args.stop_after.map_or(total, |n| (trainer.updates_done() + n).min(total));
        let bar = progress::bar(total as u64, "train", args.json);
        interrupt::on_interrupt(interrupt::Kept::Updates { dir: dir.clone(), updates: total }, Some(&bar));
        bar.set_position(trainer.updates_done() as u64);
        bar.set_message(format!("train: update {} of {total} running", trainer.updates_done() + 1));
        let mut before = trainer.env_steps();
        let started = trainer.updates_done();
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
                let recent = Learning::of(trainer.updates(), RECENT);
                bar.set_message(format!(
                    "train: {} of {total} updates · {} env steps · success {:.2} · return {:.2} (last {} updates) · SPE {:.0} · ε {:.2} · {:.0} env steps/s, PPO {:.0}% of the time",
                    row.update + 1,
                    row.env_steps,
                    recent.last_success,
                    recent.last_return,
                    recent.window,
                    row.steps_per_episode,
                    row.epsilon,
                    rate,
                    100.0 * ppo_share
                ));
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        if !args.json {
            let learning = Learning::of(&trainer.updates()[started..], RECENT);
            super::emit(&format!(
                "trained {} of {total} updates in {}: training success {:.2} -> {:.2}, return {:.2} -> {:.2} (the first and last {} updates of this call); parameters {}\n",
                trainer.updates_done(),
                dir.display(),
                learning.first_success,
                learning.last_success,
                learning.first_return,
                learning.last_return,
                learning.window,
                trainer.net().params_sha256()?
            ))?;
            if trainer.updates_done() < total {
                super::emit(&format!("continue with vsn train --resume {}\n", dir.display()))?;
            }
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// How many updates the progress line and the summary average over.
const RECENT: usize = 10;

/// Training's success rate and return at the start and end of some updates: the means over
/// the first and the last `window` of them.
#[derive(Debug, PartialEq)]
struct Learning {
    window: usize,
    first_success: f64,
    last_success: f64,
    first_return: f64,
    last_return: f64,
}

impl Learning {
    /// Over `rows`, each end averaging `most` updates at most (fewer when there are fewer; 0
    /// rows give NaN).
    fn of(rows: &[UpdateRow], most: usize) -> Learning {
        let window = most.min(rows.len()).max(1);
        let mean = |part: &[UpdateRow], f: fn(&UpdateRow) -> f64| {
            if part.is_empty() { f64::NAN } else { part.iter().map(f).sum::<f64>() / part.len() as f64 }
        };
        let (first, last) = (&rows[..window.min(rows.len())], &rows[rows.len().saturating_sub(window)..]);
        Learning {
            window,
            first_success: mean(first, |r| r.success),
            last_success: mean(last, |r| r.success),
            first_return: mean(first, |r| r.episode_return),
            last_return: mean(last, |r| r.episode_return),
        }
    }
}
