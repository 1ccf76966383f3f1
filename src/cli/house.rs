//! `vsn house`: the indoor ObjectNav task on generated houses (test sets, evaluation,
//! pictures).

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vsn::house::{HouseSet, HouseSetName};
use vsn::objectnav::{HouseEnv, IndoorAction, IndoorAgent, ObjectNavConfig, StopRule, evaluate, follower_action};
use vsn::render::{HouseRenderer, Image, instance_colour, parse_size, render_house_top_down};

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
struct TaskArgs {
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
    fn resolve(&self) -> anyhow::Result<(HouseSetName, ObjectNavConfig)> {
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

/// Arguments of `vsn house eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    task: TaskArgs,
    /// Agent: random, or follower (the shortest-path oracle, an upper bound).
    #[arg(long, default_value = "random")]
    agent: String,
    /// Root seed of the run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print a JSON summary instead of the table.
    #[arg(long)]
    json: bool,
    /// With --json, also list every episode.
    #[arg(long, requires = "json")]
    per_episode: bool,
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
    }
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
    let renderers: Vec<HouseRenderer> = set.houses.iter().map(|w| HouseRenderer::new(&w.house)).collect();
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

fn eval(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let (name, config) = args.task.resolve()?;
    let agent = IndoorAgent::parse(&args.agent).context("--agent")?;
    if args.threads > MAX_THREADS {
        anyhow::bail!("--threads: {} is out of range (accepted: 0 for all cores, or 1 to {MAX_THREADS})", args.threads);
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build().context("thread pool")?;
    let set = pool.install(|| HouseSet::generate(name));
    let bar = progress::bar(set.episodes.len() as u64, "house eval", args.json);
    let report = pool.install(|| evaluate(&set, &config, agent, args.seed, &|| bar.inc(1)))?;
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
            let frame = HouseRenderer::new(&world.house).render(last.position, last.yaw, last.pitch, [width, height]);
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
