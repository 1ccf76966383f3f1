//! `vsn house`: the indoor ObjectNav task on generated houses (test sets, evaluation,
//! pictures).

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::house::{HouseSet, HouseSetName};
use vsn::objectnav::{
    HouseEnv, HouseEvalReport, HouseRunConfig, IndoorAction, IndoorAgent, ObjectNavConfig, StopRule, evaluate,
    follower_action,
};
use vsn::render::{Image, IndoorRenderer, instance_colour, parse_size, render_house_top_down};

use super::progress;
use super::task::MAX_THREADS;

/// Arguments of `vsn house`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// List a house test set's houses and episodes, and its fingerprint.
    Testset(TestsetArgs),
    /// Run an agent on every episode of a house test set; print Habitat's metrics.
    Eval(EvalArgs),
    /// Write a PNG of the agent's view, its instance view or the top-down map of an episode.
    Render(RenderArgs),
    /// Measure house frames and env steps with frames per second, on one thread.
    Bench(BenchArgs),
    /// Run the task on a scene you bring: a .glb (or HM3D's .basis.glb) with its stage config
    /// and semantics.
    Import(ImportArgs),
    /// Record an agent's episodes on a house test set into a run folder, committed episode by
    /// episode: resumable, shardable (merge with `vsn merge`), verified and replayed exactly.
    Record(super::house_record::Args),
    /// Check a recorded house run without re-executing it (exit 1: damaged).
    Verify(RunArgs),
    /// Verify, then re-execute a recorded house evaluation and compare every step (exit 1: a
    /// difference, named).
    Replay(RunArgs),
}

/// Arguments of `vsn house verify` and `vsn house replay`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The run folder (`vsn house record --out RUN`, `vsn house eval --out RUN`).
    run: PathBuf,
    /// Print JSON: {"run", "ok", "problems"} (verify) or {"run", "ok", "difference"} (replay).
    #[arg(long)]
    json: bool,
}

