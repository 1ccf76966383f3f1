//! Gymnasium's contract, for the Python package: what any task's env gives a Gymnasium env
//! ([`GymEnvironment`]: `reset(seed, index)` and `step(action)` with `terminated`/`truncated`,
//! a chained state hash per episode, an info of named values), the maze task's env
//! ([`GymEnv`]), and a vector of envs of any task stepped in parallel with Gymnasium 1.x's
//! three autoreset modes ([`GymVecEnv`]). The Python layer only converts; every rule lives here.
//!
//! Where a reset without a chosen maze draws from: the `paper` profile continues one reference
//! stream (`PyMaze(seed)`, so `reset(seed=K)` plays test maze K for K < 100, and later resets
//! continue that stream with the reference's draws); the `vsn` profile plays the run's own
//! maze stream of that seed (`vsn record --mazes vsn-sN --seed N`: episode e is its maze e).
//! A reset before any seed uses seed 0.

use rayon::prelude::*;

use super::{Action, EnvError, EpisodeResult, MazeConfig, MazeEnv, StepChain, StepOutcome};
use crate::render::{Image, render_top_down};
use crate::sim::{AgentPose, reference_distance};
use crate::world::{MazeSource, Profile, TestSetName};

/// A value of an env's info dict.
#[derive(Clone, Debug, PartialEq)]
pub enum InfoValue {
    /// An integer.
    Int(i64),
    /// A number.
    Real(f64),
    /// A flag.
    Flag(bool),
    /// A text (a hash, a category).
    Text(String),
}

/// What a reset or step of any task's env gives back besides the observation.
pub trait GymOutcome: Clone + Send {
    /// The step's reward (0 at a reset).
    fn reward(&self) -> f64;
    /// The episode reached a terminal state.
    fn terminated(&self) -> bool;
    /// The episode hit the step limit first.
    fn truncated(&self) -> bool;
    /// Steps taken in the episode.
    fn steps(&self) -> usize;
    /// The info dict: named values, in order (an ended episode's metrics last).
    fn info(&self) -> Vec<(&'static str, InfoValue)>;
}

/// An env of any task under Gymnasium's reset and step contract.
pub trait GymEnvironment: Send {
    /// What a reset or step gives back.
    type Outcome: GymOutcome;
    /// Starts an episode: the set's episode `index` when given, else the next of the stream
    /// that `seed` (when given) restarts.
    fn reset(&mut self, seed: Option<u64>, index: Option<usize>) -> Result<&Self::Outcome, EnvError>;
    /// Applies the action with id `action`.
    fn step(&mut self, action: i64) -> Result<&Self::Outcome, EnvError>;
    /// What the latest reset or step gave back.
    fn last(&self) -> Option<&Self::Outcome>;
    /// The latest observation.
    fn observation(&self) -> Option<&Image>;
    /// The goal's index (a house's category), when the task has goals.
    fn goal(&self) -> Option<usize>;
    /// How many test episodes `reset` can be asked for by index.
    fn test_episodes(&self) -> usize;
    /// Its actions' names, by id.
    fn action_names(&self) -> &'static [&'static str];
    /// How many actions it takes.
    fn actions(&self) -> usize {
        self.action_names().len()
    }
    /// Bytes of one observation.
    fn frame_len(&self) -> usize;
}

impl GymOutcome for GymStep {
    fn reward(&self) -> f64 {
        self.outcome.reward
    }

    fn terminated(&self) -> bool {
        self.terminated
    }

    fn truncated(&self) -> bool {
        self.truncated
    }

    fn steps(&self) -> usize {
        self.outcome.step
    }

