//! `vsn report RUN... --out DIR`: a self-contained HTML page over verified runs of any task,
//! with the files it shows beside it: learning curves of training runs (success, return and
//! steps per episode against env steps), each run's results as its task tabulates them (mean ±
//! std), success and steps per test maze or house (SVG charts drawn with `plotters`), top-down
//! figures of chosen successes and failures (PNG, the task's top-down map), and each run's
//! manifest summary with its hashes.
//!
//! The output is a pure function of the runs: no clock, no absolute paths, so two reports of
//! the same runs are byte-identical.

mod charts;
mod seeds;

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use thiserror::Error;

use crate::on_run;
use crate::record::{RecordError, Run, open_run, read_intact};
use crate::task::{EpisodeRecord, RunSettings, Summary, Task};
use charts::Outcome;
use seeds::{EvalGroup, EvalScores, RunCurve, SeedOf};

/// Errors of the report stage.
#[derive(Debug, Error)]
pub enum ReportError {
    /// A run that cannot be read, or is damaged or incomplete.
    #[error(transparent)]
    Run(#[from] RecordError),
    /// Bad options.
    #[error("{0}")]
    Options(String),
    /// A file of the report could not be written.
    #[error("{path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl ReportError {
    fn write(path: &Path, e: impl std::fmt::Display) -> Self {
        ReportError::Write { path: path.display().to_string(), message: e.to_string() }
    }
}

/// What to put in a report.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Trajectory figures per kind (successes, failures) and run.
    pub trajectories: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions { trajectories: 3 }
    }
}

/// What a report holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReportSummary {
    /// Runs reported.
    pub runs: usize,
    /// Files written besides `index.html`, in order.
    pub files: Vec<String>,
}

