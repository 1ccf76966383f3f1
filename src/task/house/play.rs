//! Playing a house episode: who acts ([`HouseAgent`]: any agent, or the shortest-path
//! follower), the one episode loop every command shares ([`play_house_episode`]), and a run
//! configuration resolved once to play its episodes ([`HouseSimulation`]).

use std::sync::Arc;

use super::HouseRunConfig;
use super::rows::{HouseEpisodeRow, HouseStepRow};
use super::source::HouseSource;
use crate::agent::{AgentError, AgentKind, Choice, View};
use crate::hash::hex;
use crate::house::{Episode, HouseSet};
use crate::objectnav::{HouseEnv, IndoorAction, IndoorStep, IndoorWorld, ObjectNavConfig, follower_action};
use crate::render::EpisodePngs;
use crate::task::{EXTERNAL_AGENT, PolicyFor, RecordError, RunSettings, agent_node, load_policy, policy_step};

/// Who acts in a house.
#[derive(Clone, Debug)]
pub enum HouseAgent {
    /// The shortest-path follower: an oracle that knows the geodesic field (Habitat's
    /// `ShortestPathFollower` in spirit), an upper bound for learned agents.
    Follower,
    /// Any agent (random, a trained or ONNX policy, an external agent's recorded choices),
    /// seeing each frame and the goal's one-hot.
    Agent(AgentKind),
}

impl HouseAgent {
    /// Parses `random` or `follower`.
    pub fn parse(name: &str) -> Result<Self, RecordError> {
        match name {
            "follower" => Ok(HouseAgent::Follower),
            other => AgentKind::parse(other).map(HouseAgent::Agent).map_err(|_| {
                RecordError::Config(format!("unknown house agent '{other}' (accepted: random, follower)"))
            }),
        }
    }

    /// The agent's name as a run records it.
    pub fn name(&self) -> &'static str {
        match self {
            HouseAgent::Follower => "follower",
            HouseAgent::Agent(AgentKind::Random) => "random",
            HouseAgent::Agent(AgentKind::External(_)) => EXTERNAL_AGENT,
            HouseAgent::Agent(_) => "policy",
        }
    }
}

/// Plays `episode` in `world` to its end with `agent` (episode `k` of a run with root `seed`:
/// its agent draws from seed-tree node `agent/k`), calling `on_step` with the reset (step 0)
/// and every step after it, the choice that led to it and the env. Returns the env at the end.
pub fn play_house_episode(
    world: Arc<dyn IndoorWorld>,
    episode: Episode,
    task: &ObjectNavConfig,
    agent: &HouseAgent,
    (seed, k): (u64, usize),
    on_step: &mut dyn FnMut(&IndoorStep, Option<&Choice>, &HouseEnv),
) -> Result<HouseEnv, RecordError> {
    let failed = |e: &dyn std::fmt::Display| RecordError::failed("playing", format!("episode {k}: {e}"));
    let rule = task.stop;
    let mut env = HouseEnv::new(world, episode, *task).map_err(|e| failed(&e))?;
    let goal = env.category().one_hot();
    fn view<'a>(env: &'a HouseEnv, goal: &'a [f32], step: usize) -> View<'a> {
        View { step, observation: env.frame().map(|f| &f.image), goal: Some(goal) }
    }
    let mut built = match agent {
        HouseAgent::Agent(kind) => Some(kind.build(&agent_node(seed, k), k, rule.action_count())),
        HouseAgent::Follower => None,
    };
    let mut last = env.start_step();
    on_step(&last, None, &env);
    if let Some(agent) = built.as_mut() {
        agent.reset(&view(&env, &goal, 0)).map_err(|e| failed(&e))?;
    }
    while !env.is_done() {
        let (action, choice) = match built.as_mut() {
            None => (follower_action(&env), None),
            Some(agent) => {
                // A bad answer names its episode and step itself.
                let bad = |e: AgentError| RecordError::failed("playing", e.at(k, last.step));
                let choice = agent.act(&view(&env, &goal, last.step)).map_err(bad)?;
                if let Some(probs) = &choice.probs {
                    probs
                        .check()
                        .map_err(|message| bad(AgentError::BadAnswer { episode: k, step: last.step, message }))?;
                }
                (IndoorAction::from_id(choice.action, rule).map_err(|e| failed(&e))?, Some(choice))
            }
        };
        last = env.step(action).map_err(|e| failed(&e))?;
        on_step(&last, choice.as_ref(), &env);
    }
    Ok(env)
}

