//! The report's section for recorded house evaluations (`vsn house eval --out RUN`): Habitat's
//! measures per run as mean ± std, and top-down figures of chosen successes and failures (the
//! house, its free space, the goal's view points and the path).

use std::fmt::Write;
use std::path::Path;

use super::{ReportError, ReportOptions, choose, escape, write_file};
use crate::house::Category;
use crate::objectnav::{
    HouseRunManifest, HouseSummary, house_run_steps, read_house_manifest, recorded_house, recorded_source,
    verify_house_run,
};
use crate::record::RecordError;
use crate::render::render_house_top_down;

/// A recorded house evaluation as the report sees it.
pub(super) struct HouseView {
    name: String,
    dir: std::path::PathBuf,
    manifest: HouseRunManifest,
}

/// Reads the house run in `dir` (refusing a damaged one) as the report's run number `number`.
pub(super) fn house_view(dir: &Path, number: usize) -> Result<HouseView, ReportError> {
    if let Some(p) = verify_house_run(dir)?.first() {
        return Err(RecordError::Input(format!("{} is damaged: {p}", dir.display())).into());
    }
    let manifest = read_house_manifest(dir)?;
    let base = dir.file_name().map_or_else(|| format!("run {number}"), |n| n.to_string_lossy().to_string());
    Ok(HouseView { name: format!("{number}. {base}"), dir: dir.to_path_buf(), manifest })
}

/// The section's HTML; the figures it names are written into `out` and listed in `files`.
pub(super) fn house_section(
    views: &[HouseView],
    out: &Path,
    options: &ReportOptions,
    files: &mut Vec<String>,
) -> Result<String, ReportError> {
    let mut html = String::from(
        "<h2>House evaluations</h2>\n<table><tr><th>run</th><th>test set</th><th>agent</th><th>stop</th><th>seed</th>\
         <th>episodes</th><th>success</th><th>SPL</th><th>SoftSPL</th><th>SPL (oracle stop)</th><th>DTG (m)</th>\
         <th>steps per episode</th><th>reward</th><th>collisions</th></tr>\n",
    );
    for v in views {
        let m = &v.manifest;
        let results: Vec<_> = m.episodes.iter().map(|e| e.result.clone()).collect();
        let s = HouseSummary::of(&results);
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&v.name),
            escape(&m.run.episodes_name()),
            escape(&shown_agent(m)),
            m.run.config.stop.name(),
            m.run.seed,
            s.episodes,
            s.success.display(),
            s.spl.display(),
            s.soft_spl.display(),
            s.spl_oracle.display(),
            s.dtg.display(),
            s.spe.display(),
            s.reward.display(),
            s.collisions.display(),
        );
    }
    html.push_str("</table>\n<p>Habitat's measures, mean ± sample standard deviation (ddof 1).</p>\n");
    html.push_str("<p>Top-down maps: the free space (light), chairs and other goals by colour, the goal's view points (green), the path (blue) from its start (white).</p>\n");
    for (i, v) in views.iter().enumerate() {
        let chosen = choose(&v.manifest.episodes, options.trajectories, |e| e.result.success, |e| e.episode);
        if chosen.is_empty() {
            continue;
        }
        let source = recorded_source(&v.dir, &v.manifest)?;
        let steps = house_run_steps(&v.dir, &v.manifest)?;
        let _ = writeln!(html, "<h3>{}</h3>\n<div class=\"grid\">", escape(&v.name));
        for e in chosen {
            let world = recorded_house(&source, &v.dir, e)?;
            let goal = Category::parse_goal(&e.category).ok().and_then(|c| world.goal(c));
            let view_points = goal.map_or(&[][..], |g| &g.view_points[..]);
            let path: Vec<[f64; 2]> = steps.get(&e.episode).into_iter().flatten().map(|s| s.position).collect();
            let image = render_house_top_down(&world.house, &world.grid, view_points, &path, 40.0);
            let png = image.to_png().map_err(|err| ReportError::write(out, err))?;
            let file = format!("house-{}-{:06}.png", i + 1, e.episode);
            write_file(&out.join(&file), &png)?;
            let verdict = if e.result.success { "success" } else { "failure" };
            let _ = writeln!(
                html,
                "<figure><img src=\"{file}\" alt=\"episode {}\"><figcaption>episode {} (house {}, {}): {verdict}, {} steps, DTG {:.2} m, SoftSPL {:.2}</figcaption></figure>",
                e.episode,
                e.episode,
                e.house,
                escape(&e.category),
                e.result.steps,
                e.result.dtg,
                e.result.soft_spl
            );
            files.push(file);
        }
        html.push_str("</div>\n");
    }
    Ok(html)
}

/// The agent as the page names it: a policy by its checkpoint's file name and its selection,
/// not by this machine's path.
fn shown_agent(m: &HouseRunManifest) -> String {
    match &m.run.policy {
        Some(p) => {
            let file =
                Path::new(&p.checkpoint).file_name().map_or_else(String::new, |n| n.to_string_lossy().to_string());
            format!("policy {file} ({})", p.selection)
        }
        None => m.run.agent.clone(),
    }
}