/// One recorded run as the page shows it, whichever its task.
struct RunView {
    name: String,
    task: &'static str,
    /// The test set (or stream) it played.
    testset: String,
    agent: String,
    seed: u64,
    /// The results table's lines: label and `mean ± std`.
    lines: Vec<(&'static str, String)>,
    episodes: usize,
    /// The chart's x axis: maze or house.
    place: &'static str,
    outcomes: Vec<Outcome>,
    /// Chosen episodes' figures: file name, PNG, caption.
    figures: Vec<(String, Vec<u8>, String)>,
    manifest: String,
    /// What the section over training seeds reads of it.
    scores: EvalScores,
}

/// Reads the complete, intact run `run` as the report's run number `number`, with the figures
/// of its first successes and failures.
fn view_of<T: Task>(
    run: &Run<T>,
    number: usize,
    options: &ReportOptions,
    on_episode: &(dyn Fn() + Sync),
) -> Result<RunView, ReportError> {
    let config = &run.manifest.config;
    let source = T::source(config)?;
    let (n, mut rows, mut figures) = (options.trajectories, Vec::new(), Vec::new());
    let (mut successes, mut failures) = (0, 0);
    // One part in memory at a time; a chosen episode's steps are kept only for its figure.
    for episode in read_intact(run, on_episode)? {
        let (steps, row) = episode?;
        let chosen = if row.success() { &mut successes } else { &mut failures };
        if *chosen < n {
            *chosen += 1;
            let png = T::top_down(&source, &row, &steps)?.to_png().map_err(|e| RecordError::failed("report", e))?;
            figures.push((format!("trajectory-{number}-{:06}.png", row.episode_index()), png, T::caption(&row)));
        }
        rows.push(row);
    }
    let summary = Summary::of(&rows, &T::summary_lines(config));
    let shown: Vec<&str> = T::summary_lines(config).iter().filter(|l| l.table).map(|l| l.key).collect();
    let lines = summary.lines.iter().filter(|(k, _, _)| shown.contains(k)).map(|(_, l, s)| (*l, s.display())).collect();
    let base = run.dir.file_name().map_or_else(|| format!("run {number}"), |n| n.to_string_lossy().to_string());
    let outcomes =
        rows.iter().map(|r| Outcome { place: T::place(r), success: r.success(), length: r.length() }).collect();
    let policy = serde_json::to_value(config).unwrap_or_default().get("policy").cloned().unwrap_or_default();
    let text = |key: &str| policy.get(key).and_then(|v| v.as_str()).map(str::to_string);
    let spl_key = crate::eval::spl_shown::<T>(config).0;
    let mean = |key: &str| summary.get(key).map_or(f64::NAN, |s| s.mean);
    let scores = EvalScores {
        seed_of: text("checkpoint").as_deref().and_then(seeds::seed_of_checkpoint),
        mode: text("selection").unwrap_or_else(|| config.agent_label()),
        testset: config.episodes_name(),
        fingerprint: run.manifest.testset_fingerprint.clone(),
        eval_seed: config.seed(),
        episodes: rows.len(),
        success: mean("success"),
        spl: mean(spl_key),
        spl_key,
        spe: mean("spe"),
    };
    Ok(RunView {
        name: format!("{number}. {base}"),
        task: T::NAME,
        testset: config.episodes_name(),
        agent: config.agent_label(),
        seed: config.seed(),
        lines,
        episodes: rows.len(),
        place: if T::PLACE == "house" { "house" } else { "maze" },
        outcomes,
        figures,
        manifest: manifest_summary(&format!("{number}. {base}"), run)?,
        scores,
    })
}

/// Writes the report of `runs` (complete, intact run directories) into the new folder `out`;
/// `on_episode` is called as each recorded episode is verified and again as it is read.
pub fn write_report(
    runs: &[&Path],
    out: &Path,
    options: &ReportOptions,
    on_episode: &(dyn Fn() + Sync),
) -> Result<ReportSummary, ReportError> {
    if runs.is_empty() {
        return Err(ReportError::Options(
            "no runs to report (accepted: one or more run directories, recorded or training)".to_string(),
        ));
    }
    if out.exists() {
        return Err(ReportError::Options(format!("{} already exists; choose a new folder", out.display())));
    }
    let (mut views, mut curves) = (Vec::new(), Vec::new());
    for dir in runs {
        let number = views.len() + 1;
        on_run!(open_run(dir)?, run => views.push(view_of(&run, number, options, on_episode)?), dir => curves.push(learning_rows(&dir)?));
    }
    crate::output::write_whole(
        out,
        |partial| {
            std::fs::create_dir_all(partial).map_err(|e| ReportError::write(partial, e))?;
            write_files(&views, &curves, partial)
        },
        ReportError::write,
    )
}

fn write_files(views: &[RunView], curves: &[TrainingCurves], out: &Path) -> Result<ReportSummary, ReportError> {
    let mut files = Vec::new();
    let mut html = String::new();
    let _ = write!(
        html,
        "{HEAD}<h1>vsn report</h1>\n<p>{} run(s) and {} training run(s), written by vsn {}.</p>\n",
        views.len(),
        curves.len(),
        env!("CARGO_PKG_VERSION")
    );
    if !curves.is_empty() {
        html.push_str(
            "<h2>Learning curves</h2>\n<p>Per update, over the episodes it collected (exploration included); \
             the runs of one recipe over several seeds as the interquartile mean across seeds with its 95 % \
             stratified bootstrap band.</p>\n",
        );
        let metrics: [Metric; 3] = [
            ("success", "success rate", |p| p.success),
            ("return", "episode return", |p| p.episode_return),
            ("spe", "steps per episode", |p| p.steps_per_episode),
        ];
        for (kind, label, value) in metrics {
            let series: Vec<RunCurve> = curves
                .iter()
                .map(|c| RunCurve {
                    name: &c.name,
                    seed_of: c.seed_of.as_ref(),
                    points: c.points.iter().map(|p| (p.env_steps, value(p))).collect(),
                })
                .collect();
            let file = format!("learning-{kind}.svg");
            let drawn = seeds::curves(&series, kind);
            write_file(&out.join(&file), charts::learning_curve(label, label, &drawn)?.as_bytes())?;
            let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{label} against env steps\"></figure>");
            files.push(file);
        }
    }
    if views.is_empty() {
        html.push_str(TAIL);
        write_file(&out.join("index.html"), html.as_bytes())?;
        return Ok(ReportSummary { runs: curves.len(), files });
    }
    html.push_str(&results_tables(views));
    let scores: Vec<EvalScores> = views.iter().map(|v| v.scores.clone()).collect();
    let groups = seeds::eval_groups(&scores);
    if !groups.is_empty() {
        html.push_str(&over_seeds_table(&groups));
        let success: Vec<(String, &crate::stats::OverSeeds)> =
            groups.iter().map(|g| (format!("{} ({})", g.name, g.mode), &g.success)).collect();
        let profiles: Vec<(String, Vec<(f64, crate::stats::Estimate)>)> =
            groups.iter().map(|g| (format!("{} ({})", g.name, g.mode), g.profile.clone())).collect();
        for (file, svg) in [
            (
                "seeds-success.svg",
                charts::scores_over_seeds("success rate per training seed", "success rate", &success)?,
            ),
            ("profile-success.svg", charts::performance_profile("performance profile", "success rate", &profiles)?),
        ] {
            write_file(&out.join(file), svg.as_bytes())?;
            let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{file}\"></figure>");
            files.push(file.to_string());
        }
    }

    // Per test maze (or house), over the runs of each test set.
    let mut by_testset: BTreeMap<(&str, &str), Vec<&RunView>> = BTreeMap::new();
    for v in views {
        by_testset.entry((v.task, v.testset.as_str())).or_default().push(v);
    }
    html.push_str("<h2>Per maze and per house</h2>\n");
    for ((_, testset), group) in &by_testset {
        let place = group[0].place;
        let series: Vec<(String, Vec<Outcome>)> = group.iter().map(|v| (v.name.clone(), v.outcomes.clone())).collect();
        let safe = testset.replace(' ', "-");
        for (kind, svg) in [
            ("success", charts::success_per_place(testset, place, &series)?),
            ("spe", charts::spe_per_place(testset, place, &series)?),
        ] {
            let file = format!("{kind}-{safe}.svg");
            write_file(&out.join(&file), svg.as_bytes())?;
            let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{kind} per {place}, {testset}\"></figure>");
            files.push(file);
        }
    }

    html.push_str(
        "<h2>Trajectories</h2>\n<p>Top-down maps (x right, z down): the path in blue; a maze's red box and the \
         agent's last pose in green; a house's free space, its goals by colour and the goal's view points (green).</p>\n",
    );
    for v in views.iter().filter(|v| !v.figures.is_empty()) {
        let _ = writeln!(html, "<h3>{}</h3>\n<div class=\"grid\">", escape(&v.name));
        for (file, png, caption) in &v.figures {
            write_file(&out.join(file), png)?;
            let _ = writeln!(
                html,
                "<figure><img src=\"{file}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                escape(caption),
                escape(caption)
            );
            files.push(file.clone());
        }
        html.push_str("</div>\n");
    }

    html.push_str("<h2>Runs</h2>\n");
    for v in views {
        html.push_str(&v.manifest);
    }
    html.push_str(TAIL);
    write_file(&out.join("index.html"), html.as_bytes())?;
    Ok(ReportSummary { runs: views.len() + curves.len(), files })
}

