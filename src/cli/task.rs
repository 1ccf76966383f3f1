//! Task options shared by the subcommands that run episodes.

use anyhow::Context;
use vsn::env::{MazeConfig, RewardKind, default_max_steps};
use vsn::render::{RenderSettings, parse_size};
use vsn::world::TestSetName;

/// How the maze task is set up; defaults are the paper's main setting.
#[derive(Debug, clap::Args)]
pub struct TaskArgs {
    /// Test set: PROFILE-sSIZE (paper-s3, paper-s5, vsn-s3, ...).
    #[arg(long, default_value = "paper-s3")]
    pub testset: String,
    /// Reward: distance (the reference code's), geodesic (the paper text's) or navigation (sparse).
    #[arg(long, default_value = "distance")]
    pub reward: String,
    /// Forward step in metres (the paper's alternative: 0.4).
    #[arg(long, default_value_t = 0.7)]
    pub forward_step: f64,
    /// Turn step in degrees (the paper's alternative: 22.5).
    #[arg(long, default_value_t = 45.0)]
    pub turn_step: f64,
    /// Step limit [default: 300 for S3, 600 for S5, rows·cols·24 otherwise].
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Render egocentric observations of this size (WIDTHxHEIGHT, e.g. 80x60) at every step;
    /// their hashes enter the step hashes.
    #[arg(long)]
    pub observe: Option<String>,
}

impl TaskArgs {
    /// The `--observe` size as `[width, height]`, when given.
    pub fn observe_size(&self) -> anyhow::Result<Option<[usize; 2]>> {
        self.observe.as_deref().map(|s| parse_size(s).map(|(w, h)| [w, h]).context("--observe")).transpose()
    }

    /// The parsed test-set name and the task configuration.
    pub fn resolve(&self) -> anyhow::Result<(TestSetName, MazeConfig)> {
        self.resolve_named(&self.testset, "--testset")
    }

    /// The name `name` given by `flag` (a test set, or a maze stream's), parsed, and the task
    /// configuration.
    pub fn resolve_named(&self, name: &str, flag: &str) -> anyhow::Result<(TestSetName, MazeConfig)> {
        if vsn::house::HouseSetName::is_house_name(name) {
            anyhow::bail!(
                "{flag}: '{name}' is a house test set; the indoor task runs under `vsn house` (vsn house eval --testset {name}), this command takes maze test sets (paper-s3, paper-s5, vsn-sN)"
            );
        }
        let testset = TestSetName::parse(name).with_context(|| flag.to_string())?;
        let config = MazeConfig {
            size: testset.size,
            forward_step: self.forward_step,
            turn_step: self.turn_step,
            max_steps: self.max_steps.unwrap_or_else(|| default_max_steps(testset.size)),
            reward: RewardKind::parse(&self.reward).context("--reward")?,
            observation: match &self.observe {
                Some(size) => {
                    let (w, h) = parse_size(size).context("--observe")?;
                    Some(RenderSettings::sized(w, h))
                }
                None => None,
            },
        };
        config.validate().context("task configuration")?;
        Ok((testset, config))
    }
}

/// Refuses the first of `flags` (a maze-only flag and whether it was given) that was given,
/// for a house test set.
pub fn refuse_maze_only(flags: &[(&str, bool)]) -> anyhow::Result<()> {
    match flags.iter().find(|(_, given)| *given) {
        Some((flag, _)) => anyhow::bail!(
            "{flag} is a maze option; a house test set takes Habitat's task (accepted here: --agent, --checkpoint, --mode, --seed, --max-steps, --observe and the command's own flags; the rest in vsn house)"
        ),
        None => Ok(()),
    }
}

impl TaskArgs {
    /// For a house test set (`--testset house-...`, or the stream named `stream`): its name and
    /// Habitat's task with this step limit (500 unless given) and observations; the maze-only
    /// flags are refused.
    pub fn house_task(
        &self,
        stream: Option<&str>,
    ) -> anyhow::Result<(vsn::house::HouseSetName, vsn::objectnav::ObjectNavConfig)> {
        refuse_maze_only(&[
            ("--reward", self.reward != "distance"),
            ("--forward-step", self.forward_step != 0.7),
            ("--turn-step", self.turn_step != 45.0),
        ])?;
        let name = match stream {
            Some(name) => vsn::house::HouseSetName::parse(name).context("--mazes")?,
            None => vsn::house::HouseSetName::parse(&self.testset).context("--testset")?,
        };
        let config = vsn::objectnav::ObjectNavConfig {
            max_steps: self.max_steps.unwrap_or(500),
            observation: self.observe_size()?,
            ..Default::default()
        };
        config.validate().context("task configuration")?;
        Ok((name, config))
    }
}

/// The most worker threads a command accepts.
pub const MAX_THREADS: usize = 512;

