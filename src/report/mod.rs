//! `vsn report RUN... --out DIR`: a self-contained HTML page over verified runs, with the
//! files it shows beside it: learning curves of training runs (success, return and steps per
//! episode against env steps), the paper-style table per run (success, steps per episode and
//! reward as mean ± std, SPL, DTG), success and steps per test maze (SVG charts drawn with
//! `plotters`), top-down trajectory figures of chosen successes and failures (PNG, the
//! renderer's top-down map), and each run's manifest summary with its hashes; recorded house
//! evaluations get Habitat's measures and top-down figures of their episodes (`house`).
//!
//! The output is a pure function of the runs: no clock, no absolute paths, so two reports of
//! the same runs are byte-identical.

mod charts;
mod house;

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use thiserror::Error;

use crate::env::Stat;
use crate::record::{EpisodeRow, FileLayout, Manifest, RecordError, read_committed_rows, verify_run};
use crate::render::render_top_down;
use crate::sim::AgentPose;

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

/// One run as the report sees it.
struct RunView {
    name: String,
    manifest: Manifest,
    rows: Vec<EpisodeRow>,
    bytes: u64,
}

/// Writes the report of `runs` (complete, intact run directories) into the new folder `out`.
pub fn write_report(runs: &[&Path], out: &Path, options: &ReportOptions) -> Result<ReportSummary, ReportError> {
    if runs.is_empty() {
        return Err(ReportError::Options(
            "no runs to report (accepted: one or more run directories, recorded or training)".to_string(),
        ));
    }
    if out.exists() {
        return Err(ReportError::Options(format!("{} already exists; choose a new folder", out.display())));
    }
    // Training runs (a train.json, no manifest.json) get learning curves, house evaluations (a
    // house.json) their own section; the rest are runs.
    let (training, runs): (Vec<&Path>, Vec<&Path>) = runs.iter().partition(|d| crate::record::is_training_run(d));
    let (houses, runs): (Vec<&Path>, Vec<&Path>) = runs.into_iter().partition(|d| crate::objectnav::is_house_run(d));
    let houses = houses.iter().enumerate().map(|(i, d)| house::house_view(d, i + 1)).collect::<Result<Vec<_>, _>>()?;
    let runs = &runs[..];
    let mut views = Vec::new();
    for (i, dir) in runs.iter().enumerate() {
        let report = verify_run(dir)?;
        if let Some(p) = report.problems.first() {
            return Err(RecordError::Input(format!("{} is damaged: {p}", dir.display())).into());
        }
        if !report.complete() {
            return Err(RecordError::Input(format!("{} is incomplete; finish it first", dir.display())).into());
        }
        let manifest = Manifest::load(&dir.join("manifest.json"))?;
        let rows = read_committed_rows(dir, &manifest)?;
        let base = dir.file_name().map_or_else(|| format!("run {i}"), |n| n.to_string_lossy().to_string());
        views.push(RunView { name: format!("{}. {base}", i + 1), manifest, rows, bytes: report.bytes });
    }
    let curves = training.iter().map(|d| learning_rows(d)).collect::<Result<Vec<_>, _>>()?;
    std::fs::create_dir_all(out).map_err(|e| ReportError::write(out, e))?;
    let result = write_files(runs, (&views, &houses), &curves, out, options);
    if result.is_err() {
        let _ = std::fs::remove_dir_all(out);
    }
    result
}

