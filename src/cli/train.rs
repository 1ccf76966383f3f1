//! `vsn train --config FILE --out RUN` / `vsn train --resume RUN`: PPO training of the
//! paper's actor-critic, update by update, with a progress line per update.

use std::path::{Path, PathBuf};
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
    /// Run directory to write (with --seeds: the folder of the runs, OUT/seed-K).
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Train one run per seed into OUT/seed-K, the configuration's seed replaced: A..B (B
    /// excluded, e.g. 0..5), a list 0,2,4 or one seed. Runs already there are resumed, or left
    /// as they are when complete; each is an ordinary training run.
    #[arg(long, value_name = "SEEDS", requires = "config")]
    seeds: Option<String>,
    /// With --seeds: train only shard K of N of them (a contiguous block), as a cluster's task K
    /// does (a Slurm array, a Kubernetes Indexed Job); the runs equal one machine's, byte for byte.
    #[arg(long, value_name = "K/N", requires = "seeds")]
    shard: Option<String>,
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
        if let Some(seeds) = &args.seeds {
            return sweep(&args, seeds);
        }
        let dir = args.resume.as_ref().or(args.out.as_ref()).context("--out")?.clone();
        let trainer = match (&args.resume, &args.config) {
            (Some(dir), _) => Trainer::resume(dir)?,
            (None, Some(config)) => Trainer::create(&dir, read_config(config)?)?,
            _ => anyhow::bail!("give --config FILE and --out RUN, or --resume RUN"),
        };
        train(&args, trainer, &dir)?;
        Ok(ExitCode::SUCCESS)
    })
}

/// The training configuration in the file `path`; an encoder file is stored by its absolute
/// path, so the run resumes and its checkpoints evaluate from any directory.
fn read_config(path: &Path) -> anyhow::Result<TrainConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading '{}'", path.display()))?;
    let mut parsed = TrainConfig::from_toml(&text, &path.display().to_string())?;
    if let Some(model) = parsed.features.strip_prefix("encoder:")
        && model != vsn::agent::BUILTIN_NAME
    {
        let file = Path::new(model)
            .canonicalize()
            .with_context(|| format!("features = 'encoder:{model}': no such model file"))?;
        parsed.features = format!("encoder:{}", file.display());
    }
    Ok(parsed)
}

/// `--seeds`: one ordinary training run per seed, `OUT/seed-K` (this shard's block of them with
/// `--shard`), each created, resumed where it stopped, or left as it is when complete.
fn sweep(args: &Args, seeds: &str) -> anyhow::Result<ExitCode> {
    let (config, out) = (args.config.as_deref().context("--config")?, args.out.as_deref().context("--out")?);
    let all = parse_seeds(seeds).context("--seeds")?;
    let mine = match &args.shard {
        Some(text) => {
            let shard = vsn::task::Shard::parse(text).context("--shard")?;
            if shard.count > all.len() {
                anyhow::bail!("--shard: {text} splits {} seeds into more shards than seeds", all.len());
            }
            all[shard.range(all.len(), 1)].to_vec()
        }
        None => all,
    };
    let base = read_config(config)?;
    for &seed in &mine {
        let dir = out.join(format!("seed-{seed}"));
        let trainer = if dir.join("train.json").is_file() {
            Trainer::resume(&dir)?
        } else {
            Trainer::create(&dir, TrainConfig { seed, ..base.clone() })?
        };
        if trainer.config().seed != seed || trainer.config().updates != base.updates {
            anyhow::bail!(
                "{}: holds a run of another configuration (seed {}, {} updates) than --config's with seed {seed}",
                dir.display(),
                trainer.config().seed,
                trainer.config().updates
            );
        }
        train(args, trainer, &dir)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The seeds `text` names: `A..B` (B excluded), a comma list, or one seed.
fn parse_seeds(text: &str) -> anyhow::Result<Vec<u64>> {
    let bad =
        || anyhow::anyhow!("'{text}' names no seeds (accepted: A..B with A < B, e.g. 0..5; a list 0,1,2; one seed)");
    let seeds: Vec<u64> = match text.split_once("..") {
        Some((a, b)) => {
            let (a, b): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
            (a..b).collect()
        }
        None => text.split(',').map(|s| s.trim().parse().map_err(|_| bad())).collect::<anyhow::Result<_>>()?,
    };
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    if seeds.is_empty() || seeds.len() > 1000 || unique.len() != seeds.len() {
        return Err(bad());
    }
    Ok(seeds)
}

/// Trains `trainer` (the run in `dir`) to its end or `--stop-after`, with the progress line and
/// the summary.
fn train(args: &Args, mut trainer: Trainer, dir: &Path) -> anyhow::Result<()> {
    let total = trainer.config().updates;
    if (args.resume.is_some() || args.seeds.is_some()) && trainer.updates_done() == total {
        // As `vsn record --resume` of a complete run: nothing to do, and that is no error.
        if !args.json {
            super::emit(&format!("{} is complete ({total} of {total} updates); nothing to resume\n", dir.display()))?;
        }
        return Ok(());
    }
    let end = args.stop_after.map_or(total, |n| (trainer.updates_done() + n).min(total));
    let bar = progress::bar(total as u64, "train", args.json);
    interrupt::on_interrupt(interrupt::Kept::Updates { dir: dir.to_path_buf(), updates: total }, Some(&bar));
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
    Ok(())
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