/// A house run configuration resolved once (its source, task and agent, a policy loaded and
/// checked), to play its episodes: the code path recording, evaluation and replay share.
pub struct HouseSimulation {
    config: HouseRunConfig,
    source: Arc<HouseSource>,
    agent: Option<HouseAgent>,
}

impl HouseSimulation {
    /// Resolves `config` over `source` with `agent`, or the agent it names (none for an
    /// external agent's run without its choices).
    pub fn new(
        config: &HouseRunConfig,
        source: &Arc<HouseSource>,
        agent: Option<HouseAgent>,
    ) -> Result<Self, RecordError> {
        let bad = |m: String| Err(RecordError::Config(m));
        config.task.validate().map_err(|e| RecordError::Config(e.to_string()))?;
        if config.images && config.task.observation.is_none() {
            return bad("storing images needs observations (accepted: --observe WxH with --images)".to_string());
        }
        let external = matches!(agent, Some(HouseAgent::Agent(AgentKind::External(_))));
        if agent.is_some() && external != config.external.is_some() {
            return bad(format!(
                "the agent given is {}, the configuration names agent '{}'",
                if external { "an external agent" } else { "vsn's own" },
                config.agent
            ));
        }
        let agent = match (agent, &config.policy, &config.external) {
            (Some(agent), _, _) => Some(agent),
            (None, _, Some(_)) => None,
            (None, None, None) => Some(HouseAgent::parse(&config.agent)?),
            (None, Some(policy), None) => {
                let (kind, takes) = load_policy(policy, config.task.observation, PolicyFor::House(config.task.stop))?;
                if config.task.observation != Some(takes) {
                    let [w, h] = takes;
                    return bad(format!("the policy sees {w}x{h} observations (accepted: --observe {w}x{h})"));
                }
                Some(HouseAgent::Agent(kind))
            }
        };
        if let Some(HouseAgent::Agent(kind)) = &agent {
            check_agent_task(kind, &config.task)?;
        }
        Ok(HouseSimulation { config: config.clone(), source: source.clone(), agent })
    }

    /// Makes `agent` the one that acts.
    pub fn set_agent(&mut self, agent: HouseAgent) {
        self.agent = Some(agent);
    }

    /// Episode `k`, reset, for an agent outside vsn to step.
    pub fn env(&self, k: usize) -> Result<HouseEpisode, RecordError> {
        let (world, episode) = self.source.episode(k)?;
        let goal = episode.category.one_hot();
        let env = HouseEnv::new(world, episode, self.config.task).map_err(|e| RecordError::Config(e.to_string()))?;
        Ok(HouseEpisode { env, goal })
    }

    /// Plays episode `k`: its step rows (global indices from 0) and its episode row.
    pub fn episode(&self, k: usize) -> Result<(Vec<HouseStepRow>, HouseEpisodeRow), RecordError> {
        let config = &self.config;
        let agent = self.agent.as_ref().ok_or_else(|| {
            let who = config.external.as_ref().map_or(String::new(), |e| format!(" {} {}", e.name, e.version));
            RecordError::Config(format!(
                "the run's actions came from the external agent{who}, which vsn cannot re-run; only its recorded episodes replay"
            ))
        })?;
        let (world, episode) = self.source.episode(k)?;
        let house_hash = HouseSet::house_hash(&world.house);
        let rule = config.task.stop;
        let mut steps = Vec::new();
        let mut failure = None;
        let played = episode.clone();
        let mut pngs = EpisodePngs::new(config.png_compression());
        let env = play_house_episode(world, played, &config.task, agent, (config.seed, k), &mut |s, choice, env| {
            let image_png = if config.images {
                let stored = |i: usize| steps.get(i).and_then(|r: &HouseStepRow| r.image_png.clone());
                let frame = env.frame().zip(s.observation_hash.as_ref());
                match frame.map(|(f, hash)| pngs.png(steps.len(), hash, &f.image, stored)).transpose() {
                    Ok(Some(png)) => Some(png),
                    Err(e) => {
                        failure = Some(e.to_string());
                        None
                    }
                    Ok(None) => {
                        failure = Some("the env rendered no observation".to_string());
                        None
                    }
                }
            } else {
                None
            };
            steps.push(HouseStepRow {
                episode_index: k as i64,
                frame_index: s.step as i64,
                index: steps.len() as i64,
                action: s.action.map(|a| a.id(rule) as i64),
                reward: s.reward,
                done: s.done,
                success: s.success,
                collided: s.collided,
                pose: [s.position[0], s.position[1], s.yaw],
                pitch: s.pitch,
                dtg: s.dtg,
                state_hash: env.digest(),
                observation_hash: s.observation_hash,
                image_png,
                policy: policy_step(choice),
            });
        })?;
        if let Some(message) = failure {
            return Err(RecordError::failed("storing an observation", format!("episode {k}: {message}")));
        }
        Ok((steps, episode_row((config.seed, k), &episode, house_hash, &env)))
    }
}

