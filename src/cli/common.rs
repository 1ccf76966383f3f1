//! What the subcommands share: the task and agent arguments and their resolution into a run
//! configuration of the task they name (the CLI's one place that branches on the task), the
//! thread pool, the results table, what `vsn verify` prints of a run, exit codes.

use std::fmt::Write;
use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use vsn::agent::AgentKind;
use vsn::env::{MazeConfig, RewardKind, default_max_steps};
use vsn::house::HouseSetName;
use vsn::objectnav::{ObjectNavConfig, StopRule};
use vsn::record::IntegrityReport;
use vsn::render::{RenderSettings, parse_size};
use vsn::task::house::{HouseAgent, HouseRunConfig};
use vsn::task::maze::RunConfig;
use vsn::task::{PolicyFor, PolicyRef, RunSettings, Summary, Task};
use vsn::world::TestSetName;

/// A maze's frame as the paper renders it, `[width, height]`.
const MAZE_FRAME: [usize; 2] = [80, 60];

/// Exit status of an intact but incomplete run.
pub const INCOMPLETE: u8 = 3;

/// How the task is set up; defaults are the paper's settings (a maze's or Habitat's).
#[derive(Debug, clap::Args)]
pub struct TaskArgs {
    /// Test set: PROFILE-sSIZE (paper-s3, paper-s5, vsn-s3, ...) or a house test set
    /// (house-chair, house-multi, house-one).
    #[arg(long, default_value = "paper-s3")]
    pub testset: String,
    /// Maze reward: distance (the reference code's), geodesic (the paper text's) or navigation (sparse).
    #[arg(long)]
    pub reward: Option<String>,
    /// Maze forward step in metres [default: 0.7; the paper's alternative: 0.4].
    #[arg(long)]
    pub forward_step: Option<f64>,
    /// Maze turn step in degrees [default: 45; the paper's alternative: 22.5].
    #[arg(long)]
    pub turn_step: Option<f64>,
    /// House stop rule: oracle (success on arrival, 5 actions: pyRIL) or action (the agent
    /// calls STOP, 6 actions: Habitat) [default: oracle].
    #[arg(long)]
    pub stop: Option<String>,
    /// House success distance to the nearest view point, in metres [default: 0.2; the 2022
    /// challenge: 0.1].
    #[arg(long)]
    pub success_distance: Option<f64>,
    /// Step limit [default: 300 for S3, 600 for S5, rows·cols·24 for other mazes; 500 in a house].
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Render egocentric observations of this size (WIDTHxHEIGHT, e.g. 80x60 or 224x224) at
    /// every step; their hashes enter the step hashes.
    #[arg(long)]
    pub observe: Option<String>,
}

impl TaskArgs {
    /// The `--max-steps` limit, when given, checked against the accepted range.
    fn max_steps(&self) -> anyhow::Result<Option<usize>> {
        let given = self.max_steps.map(|n| i64::try_from(n).unwrap_or(i64::MAX));
        Ok(given.map(|n| vsn::limits::max_steps("--max-steps", n)).transpose()?)
    }

    /// The `--observe` size as `[width, height]`, when given.
    pub fn observe_size(&self) -> anyhow::Result<Option<[usize; 2]>> {
        self.observe.as_deref().map(|s| parse_size(s).map(|(w, h)| [w, h]).context("--observe")).transpose()
    }

    /// Refuses the options of the task `name` does not name (`maze` flags for a house test
    /// set, house flags for a maze one).
    fn refuse_other_task(&self, house: bool) -> anyhow::Result<()> {
        let (flags, what): (&[(&str, bool)], &str) = if house {
            (
                &[
                    ("--reward", self.reward.is_some()),
                    ("--forward-step", self.forward_step.is_some()),
                    ("--turn-step", self.turn_step.is_some()),
                ],
                "a maze option; a house test set takes Habitat's task (--stop, --success-distance, --max-steps, --observe)",
            )
        } else {
            (
                &[("--stop", self.stop.is_some()), ("--success-distance", self.success_distance.is_some())],
                "a house option; a maze test set takes the paper's maze task (--reward, --forward-step, --turn-step, --max-steps, --observe)",
            )
        };
        match flags.iter().find(|(_, given)| *given) {
            Some((flag, _)) => anyhow::bail!("{flag} is {what}"),
            None => Ok(()),
        }
    }