    /// The names `vsn rollout` prints; the episode's metrics on the step that ends it.
    fn info(&self) -> Vec<(&'static str, InfoValue)> {
        let o = &self.outcome;
        let mut info = vec![
            ("step", InfoValue::Int(o.step as i64)),
            ("x", InfoValue::Real(o.pose.x)),
            ("z", InfoValue::Real(o.pose.z)),
            ("dir", InfoValue::Real(o.pose.dir)),
            ("distance", InfoValue::Real(self.distance)),
            ("success", InfoValue::Flag(o.success)),
            ("reached", InfoValue::Flag(o.reached)),
            ("state_hash", InfoValue::Text(crate::hash::hex(&self.state_hash))),
            ("maze", InfoValue::Int(self.maze.map_or(-1, |m| m as i64))),
        ];
        if let Some(r) = &self.result {
            info.extend([
                ("episode_reward", InfoValue::Real(r.reward)),
                ("spl", InfoValue::Real(r.spl)),
                ("dtg", InfoValue::Real(r.dtg)),
                ("path_length", InfoValue::Real(r.path_length)),
                ("shortest_path", InfoValue::Real(r.shortest_path)),
            ]);
        }
        info
    }
}

/// What a reset or step gives back besides the observation.
#[derive(Clone, Debug, PartialEq)]
pub struct GymStep {
    /// The step (step 0 after a reset).
    pub outcome: StepOutcome,
    /// The chained state hash up to this step (the episode hash once it ends).
    pub state_hash: [u8; 32],
    /// Straight-line distance from the agent to the box's centre.
    pub distance: f64,
    /// The episode reached its goal (a terminal state).
    pub terminated: bool,
    /// The episode hit the step limit without reaching the goal.
    pub truncated: bool,
    /// The test maze the episode plays, when the reset chose one (`None`: a stream's maze).
    pub maze: Option<usize>,
    /// The episode's results and metrics (SPL, DTG), on the step that ends it.
    pub result: Option<EpisodeResult>,
}

/// Where resets without a chosen maze draw from.
enum Draws {
    /// The reference's single stream, continued across resets.
    Paper(Box<MazeEnv>),
    /// The run's own stream of this seed; the next episode's index.
    Vsn { source: MazeSource, next: usize },
}

/// One maze env with Gymnasium's reset and step contract.
pub struct GymEnv {
    config: MazeConfig,
    testset: TestSetName,
    draws: Option<Draws>,
    /// The env of the episode in progress when it is not the paper stream's.
    own: Option<MazeEnv>,
    on_paper_stream: bool,
    chain: StepChain,
    maze: Option<usize>,
    trajectory: Vec<AgentPose>,
    last: Option<GymStep>,
}

impl GymEnv {
    /// An env over `testset`'s mazes under `config`, which must render observations.
    pub fn new(testset: TestSetName, config: MazeConfig) -> Result<Self, EnvError> {
        config.validate()?;
        if config.observation.is_none() {
            return Err(EnvError::BadParameter { name: "observation size", value: 0.0 });
        }
        if config.size != testset.size {
            return Err(EnvError::BadParameter { name: "maze size", value: config.size as f64 });
        }
        Ok(GymEnv {
            config,
            testset,
            draws: None,
            own: None,
            on_paper_stream: false,
            chain: StepChain::default(),
            maze: None,
            trajectory: Vec::new(),
            last: None,
        })
    }

    /// The task configuration.
    pub fn config(&self) -> &MazeConfig {
        &self.config
    }

    /// The test set.
    pub fn testset(&self) -> TestSetName {
        self.testset
    }