/// Arguments of `vsn house import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// The scene: a .glb file (HM3D's ID.basis.glb, a plain ID.glb, any glTF binary).
    scene: PathBuf,
    /// Habitat's stage config (`up`, `front`, `scale`), e.g. simple_room.stage_config.json.
    #[arg(long, value_name = "JSON")]
    stage: Option<PathBuf>,
    /// HM3D's semantic mesh (ID.semantic.glb: the instances as vertex colours).
    #[arg(long, value_name = "GLB", requires = "semantic_txt")]
    semantic_mesh: Option<PathBuf>,
    /// HM3D's ID.semantic.txt (instance id, colour, category, region).
    #[arg(long, value_name = "TXT", requires = "semantic_mesh")]
    semantic_txt: Option<PathBuf>,
    /// Make a node an instance of a goal category: NODE=CATEGORY (repeatable), for scenes
    /// without semantics.
    #[arg(long, value_name = "NODE=CATEGORY")]
    label: Vec<String>,
    /// The goal category: chair, bed, plant, toilet, tv_monitor or sofa [default: chair, or
    /// the first episode's with --episodes-file].
    #[arg(long)]
    goal: Option<String>,
    /// Play the episodes of Habitat's ObjectNav dataset file (.json.gz or .json) instead of
    /// sampling them: their starts, rotations and categories; their stored geodesic distance is
    /// printed beside vsn's.
    #[arg(long, value_name = "FILE", conflicts_with = "episodes")]
    episodes_file: Option<PathBuf>,
    /// Episodes to sample and play.
    #[arg(long, default_value_t = 3)]
    episodes: usize,
    /// Geodesic start distances, MIN,MAX in metres (OVON's HM3D band: 1,30).
    #[arg(long, default_value = "1,30", value_name = "MIN,MAX")]
    band: String,
    /// Root seed of the episodes and the random agent.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent: random or follower.
    #[arg(long, default_value = "random")]
    agent: String,
    /// oracle or action (see `vsn house eval`).
    #[arg(long, default_value = "oracle")]
    stop: String,
    /// Step limit.
    #[arg(long, default_value_t = 500)]
    max_steps: usize,
    /// Write the top-down map (free space, goal instances, view points, episode 0's path).
    #[arg(long, value_name = "PNG")]
    top: Option<PathBuf>,
    /// Write the agent's view at the end of episode 0 (224x224).
    #[arg(long, value_name = "PNG")]
    view: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Arguments of `vsn house bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Env steps to time (random actions on house-chair's episodes, 224x224 frames).
    #[arg(long, default_value_t = 3_000)]
    steps: usize,
    /// Print JSON: {"house_224x224_steps_per_s", "house_224x224_frames_per_s", "steps"}.
    #[arg(long)]
    json: bool,
}

/// Arguments of `vsn house testset`.
#[derive(Debug, clap::Args)]
pub struct TestsetArgs {
    /// House test set: house-chair or house-multi.
    pub name: String,
    /// Print JSON: {"testset", "fingerprint", "houses": [...], "episodes": [...]}.
    #[arg(long)]
    pub json: bool,
}

/// The task's options; the defaults are the paper's Habitat run.
#[derive(Debug, clap::Args)]
pub(super) struct TaskArgs {
    /// House test set: house-chair or house-multi.
    #[arg(long, default_value = "house-chair")]
    testset: String,
    /// oracle: success when the distance to a view point is ≤ the success distance (pyRIL,
    /// 5 actions); action: the agent calls STOP (Habitat, 6 actions) and succeeds under it.
    #[arg(long, default_value = "oracle")]
    stop: String,
    /// Success distance to the nearest view point, in metres (the 2022 challenge: 0.1).
    #[arg(long, default_value_t = 0.2)]
    success_distance: f64,
    /// Step limit.
    #[arg(long, default_value_t = 500)]
    max_steps: usize,
    /// Render observations of this size (WIDTHxHEIGHT, e.g. 224x224) at every step; their
    /// hashes enter the episode hashes.
    #[arg(long)]
    observe: Option<String>,
}

impl TaskArgs {
    pub(super) fn resolve(&self) -> anyhow::Result<(HouseSetName, ObjectNavConfig)> {
        let name = HouseSetName::parse(&self.testset).context("--testset")?;
        let observation =
            self.observe.as_deref().map(|s| parse_size(s).map(|(w, h)| [w, h]).context("--observe")).transpose()?;
        let config = ObjectNavConfig {
            stop: StopRule::parse(&self.stop).context("--stop")?,
            success_distance: self.success_distance,
            max_steps: self.max_steps,
            observation,
            ..ObjectNavConfig::default()
        };
        config.validate().context("task configuration")?;
        Ok((name, config))
    }
}

/// Who acts in a house, from which seed, on how many threads.
#[derive(Debug, clap::Args)]
pub(super) struct HouseAgentArgs {
    /// Agent: random, or follower (the shortest-path oracle, an upper bound).
    #[arg(long, default_value = "random")]
    agent: String,
    /// A policy trained on houses (`vsn train` with a [house] config) instead of --agent: a
    /// training run (its latest checkpoint) or one of its checkpoints/update-NNNNNN.safetensors.
    /// Observations are rendered at the size it was trained on.
    #[arg(long, value_name = "RUN|CKPT", conflicts_with = "agent")]
    checkpoint: Option<PathBuf>,
    /// How the policy picks actions: argmax (the paper's test), sample, egreedy:EPS,
    /// egreedy-sample:EPS or random.
    #[arg(long, requires = "checkpoint", default_value = "argmax")]
    mode: String,
    /// Root seed of the run.
    #[arg(long, default_value_t = 0)]
    pub(super) seed: u64,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub(super) threads: usize,
}

impl HouseAgentArgs {
    /// The agent, and `config` with the observations it needs.
    pub(super) fn resolve(&self, config: ObjectNavConfig) -> anyhow::Result<(IndoorAgent, ObjectNavConfig)> {
        house_agent(&self.agent, self.checkpoint.as_deref(), &self.mode, config)
    }
}

/// A thread pool of `threads` workers (0: all cores).
pub(super) fn pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    if threads > MAX_THREADS {
        anyhow::bail!("--threads: {threads} is out of range (accepted: 0 for all cores, or 1 to {MAX_THREADS})");
    }
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("thread pool")
}

/// Arguments of `vsn house eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    task: TaskArgs,
    #[command(flatten)]
    who: HouseAgentArgs,
    /// Print a JSON summary instead of the table.
    #[arg(long)]
    json: bool,
    /// With --json, also list every episode.
    #[arg(long, requires = "json")]
    per_episode: bool,
    /// Also record the evaluation as `vsn house record --out RUN` does (house.json, a steps
    /// and an episodes table per episode, run.mcap); `vsn verify` and `vsn replay` check it.
    #[arg(long, value_name = "RUN")]
    out: Option<PathBuf>,
}