/// A house episode stepped by an agent outside vsn: the env and its goal's one-hot.
pub struct HouseEpisode {
    env: HouseEnv,
    goal: [f32; crate::house::GOAL_CATEGORIES.len()],
}

impl crate::task::TaskEnv for HouseEpisode {
    fn observation(&self) -> Option<&crate::render::Image> {
        self.env.frame().map(|f| &f.image)
    }

    fn goal(&self) -> Option<&[f32]> {
        Some(&self.goal)
    }

    fn step(&mut self, action: usize) -> Result<(), RecordError> {
        if self.env.is_done() {
            return Ok(());
        }
        let action =
            IndoorAction::from_id(action, self.env.config().stop).map_err(|e| RecordError::Input(e.to_string()))?;
        self.env.step(action).map(drop).map_err(|e| RecordError::Input(e.to_string()))
    }

    fn steps(&self) -> usize {
        self.env.result().steps
    }

    fn done(&self) -> bool {
        self.env.is_done()
    }

    fn digest(&self) -> [u8; 32] {
        self.env.digest()
    }
}

/// The episode row of episode `k` of a run with root `seed` (`episode` in the house hashing to
/// `house_hash`), from its env at the end.
pub fn episode_row((seed, k): (u64, usize), episode: &Episode, house_hash: String, env: &HouseEnv) -> HouseEpisodeRow {
    let r = env.result();
    HouseEpisodeRow {
        episode_index: k as i64,
        house: episode.house as i64,
        category: episode.category.name().to_string(),
        house_hash,
        agent_seed: agent_node(seed, k).seed_hex(),
        length: r.steps as i64,
        episode_return: r.reward,
        success: r.success,
        oracle_success: r.oracle_success,
        spl: r.spl,
        soft_spl: r.soft_spl,
        spl_oracle: r.spl_oracle,
        dtg: r.dtg,
        path_length: r.path_length,
        geodesic: r.geodesic,
        collisions: r.collisions as i64,
        episode_hash: hex(&env.digest()),
    }
}

/// Checks that an agent can act in the task: a policy's actions are the stop rule's, and a
/// policy sees observations.
fn check_agent_task(kind: &AgentKind, task: &ObjectNavConfig) -> Result<(), RecordError> {
    let actions = match kind {
        #[cfg(feature = "train")]
        AgentKind::Policy(p, _) => Some(p.actions()),
        AgentKind::Onnx(p, _) => Some(p.actions()),
        _ => None,
    };
    if let Some(n) = actions {
        let rule = task.stop;
        if n != rule.action_count() {
            return Err(RecordError::Config(format!(
                "the policy chooses among {n} actions, the {} stop rule has {} (accepted: a policy for --stop {})",
                rule.name(),
                rule.action_count(),
                if n == 6 { "action" } else { "oracle" }
            )));
        }
        if task.observation.is_none() {
            return Err(RecordError::Config("a policy needs observations (accepted: --observe WxH)".to_string()));
        }
    }
    Ok(())
}