    /// The maze test set `name` (given by `flag`), parsed, and the maze task.
    pub fn maze(&self, name: &str, flag: &str) -> anyhow::Result<(TestSetName, MazeConfig)> {
        if HouseSetName::is_house_name(name) {
            anyhow::bail!(
                "{flag}: '{name}' is a house test set; this command takes maze test sets (pictures of a house episode: vsn house render)"
            );
        }
        self.refuse_other_task(false)?;
        let testset = TestSetName::parse(name).with_context(|| flag.to_string())?;
        let config = MazeConfig {
            size: testset.size,
            forward_step: self.forward_step.unwrap_or(0.7),
            turn_step: self.turn_step.unwrap_or(45.0),
            max_steps: self.max_steps()?.unwrap_or_else(|| default_max_steps(testset.size)),
            reward: RewardKind::parse(self.reward.as_deref().unwrap_or("distance")).context("--reward")?,
            observation: self.observe_size()?.map(|[w, h]| RenderSettings::sized(w, h)),
        };
        config.validate().context("task configuration")?;
        Ok((testset, config))
    }

    /// The house test set `name` (given by `flag`), parsed, and Habitat's task.
    fn house(&self, name: &str, flag: &str) -> anyhow::Result<(HouseSetName, ObjectNavConfig)> {
        self.refuse_other_task(true)?;
        let set = HouseSetName::parse(name).with_context(|| flag.to_string())?;
        let config = ObjectNavConfig {
            stop: StopRule::parse(self.stop.as_deref().unwrap_or("oracle")).context("--stop")?,
            success_distance: self.success_distance.unwrap_or(0.2),
            max_steps: self.max_steps()?.unwrap_or(500),
            observation: self.observe_size()?,
            ..ObjectNavConfig::default()
        };
        config.validate().context("task configuration")?;
        Ok((set, config))
    }
}

/// Who acts, from which seed, on how many threads.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Agent: random, or in a house follower (the shortest-path oracle, an upper bound); or a
    /// trained policy (--checkpoint) or an ONNX policy (--policy).
    #[arg(long, default_value = "random")]
    pub agent: String,
    /// Act with a trained policy: a training run (its latest checkpoint) or one of its
    /// checkpoints/update-NNNNNN.safetensors, instead of --agent.
    #[arg(long, value_name = "CKPT", conflicts_with_all = ["agent", "policy"])]
    pub checkpoint: Option<std::path::PathBuf>,
    /// Act with an ONNX policy (see "ONNX policies" in the README for its input/output
    /// contract), instead of --agent.
    #[arg(long, value_name = "MODEL.onnx", conflicts_with = "agent")]
    pub policy: Option<std::path::PathBuf>,
    /// How the policy picks actions: egreedy:EPS (the paper's evaluator: egreedy:0.2),
    /// egreedy-sample:EPS, sample, argmax or random [default: egreedy:0.2; on a house test set
    /// argmax, the paper's Habitat test].
    #[arg(long)]
    pub mode: Option<String>,
    /// Root seed of the run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0: all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl AgentArgs {
    /// The policy reference of `--checkpoint` or `--policy` acting by `--mode` (`default` unless
    /// given); `None` for a named agent (a `--mode` without a policy is refused).
    fn policy_ref(&self, default: &str) -> anyhow::Result<Option<PolicyRef>> {
        let path = match (&self.checkpoint, &self.policy) {
            (Some(p), _) => p,
            (None, Some(p)) => p,
            (None, None) => {
                if self.mode.is_some() {
                    anyhow::bail!(
                        "--mode picks a policy's actions: give --policy MODEL.onnx or --checkpoint RUN with it"
                    );
                }
                return Ok(None);
            }
        };
        let flag = if self.checkpoint.is_some() { "--checkpoint" } else { "--policy" };
        let is_onnx = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx"));
        if self.policy.is_some() && !is_onnx {
            anyhow::bail!(
                "--policy '{}': not an ONNX model (accepted: a .onnx file; a training run or its .safetensors checkpoint goes to --checkpoint)",
                path.display()
            );
        }
        let selection = self.mode.clone().unwrap_or_else(|| default.to_string());
        vsn::agent::Selection::parse(&selection).context("--mode")?;
        let checkpoint = if self.checkpoint.is_some() { checkpoint_file(path).context(flag)? } else { path.clone() };
        let checkpoint = checkpoint
            .canonicalize()
            .with_context(|| format!("{flag} '{}': no such file", path.display()))?
            .display()
            .to_string();
        Ok(Some(PolicyRef { checkpoint, params_sha256: String::new(), selection }))
    }

    /// A thread pool of the requested size.
    pub fn pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        pool(self.threads)
    }
}