/// Which picture `vsn house render` draws.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum View {
    /// The agent's RGB camera.
    Ego,
    /// The agent's instance view (a colour per object instance).
    Instances,
    /// The house from above, with the free space, the goal's view points and the path.
    Top,
}

/// Arguments of `vsn house render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    #[command(flatten)]
    task: TaskArgs,
    /// Index of the episode.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Actions to play first (ids under --stop, separated by whitespace or commas; a file,
    /// or `-` for stdin); the picture shows the final state (the top view, the whole path).
    #[arg(long)]
    actions: Option<String>,
    /// Play the shortest-path follower's actions (after any --actions) until the episode ends.
    #[arg(long)]
    follow: bool,
    /// ego, instances or top.
    #[arg(long, value_enum, default_value = "ego")]
    view: View,
    /// Image size WIDTHxHEIGHT of the ego and instance views.
    #[arg(long, default_value = "224x224")]
    size: String,
    /// Pixels per metre of the top view.
    #[arg(long, default_value_t = 40.0)]
    scale: f64,
    /// Output PNG.
    #[arg(long, required_unless_present = "hash")]
    out: Option<PathBuf>,
    /// Print the SHA-256 of the picture's pixels.
    #[arg(long)]
    hash: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        Command::Testset(a) => testset(a),
        Command::Eval(a) => eval(a),
        Command::Render(a) => render(a),
        Command::Bench(a) => bench(a),
        Command::Import(a) => import(a),
        Command::Record(a) => super::house_record::run(a),
        Command::Verify(a) => verify(a),
        Command::Replay(a) => replay(a),
    }
}

fn verify(args: RunArgs) -> anyhow::Result<ExitCode> {
    verify_run(&args.run, args.json)
}

/// `vsn house verify RUN` (and `vsn verify` of a house run): exit 0 complete and intact, 1
/// damaged, 3 intact but incomplete.
pub(super) fn verify_run(run: &std::path::Path, json: bool) -> anyhow::Result<ExitCode> {
    let problems = vsn::objectnav::verify_house_run(run)?;
    let difference = problems.first().cloned();
    let manifest = vsn::objectnav::read_house_manifest(run)?;
    let shown = run.display().to_string();
    if json {
        let doc = serde_json::json!({"run": shown, "ok": problems.is_empty(), "complete": manifest.complete(), "problems": problems});
        super::emit(&format!("{doc}\n"))?;
    } else if problems.is_empty() {
        super::emit(&format!(
            "{shown}: intact ({} episodes: every file matches its sum, every episode's rows chain to its hash{})\n{}",
            manifest.episodes.len(),
            if manifest.complete() { ", the log is the tables'" } else { "" },
            incomplete_line(run, &manifest)
        ))?;
    } else {
        for p in &problems {
            eprintln!("{shown}: {p}");
        }
    }
    Ok(house_exit(&difference, &manifest))
}

/// The line naming an incomplete run's progress and how to continue it (empty when complete).
fn incomplete_line(run: &std::path::Path, m: &vsn::objectnav::HouseRunManifest) -> String {
    if m.complete() {
        return String::new();
    }
    format!(
        "incomplete: {} of {} episodes (finish it with vsn record --resume {})\n",
        m.episodes.len(),
        m.run.episode_range().len(),
        run.display()
    )
}

/// Exit 1 on a problem or difference, else 3 for an incomplete run, else 0.
fn house_exit(problem: &Option<String>, m: &vsn::objectnav::HouseRunManifest) -> ExitCode {
    match (problem, m.complete()) {
        (Some(_), _) => ExitCode::from(1),
        (None, false) => ExitCode::from(super::verify::INCOMPLETE),
        (None, true) => ExitCode::SUCCESS,
    }
}

fn replay(args: RunArgs) -> anyhow::Result<ExitCode> {
    replay_run(&args.run, args.json)
}

