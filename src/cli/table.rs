//! `vsn table RUN...`: the paper's tables from training runs. Each run's latest checkpoint (or
//! a given checkpoint) is evaluated on a test set under its own task (a maze run's reward
//! function, steps and step limit; a house run's stop rule, success distance and step limit),
//! once per `--mode`: Table II's grid (maze runs, one mode) or Table III's rows (a house run
//! under several modes, with `--random` for the random agent's row). One row per run and mode,
//! with its reward function and exploration strategy; the SPL column is the stop rule's.

use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use serde_json::json;
use vsn::agent::{Selection, TrainedPolicy};
use vsn::eval::{Evaluation, evaluate};
use vsn::record::{Run, record};
use vsn::seed::SeedTree;
use vsn::stats::{DEFAULT_RESAMPLES, OverSeeds};
use vsn::task::{RunSettings, Summary};
use vsn::train::{TrainConfig, read_manifest, read_updates, seed_group_name};

use super::common::{AgentArgs, Storage, TaskArgs, resolve, with_resolved};
use super::{interrupt, progress};

/// Arguments of `vsn table`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Training runs (each evaluated at its latest checkpoint) or checkpoints
    /// (RUN/checkpoints/update-NNNNNN.safetensors), all of one task (mazes or houses).
    #[arg(required = true, value_name = "RUN")]
    runs: Vec<PathBuf>,
    /// Test set [default: paper-sN for a run trained on N×N mazes (N = 3 or 5), else vsn-sN;
    /// house-one for a house run trained in house-one's house, else house-chair or house-multi
    /// by its goals].
    #[arg(long)]
    testset: Option<String>,
    /// How the policies pick actions (the paper's evaluator: egreedy:0.2); repeat it for a row
    /// per mode (Table III: --mode egreedy:0.2 --mode sample).
    #[arg(long, default_values_t = ["egreedy:0.2".to_string()])]
    mode: Vec<String>,
    /// Add the random agent's row on each test set of the table (Table III's last row).
    #[arg(long)]
    random: bool,
    /// Root seed of the evaluations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Evaluate each run and mode under this many evaluation seeds (--seed, --seed + 1, ...):
    /// a row per evaluation seed, and the rows over training seeds give each training seed's
    /// mean over them and the spread the evaluation seed alone makes.
    #[arg(long, default_value_t = 1, value_name = "N")]
    eval_seeds: u64,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Also record each evaluation as a run, OUT/NAME (NAME: the training run's folder name,
    /// with `-MODE` when several modes are given; `random-TESTSET` for a random row), and write
    /// the table to OUT/table.md.
    #[arg(long, value_name = "OUT")]
    out: Option<PathBuf>,
    /// Print JSON (one object per row).
    #[arg(long)]
    json: bool,
}

/// A training run of the table, at the checkpoint it is evaluated at.
struct Trained {
    /// The path given for it.
    path: PathBuf,
    /// Its folder's name.
    name: String,
    /// Its seed group's name (see [`seed_group_name`]).
    group: String,
    config: TrainConfig,
    checkpoint: PathBuf,
    /// Env steps trained up to the checkpoint.
    env_steps: Option<i64>,
}

/// One row of the table.
struct Row {
    /// The run's folder name (`random` for the random agent).
    name: String,
    /// What its seed group is called: a sweep's folder for its `seed-K` runs, else the name.
    group: String,
    /// Its training configuration (none for the random agent).
    config: Option<TrainConfig>,
    /// The selection it acted by.
    mode: String,
    /// Env steps trained up to the checkpoint.
    env_steps: Option<i64>,
    /// Its evaluation.
    result: Evaluated,
}