/// A learning curve's file name, axis label and value.
type Metric = (&'static str, &'static str, fn(&CurvePoint) -> f64);

/// One update of a training run, as the learning curves plot it.
struct CurvePoint {
    env_steps: f64,
    success: f64,
    episode_return: f64,
    steps_per_episode: f64,
}

/// A training run's name, its place among seeds and its updates.
struct TrainingCurves {
    name: String,
    seed_of: Option<SeedOf>,
    points: Vec<CurvePoint>,
}

/// The training run in `dir` as its learning curves show it.
fn learning_rows(dir: &Path) -> Result<TrainingCurves, ReportError> {
    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string());
    #[cfg(feature = "train")]
    {
        let rows = crate::train::read_updates(&dir.join("updates.parquet"))
            .map_err(|e| ReportError::Options(e.to_string()))?;
        if rows.is_empty() {
            return Err(ReportError::Options(format!("{} has no updates yet", dir.display())));
        }
        let points = rows
            .iter()
            .map(|r| CurvePoint {
                env_steps: r.env_steps as f64,
                success: r.success,
                episode_return: r.episode_return,
                steps_per_episode: r.steps_per_episode,
            })
            .collect();
        Ok(TrainingCurves { name, seed_of: seeds::seed_of_training_run(dir), points })
    }
    #[cfg(not(feature = "train"))]
    Err(ReportError::Options(format!("{name}: a training run, and this vsn was built without training")))
}

/// The results, one table per task (its own columns), one row per run.
fn results_tables(views: &[RunView]) -> String {
    let mut t = String::from("<h2>Results</h2>\n");
    let mut tasks: Vec<&str> = views.iter().map(|v| v.task).collect();
    tasks.dedup();
    for task in tasks {
        let group: Vec<&RunView> = views.iter().filter(|v| v.task == task).collect();
        let _ = write!(
            t,
            "<h3>{task} runs</h3>\n<table><tr><th>run</th><th>test set</th><th>agent</th><th>seed</th><th>episodes</th>"
        );
        for (label, _) in &group[0].lines {
            let _ = write!(t, "<th>{}</th>", escape(label));
        }
        t.push_str("</tr>\n");
        for v in group {
            let _ = write!(
                t,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>",
                escape(&v.name),
                escape(&v.testset),
                escape(&v.agent),
                v.seed,
                v.episodes
            );
            for (_, cell) in &v.lines {
                let _ = write!(t, "<td>{cell}</td>");
            }
            t.push_str("</tr>\n");
        }
        t.push_str("</table>\n");
    }
    t.push_str("<p>mean ± sample standard deviation (ddof 1), as the paper's tables.</p>\n");
    t
}