/// `vsn house replay RUN` (and `vsn replay` of a house run): its committed episodes
/// re-executed; exit as `verify_run`.
pub(super) fn replay_run(run: &std::path::Path, json: bool) -> anyhow::Result<ExitCode> {
    let shown = run.display().to_string();
    let problems = vsn::objectnav::verify_house_run(run)?;
    let manifest = vsn::objectnav::read_house_manifest(run)?;
    let difference = match problems.first() {
        Some(p) => Some(format!("not intact: {p}")),
        None => vsn::objectnav::replay_house_run(run)?,
    };
    if json {
        let doc = serde_json::json!({"run": shown, "ok": difference.is_none(), "complete": manifest.complete(), "difference": difference});
        super::emit(&format!("{doc}\n"))?;
    } else {
        match &difference {
            None => super::emit(&format!(
                "{shown}: replayed exactly ({} episodes: every step, image and episode hash)\n{}",
                manifest.episodes.len(),
                incomplete_line(run, &manifest)
            ))?,
            Some(d) => eprintln!("{shown}: {d}"),
        }
    }
    Ok(house_exit(&difference, &manifest))
}

/// Reads a file for import, naming it in the error.
fn read_bytes(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading '{}'", path.display()))
}

fn import(args: ImportArgs) -> anyhow::Result<ExitCode> {
    use vsn::objectnav::{ImportOptions, ImportedWorld, IndoorWorld};
    use vsn::scene::{StageAxes, load_glb, parse_semantic_txt, parse_stage_config};
    let agent = IndoorAgent::parse(&args.agent).context("--agent")?;
    let habitat = match &args.episodes_file {
        Some(p) => Some(vsn::scene::parse_objectnav_episodes(&read_bytes(p)?, &p.display().to_string())?),
        None => None,
    };
    let goal = match (&args.goal, &habitat) {
        (Some(g), _) => vsn::house::Category::parse_goal(g).context("--goal")?,
        (None, Some(h)) => h
            .iter()
            .find_map(|e| vsn::objectnav::category_of_name(&e.object_category))
            .context("--episodes-file: no episode asks for a goal category vsn knows (chair, bed, plant, toilet, tv_monitor, sofa)")?,
        (None, None) => vsn::house::Category::Chair,
    };
    let band = parse_band(&args.band).context("--band")?;
    if !(1..=10_000).contains(&args.episodes) {
        anyhow::bail!("--episodes: {} is out of range (accepted: 1 to 10000)", args.episodes);
    }
    let config = ObjectNavConfig {
        stop: StopRule::parse(&args.stop).context("--stop")?,
        max_steps: args.max_steps,
        observation: None,
        ..ObjectNavConfig::default()
    };
    config.validate().context("task configuration")?;
    let labels: Vec<(String, vsn::house::Category)> = args
        .label
        .iter()
        .map(|l| {
            let (node, category) =
                l.split_once('=').with_context(|| format!("--label '{l}': expected NODE=CATEGORY"))?;
            Ok((
                node.to_string(),
                vsn::house::Category::parse_goal(category).with_context(|| format!("--label '{l}'"))?,
            ))
        })
        .collect::<anyhow::Result<_>>()?;
    let axes = match &args.stage {
        Some(p) => parse_stage_config(&String::from_utf8_lossy(&read_bytes(p)?), &p.display().to_string())?,
        None => StageAxes::default(),
    };
    let shown = args.scene.display().to_string();
    let scene = load_glb(&read_bytes(&args.scene)?, &shown, &axes)?;
    for (node, _) in &labels {
        if !scene.node_names.iter().any(|n| n.as_deref() == Some(node.as_str())) {
            let names: Vec<&str> = scene.node_names.iter().flatten().map(String::as_str).collect();
            anyhow::bail!("--label: no node named '{node}' in '{shown}' (its nodes: {})", names.join(", "));
        }
    }
    let semantic = match (&args.semantic_mesh, &args.semantic_txt) {
        (Some(mesh), Some(txt)) => {
            let m = load_glb(&read_bytes(mesh)?, &mesh.display().to_string(), &axes)?;
            let t = parse_semantic_txt(&String::from_utf8_lossy(&read_bytes(txt)?), &txt.display().to_string())?;
            Some((m, t))
        }
        _ => None,
    };
    let world = ImportedWorld::build(
        &scene,
        semantic.as_ref().map(|(m, t)| (m, t.as_slice())),
        &labels,
        ImportOptions::default(),
    )
    .map_err(|e| anyhow::anyhow!("{shown}: {e}"))?;
    let world = std::sync::Arc::new(world);
    let goals = world.goal(goal);
    let Some(goals) = goals else {
        let found: Vec<String> =
            world.instances.iter().map(|i| format!("{} ({})", i.name, i.category.map_or("-", |c| c.name()))).collect();
        anyhow::bail!(
            "{shown}: no '{}' with a view point to find (instances: {}; accepted: --label NODE={} or semantics naming one)",
            goal.name(),
            if found.is_empty() { "none".to_string() } else { found.join(", ") },
            goal.name()
        );
    };
    let episodes = match &habitat {
        Some(h) => world.episodes_from_habitat(h),
        None => world.episodes(goal, args.episodes, args.seed, band),
    };
    let habitat_geodesic = |k: usize| -> Option<f64> {
        let h = habitat.as_ref()?;
        let mapped: Vec<&vsn::scene::HabitatEpisode> = h
            .iter()
            .filter(|e| vsn::objectnav::category_of_name(&e.object_category).is_some_and(|c| world.goal(c).is_some()))
            .collect();
        mapped.get(k)?.geodesic_distance
    };
    if episodes.is_empty() && habitat.is_some() {
        anyhow::bail!("--episodes-file: none of its episodes asks for a category with a goal in '{shown}'");
    }
    if episodes.is_empty() {
        anyhow::bail!(
            "{shown}: no start in the main free space lies {}–{} m from a '{}' view point (try --band)",
            band.0,
            band.1,
            goal.name()
        );
    }
    let mut rows = Vec::new();
    let mut first_path = Vec::new();
    let mut last_pose = None;
    for (k, e) in episodes.iter().enumerate() {
        let mut env = HouseEnv::new(world.clone(), e.clone(), config)?;
        let mut path = vec![e.start];
        vsn::objectnav::play_episode(&mut env, &agent, args.seed, k, &mut |s, _| {
            path.push(s.position);
            if k == 0 {
                last_pose = Some(*s);
            }
        })?;
        if k == 0 {
            first_path = path;
        }
        rows.push((e.clone(), env.result(), env.episode_hash()));
    }
    let results: Vec<_> = rows.iter().map(|r| r.1.clone()).collect();
    let summary = vsn::objectnav::HouseSummary::of(&results);
    if let Some(out) = &args.top {
        let boxes: Vec<([f64; 2], [f64; 2], [u8; 3])> = world
            .instances
            .iter()
            .map(|i| {
                (
                    [i.min[0], i.min[2]],
                    [i.max[0], i.max[2]],
                    if i.category == Some(goal) { [220, 40, 40] } else { [90, 100, 140] },
                )
            })
            .collect();
        let image = vsn::render::render_grid_top_down(
            &world.grid,
            &|c| world.has_floor(c),
            &boxes,
            &goals.view_points,
            &first_path,
            40.0,
        );
        image.write_png(out)?;
    }
    if let (Some(out), Some(s)) = (&args.view, last_pose) {
        let eye = [s.position[0], world.eye_height(s.position), s.position[1]];
        world.renderer().render_from(eye, s.yaw, s.pitch, [224, 224]).image.write_png(out)?;
    }
    let (free, main) = world.grid.counts();
    if args.json {
        let doc = serde_json::json!({
            "scene": shown, "triangles": scene.triangles.len(),
            "textures": {"basis": scene.textures[0], "png": scene.textures[1], "not_decoded": scene.textures[2]},
            "grid": {"origin": world.grid.origin, "cols": world.grid.cols, "rows": world.grid.rows, "free_cells": free, "main_cells": main},
            "instances": world.instances, "goal": goal.name(), "goal_instances": goals.instances, "view_points": goals.view_points.len(),
            "agent": agent.name(), "config": config, "summary": summary,
            "episodes": rows.iter().enumerate().map(|(k, (e, r, h))| serde_json::json!({
                "episode": e, "result": r, "episode_hash": h, "habitat_geodesic": habitat_geodesic(k),
            })).collect::<Vec<_>>(),
        });
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "{shown}: {} triangles, textures decoded {} Basis + {} PNG ({} not decoded); free space {:.1} m² ({:.1} m² in the main component); {} instances",
            scene.triangles.len(),
            scene.textures[0],
            scene.textures[1],
            scene.textures[2],
            free as f64 * 0.0025,
            main as f64 * 0.0025,
            world.instances.len()
        )?;
        writeln!(
            out,
            "goal {}: instances {:?}, {} view points",
            goal.name(),
            goals.instances,
            goals.view_points.len()
        )?;
        for (k, (e, r, h)) in rows.iter().enumerate() {
            writeln!(
                out,
                "episode {k}: start ({:.2}, {:.2}) geodesic {:.2} m · {} steps · success {} · DTG {:.2} m · SPL {:.2} · hash {}",
                e.start[0],
                e.start[1],
                e.geodesic,
                r.steps,
                r.success,
                r.dtg,
                r.spl,
                &h[..16]
            )?;
        }
        writeln!(
            out,
            "agent {} · stop {} · success {} · SoftSPL {} · DTG {}",
            agent.name(),
            config.stop.name(),
            summary.success.display(),
            summary.soft_spl.display(),
            summary.dtg.display()
        )?;
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Parses `MIN,MAX` metres.
fn parse_band(text: &str) -> anyhow::Result<(f64, f64)> {
    let bad = || anyhow::anyhow!("'{text}': expected MIN,MAX in metres with 0 <= MIN < MAX, e.g. 1,30");
    let (a, b) = text.split_once(',').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if !(a.is_finite() && b.is_finite() && a >= 0.0 && a < b) {
        return Err(bad());
    }
    Ok((a, b))
}

fn bench(args: BenchArgs) -> anyhow::Result<ExitCode> {
    if args.steps == 0 {
        anyhow::bail!("--steps: 0 measures nothing (accepted: at least 1)");
    }
    let [steps_per_s, frames_per_s] = house_throughput(args.steps)?;
    if args.json {
        let doc = serde_json::json!({
            "steps": args.steps, "house_224x224_steps_per_s": steps_per_s, "house_224x224_frames_per_s": frames_per_s,
        });
        super::emit(&format!("{doc}\n"))?;
    } else {
        super::emit(&format!(
            "house-chair, 224x224, 1 thread: {steps_per_s:.0} env steps/s with a frame each (random actions, resets included), {frames_per_s:.0} frames/s for the renderer alone\n"
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// One thread, wall clock: env steps with a 224x224 frame each (random actions over
/// house-chair's episodes in turn, each env made when its episode starts), then the renderer
/// alone over the poses of that walk.
pub(super) fn house_throughput(steps: usize) -> anyhow::Result<[f64; 2]> {
    use vsn::seed::Draws;
    let set = HouseSet::generate(HouseSetName::Chair);
    let config = ObjectNavConfig { observation: Some([224, 224]), ..ObjectNavConfig::default() };
    let mut draws = vsn::seed::SeedTree::new(0).child("bench").stream();
    let mut poses = Vec::with_capacity(steps);
    let clock = std::time::Instant::now();
    let (mut done, mut episode) = (0, 0);
    while done < steps {
        let e = set.episodes[episode % set.episodes.len()].clone();
        let house = e.house;
        let mut env = HouseEnv::new(set.houses[house].clone(), e, config)?;
        while !env.is_done() && done < steps {
            let s = env.step(IndoorAction::from_id(draws.randint(5) as usize, config.stop)?)?;
            poses.push((house, s.position, s.yaw, s.pitch));
            done += 1;
        }
        episode += 1;
    }
    let steps_per_s = steps as f64 / clock.elapsed().as_secs_f64();
    let renderers: Vec<IndoorRenderer> = set.houses.iter().map(|w| IndoorRenderer::new(&w.house)).collect();
    let clock = std::time::Instant::now();
    for &(house, position, yaw, pitch) in &poses {
        std::hint::black_box(renderers[house].render(position, yaw, pitch, [224, 224]));
    }
    Ok([steps_per_s, poses.len() as f64 / clock.elapsed().as_secs_f64()])
}

/// `vsn house testset NAME`, also reached as `vsn testset house-...`.
pub fn testset(args: TestsetArgs) -> anyhow::Result<ExitCode> {
    let name = HouseSetName::parse(&args.name).context("test set")?;
    let set = HouseSet::generate(name);
    if args.json {
        let houses: Vec<_> = set
            .houses
            .iter()
            .enumerate()
            .map(|(k, w)| {
                serde_json::json!({"index": k, "attempt": w.attempt, "hash": HouseSet::house_hash(&w.house), "house": w.house})
            })
            .collect();
        let doc = serde_json::json!({
            "testset": name.name(), "fingerprint": set.fingerprint(), "houses": houses, "episodes": set.episodes,
        });
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "test set {} · {} houses · {} episodes · fingerprint {}",
            name.name(),
            set.houses.len(),
            set.episodes.len(),
            set.fingerprint()
        )?;
        writeln!(out, "{:>5}  {:>5}  {:>13}  {:>7}  {:>6}  rooms", "house", "rooms", "size (m)", "objects", "chairs")?;
        for (k, w) in set.houses.iter().enumerate() {
            let h = &w.house;
            let chairs = h.objects.iter().filter(|o| o.category == vsn::house::Category::Chair).count();
            let rooms: Vec<&str> = h.rooms.iter().map(|r| r.kind.name()).collect();
            writeln!(
                out,
                "{k:>5}  {:>5}  {:>5.2} × {:>5.2}  {:>7}  {chairs:>6}  {}",
                h.rooms.len(),
                h.extent[0],
                h.extent[1],
                h.objects.len(),
                rooms.join(" ")
            )?;
        }
        writeln!(
            out,
            "{:>7}  {:>5}  {:>10}  {:>15}  {:>6}  {:>8}",
            "episode", "house", "category", "start (x, z)", "yaw", "geodesic"
        )?;
        for (i, e) in set.episodes.iter().enumerate() {
            writeln!(
                out,
                "{i:>7}  {:>5}  {:>10}  {:>6.3}, {:>6.3}  {:>6.3}  {:>8.3}",
                e.house,
                e.category.name(),
                e.start[0],
                e.start[1],
                e.yaw,
                e.geodesic
            )?;
        }
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The agent `agent` names, or the trained house policy at `checkpoint` acting by `mode`;
/// and `config` with the observations it needs.
pub(super) fn house_agent(
    agent: &str,
    checkpoint: Option<&std::path::Path>,
    mode: &str,
    mut config: ObjectNavConfig,
) -> anyhow::Result<(IndoorAgent, ObjectNavConfig)> {
    let Some(path) = checkpoint else {
        return Ok((IndoorAgent::parse(agent).context("--agent")?, config));
    };
    #[cfg(feature = "train")]
    {
        let policy = vsn::agent::TrainedPolicy::load_house(path).context("--checkpoint")?;
        let selection = vsn::agent::Selection::parse(mode).context("--mode")?;
        config.observation = config.observation.or(Some(policy.observe()));
        vsn::objectnav::check_policy_task(&policy, &config).context("--checkpoint")?;
        Ok((IndoorAgent::Policy(std::sync::Arc::new(policy), selection), config))
    }
    #[cfg(not(feature = "train"))]
    {
        let _ = (&mut config, mode);
        anyhow::bail!(
            "--checkpoint {}: this vsn was built without training (cargo build with the train feature)",
            path.display()
        )
    }
}

fn eval(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let (name, config) = args.task.resolve()?;
    let (agent, config) = args.who.resolve(config)?;
    let evaluation = HouseEvaluation {
        name,
        config,
        agent,
        seed: args.who.seed,
        threads: args.who.threads,
        json: args.json,
        per_episode: args.per_episode,
        out: args.out,
    };
    evaluate_houses(evaluation)
}

/// A house evaluation the flags of `vsn house eval` (or `vsn eval --testset house-...`) describe.
pub(super) struct HouseEvaluation {
    /// The test set.
    pub(super) name: HouseSetName,
    /// The task.
    pub(super) config: ObjectNavConfig,
    /// Who acts.
    pub(super) agent: IndoorAgent,
    /// The root seed.
    pub(super) seed: u64,
    /// Worker threads (0: all cores).
    pub(super) threads: usize,
    /// Print JSON.
    pub(super) json: bool,
    /// With `json`, list every episode.
    pub(super) per_episode: bool,
    /// Also record the evaluation into this run folder.
    pub(super) out: Option<PathBuf>,
}

/// Runs a house evaluation and prints Habitat's metrics.
pub(super) fn evaluate_houses(args: HouseEvaluation) -> anyhow::Result<ExitCode> {
    let (name, config, agent) = (args.name, args.config, &args.agent);
    if let Some(dir) = &args.out {
        vsn::objectnav::check_new_run_dir(dir).context("--out")?;
    }
    let pool = pool(args.threads)?;
    // The test set is generated once: by the recording with --out, else here.
    let episodes = vsn::objectnav::HouseSource::capacity_of(false);
    let bar = progress::bar(episodes as u64, "house eval", args.json);
    let report = match &args.out {
        Some(dir) => {
            let run = HouseRunConfig::new(name, agent, args.seed, config, episodes);
            super::record::say_what_is_committed_on_interrupt(dir, episodes, &bar, super::house_record::committed);
            let manifest = pool.install(|| vsn::objectnav::record_house(dir, run, agent, &|| bar.inc(1)))?;
            HouseEvalReport::of_run(&manifest)?
        }
        None => {
            let set = pool.install(|| HouseSet::generate(name));
            pool.install(|| evaluate(&set, &config, agent, args.seed, &|| bar.inc(1)))?
        }
    };
    bar.finish_and_clear();
    let s = &report.summary;
    if args.json {
        let mut doc = serde_json::json!({
            "testset": report.testset, "fingerprint": report.fingerprint, "agent": report.agent,
            "seed": report.seed, "config": report.config, "summary": report.summary,
        });
        if args.per_episode {
            doc["per_episode"] = serde_json::to_value(&report.episodes)?;
        }
        super::emit(&format!("{doc}\n"))?;
    } else {
        let mut out = String::new();
        writeln!(
            out,
            "{} · agent {} · seed {} · {} episodes · stop {} · success < {} m · max {} steps",
            report.testset,
            report.agent,
            report.seed,
            s.episodes,
            config.stop.name(),
            config.success_distance,
            config.max_steps
        )?;
        super::eval::metric_lines(
            &mut out,
            &[
                ("success", s.success),
                ("SPL", s.spl),
                ("SoftSPL", s.soft_spl),
                ("SPL (oracle stop)", s.spl_oracle),
                ("DTG (m)", s.dtg),
                ("steps per episode", s.spe),
                ("episode reward", s.reward),
                ("collisions", s.collisions),
            ],
        );
        writeln!(out, "test set fingerprint {}", report.fingerprint)?;
        super::emit(&out)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Parses action ids (whitespace- or comma-separated) for `rule`.
fn parse_actions(text: &str, rule: StopRule) -> anyhow::Result<Vec<IndoorAction>> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .enumerate()
        .map(|(i, t)| {
            let id: usize = t.parse().map_err(|_| {
                anyhow::anyhow!(
                    "bad action '{t}' at item {} (accepted: 0 to {} under the {} stop rule)",
                    i + 1,
                    rule.action_count() - 1,
                    rule.name()
                )
            })?;
            IndoorAction::from_id(id, rule).with_context(|| format!("item {}", i + 1))
        })
        .collect()
}

fn render(args: RenderArgs) -> anyhow::Result<ExitCode> {
    let (name, config) = args.task.resolve()?;
    let (width, height) = parse_size(&args.size).context("--size")?;
    if !(args.scale.is_finite() && args.scale > 0.0 && args.scale <= 400.0) {
        anyhow::bail!("--scale: {} is out of range (accepted: more than 0, at most 400 pixels per metre)", args.scale);
    }
    let set = HouseSet::generate(name);
    let episode = set.episode(args.episode).context("--episode")?.clone();
    let world = set.houses[episode.house].clone();
    let actions = match &args.actions {
        Some(source) => parse_actions(&super::read_input(source)?, config.stop)
            .with_context(|| format!("actions file '{source}'"))?,
        None => Vec::new(),
    };
    let mut env = HouseEnv::new(world.clone(), episode.clone(), config)?;
    let mut path = vec![episode.start];
    let mut last = env.reset();
    for &action in &actions {
        if env.is_done() {
            break;
        }
        last = env.step(action)?;
        path.push(last.position);
    }
    while args.follow && !env.is_done() {
        last = env.step(follower_action(&env))?;
        path.push(last.position);
    }
    let image = match args.view {
        View::Top => {
            let goal = world.goal(episode.category).context("the episode's goal")?;
            render_house_top_down(&world.house, &world.grid, &goal.view_points, &path, args.scale)
        }
        View::Ego | View::Instances => {
            let frame = IndoorRenderer::new(&world.house).render(last.position, last.yaw, last.pitch, [width, height]);
            match args.view {
                View::Ego => frame.image,
                _ => {
                    let mut image = Image::filled(width, height, [0, 0, 0]);
                    for (i, &id) in frame.instances.iter().enumerate() {
                        image.rgb[i * 3..i * 3 + 3].copy_from_slice(&instance_colour(id));
                    }
                    image
                }
            }
        }
    };
    if let Some(out) = &args.out {
        image.write_png(out)?;
    }
    if args.hash {
        super::emit(&format!("{}\n", vsn::hash::hex(&image.sha256())))?;
    }
    Ok(ExitCode::SUCCESS)
}