/// The weights file a `--checkpoint` names: the file itself, or a training run's latest.
fn checkpoint_file(path: &Path) -> anyhow::Result<std::path::PathBuf> {
    #[cfg(feature = "train")]
    {
        Ok(vsn::agent::TrainedPolicy::checkpoint_file(path)?.1)
    }
    #[cfg(not(feature = "train"))]
    anyhow::bail!("{}: this vsn was built without training (cargo build with the train feature)", path.display())
}

/// A thread pool of `threads` workers (0: all cores).
pub fn pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    Ok(vsn::limits::thread_pool("--threads", i64::try_from(threads).unwrap_or(i64::MAX))?)
}

/// What a run records beyond its task and agent: how many episodes of which source, what is
/// stored, which shard.
#[derive(Clone, Debug, Default)]
pub struct Storage {
    /// A stream's name (`--mazes`), instead of the test set's episodes.
    pub stream: Option<String>,
    /// Episodes (none: the test set's, or 100 of a stream).
    pub episodes: Option<usize>,
    /// Episodes per file (none: 1 for a test set, 100 for a stream).
    pub per_file: Option<usize>,
    /// Store images.
    pub images: bool,
    /// Their PNG compression (none: the default level).
    pub image_compression: Option<vsn::render::ImageCompression>,
    /// Render no observations (mazes only).
    pub no_observe: bool,
    /// Observations a maze recording renders when none are asked (`vsn record`'s 80x60).
    pub observe_by_default: bool,
    /// The encoder whose embeddings are stored (mazes only).
    pub encoder: Option<String>,
    /// `--shard K/N`.
    pub shard: Option<vsn::task::Shard>,
}

/// A run configuration of the task the arguments name, and its agent.
pub enum Resolved {
    /// A maze run.
    Maze(RunConfig, AgentKind),
    /// A house run.
    House(HouseRunConfig, HouseAgent),
}

/// Runs `$body` with `$config` and `$agent` bound to a [`Resolved`]'s, and `$task` to its task
/// type (the body is generic code, compiled once per task).
macro_rules! with_resolved {
    ($resolved:expr, $task:ident, ($config:ident, $agent:ident) => $body:expr) => {
        match $resolved {
            $crate::cli::common::Resolved::Maze($config, $agent) => {
                type $task = vsn::task::Maze;
                $body
            }
            $crate::cli::common::Resolved::House($config, $agent) => {
                type $task = vsn::task::ObjectNav;
                $body
            }
        }
    };
}
pub(crate) use with_resolved;