    /// Starts an episode: test maze `maze` when given, else the next maze of the stream, which
    /// `seed` (when given) restarts.
    pub fn reset_maze(&mut self, seed: Option<u64>, maze: Option<usize>) -> Result<&GymStep, EnvError> {
        if let Some(k) = maze {
            self.testset.check_index(k).map_err(|e| EnvError::BadMaze(e.to_string()))?;
        }
        if seed.is_some() || self.draws.is_none() {
            let seed = seed.unwrap_or(0);
            self.draws = Some(match self.testset.profile {
                Profile::Paper => {
                    let stream = crate::world::MazeStream::paper(self.testset.size, self.testset.size, seed);
                    Draws::Paper(Box::new(MazeEnv::new(self.config.clone(), stream)?))
                }
                Profile::Vsn => Draws::Vsn {
                    source: MazeSource::new(&self.testset.name(), true, seed)
                        .map_err(|e| EnvError::BadMaze(e.to_string()))?,
                    next: 0,
                },
            });
        }
        let env = match (maze, &mut self.draws) {
            (Some(k), _) => {
                self.own = Some(MazeEnv::new(self.config.clone(), self.testset.stream(k))?);
                self.on_paper_stream = false;
                self.own.as_mut()
            }
            (None, Some(Draws::Paper(env))) => {
                self.on_paper_stream = true;
                Some(env.as_mut())
            }
            (None, Some(Draws::Vsn { source, next })) => {
                self.own = Some(MazeEnv::new(self.config.clone(), source.stream(*next))?);
                *next += 1;
                self.on_paper_stream = false;
                self.own.as_mut()
            }
            (None, None) => None,
        };
        let env = env.ok_or(EnvError::NotStarted)?;
        let outcome = env.reset();
        self.chain = StepChain::default();
        self.maze = maze;
        self.trajectory.clear();
        Ok(self.record(outcome))
    }

    /// Applies the action with id `action` (0, 1, 2).
    pub fn step_maze(&mut self, action: i64) -> Result<&GymStep, EnvError> {
        let action = u8::try_from(action)
            .ok()
            .and_then(Action::from_id)
            .ok_or(EnvError::ActionOutOfRange { value: action, names: &Action::NAMES })?;
        let last = self.last.as_ref().ok_or(EnvError::NotStarted)?;
        if last.outcome.done {
            return Err(EnvError::EpisodeOver { step: last.outcome.step });
        }
        let outcome = self.env_mut().and_then(|env| env.step(action)).ok_or(EnvError::NotStarted)?;
        Ok(self.record(outcome))
    }

    /// The top-down map of the episode's maze with its path so far, at `pixels_per_metre`.
    pub fn top_down(&self, pixels_per_metre: f64) -> Option<Image> {
        let scene = self.env()?.scene()?;
        Some(render_top_down(scene, &self.trajectory, pixels_per_metre))
    }

    fn env(&self) -> Option<&MazeEnv> {
        match (&self.draws, self.on_paper_stream) {
            (Some(Draws::Paper(env)), true) => Some(env),
            _ => self.own.as_ref(),
        }
    }

    fn env_mut(&mut self) -> Option<&mut MazeEnv> {
        match (&mut self.draws, self.on_paper_stream) {
            (Some(Draws::Paper(env)), true) => Some(env.as_mut()),
            _ => self.own.as_mut(),
        }
    }

    /// Chains `outcome` and keeps it as the latest step.
    fn record(&mut self, outcome: StepOutcome) -> &GymStep {
        self.chain.push(&outcome);
        self.trajectory.push(outcome.pose);
        let env = self.env_mut();
        let distance = env
            .as_ref()
            .and_then(|e| e.scene())
            .map_or(f64::NAN, |s| reference_distance(s.goal.x - outcome.pose.x, s.goal.z - outcome.pose.z));
        let result = if outcome.done { env.and_then(MazeEnv::episode_result) } else { None };
        self.last.insert(GymStep {
            outcome,
            state_hash: self.chain.digest(),
            distance,
            terminated: outcome.done && outcome.reached,
            truncated: outcome.done && !outcome.reached,
            maze: self.maze,
            result,
        })
    }
}

impl GymEnvironment for GymEnv {
    type Outcome = GymStep;

    fn reset(&mut self, seed: Option<u64>, index: Option<usize>) -> Result<&GymStep, EnvError> {
        self.reset_maze(seed, index)
    }

    fn step(&mut self, action: i64) -> Result<&GymStep, EnvError> {
        self.step_maze(action)
    }

