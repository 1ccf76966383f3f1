//! `vsn house`: what is particular to the indoor ObjectNav task: its test sets' houses and
//! episodes, pictures of an episode, house frame throughput, and scenes users bring. Its runs
//! are evaluated, recorded, verified and replayed by the general commands (`vsn eval
//! --testset house-chair`, `vsn record`, `vsn verify`, `vsn replay`).

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::house::{HouseSet, HouseSetName};
use vsn::objectnav::{HouseEnv, IndoorAction, ObjectNavConfig, StopRule, follower_action};
use vsn::render::{Image, IndoorRenderer, instance_colour, parse_size, render_house_top_down};
use vsn::task::house::{HouseAgent, HouseEpisodeRow, HouseRunConfig};

/// Arguments of `vsn house`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Write a PNG of the agent's view, its instance view or the top-down map of an episode.
    Render(RenderArgs),
    /// Measure house frames and env steps with frames per second, on one thread.
    Bench(BenchArgs),
    /// Run the task on a scene you bring: a .glb (or HM3D's .basis.glb) with its stage config
    /// and semantics.
    Import(ImportArgs),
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

/// The episode's task; the defaults are the paper's Habitat run.
#[derive(Debug, clap::Args)]
pub struct RenderTask {
    /// House test set: house-chair, house-multi or house-one.
    #[arg(long, default_value = "house-chair")]
    testset: String,
    /// oracle (5 actions) or action (6 actions: STOP first).
    #[arg(long, default_value = "oracle")]
    stop: String,
}

impl RenderTask {
    fn resolve(&self) -> anyhow::Result<(HouseSetName, ObjectNavConfig)> {
        let name = HouseSetName::parse(&self.testset).context("--testset")?;
        let config = ObjectNavConfig { stop: StopRule::parse(&self.stop).context("--stop")?, ..Default::default() };
        Ok((name, config))
    }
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
    task: RenderTask,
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
    /// Print the SHA-256 of the picture's pixels, as the only output (instead of the line naming
    /// the PNG written).
    #[arg(long)]
    hash: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        Command::Render(a) => render(a),
        Command::Bench(a) => bench(a),
        Command::Import(a) => import(a),
    }
}

/// Reads a file for import, naming it in the error.
fn read_bytes(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading '{}'", path.display()))
}

fn import(args: ImportArgs) -> anyhow::Result<ExitCode> {
    use vsn::objectnav::{ImportOptions, ImportedWorld, IndoorWorld};
    use vsn::scene::{StageAxes, load_glb, parse_semantic_txt, parse_stage_config};
    let agent = HouseAgent::parse(&args.agent).context("--agent")?;
    if !matches!(agent, HouseAgent::Follower | HouseAgent::Agent(vsn::agent::AgentKind::Random)) {
        anyhow::bail!("--agent: '{}' (accepted: random, follower)", args.agent);
    }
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
        let hint = if args.stage.is_none() {
            "its axes may need its stage config (accepted: --stage ID.stage_config.json), or a wider --band"
        } else {
            "try a wider --band"
        };
        anyhow::bail!(
            "{shown}: no start in the main free space lies {}–{} m from a '{}' view point ({hint})",
            band.0,
            band.1,
            goal.name()
        );
    }
    let mut rows: Vec<HouseEpisodeRow> = Vec::new();
    let mut first_path = Vec::new();
    let mut last_pose = None;
    for (k, e) in episodes.iter().enumerate() {
        let mut path = Vec::new();
        let env = vsn::task::house::play_house_episode(
            world.clone(),
            e.clone(),
            &config,
            &agent,
            (args.seed, k),
            &mut |s, _, _| {
                path.push(s.position);
                if k == 0 {
                    last_pose = Some(*s);
                }
            },
        )?;
        if k == 0 {
            first_path = path;
        }
        rows.push(vsn::task::house::episode_row((args.seed, k), e, shown.clone(), &env));
    }
    let lines = <vsn::task::ObjectNav as vsn::task::Task>::summary_lines(&HouseRunConfig {
        testset: shown.clone(),
        agent: agent.name().to_string(),
        seed: args.seed,
        task: config,
        episodes: rows.len(),
        shard: None,
        stream: false,
        episodes_per_file: 1,
        images: false,
        image_compression: None,
        policy: None,
        external: None,
    });
    let summary = vsn::task::Summary::of(&rows, &lines);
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
            "agent": agent.name(), "config": config, "summary": summary.to_json(),
            "episodes": rows.iter().zip(&episodes).enumerate().map(|(k, (r, e))| serde_json::json!({
                "episode": e, "result": <vsn::task::ObjectNav as vsn::task::Task>::episode_json(r),
                "episode_hash": r.episode_hash, "habitat_geodesic": habitat_geodesic(k),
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
        for (k, (r, e)) in rows.iter().zip(&episodes).enumerate() {
            writeln!(
                out,
                "episode {k}: start ({:.2}, {:.2}) geodesic {:.2} m · {} steps · success {} · DTG {:.2} m · SPL (oracle stop) {:.2} · hash {}",
                e.start[0],
                e.start[1],
                e.geodesic,
                r.length,
                r.success,
                r.dtg,
                r.spl_oracle,
                &r.episode_hash[..16]
            )?;
        }
        let stat = |key: &str| summary.get(key).map_or("-".to_string(), |s| s.display());
        writeln!(
            out,
            "agent {} · stop {} · success {} · SoftSPL {} · DTG {}",
            agent.name(),
            config.stop.name(),
            stat("success"),
            stat("soft_spl"),
            stat("dtg")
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
    let measured = super::throughput::house(args.steps)?;
    let (steps_per_s, frames_per_s) = (measured.steps_per_s, measured.frames_per_s);
    let paths = vsn::render::simd_paths();
    if args.json {
        let doc = serde_json::json!({
            "steps": args.steps, "house_224x224_steps_per_s": steps_per_s, "house_224x224_frames_per_s": frames_per_s,
            "render_simd": paths, "house_224x224_avx512_speedup": measured.paths.avx512,
            "house_224x224_simd_speedup": measured.paths.widest,
            "house_224x224_room_culling_speedup": measured.room_culling_speedup,
        });
        super::emit(&format!("{doc}\n"))?;
    } else {
        let ratio = |r: Option<f64>| r.map_or_else(|| "-".to_string(), |r| format!("{r:.2}x"));
        super::emit(&format!(
            "house-chair, 224x224, 1 thread: {steps_per_s:.0} env steps/s with a frame each (random actions, resets included), {frames_per_s:.0} frames/s for the renderer alone; rasteriser paths {paths}: AVX-512 {} as fast as AVX2, the widest {} as fast as the baseline; drawing only the rooms in sight {:.2}x as fast as every triangle (the same pixels)\n",
            ratio(measured.paths.avx512),
            ratio(measured.paths.widest),
            measured.room_culling_speedup
        ))?;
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
    super::emit(&super::common::written(&image, args.out.as_deref(), args.hash))?;
    Ok(ExitCode::SUCCESS)
}