/// Resolves the task and agent arguments (and what a recording stores) into the run
/// configuration of the task they name: the test set's (or `storage.stream`'s) task decides.
pub fn resolve(task: &TaskArgs, who: &AgentArgs, storage: &Storage) -> anyhow::Result<Resolved> {
    let (name, flag) = match &storage.stream {
        Some(name) => (name.as_str(), "--mazes"),
        None => (task.testset.as_str(), "--testset"),
    };
    if HouseSetName::is_house_name(name) {
        resolve_house(task, who, storage, (name, flag))
    } else {
        resolve_maze(task, who, storage, (name, flag))
    }
}

fn resolve_maze(task: &TaskArgs, who: &AgentArgs, s: &Storage, (name, flag): (&str, &str)) -> anyhow::Result<Resolved> {
    let (testset, mut maze) = task.maze(name, flag)?;
    let mut policy = who.policy_ref("egreedy:0.2")?;
    let agent = match &mut policy {
        Some(p) => {
            let observe = maze.observation.map(|r| [r.width, r.height]);
            let (agent, takes) = load(p, observe, PolicyFor::Maze)?;
            match maze.observation {
                Some(r) if [r.width, r.height] != takes => anyhow::bail!(
                    "--observe: {}x{} differs from the {}x{} observations the policy takes (accepted: --observe {}x{}, or none)",
                    r.width,
                    r.height,
                    takes[0],
                    takes[1],
                    takes[0],
                    takes[1]
                ),
                Some(_) => {}
                None if takes == [MAZE_FRAME[1], MAZE_FRAME[0]] => anyhow::bail!(
                    "--policy: the model takes {}x{} frames (obs [N, {}, {}, 3]), the maze's {}x{} with H and W swapped (accepted: a model of obs [N, {}, {}, 3], N×H×W×3; or --observe {}x{} to play it at that size)",
                    takes[0],
                    takes[1],
                    takes[1],
                    takes[0],
                    MAZE_FRAME[0],
                    MAZE_FRAME[1],
                    MAZE_FRAME[1],
                    MAZE_FRAME[0],
                    takes[0],
                    takes[1]
                ),
                None => maze.observation = Some(RenderSettings::sized(takes[0], takes[1])),
            }
            agent
        }
        None => AgentKind::parse(&who.agent).context("--agent")?,
    };
    let stream = s.stream.is_some();
    let most = if stream { vsn::world::MAX_STREAM_MAZES } else { vsn::world::TESTSET_MAZES };
    let episodes = s.episodes.unwrap_or(if stream { 100 } else { most });
    if !(1..=most).contains(&episodes) {
        let what = if stream { "a maze stream" } else { "a test set (for more, record a maze stream: --mazes vsn-sN)" };
        anyhow::bail!("--episodes: {episodes} is out of range (accepted: 1 to {most} for {what})");
    }
    let observe = match (s.no_observe, maze.observation) {
        (true, _) => None,
        (false, Some(r)) => Some([r.width, r.height]),
        (false, None) => s.observe_by_default.then_some(MAZE_FRAME),
    };
    let encoder = match s.encoder.as_deref() {
        Some(name) if name != vsn::agent::BUILTIN_NAME => Some(
            Path::new(name)
                .canonicalize()
                .with_context(|| format!("--encoder '{name}': no such model file"))?
                .display()
                .to_string(),
        ),
        other => other.map(str::to_string),
    };
    let config = RunConfig {
        observe,
        images: s.images,
        image_compression: s.images.then(|| s.image_compression.unwrap_or_default()),
        episodes,
        encoder,
        shard: s.shard,
        maze_stream: stream,
        episodes_per_file: per_file(s, stream)?,
        ..RunConfig::of(&agent, who.seed, testset, &maze)?
    };
    Ok(Resolved::Maze(config, agent))
}