    fn last(&self) -> Option<&GymStep> {
        self.last.as_ref()
    }

    fn observation(&self) -> Option<&Image> {
        self.env().and_then(MazeEnv::observation)
    }

    fn goal(&self) -> Option<usize> {
        None
    }

    fn test_episodes(&self) -> usize {
        crate::world::TESTSET_MAZES
    }

    fn action_names(&self) -> &'static [&'static str] {
        &Action::NAMES
    }

    fn frame_len(&self) -> usize {
        self.config.observation.map_or(0, |r| r.width * r.height * 3)
    }
}

/// Gymnasium 1.x's autoreset modes of a vector env.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Autoreset {
    /// The step after an episode ends resets that env (its action is ignored; reward 0).
    NextStep,
    /// The ending step resets at once: it returns the next episode's first observation, and
    /// the final observation and step separately.
    SameStep,
    /// No autoreset: an ended env must be reset (with a mask) before it steps again.
    Disabled,
}

impl Autoreset {
    /// Every mode, by name.
    pub const ALL: [(Autoreset, &'static str); 3] =
        [(Autoreset::NextStep, "next_step"), (Autoreset::SameStep, "same_step"), (Autoreset::Disabled, "disabled")];

    /// Parses `next_step`, `same_step` or `disabled`.
    pub fn parse(name: &str) -> Result<Self, EnvError> {
        Autoreset::ALL
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(m, _)| *m)
            .ok_or_else(|| EnvError::UnknownAutoreset(name.to_string()))
    }
}

/// One env's part of a vector step.
#[derive(Clone, Debug, PartialEq)]
pub struct VecEnvStep<S> {
    /// What the env returns: the step, or (next-step mode, after an ended episode) the reset,
    /// or (same-step mode, at an end) the next episode's reset.
    pub step: S,
    /// The reward returned (0 for a next-step reset).
    pub reward: f64,
    /// `terminated` as returned.
    pub terminated: bool,
    /// `truncated` as returned.
    pub truncated: bool,
    /// Same-step mode, at an episode's end: the final step and its observation.
    pub last: Option<(S, Image)>,
}

/// Many envs of one task stepped together on a thread pool, with results in env order whatever
/// the thread count (each env is independent).
pub struct GymVecEnv<E> {
    envs: Vec<E>,
    mode: Autoreset,
    pending_reset: Vec<bool>,
    pool: rayon::ThreadPool,
}

impl<E: GymEnvironment> GymVecEnv<E> {
    /// The vector of `envs` (at least one), stepped on `threads` threads (0: all cores).
    pub fn new(envs: Vec<E>, mode: Autoreset, threads: usize) -> Result<Self, EnvError> {
        if envs.is_empty() {
            return Err(EnvError::BadParameter { name: "number of envs", value: 0.0 });
        }
        let pool = crate::limits::thread_pool("threads", i64::try_from(threads).unwrap_or(i64::MAX))?;
        let pending_reset = vec![false; envs.len()];
        Ok(GymVecEnv { envs, mode, pending_reset, pool })
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there are none (never: [`GymVecEnv::new`] refuses 0).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The autoreset mode.
    pub fn mode(&self) -> Autoreset {
        self.mode
    }

    /// Env `i`.
    pub fn env(&self, i: usize) -> Option<&E> {
        self.envs.get(i)
    }

    /// Resets the envs `mask` selects (all when `None`), env i with `seeds[i]` (Gymnasium's
    /// vector envs give env i `seed + i`; the caller spells that out). Returns the indices reset.
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        index: Option<usize>,
        mask: Option<&[bool]>,
    ) -> Result<Vec<usize>, EnvError> {
        let n = self.envs.len();
        if seeds.len() != n {
            return Err(EnvError::BadParameter { name: "number of seeds", value: seeds.len() as f64 });
        }
        if let Some(m) = mask
            && m.len() != n
        {
            return Err(EnvError::BadParameter { name: "reset mask length", value: m.len() as f64 });
        }
        let chosen: Vec<usize> = (0..n).filter(|&i| mask.is_none_or(|m| m[i])).collect();
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_iter_mut()
                .zip(seeds.par_iter())
                .enumerate()
                .filter(|(i, _)| mask.is_none_or(|m| m[*i]))
                .try_for_each(|(_, (env, &seed))| env.reset(seed, index).map(drop))
        })?;
        for &i in &chosen {
            self.pending_reset[i] = false;
        }
        Ok(chosen)
    }

    /// Steps env i with `actions[i]` in parallel (autoresetting by the mode) and writes env i's
    /// observation into `obs[i · frame .. (i + 1) · frame]`. In disabled mode an ended env is
    /// refused before any env steps.
    pub fn step(&mut self, actions: &[i64], obs: &mut [u8]) -> Result<Vec<VecEnvStep<E::Outcome>>, EnvError> {
        let n = self.envs.len();
        if actions.len() != n {
            return Err(EnvError::BadParameter { name: "number of actions", value: actions.len() as f64 });
        }
        let frame = self.frame_len();
        if obs.len() != n * frame {
            return Err(EnvError::BadParameter { name: "observation buffer length", value: obs.len() as f64 });
        }
        for (i, (env, &a)) in self.envs.iter().zip(actions).enumerate() {
            match env.last() {
                None => return Err(EnvError::VectorNotReset { env: i }),
                Some(s) if self.mode == Autoreset::Disabled && (s.terminated() || s.truncated()) => {
                    return Err(EnvError::VectorEnded { env: i, step: s.steps() });
                }
                _ if !self.pending_reset[i] && !(0..env.actions() as i64).contains(&a) => {
                    return Err(EnvError::ActionOutOfRange { value: a, names: env.action_names() });
                }
                _ => {}
            }
        }
        let mode = self.mode;
        let envs = &mut self.envs;
        let pending = &mut self.pending_reset;
        let out: Vec<Result<VecEnvStep<E::Outcome>, EnvError>> = self.pool.install(|| {
            envs.par_iter_mut()
                .zip(pending.par_iter_mut())
                .zip(actions.par_iter())
                .zip(obs.par_chunks_mut(frame))
                .map(|(((env, pending), &action), buf)| {
                    let step = step_one(env, pending, mode, action)?;
                    if let Some(img) = env.observation() {
                        buf.copy_from_slice(&img.rgb);
                    }
                    Ok(step)
                })
                .collect()
        });
        out.into_iter().collect()
    }

    /// Bytes of one observation.
    pub fn frame_len(&self) -> usize {
        self.envs.first().map_or(0, GymEnvironment::frame_len)
    }
}

/// One env's vector step under `mode`.
fn step_one<E: GymEnvironment>(
    env: &mut E,
    pending: &mut bool,
    mode: Autoreset,
    action: i64,
) -> Result<VecEnvStep<E::Outcome>, EnvError> {
    if *pending {
        *pending = false;
        let step = env.reset(None, None)?.clone();
        return Ok(VecEnvStep { step, reward: 0.0, terminated: false, truncated: false, last: None });
    }
    let step = env.step(action)?.clone();
    let (reward, terminated, truncated) = (step.reward(), step.terminated(), step.truncated());
    if !(terminated || truncated) || mode == Autoreset::Disabled {
        return Ok(VecEnvStep { step, reward, terminated, truncated, last: None });
    }
    if mode == Autoreset::NextStep {
        *pending = true;
        return Ok(VecEnvStep { step, reward, terminated, truncated, last: None });
    }
    let final_obs = env.observation().cloned().ok_or(EnvError::NotStarted)?;
    let next = env.reset(None, None)?.clone();
    Ok(VecEnvStep { step: next, reward, terminated, truncated, last: Some((step, final_obs)) })
}