/// What one evaluation of a row gives.
struct Evaluated {
    testset: String,
    seed: u64,
    episodes: usize,
    agent: String,
    fingerprint: String,
    summary: Summary,
    /// The summary key the SPL column shows (the stop rule's SPL) and its label.
    spl: (&'static str, &'static str),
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

/// The reward function a run trained with (a house run's is pyRIL's distance reward).
fn reward_function(config: &TrainConfig) -> &str {
    match (&config.task, &config.house) {
        (Some(t), _) => t.reward.as_str(),
        (None, Some(_)) => "distance to view points (pyRIL)",
        (None, None) => "-",
    }
}

/// The task options a run's evaluation takes from its training configuration, on `testset`
/// (the run's default test set when none is given).
fn task_of(config: &TrainConfig, testset: Option<&str>) -> anyhow::Result<TaskArgs> {
    let mut args = TaskArgs {
        testset: String::new(),
        reward: None,
        forward_step: None,
        turn_step: None,
        stop: None,
        success_distance: None,
        max_steps: None,
        observe: None,
    };
    match (&config.task, &config.house) {
        (Some(t), _) => {
            let n = t.size;
            args.testset = if n == 3 || n == 5 { format!("paper-s{n}") } else { format!("vsn-s{n}") };
            let maze = config.maze()?;
            (args.reward, args.forward_step, args.turn_step) =
                (Some(t.reward.clone()), Some(maze.forward_step), Some(maze.turn_step));
            args.max_steps = Some(maze.max_steps);
        }
        (None, Some(h)) => {
            args.testset = vsn::house::HouseSetName::name(h.goal_rule()?).to_string();
            (args.stop, args.success_distance, args.max_steps) =
                (Some(h.stop.clone()), Some(h.success_distance), Some(h.max_steps));
        }
        (None, None) => anyhow::bail!("the run's configuration names no task"),
    }
    if let Some(name) = testset {
        args.testset = name.to_string();
    }
    if let Some(t) = &config.task
        && let Ok(set) = vsn::world::TestSetName::parse(&args.testset)
        && set.size != t.size
    {
        anyhow::bail!("trained on {0}x{0} mazes, {1} has {2}x{2}", t.size, args.testset, set.size);
    }
    Ok(args)
}

/// Whether a configuration trains on houses.
fn is_house(config: &TrainConfig) -> bool {
    config.house.is_some()
}

/// Evaluates one agent (`who`) on `task` in `pool` and makes its row; `target` records it as a
/// run.
fn evaluate_row(
    name: &str,
    (task, who): (&TaskArgs, &AgentArgs),
    pool: &rayon::ThreadPool,
    target: Option<&Path>,
    quiet: bool,
) -> anyhow::Result<Evaluated> {
    let resolved = resolve(task, who, &Storage::default()).with_context(|| name.to_string())?;
    with_resolved!(resolved, T, (config, agent) => {
        let spl = vsn::eval::spl_shown::<T>(&config);
        let bar = progress::bar(config.episode_range().len() as u64, name, quiet);
        let kept = target.map_or(interrupt::Kept::Nothing, |dir| interrupt::Kept::Episodes {
            dir: dir.to_path_buf(),
            episodes: config.episode_range().len(),
        });
        interrupt::on_interrupt(kept, Some(&bar));
        let report: Evaluation<T> = match target {
            Some(dir) => {
                pool.install(|| record::<T>(dir, config, Some(agent), &|| bar.inc(1)))?;
                Evaluation::of_run(&Run::<T>::open(dir)?)?
            }
            None => pool.install(|| evaluate::<T>(&config, Some(agent), &|| bar.inc(1)))?,
        };
        bar.finish_and_clear();
        let c = &report.config;
        Ok(Evaluated {
            summary: report.summary(),
            fingerprint: report.fingerprint.clone(),
            testset: c.testset().to_string(),
            seed: c.seed(),
            episodes: c.episode_range().len(),
            agent: c.agent_label(),
            spl,
        })
    })
}

/// The SPL a task's results table shows for this configuration (the stop rule's) and its label.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    for m in &args.mode {
        Selection::parse(m).context("--mode")?;
    }
    if !(1..=100).contains(&args.eval_seeds) {
        anyhow::bail!("--eval-seeds: {} is out of range (accepted: 1 to 100)", args.eval_seeds);
    }
    let eval_seeds: Vec<u64> = (0..args.eval_seeds)
        .map(|k| args.seed.checked_add(k))
        .collect::<Option<_>>()
        .context("--eval-seeds: --seed plus the number of evaluation seeds passes the largest seed")?;
    let pool = super::common::pool(args.threads)?;
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    }
    let mut runs: Vec<Trained> = Vec::new();
    for path in &args.runs {
        let (dir, checkpoint) = TrainedPolicy::checkpoint_file(path)?;
        let config = read_manifest(&dir).with_context(|| format!("{} is not a training run", path.display()))?.config;
        if let Some(Trained { path: first, config: other, .. }) = runs.first()
            && is_house(other) != is_house(&config)
        {
            let kind = |c: &TrainConfig| if is_house(c) { "a house run" } else { "a maze run" };
            anyhow::bail!(
                "{} is {} and {} {}; vsn table takes runs of one task (accepted: maze runs, or house runs)",
                path.display(),
                kind(&config),
                first.display(),
                kind(other)
            );
        }
        let updates = checkpoint.file_stem().and_then(|s| s.to_str()?.strip_prefix("update-")?.parse::<usize>().ok());
        let env_steps = updates.and_then(|u| {
            let rows = read_updates(&dir.join("updates.parquet")).ok()?;
            Some(rows.get(u.checked_sub(1)?)?.env_steps)
        });
        let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string());
        let group = seed_group_name(&dir);
        runs.push(Trained { path: path.clone(), name, group, config, checkpoint, env_steps });
    }
    let mut rows = Vec::new();
    let mut random_on: Vec<TaskArgs> = Vec::new();
    for Trained { name, group, config, checkpoint, env_steps, .. } in &runs {
        let task = task_of(config, args.testset.as_deref()).with_context(|| name.clone())?;
        for (mode, &seed) in args.mode.iter().flat_map(|m| eval_seeds.iter().map(move |s| (m, s))) {
            let who = AgentArgs {
                agent: "random".to_string(),
                checkpoint: Some(checkpoint.clone()),
                policy: None,
                mode: Some(mode.clone()),
                seed,
                threads: args.threads,
            };
            let mut folder = name.clone();
            if args.mode.len() > 1 {
                folder = format!("{folder}-{}", mode.replace(':', "-"));
            }
            if eval_seeds.len() > 1 {
                folder = format!("{folder}-eval-seed-{seed}");
            }
            let target = args.out.as_ref().map(|o| o.join(&folder));
            let result = evaluate_row(name, (&task, &who), &pool, target.as_deref(), args.json)?;
            rows.push(Row {
                name: name.clone(),
                group: group.clone(),
                config: Some(config.clone()),
                mode: mode.clone(),
                env_steps: *env_steps,
                result,
            });
        }
        if args.random && !random_on.iter().any(|t| t.testset == task.testset) {
            random_on.push(task);
        }
    }
    for task in &random_on {
        let who = AgentArgs {
            agent: "random".to_string(),
            checkpoint: None,
            policy: None,
            mode: None,
            seed: args.seed,
            threads: args.threads,
        };
        let target = args.out.as_ref().map(|o| o.join(format!("random-{}", task.testset)));
        let result = evaluate_row("random", (task, &who), &pool, target.as_deref(), args.json)?;
        rows.push(Row {
            name: "random".to_string(),
            group: "random".to_string(),
            config: None,
            mode: "random".to_string(),
            env_steps: None,
            result,
        });
    }
    let groups = seed_groups(&rows);
    let seeds = OverSeeds::tree(args.seed);
    let over_seeds: Vec<GroupRow> = groups.iter().map(|g| GroupRow::of(g, &rows, &seeds)).collect();
    let mut table = markdown(&rows);
    if !over_seeds.is_empty() {
        table.push_str(&seeds_markdown(&over_seeds));
    }
    if let Some(out) = &args.out {
        std::fs::write(out.join("table.md"), &table).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        let mut text = String::new();
        for r in &rows {
            let (e, s) = (&r.result, &r.result.summary);
            let stat = |k: &str| json!(s.get(k));
            let mut doc = json!({
                "run": r.name, "checkpoint": e.agent, "testset": e.testset,
                "fingerprint": e.fingerprint, "mode": r.mode, "seed": e.seed,
                "reward_function": r.config.as_ref().map_or("-", reward_function),
                "exploration": r.config.as_ref().map_or_else(|| "-".to_string(), exploration),
                "env_steps": r.env_steps, "episodes": s.episodes, "success": stat("success"), "spe": stat("spe"),
                "reward": stat("reward"), "spl": stat("spl"), "dtg": stat("dtg"), "spl_shown": e.spl.0,
            });
            if s.get("spl_oracle").is_some() {
                doc["spl_oracle"] = stat("spl_oracle");
            }
            writeln!(text, "{doc}")?;
        }
        for g in &over_seeds {
            writeln!(text, "{}", serde_json::to_string(g)?)?;
        }
        super::emit(&text)?;
    } else {
        super::emit(&table)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The table as Markdown, the paper's columns first.
fn markdown(rows: &[Row]) -> String {
    let mut out = String::new();
    let eval_seeds = distinct(rows.iter().map(|r| r.result.seed));
    let _ = writeln!(
        out,
        "| run | reward function | exploration | mode | success | SPE | reward | SPL | DTG | trained env steps |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let stat = |k: &str| r.result.summary.get(k).map_or_else(|| "-".to_string(), |s| s.display());
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.config.as_ref().map_or("-", reward_function),
            r.config.as_ref().map_or_else(|| "-".to_string(), exploration),
            if eval_seeds.len() > 1 { format!("{}, seed {}", r.mode, r.result.seed) } else { r.mode.clone() },
            stat("success"),
            stat("spe"),
            stat("reward"),
            stat(r.result.spl.0),
            stat("dtg"),
            r.env_steps.map_or_else(|| "-".to_string(), |n| n.to_string())
        );
    }
    let mut testsets: Vec<String> = Vec::new();
    for r in rows {
        let t = format!("{} ({} episodes)", r.result.testset, r.result.episodes);
        if !testsets.contains(&t) {
            testsets.push(t);
        }
    }
    let mut spls: Vec<String> = Vec::new();
    for r in rows {
        let s = format!("{} (`{}`)", r.result.spl.1, r.result.spl.0);
        if !spls.contains(&s) {
            spls.push(s);
        }
    }
    let seeds = match eval_seeds.as_slice() {
        [one] => format!("seed {one}"),
        many => format!("evaluation seeds {}", many.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")),
    };
    let _ = writeln!(out, "\nEvaluated on {}, {seeds}. SPL: {}.", testsets.join(", "), spls.join(", "));
    out
}

/// `values` without repeats, in the order they first appear.
fn distinct<T: PartialEq>(values: impl Iterator<Item = T>) -> Vec<T> {
    let mut seen = Vec::new();
    for v in values {
        if !seen.contains(&v) {
            seen.push(v);
        }
    }
    seen
}

/// Rows (by index) of runs whose configurations differ only by their seed, evaluated the same
/// way on the same episodes (under any of the table's evaluation seeds): two or more to a
/// group, in the order they first appear.
fn seed_groups(rows: &[Row]) -> Vec<Vec<usize>> {
    let key = |r: &Row| Some(json!([r.config.as_ref()?.recipe(), r.mode, r.result.fingerprint]));
    let mut groups: Vec<(serde_json::Value, Vec<usize>)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let Some(k) = key(r) else { continue };
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, members)) => members.push(i),
            None => groups.push((k, vec![i])),
        }
    }
    groups.into_iter().map(|(_, m)| m).filter(|m| m.len() >= 2).collect()
}