fn resolve_house(
    task: &TaskArgs,
    who: &AgentArgs,
    s: &Storage,
    (name, flag): (&str, &str),
) -> anyhow::Result<Resolved> {
    for (given, option) in [(s.no_observe, "--no-observe"), (s.encoder.is_some(), "--encoder")] {
        if given {
            anyhow::bail!("{option} is a maze option (a house run renders observations only with --observe WxH)");
        }
    }
    let (set, mut nav) = task.house(name, flag)?;
    let mut policy = who.policy_ref("argmax")?;
    let agent = match &mut policy {
        Some(p) => {
            let (agent, takes) = load(p, nav.observation, PolicyFor::House(nav.stop))?;
            match nav.observation {
                Some(o) if o != takes => anyhow::bail!(
                    "--observe: {}x{} differs from the {}x{} observations the policy takes (accepted: --observe {}x{}, or none)",
                    o[0],
                    o[1],
                    takes[0],
                    takes[1],
                    takes[0],
                    takes[1]
                ),
                _ => nav.observation = Some(takes),
            }
            HouseAgent::Agent(agent)
        }
        None => HouseAgent::parse(&who.agent).map_err(|e| anyhow::anyhow!("--agent: {e}"))?,
    };
    let stream = s.stream.is_some();
    let capacity = vsn::task::house::HouseSource::capacity_of(set, stream);
    let episodes = s.episodes.unwrap_or(if stream { 100 } else { capacity });
    if !(1..=capacity).contains(&episodes) {
        let what = if stream { "the most a house stream records" } else { "the test set's episodes" };
        anyhow::bail!("--episodes: {episodes} is out of range (accepted: 1 to {capacity}, {what})");
    }
    if s.images && nav.observation.is_none() {
        anyhow::bail!("--images: storing images needs observations (accepted: --observe WxH with it, e.g. 224x224)");
    }
    let config = HouseRunConfig {
        testset: set.name().to_string(),
        agent: agent.name().to_string(),
        seed: who.seed,
        task: nav,
        episodes,
        shard: s.shard,
        stream,
        episodes_per_file: per_file(s, stream)?,
        images: s.images,
        image_compression: s.images.then(|| s.image_compression.unwrap_or_default()),
        policy,
        external: None,
    };
    Ok(Resolved::House(config, agent))
}

/// Episodes per file: given, else 1 for a test set and 100 for a stream.
fn per_file(s: &Storage, stream: bool) -> anyhow::Result<usize> {
    let n = s.per_file.unwrap_or(if stream { 100 } else { 1 });
    let most = vsn::record::MAX_EPISODES_PER_FILE;
    if !(1..=most).contains(&n) {
        anyhow::bail!("--episodes-per-file: {n} is out of range (accepted: 1 to {most})");
    }
    Ok(n)
}

/// Loads the policy `p` names (filling in its parameters' hash) for `task`: the agent and the
/// observation size it takes.
fn load(p: &mut PolicyRef, observe: Option<[usize; 2]>, task: PolicyFor) -> anyhow::Result<(AgentKind, [usize; 2])> {
    let flag = if p.checkpoint.ends_with(".onnx") { "--policy" } else { "--checkpoint" };
    let (agent, takes) = vsn::task::load_policy_fresh(p, observe, task).context(flag)?;
    Ok((agent, takes))
}

/// A results table: the header line, each table line of the summary padded to 20 columns, then
/// `mean ± std`, then the fingerprint.
pub fn results<T: Task>(config: &T::Config, summary: &Summary, fingerprint: &str) -> String {
    let mut out = String::new();
    let frames = config.observe().map_or(String::new(), |[w, h]| format!(" · {w}x{h} frames"));
    let _ = writeln!(
        out,
        "{} · agent {} · seed {} · {} episodes · {}{frames}",
        config.episodes_name(),
        config.agent_label(),
        config.seed(),
        summary.episodes,
        T::settings_line(config)
    );
    let shown: Vec<&str> = T::summary_lines(config).iter().filter(|l| l.table).map(|l| l.key).collect();
    for (key, label, stat) in &summary.lines {
        if shown.contains(key) {
            let _ = writeln!(out, "  {label:<20}{}", stat.display());
        }
    }
    let _ = writeln!(out, "test set fingerprint {fingerprint}");
    out
}