fn write_files(
    runs: &[&Path],
    (views, houses): (&[RunView], &[house::HouseView]),
    curves: &[(String, Vec<CurvePoint>)],
    out: &Path,
    options: &ReportOptions,
) -> Result<ReportSummary, ReportError> {
    let mut files = Vec::new();
    let mut html = String::new();
    let _ = write!(
        html,
        "{HEAD}<h1>vsn report</h1>\n<p>{} run(s) and {} training run(s), written by vsn {}.</p>\n",
        views.len() + houses.len(),
        curves.len(),
        env!("CARGO_PKG_VERSION")
    );
    if !curves.is_empty() {
        html.push_str(
            "<h2>Learning curves</h2>\n<p>Per update, over the episodes it collected (exploration included).</p>\n",
        );
        let metrics: [Metric; 3] = [
            ("success", "success rate", |p| p.success),
            ("return", "episode return", |p| p.episode_return),
            ("spe", "steps per episode", |p| p.steps_per_episode),
        ];
        for (kind, label, value) in metrics {
            let series: Vec<(String, Vec<(f64, f64)>)> = curves
                .iter()
                .map(|(name, points)| (name.clone(), points.iter().map(|p| (p.env_steps, value(p))).collect()))
                .collect();
            let file = format!("learning-{kind}.svg");
            write_file(&out.join(&file), charts::learning_curve(label, label, &series)?.as_bytes())?;
            let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{label} against env steps\"></figure>");
            files.push(file);
        }
    }
    if !houses.is_empty() {
        html.push_str(&house::house_section(houses, out, options, &mut files)?);
    }
    if views.is_empty() {
        html.push_str(TAIL);
        write_file(&out.join("index.html"), html.as_bytes())?;
        return Ok(ReportSummary { runs: curves.len() + houses.len(), files });
    }
    html.push_str(&results_table(views));

    // Per test maze, over the runs of each test set.
    let mut by_testset: BTreeMap<&str, Vec<&RunView>> = BTreeMap::new();
    for v in views {
        by_testset.entry(v.manifest.config.testset.as_str()).or_default().push(v);
    }
    html.push_str("<h2>Per maze</h2>\n");
    for (testset, group) in &by_testset {
        let series: Vec<(String, Vec<&EpisodeRow>)> =
            group.iter().map(|v| (v.name.clone(), v.rows.iter().collect())).collect();
        for (kind, svg) in
            [("success", charts::success_per_maze(testset, &series)?), ("spe", charts::spe_per_maze(testset, &series)?)]
        {
            let file = format!("{kind}-{testset}.svg");
            write_file(&out.join(&file), svg.as_bytes())?;
            let _ = writeln!(html, "<figure><img src=\"{file}\" alt=\"{kind} per maze, {testset}\"></figure>");
            files.push(file);
        }
    }

    html.push_str("<h2>Trajectories</h2>\n<p>Top-down maps (x right, z down): the path in blue, the last pose in green, the red box.</p>\n");
    for (i, (dir, v)) in runs.iter().zip(views).enumerate() {
        let chosen = choose(&v.rows, options.trajectories, |r| r.success, |r| r.episode_index);
        if chosen.is_empty() {
            continue;
        }
        let _ = writeln!(html, "<h3>{}</h3>\n<div class=\"grid\">", escape(&v.name));
        let source = v.manifest.config.maze_source()?;
        let layout = FileLayout::of(&v.manifest.config);
        for row in chosen {
            let k = row.episode_index as usize;
            let steps = layout
                .read_part(dir, layout.part_of(k))?
                .into_iter()
                .find(|(_, r)| r.episode_index == row.episode_index)
                .map(|(s, _)| s)
                .unwrap_or_default();
            let poses: Vec<AgentPose> =
                steps.iter().map(|s| AgentPose { x: s.pose[0], z: s.pose[1], dir: s.pose[2] }).collect();
            let spec = source.stream(row.maze_index as usize).next_maze();
            let scene = crate::world::Scene::new(&spec.layout, spec.box_yaw);
            let png = render_top_down(&scene, &poses, 40.0).to_png().map_err(|e| ReportError::write(out, e))?;
            let file = format!("trajectory-{}-{k:06}.png", i + 1);
            write_file(&out.join(&file), &png)?;
            let verdict = if row.success { "success" } else { "failure" };
            let _ = writeln!(
                html,
                "<figure><img src=\"{file}\" alt=\"episode {k}\"><figcaption>episode {k} (maze {}): {verdict}, {} steps, return {:.2}, SPL {:.2}</figcaption></figure>",
                row.maze_index, row.length, row.episode_return, row.spl
            );
            files.push(file);
        }
        html.push_str("</div>\n");
    }

    html.push_str("<h2>Runs</h2>\n");
    for v in views {
        html.push_str(&manifest_summary(v));
    }
    html.push_str(TAIL);
    write_file(&out.join("index.html"), html.as_bytes())?;
    Ok(ReportSummary { runs: views.len() + curves.len() + houses.len(), files })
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

/// A training run's name and its updates.
fn learning_rows(dir: &Path) -> Result<(String, Vec<CurvePoint>), ReportError> {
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
        Ok((name, points))
    }
    #[cfg(not(feature = "train"))]
    Err(ReportError::Options(format!("{name}: a training run, and this vsn was built without training")))
}

/// The first `n` successes and the first `n` failures of `rows`, in episode order (`success`
/// and `episode` read a row's).
fn choose<T, K: Ord>(rows: &[T], n: usize, success: fn(&T) -> bool, episode: fn(&T) -> K) -> Vec<&T> {
    let successes = rows.iter().filter(|r| success(r)).take(n);
    let failures = rows.iter().filter(|r| !success(r)).take(n);
    let mut chosen: Vec<&T> = successes.chain(failures).collect();
    chosen.sort_by_key(|r| episode(r));
    chosen
}

/// The paper's table (Table I's columns, plus SPL and DTG), one row per run.
fn results_table(views: &[RunView]) -> String {
    let mut t = String::from(
        "<h2>Results</h2>\n<table><tr><th>run</th><th>mazes</th><th>agent</th><th>seed</th><th>episodes</th>\
         <th>success</th><th>steps per episode</th><th>reward</th><th>SPL</th><th>DTG (m)</th></tr>\n",
    );
    for v in views {
        let stat = |f: fn(&EpisodeRow) -> f64| Stat::of(&v.rows.iter().map(f).collect::<Vec<_>>()).display();
        let c = &v.manifest.config;
        let mazes = if c.maze_stream { format!("{} stream", c.testset) } else { c.testset.clone() };
        let _ = writeln!(
            t,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&v.name),
            escape(&mazes),
            escape(&c.agent_label()),
            c.seed,
            v.rows.len(),
            stat(|r| f64::from(u8::from(r.success))),
            stat(|r| r.length as f64),
            stat(|r| r.episode_return),
            stat(|r| r.spl),
            stat(|r| r.dtg),
        );
    }
    t.push_str("</table>\n<p>mean ± sample standard deviation (ddof 1), as the paper's tables.</p>\n");
    t
}

/// A run's manifest: configuration, identity and hashes.
fn manifest_summary(v: &RunView) -> String {
    let m = &v.manifest;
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
    format!(
        "<h3>{}</h3>\n<table class=\"kv\">{rows}\
         <tr><td>content hash</td><td><code>{}</code></td></tr>\
         <tr><td>manifest SHA-256</td><td><code>{}</code></td></tr>\
         <tr><td>test-set fingerprint</td><td><code>{}</code></td></tr>\
         <tr><td>encoder SHA-256</td><td><code>{}</code></td></tr>\
         <tr><td>files</td><td>{} ({} bytes, every one verified)</td></tr>\
         <tr><td>written by</td><td>vsn {} ({})</td></tr></table>\n",
        escape(&v.name),
        hash(&m.content_hash),
        hash(&m.manifest_sha256),
        m.testset_fingerprint,
        hash(&m.encoder_sha256),
        m.files.len(),
        v.bytes,
        escape(&m.vsn_version),
        escape(&m.git_revision),
    )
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