/// How much a measure moves with the evaluation seed alone: the mean over training seeds of
/// each one's sample standard deviation across its evaluation seeds.
#[derive(serde::Serialize)]
struct EvalSpread {
    success: f64,
    spl: f64,
    spe: f64,
}

/// One row of the table over training seeds.
#[derive(serde::Serialize)]
struct GroupRow {
    group: String,
    mode: String,
    testset: String,
    /// The runs' training seeds, in the order of the measures' `per_seed`.
    seeds: Vec<u64>,
    /// The evaluation seeds each training seed was evaluated under (its score: their mean).
    eval_seeds: Vec<u64>,
    /// Test episodes of each evaluation.
    episodes: usize,
    resamples: usize,
    success: OverSeeds,
    /// The SPL the stop rule reports (`spl_shown`).
    spl: OverSeeds,
    spl_shown: &'static str,
    spe: OverSeeds,
    /// The spread of the evaluation seed alone (with two or more of them).
    eval_spread: Option<EvalSpread>,
}

impl GroupRow {
    /// The group of `rows` at `members`, its intervals drawn from `seeds`.
    fn of(members: &[usize], rows: &[Row], seeds: &SeedTree) -> GroupRow {
        let first = &rows[members[0]];
        let eval_seeds = distinct(members.iter().map(|&i| rows[i].result.seed));
        // Each training seed's rows, one per evaluation seed.
        let grouped = vsn::stats::by_seed(members.iter().copied(), |&i| rows[i].config.as_ref().map_or(0, |c| c.seed));
        let training_seeds: Vec<u64> = grouped.iter().map(|(k, _)| *k).collect();
        let by_seed: Vec<Vec<usize>> = grouped.into_iter().map(|(_, rows_of)| rows_of).collect();
        let values = |rows_of: &[usize], key: &str| -> Vec<f64> {
            rows_of.iter().map(|&i| rows[i].result.summary.get(key).map_or(f64::NAN, |s| s.mean)).collect()
        };
        let measure = |key: &str| {
            let per_seed: Vec<f64> = by_seed.iter().map(|r| vsn::stats::mean(&values(r, key))).collect();
            OverSeeds::of(per_seed, DEFAULT_RESAMPLES, &seeds.child(key))
        };
        let spread =
            |key: &str| vsn::stats::mean(&by_seed.iter().map(|r| sample_sd(&values(r, key))).collect::<Vec<_>>());
        let spl = first.result.spl.0;
        GroupRow {
            group: first.group.clone(),
            mode: first.mode.clone(),
            testset: first.result.testset.clone(),
            seeds: training_seeds,
            eval_spread: (eval_seeds.len() > 1).then(|| EvalSpread {
                success: spread("success"),
                spl: spread(spl),
                spe: spread("spe"),
            }),
            eval_seeds,
            episodes: first.result.episodes,
            resamples: DEFAULT_RESAMPLES,
            success: measure("success"),
            spl: measure(spl),
            spl_shown: spl,
            spe: measure("spe"),
        }
    }
}