/// `DAMAGED RUN: the first problem (and N more problems)`, when there are problems.
pub fn damaged(run: &Path, problems: &[impl std::fmt::Display]) -> Option<String> {
    let first = problems.first()?;
    let more = problems.len() - 1;
    let tail = if more > 0 { format!(" (and {more} more problems)") } else { String::new() };
    Some(format!("DAMAGED {}: {first}{tail}", run.display()))
}

/// The human-readable verdict of `vsn verify` on a recorded run: what was checked, the first
/// problem (and how many more), extra files, and whether the run is incomplete.
pub fn integrity_summary(run: &Path, report: &IntegrityReport) -> String {
    let mut out = String::new();
    let _ = match damaged(run, &report.problems) {
        Some(line) => writeln!(out, "{line}"),
        None => writeln!(
            out,
            "verified {}: {} files ({} bytes), {} episodes, {} steps, {} images{}, {} embeddings",
            run.display(),
            report.files,
            report.bytes,
            report.completed,
            report.steps,
            report.images,
            if report.images_decoded || report.images == 0 { "" } else { " (left encoded)" },
            report.embeddings
        ),
    };
    for extra in &report.extra {
        let _ = writeln!(out, "extra file not part of the run: {extra}");
    }
    if report.ok() && !report.complete() {
        let _ = writeln!(out, "{}", incomplete_line(run, report.completed, report.episodes));
    }
    out
}

/// The line naming an incomplete run's progress and how to continue it.
pub fn incomplete_line(run: &Path, committed: usize, episodes: usize) -> String {
    format!("incomplete: {committed} of {episodes} episodes (finish it with vsn record --resume {})", run.display())
}

/// Exit 1 when something is wrong, else 3 for an incomplete run, else 0.
pub fn exit_code(ok: bool, complete: bool) -> ExitCode {
    match (ok, complete) {
        (false, _) => ExitCode::from(1),
        (true, false) => ExitCode::from(INCOMPLETE),
        (true, true) => ExitCode::SUCCESS,
    }
}

/// The human-readable verdict on a training run.
#[cfg(feature = "train")]
pub fn training_summary(run: &Path, report: &vsn::train::TrainIntegrity) -> String {
    let mut out = String::new();
    let _ = match damaged(run, &report.problems) {
        Some(line) => writeln!(out, "{line}"),
        None if report.golden.is_some() => writeln!(
            out,
            "verified training run {}: a golden: checkpoint {} only ({} update rows; its step records and other checkpoints left behind on purpose)",
            run.display(),
            report.updates_committed,
            report.updates_recorded
        ),
        None => writeln!(
            out,
            "verified training run {}: {} updates recorded, {} checkpointed ({} checkpoints), {} update files ({} bytes){}",
            run.display(),
            report.updates_recorded,
            report.updates_committed,
            report.checkpoints.len(),
            report.files,
            report.bytes,
            if report.steps_recorded { "" } else { "; no step records (checkpoints and updates only)" }
        ),
    };
    if !report.provisional.is_empty() {
        let _ = writeln!(
            out,
            "{} update files after the last checkpoint are provisional (a resume redoes them)",
            report.provisional.len()
        );
    }
    for extra in &report.extra {
        let _ = writeln!(out, "extra file not part of the run: {extra}");
    }
    if report.ok() && !report.complete() {
        let _ = writeln!(
            out,
            "incomplete: {} of {} updates (continue it with vsn train --resume {})",
            report.updates_committed,
            report.updates_planned,
            run.display()
        );
    }
    out
}

/// What a render command prints: with `hash`, the SHA-256 of `image`'s pixels alone; else the
/// line naming the PNG written to `out` (nothing when there is none).
pub fn written(image: &vsn::render::Image, out: Option<&std::path::Path>, hash: bool) -> String {
    match (hash, out) {
        (true, _) => format!("{}\n", vsn::hash::hex(&image.sha256())),
        (false, Some(out)) => format!("wrote {} ({}x{} PNG)\n", out.display(), image.width, image.height),
        (false, None) => String::new(),
    }
}