/// The table over training seeds: per seed group, each seed's score and the interquartile mean
/// with its interval, for success, the stop rule's SPL and steps per episode.
fn over_seeds_table(groups: &[EvalGroup]) -> String {
    let mut t = String::from(
        "<h2>Over training seeds</h2>\n<p>Evaluations of one recipe's training seeds on the same test episodes: \
         the interquartile mean of the seeds' scores [95 % stratified bootstrap interval], their mean and each \
         seed's score.</p>\n<table><tr><th>runs</th><th>mode</th><th>test set</th><th>seeds × episodes</th>\
         <th>success IQM [interval]</th><th>mean</th><th>per seed</th><th>SPL IQM [interval]</th>\
         <th>SPE IQM [interval]</th></tr>\n",
    );
    for g in groups {
        let interval = |m: &crate::stats::OverSeeds, digits: usize| {
            format!("{:.digits$} [{:.digits$}, {:.digits$}]", m.iqm, m.low, m.high)
        };
        let per_seed: Vec<String> =
            g.seeds.iter().zip(&g.success.per_seed).map(|(k, v)| format!("{k}: {v:.2}")).collect();
        let _ = writeln!(
            t,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{} × {}</td><td>{}</td><td>{:.2}</td><td>{}</td><td>{} (<code>{}</code>)</td><td>{}</td></tr>",
            escape(&g.name),
            escape(&g.mode),
            escape(&g.testset),
            g.seeds.len(),
            g.episodes,
            interval(&g.success, 2),
            g.success.mean,
            per_seed.join(", "),
            interval(&g.spl, 2),
            g.spl_key,
            interval(&g.spe, 0)
        );
    }
    t.push_str("</table>\n");
    t
}

/// A run's manifest: configuration, identity and hashes.
fn manifest_summary<T: Task>(name: &str, run: &Run<T>) -> Result<String, ReportError> {
    let m = &run.manifest;
    let mut config = serde_json::to_value(&m.config).unwrap_or_default();
    // The manifest keeps model files by absolute path (so runs replay from anywhere); the page
    // names them by their folder and file and by their hashes, never by this machine's paths.
    if let Some(path) = config.pointer_mut("/policy/checkpoint") {
        *path = shown_path(path, 3);
    }
    if let Some(path) = config.get_mut("encoder") {
        *path = shown_path(path, 1);
    }
    let mut rows = String::new();
    for (key, value) in config.as_object().into_iter().flatten() {
        let _ = write!(rows, "<tr><td>{}</td><td><code>{}</code></td></tr>", escape(key), escape(&value.to_string()));
    }
    let hash = |h: &Option<String>| h.clone().unwrap_or_else(|| "-".to_string());
    let bytes: u64 = m.files.values().map(|f| f.size).sum();
    Ok(format!(
        "<h3>{}</h3>\n<table class=\"kv\">{rows}\
         <tr><td>content hash</td><td><code>{}</code></td></tr>\
         <tr><td>manifest SHA-256</td><td><code>{}</code></td></tr>\
         <tr><td>test-set fingerprint</td><td><code>{}</code></td></tr>\
         <tr><td>encoder SHA-256</td><td><code>{}</code></td></tr>\
         <tr><td>files</td><td>{} ({} bytes, every one verified)</td></tr>\
         <tr><td>written by</td><td>vsn {} ({})</td></tr></table>\n",
        escape(name),
        hash(&m.content_hash),
        hash(&m.manifest_sha256),
        m.testset_fingerprint,
        hash(&m.encoder_sha256),
        m.files.len(),
        bytes,
        escape(&m.vsn_version),
        escape(&m.git_revision),
    ))
}

/// An absolute path as the report shows it: `…/` and its last `keep` components (a checkpoint:
/// its training run, folder and file); other values as they are.
fn shown_path(value: &serde_json::Value, keep: usize) -> serde_json::Value {
    match value.as_str().map(Path::new) {
        Some(path) if path.is_absolute() => {
            let names: Vec<_> = path.components().rev().take(keep).map(|c| c.as_os_str().to_string_lossy()).collect();
            let tail: Vec<_> = names.into_iter().rev().collect();
            serde_json::Value::String(format!("…/{}", tail.join("/")))
        }
        _ => value.clone(),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    std::fs::write(path, bytes).map_err(|e| ReportError::write(path, e))
}

/// Text safe inside HTML.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

const HEAD: &str = r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>vsn report</title>
<style>
body { font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; font-size: 0.9em; }
th { background: #f0f0f0; }
code { font-size: 0.85em; word-break: break-all; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figcaption { font-size: 0.85em; max-width: 260px; }
.grid figure img { width: 240px; image-rendering: pixelated; }
table.kv td:first-child { white-space: nowrap; }
</style></head><body>
"#;

/// The page's end, with a check any browser runs: `data-broken-images` on `<body>` counts
/// the images that did not load (headless Chromium's `--dump-dom` shows it).
const TAIL: &str = r#"<script>
window.addEventListener("load", () => {
  const broken = [...document.images].filter((i) => !i.complete || i.naturalWidth === 0).length;
  document.body.dataset.brokenImages = String(broken);
});
</script>
</body></html>
"#;