/// Who acts, from which seed, on how many threads.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Agent: random (or a trained policy: --checkpoint; an ONNX policy: --policy).
    #[arg(long, default_value = "random")]
    pub agent: String,
    /// Act with a trained policy: a training run (its latest checkpoint) or one of its
    /// checkpoints/update-NNNNNN.safetensors, instead of --agent.
    #[cfg(feature = "train")]
    #[arg(long, value_name = "CKPT", conflicts_with_all = ["agent", "policy"])]
    pub checkpoint: Option<std::path::PathBuf>,
    /// Act with an ONNX policy (see "Your own agent" in the README for its input/output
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
    /// The action selection of `--mode`, which only a policy takes.
    fn selection(&self) -> anyhow::Result<vsn::agent::Selection> {
        vsn::agent::Selection::parse(self.mode.as_deref().unwrap_or("egreedy:0.2")).context("--mode")
    }

    /// The agent: the named one, the trained policy of `--checkpoint` or the ONNX policy of
    /// `--policy` (for observations of `observe`, when given; else the size the model fixes).
    pub fn kind(&self, observe: Option<[usize; 2]>) -> anyhow::Result<vsn::agent::AgentKind> {
        use vsn::agent::AgentKind;
        #[cfg(feature = "train")]
        if let Some(path) = &self.checkpoint {
            let policy = vsn::agent::TrainedPolicy::load(path).context("--checkpoint")?;
            return Ok(AgentKind::Policy(std::sync::Arc::new(policy), self.selection()?));
        }
        if let Some(path) = &self.policy {
            let sessions = rayon::current_num_threads().max(self.threads);
            let policy = vsn::agent::OnnxPolicy::load(path, observe, sessions).context("--policy")?;
            return Ok(AgentKind::Onnx(std::sync::Arc::new(policy), self.selection()?));
        }
        if self.mode.is_some() {
            anyhow::bail!("--mode picks a policy's actions: give --policy MODEL.onnx or --checkpoint RUN with it");
        }
        AgentKind::parse(&self.agent).context("--agent")
    }

    /// `config` with the observations the agent needs: a policy sees what it was trained on
    /// (an --observe that differs is refused).
    pub fn observing(&self, agent: &vsn::agent::AgentKind, mut config: MazeConfig) -> anyhow::Result<MazeConfig> {
        let needs = match agent {
            #[cfg(feature = "train")]
            vsn::agent::AgentKind::Policy(policy, _) => Some(policy.observe()),
            vsn::agent::AgentKind::Onnx(policy, _) => Some(policy.observe()),
            _ => None,
        };
        if let Some([w, h]) = needs {
            match config.observation {
                Some(r) if (r.width, r.height) != (w, h) => anyhow::bail!(
                    "--observe: {}x{} differs from the {w}x{h} observations the policy takes",
                    r.width,
                    r.height
                ),
                _ => config.observation = Some(RenderSettings::sized(w, h)),
            }
        }
        Ok(config)
    }

    /// For a house test set: the agent (`--agent`, or the house policy of `--checkpoint` acting
    /// by `--mode`, argmax unless given, the paper's test) and `config` with the observations it
    /// needs; `--policy` (an ONNX maze policy) is refused.
    pub fn house_agent(
        &self,
        config: vsn::objectnav::ObjectNavConfig,
    ) -> anyhow::Result<(vsn::objectnav::IndoorAgent, vsn::objectnav::ObjectNavConfig)> {
        refuse_maze_only(&[("--policy", self.policy.is_some())])?;
        #[cfg(feature = "train")]
        let checkpoint = self.checkpoint.as_deref();
        #[cfg(not(feature = "train"))]
        let checkpoint = None;
        if self.mode.is_some() && checkpoint.is_none() {
            anyhow::bail!("--mode picks a policy's actions: give --checkpoint RUN with it");
        }
        let mode = self.mode.as_deref().unwrap_or("argmax");
        super::house::house_agent(&self.agent, checkpoint, mode, config)
    }

    /// The run configuration of `agent` (from this seed) on `testset`'s mazes under `maze`.
    pub fn run_config(
        &self,
        agent: &vsn::agent::AgentKind,
        testset: TestSetName,
        maze: &MazeConfig,
    ) -> anyhow::Result<vsn::record::RunConfig> {
        run_config(self.seed, agent, testset, maze)
    }

    /// A thread pool of the requested size.
    pub fn pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        if self.threads > MAX_THREADS {
            anyhow::bail!(
                "--threads: {} is out of range (accepted: 0 for all cores, or 1 to {MAX_THREADS})",
                self.threads
            );
        }
        rayon::ThreadPoolBuilder::new().num_threads(self.threads).build().context("thread pool")
    }
}

/// The run configuration of `agent` from root seed `seed` on `testset`'s mazes under `maze`
/// (see [`vsn::record::RunConfig::of`]).
pub fn run_config(
    seed: u64,
    agent: &vsn::agent::AgentKind,
    testset: TestSetName,
    maze: &MazeConfig,
) -> anyhow::Result<vsn::record::RunConfig> {
    vsn::record::RunConfig::of(agent, seed, testset, maze).context("the policy's file")
}