/// The sample standard deviation (ddof 1) of `values`; NaN for fewer than two.
fn sample_sd(values: &[f64]) -> f64 {
    let m = vsn::stats::mean(values);
    (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() as f64 - 1.0)).sqrt()
}

/// The table over training seeds as Markdown.
fn seeds_markdown(groups: &[GroupRow]) -> String {
    let mut out = String::from(
        "\nOver training seeds: the interquartile mean of the seeds' scores [95 % stratified bootstrap interval], their mean, and each seed's score (its mean over the evaluation seeds, with their success SD when there are several).\n\n| runs | mode | seeds × episodes | success IQM [interval] | mean | per seed | SPL IQM [interval] | SPE IQM [interval] | success SD over evaluation seeds |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for g in groups {
        let interval =
            |m: &OverSeeds, digits: usize| format!("{:.digits$} [{:.digits$}, {:.digits$}]", m.iqm, m.low, m.high);
        let per_seed: Vec<String> = g.success.per_seed.iter().map(|v| format!("{v:.2}")).collect();
        let size = match g.eval_seeds.len() {
            1 => format!("{} × {}", g.seeds.len(), g.episodes),
            n => format!("{} × {} (× {n} evaluation seeds)", g.seeds.len(), g.episodes),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {size} | {} | {:.2} | {} | {} | {} | {} |",
            g.group,
            g.mode,
            interval(&g.success, 2),
            g.success.mean,
            per_seed.join(", "),
            interval(&g.spl, 2),
            interval(&g.spe, 0),
            g.eval_spread
                .as_ref()
                .map_or_else(|| "-".to_string(), |e| format!("{:.3} ({} seeds)", e.success, g.eval_seeds.len()))
        );
    }
    out
}
