//! `vsn._core`: the Python binding of the `vsn` library. It converts between Python and the
//! library's types and releases the GIL while Rust steps; every rule (resets, hashes,
//! autoreset, evaluation, recording) is the library's, the same for the maze task and the
//! house task.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::ndarray::Array3;
use numpy::{
    IntoPyArray, PyArray1, PyArray3, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray4,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vsn::agent::{ActionProbs, AgentKind};
use vsn::env::{
    Autoreset, EnvError, GymEnv, GymEnvironment, GymOutcome, GymVecEnv, InfoValue, MazeConfig, RewardKind, VecEnvStep,
    default_max_steps,
};
use vsn::eval::{Lockstep, PolicyAnswer};
use vsn::house::HouseSetName;
use vsn::objectnav::{ObjectNavConfig, StopRule};
use vsn::record::RunConfig;
use vsn::render::{Image, RenderSettings};
use vsn::task::house::{HouseGym, HouseRunConfig, HouseSource};
use vsn::task::{ExternalRef, Maze, ObjectNav, PolicyFor, RecordError, Shard};
use vsn::world::TestSetName;

/// A library error as a one-line Python exception: `RuntimeError` for calls in the wrong state
/// (no episode, an ended one), `ValueError` for everything a user gave.
fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::NotStarted
        | EnvError::EpisodeOver { .. }
        | EnvError::VectorNotReset { .. }
        | EnvError::VectorEnded { .. } => PyRuntimeError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A checked maze task: the test set (or stream) name and the configuration with observations
/// of `width` × `height`.
#[pyclass(module = "vsn._core", frozen)]
#[derive(Clone)]
struct Task {
    testset: TestSetName,
    config: MazeConfig,
}

#[pymethods]
impl Task {
    #[new]
    #[pyo3(signature = (testset="paper-s3", width=80, height=60, reward="distance", forward_step=0.7, turn_step=45.0, max_steps=None))]
    fn new(
        testset: &str,
        width: usize,
        height: usize,
        reward: &str,
        forward_step: f64,
        turn_step: f64,
        max_steps: Option<i64>,
    ) -> PyResult<Self> {
        let name = TestSetName::parse(testset).map_err(|e| value_error(format!("testset: {e}")))?;
        let max_steps = max_steps.map(|n| vsn::limits::max_steps("max_steps", n)).transpose().map_err(value_error)?;
        let config = MazeConfig {
            size: name.size,
            forward_step,
            turn_step,
            max_steps: max_steps.unwrap_or_else(|| default_max_steps(name.size)),
            reward: RewardKind::parse(reward).map_err(|e| value_error(format!("reward: {e}")))?,
            observation: Some(RenderSettings::sized(width, height)),
        };
        config.validate().map_err(env_error)?;
        Ok(Task { testset: name, config })
    }

    /// The step limit.
    #[getter]
    fn max_steps(&self) -> usize {
        self.config.max_steps
    }

    /// How many actions it takes (3: turn left, turn right, move forward).
    #[getter]
    fn actions(&self) -> usize {
        vsn::env::Action::ALL.len()
    }
}

/// A checked house task: the test set (its episodes generated once, shared by every env made
/// of it) and Habitat's settings with observations of `width` × `height`.
#[pyclass(module = "vsn._core", frozen)]
#[derive(Clone)]
struct HouseTask {
    name: HouseSetName,
    config: ObjectNavConfig,
    set: Arc<HouseSource>,
}

#[pymethods]
impl HouseTask {
    #[new]
    #[pyo3(signature = (testset="house-chair", width=224, height=224, stop="oracle", success_distance=0.2, max_steps=None))]
    fn new(
        py: Python<'_>,
        testset: &str,
        width: usize,
        height: usize,
        stop: &str,
        success_distance: f64,
        max_steps: Option<i64>,
    ) -> PyResult<Self> {
        let name = HouseSetName::parse(testset).map_err(|e| value_error(format!("testset: {e}")))?;
        let max_steps = max_steps.map(|n| vsn::limits::max_steps("max_steps", n)).transpose().map_err(value_error)?;
        let config = ObjectNavConfig {
            stop: StopRule::parse(stop).map_err(|e| value_error(format!("stop: {e}")))?,
            success_distance,
            max_steps: max_steps.unwrap_or(500),
            observation: Some([width, height]),
            ..ObjectNavConfig::default()
        };
        config.validate().map_err(value_error)?;
        let set = Arc::new(py.detach(|| HouseSource::new(name, false, 0)));
        Ok(HouseTask { name, config, set })
    }

    /// The step limit.
    #[getter]
    fn max_steps(&self) -> usize {
        self.config.max_steps
    }

    /// How many actions the stop rule gives (5: oracle stop; 6: the STOP action first).
    #[getter]
    fn actions(&self) -> usize {
        self.config.stop.action_count()
    }
}

fn image<'py>(py: Python<'py>, img: &Image) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let array = Array3::from_shape_vec((img.height, img.width, 3), img.rgb.clone()).map_err(value_error)?;
    Ok(array.into_pyarray(py))
}

/// The info dict of one step: its named values in order.
fn info<'py>(py: Python<'py>, s: &impl GymOutcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, value) in s.info() {
        match value {
            InfoValue::Int(v) => d.set_item(key, v)?,
            InfoValue::Real(v) => d.set_item(key, v)?,
            InfoValue::Flag(v) => d.set_item(key, v)?,
            InfoValue::Text(v) => d.set_item(key, v)?,
        }
    }
    Ok(d)
}

/// Infos of several envs as Gymnasium's vector envs batch them: each key an array over the
/// envs with a `_key` mask of the envs that have it (missing entries 0, False or None, as
/// `VectorEnv._add_info` fills them), keys in the order they first appear.
fn batched_infos<'py, O: GymOutcome>(py: Python<'py>, steps: &[Option<&O>]) -> PyResult<Bound<'py, PyDict>> {
    let infos: Vec<Option<Vec<(&'static str, InfoValue)>>> = steps.iter().map(|s| s.map(GymOutcome::info)).collect();
    let mut keys: Vec<(&'static str, &InfoValue)> = Vec::new();
    for (key, value) in infos.iter().flatten().flatten() {
        if !keys.iter().any(|(k, _)| k == key) {
            keys.push((key, value));
        }
    }
    let d = PyDict::new(py);
    let numpy = py.import("numpy")?;
    for (key, kind) in keys {
        let of = |i: &Option<Vec<(&'static str, InfoValue)>>| -> Option<InfoValue> {
            i.as_ref()?.iter().find(|(k, _)| *k == key).map(|(_, v)| v.clone())
        };
        let values: Vec<Option<InfoValue>> = infos.iter().map(of).collect();
        let mask: Vec<bool> = values.iter().map(Option::is_some).collect();
        match kind {
            InfoValue::Int(_) => {
                let v: Vec<i64> = values.iter().map(|v| if let Some(InfoValue::Int(x)) = v { *x } else { 0 }).collect();
                d.set_item(key, PyArray1::from_vec(py, v))?;
            }
            InfoValue::Real(_) => {
                let v: Vec<f64> =
                    values.iter().map(|v| if let Some(InfoValue::Real(x)) = v { *x } else { 0.0 }).collect();
                d.set_item(key, PyArray1::from_vec(py, v))?;
            }
            InfoValue::Flag(_) => {
                let v: Vec<bool> = values.iter().map(|v| matches!(v, Some(InfoValue::Flag(true)))).collect();
                d.set_item(key, PyArray1::from_vec(py, v))?;
            }
            InfoValue::Text(_) => {
                let v: Vec<Option<String>> =
                    values.into_iter().map(|v| if let Some(InfoValue::Text(x)) = v { Some(x) } else { None }).collect();
                let kwargs = PyDict::new(py);
                kwargs.set_item("dtype", numpy.getattr("object_")?)?;
                d.set_item(key, numpy.call_method("array", (PyList::new(py, v)?,), Some(&kwargs))?)?;
            }
        }
        d.set_item(format!("_{key}"), PyArray1::from_slice(py, &mask))?;
    }
    Ok(d)
}

/// An env's latest observation (a copy).
fn observation<'py, E: GymEnvironment>(py: Python<'py>, env: &E) -> PyResult<Bound<'py, PyArray3<u8>>> {
    image(py, env.observation().ok_or_else(|| env_error(EnvError::NotStarted))?)
}

/// What a single env returns after a reset or step: (observation, reward, terminated,
/// truncated, info).
#[allow(clippy::type_complexity)]
fn answer<'py, E: GymEnvironment>(
    py: Python<'py>,
    env: &E,
) -> PyResult<(Bound<'py, PyArray3<u8>>, f64, bool, bool, Bound<'py, PyDict>)> {
    let s = env.last().ok_or_else(|| env_error(EnvError::NotStarted))?;
    Ok((observation(py, env)?, s.reward(), s.terminated(), s.truncated(), info(py, s)?))
}

/// The test episode `options[key]` names for `env`, checked against the episodes it has.
fn test_index(env: &impl GymEnvironment, key: &str, index: Option<i64>) -> PyResult<Option<usize>> {
    index
        .map(|k| vsn::limits::index(&format!("options['{key}']"), k, env.test_episodes()))
        .transpose()
        .map_err(value_error)
}

/// [`test_index`] for a vector's envs (which all play the same test set).
fn vec_test_index<E: GymEnvironment>(envs: &GymVecEnv<E>, key: &str, index: Option<i64>) -> PyResult<Option<usize>> {
    match envs.env(0) {
        Some(env) => test_index(env, key, index),
        None => Ok(None),
    }
}

/// Resets the envs of a vector that `mask` selects (all without one), env i with `seeds[i]`;
/// writes their observations (and goals) into the buffers and returns their batched infos.
fn vec_reset<'py, E: GymEnvironment>(
    py: Python<'py>,
    inner: &mut GymVecEnv<E>,
    (mut obs, goals): (PyReadwriteArray4<'py, u8>, Option<PyReadwriteArray1<'py, i64>>),
    seeds: Vec<Option<u64>>,
    index: Option<usize>,
    mask: Option<PyReadonlyArray1<'py, bool>>,
) -> PyResult<Bound<'py, PyDict>> {
    let mask: Option<Vec<bool>> = mask.map(|m| m.as_array().to_vec());
    let chosen = py.detach(|| inner.reset(&seeds, index, mask.as_deref())).map_err(env_error)?;
    let out = obs.as_slice_mut().map_err(value_error)?;
    let frame = inner.frame_len();
    if out.len() != frame * inner.len() {
        return Err(value_error(format!("obs buffer of {} bytes (accepted: {})", out.len(), frame * inner.len())));
    }
    let mut steps = vec![None; inner.len()];
    for &i in &chosen {
        let env = inner.env(i).ok_or_else(|| env_error(EnvError::NotStarted))?;
        if let Some(img) = env.observation() {
            out[i * frame..(i + 1) * frame].copy_from_slice(&img.rgb);
        }
        steps[i] = env.last();
    }
    write_goals(inner, goals)?;
    batched_infos(py, &steps)
}

/// Writes every env's goal index into `goals`, when the caller gives the buffer.
fn write_goals<E: GymEnvironment>(inner: &GymVecEnv<E>, goals: Option<PyReadwriteArray1<'_, i64>>) -> PyResult<()> {
    let Some(mut goals) = goals else { return Ok(()) };
    let goals = goals.as_slice_mut().map_err(value_error)?;
    for (i, g) in goals.iter_mut().enumerate() {
        *g = inner.env(i).and_then(GymEnvironment::goal).map_or(-1, |g| g as i64);
    }
    Ok(())
}

/// The buffers a vector step writes: observations, rewards, terminated, truncated, goals.
type StepBuffers<'py> = (
    PyReadwriteArray4<'py, u8>,
    PyReadwriteArray1<'py, f64>,
    PyReadwriteArray1<'py, bool>,
    PyReadwriteArray1<'py, bool>,
    Option<PyReadwriteArray1<'py, i64>>,
);

/// Steps every env of a vector with `actions` and writes the results into `buffers`; returns
/// the batched infos (same-step mode: with `final_obs` and `final_info` for the envs that
/// ended; a final observation with a goal is a dict of `rgb` and `objectgoal`).
fn vec_step<'py, E: GymEnvironment>(
    py: Python<'py>,
    inner: &mut GymVecEnv<E>,
    actions: PyReadonlyArray1<'py, i64>,
    (mut obs, mut reward, mut terminated, mut truncated, goals): StepBuffers<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let actions = actions.as_slice().map_err(value_error)?;
    let out = obs.as_slice_mut().map_err(value_error)?;
    let steps: Vec<VecEnvStep<E::Outcome>> = py.detach(|| inner.step(actions, out)).map_err(env_error)?;
    let (reward, terminated, truncated) = (
        reward.as_slice_mut().map_err(value_error)?,
        terminated.as_slice_mut().map_err(value_error)?,
        truncated.as_slice_mut().map_err(value_error)?,
    );
    for (i, s) in steps.iter().enumerate() {
        if let (Some(r), Some(te), Some(tr)) = (reward.get_mut(i), terminated.get_mut(i), truncated.get_mut(i)) {
            (*r, *te, *tr) = (s.reward, s.terminated, s.truncated);
        }
    }
    let finals_goal: Vec<Option<usize>> =
        (0..steps.len()).map(|i| inner.env(i).and_then(GymEnvironment::goal)).collect();
    write_goals(inner, goals)?;
    let current: Vec<Option<&E::Outcome>> = steps.iter().map(|s| Some(&s.step)).collect();
    let infos = batched_infos(py, &current)?;
    if steps.iter().any(|s| s.last.is_some()) {
        let finals: Vec<Option<&E::Outcome>> = steps.iter().map(|s| s.last.as_ref().map(|(f, _)| f)).collect();
        let ended: Vec<bool> = finals.iter().map(Option::is_some).collect();
        let numpy = py.import("numpy")?;
        let objects = numpy.call_method1("empty", (steps.len(), numpy.getattr("object_")?))?;
        for (i, s) in steps.iter().enumerate() {
            let item: Bound<'py, PyAny> = match (&s.last, finals_goal[i]) {
                (Some((_, img)), None) => image(py, img)?.into_any(),
                (Some((_, img)), Some(goal)) => {
                    let d = PyDict::new(py);
                    d.set_item("rgb", image(py, img)?)?;
                    d.set_item("objectgoal", goal)?;
                    d.into_any()
                }
                (None, _) => py.None().into_bound(py),
            };
            objects.set_item(i, item)?;
        }
        infos.set_item("final_obs", objects)?;
        infos.set_item("_final_obs", PyArray1::from_slice(py, &ended))?;
        infos.set_item("final_info", batched_infos(py, &finals)?)?;
        infos.set_item("_final_info", PyArray1::from_slice(py, &ended))?;
    }
    Ok(infos)
}

/// One maze env with Gymnasium's reset/step contract (`vsn.MazeEnv` wraps it).
#[pyclass(module = "vsn._core")]
struct Env {
    inner: GymEnv,
}

#[pymethods]
impl Env {
    #[new]
    fn new(task: &Task) -> PyResult<Self> {
        Ok(Env { inner: GymEnv::new(task.testset, task.config.clone()).map_err(env_error)? })
    }

    /// Starts an episode; returns (observation, info).
    #[pyo3(signature = (seed=None, maze=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        maze: Option<i64>,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, Bound<'py, PyDict>)> {
        let maze = test_index(&self.inner, "maze", maze)?;
        let inner = &mut self.inner;
        py.detach(|| inner.reset(seed, maze).map(drop)).map_err(env_error)?;
        answer(py, &self.inner).map(|(obs, _, _, _, info)| (obs, info))
    }

    /// Applies an action id; returns (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let inner = &mut self.inner;
        py.detach(|| inner.step(action).map(drop)).map_err(env_error)?;
        answer(py, &self.inner)
    }

    /// The latest observation (a copy).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        observation(py, &self.inner)
    }

    /// The top-down map of the maze with the episode's path so far.
    #[pyo3(signature = (pixels_per_metre=20.0))]
    fn top_down<'py>(&self, py: Python<'py>, pixels_per_metre: f64) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(pixels_per_metre.is_finite() && (1.0..=200.0).contains(&pixels_per_metre)) {
            return Err(value_error(format!(
                "pixels_per_metre {pixels_per_metre} is out of range (accepted: 1 to 200)"
            )));
        }
        let img = self.inner.top_down(pixels_per_metre).ok_or_else(|| env_error(EnvError::NotStarted))?;
        image(py, &img)
    }
}

/// One house env with Gymnasium's reset/step contract (`vsn.ObjectNavEnv` wraps it).
#[pyclass(module = "vsn._core")]
struct HouseEnv {
    inner: HouseGym,
}

#[pymethods]
impl HouseEnv {
    #[new]
    fn new(task: &HouseTask) -> PyResult<Self> {
        Ok(HouseEnv { inner: HouseGym::new(task.name, task.set.clone(), task.config).map_err(env_error)? })
    }

    /// Starts an episode (test episode `episode`, or the stream's next); returns (observation,
    /// info).
    #[pyo3(signature = (seed=None, episode=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        episode: Option<i64>,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, Bound<'py, PyDict>)> {
        let episode = test_index(&self.inner, "episode", episode)?;
        let inner = &mut self.inner;
        py.detach(|| inner.reset(seed, episode).map(drop)).map_err(env_error)?;
        answer(py, &self.inner).map(|(obs, _, _, _, info)| (obs, info))
    }

    /// Applies an action id; returns (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let inner = &mut self.inner;
        py.detach(|| inner.step(action).map(drop)).map_err(env_error)?;
        answer(py, &self.inner)
    }

    /// The latest observation (a copy).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        observation(py, &self.inner)
    }

    /// The goal category's index in `vsn.GOAL_CATEGORIES`.
    fn goal(&self) -> PyResult<usize> {
        self.inner.goal().ok_or_else(|| env_error(EnvError::NotStarted))
    }
}

/// Many maze envs stepped in Rust in parallel into caller-owned arrays (`vsn.MazeVectorEnv`).
#[pyclass(module = "vsn._core")]
struct VecEnv {
    inner: GymVecEnv<GymEnv>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, autoreset="next_step", threads=0))]
    fn new(task: &Task, num_envs: usize, autoreset: &str, threads: i64) -> PyResult<Self> {
        let threads = vsn::limits::threads("threads", threads).map_err(value_error)?;
        let mode = Autoreset::parse(autoreset).map_err(env_error)?;
        let envs = (0..num_envs).map(|_| GymEnv::new(task.testset, task.config.clone())).collect::<Result<Vec<_>, _>>();
        Ok(VecEnv { inner: GymVecEnv::new(envs.map_err(env_error)?, mode, threads).map_err(env_error)? })
    }

    /// Resets the envs `mask` selects (all without one), env i with `seeds[i]`; writes their
    /// observations into `obs` and returns their batched infos.
    #[pyo3(signature = (obs, seeds, maze=None, mask=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadwriteArray4<'py, u8>,
        seeds: Vec<Option<u64>>,
        maze: Option<i64>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let maze = vec_test_index(&self.inner, "maze", maze)?;
        vec_reset(py, &mut self.inner, (obs, None), seeds, maze, mask)
    }

    /// Steps every env with `actions` (int64, one per env) and writes observations, rewards and
    /// flags into the given arrays; returns the batched infos.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        obs: PyReadwriteArray4<'py, u8>,
        reward: PyReadwriteArray1<'py, f64>,
        terminated: PyReadwriteArray1<'py, bool>,
        truncated: PyReadwriteArray1<'py, bool>,
    ) -> PyResult<Bound<'py, PyDict>> {
        vec_step(py, &mut self.inner, actions, (obs, reward, terminated, truncated, None))
    }

    /// The top-down map of env `index`'s maze with its episode's path so far.
    #[pyo3(signature = (index, pixels_per_metre=20.0))]
    fn top_down<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        pixels_per_metre: f64,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let env = self.inner.env(index).ok_or_else(|| value_error(format!("env {index} is out of range")))?;
        let img = env.top_down(pixels_per_metre).ok_or_else(|| env_error(EnvError::NotStarted))?;
        image(py, &img)
    }
}

/// Many house envs stepped in Rust in parallel into caller-owned arrays (`vsn.ObjectNavVectorEnv`).
#[pyclass(module = "vsn._core")]
struct HouseVecEnv {
    inner: GymVecEnv<HouseGym>,
}

#[pymethods]
impl HouseVecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, autoreset="next_step", threads=0))]
    fn new(task: &HouseTask, num_envs: usize, autoreset: &str, threads: i64) -> PyResult<Self> {
        let threads = vsn::limits::threads("threads", threads).map_err(value_error)?;
        let mode = Autoreset::parse(autoreset).map_err(env_error)?;
        let envs = (0..num_envs)
            .map(|_| HouseGym::new(task.name, task.set.clone(), task.config))
            .collect::<Result<Vec<_>, _>>();
        Ok(HouseVecEnv { inner: GymVecEnv::new(envs.map_err(env_error)?, mode, threads).map_err(env_error)? })
    }

    /// Resets the envs `mask` selects (all without one), env i with `seeds[i]`; writes their
    /// observations and goals into `obs` and `goals`, and returns their batched infos.
    #[pyo3(signature = (obs, goals, seeds, episode=None, mask=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadwriteArray4<'py, u8>,
        goals: PyReadwriteArray1<'py, i64>,
        seeds: Vec<Option<u64>>,
        episode: Option<i64>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let episode = vec_test_index(&self.inner, "episode", episode)?;
        vec_reset(py, &mut self.inner, (obs, Some(goals)), seeds, episode, mask)
    }

    /// Steps every env with `actions` (int64, one per env) and writes observations, goals,
    /// rewards and flags into the given arrays; returns the batched infos.
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        obs: PyReadwriteArray4<'py, u8>,
        goals: PyReadwriteArray1<'py, i64>,
        reward: PyReadwriteArray1<'py, f64>,
        terminated: PyReadwriteArray1<'py, bool>,
        truncated: PyReadwriteArray1<'py, bool>,
    ) -> PyResult<Bound<'py, PyDict>> {
        vec_step(py, &mut self.inner, actions, (obs, reward, terminated, truncated, Some(goals)))
    }
}

/// The lockstep play of one task or the other.
enum AnyPlay {
    Maze(Lockstep<Maze>),
    House(Lockstep<ObjectNav>),
}

/// Runs `$body` with `$play` bound to whichever task's lockstep an [`AnyPlay`] holds.
macro_rules! on_play {
    ($any:expr, $play:ident => $body:expr) => {
        match $any {
            AnyPlay::Maze($play) => $body,
            AnyPlay::House($play) => $body,
        }
    };
}

/// An external policy's episodes of a test set or stream, stepped in lockstep, then evaluated
/// or recorded through the library's episode loop (`vsn.evaluate`, `vsn.record`).
#[pyclass(module = "vsn._core")]
struct Play {
    inner: AnyPlay,
}

/// What a play records besides its task: the agent's name, the episodes, what is stored.
struct PlayRun {
    external: ExternalRef,
    seed: u64,
    episodes: Option<usize>,
    stream: bool,
    images: bool,
}

impl PlayRun {
    fn episodes(&self, testset_episodes: usize) -> usize {
        self.episodes.unwrap_or(if self.stream { 0 } else { testset_episodes })
    }
}

/// The run configuration of a play of the maze task `task`.
fn maze_run(task: &Task, agent: &AgentKind, run: &PlayRun) -> Result<RunConfig, RecordError> {
    Ok(RunConfig {
        images: run.images,
        episodes: run.episodes(vsn::world::TESTSET_MAZES),
        maze_stream: run.stream,
        episodes_per_file: if run.stream { 100 } else { 1 },
        ..RunConfig::of(agent, run.seed, task.testset, &task.config)?
    })
}

/// The run configuration of a play of the house task `task`.
fn house_run(task: &HouseTask, agent: &str, run: &PlayRun) -> HouseRunConfig {
    HouseRunConfig {
        testset: task.name.name().to_string(),
        agent: agent.to_string(),
        seed: run.seed,
        task: task.config,
        episodes: run.episodes(task.set.capacity()),
        shard: None::<Shard>,
        stream: run.stream,
        episodes_per_file: if run.stream { 100 } else { 1 },
        images: run.images,
        image_compression: None,
        policy: None,
        external: None,
    }
}

#[pymethods]
impl Play {
    #[new]
    #[pyo3(signature = (task, name, version, episodes=None, stream=false, seed=0, threads=0, images=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &Bound<'_, PyAny>,
        name: &str,
        version: &str,
        episodes: Option<usize>,
        stream: bool,
        seed: u64,
        threads: i64,
        images: bool,
    ) -> PyResult<Self> {
        let threads = vsn::limits::threads("threads", threads).map_err(value_error)?;
        let external = ExternalRef { name: name.to_string(), version: version.to_string() };
        let run = PlayRun { external: external.clone(), seed, episodes, stream, images };
        let inner = if let Ok(task) = task.cast::<Task>() {
            let task = task.get();
            let agent = AgentKind::External(Arc::new(vsn::agent::ExternalChoices {
                name: external.name.clone(),
                version: external.version.clone(),
                ..Default::default()
            }));
            let config = maze_run(task, &agent, &run).map_err(value_error)?;
            AnyPlay::Maze(py.detach(|| Lockstep::new(config, threads)).map_err(value_error)?)
        } else {
            let task = task.cast::<HouseTask>()?;
            let task = task.get();
            let config = HouseRunConfig { external: Some(run.external.clone()), ..house_run(task, "external", &run) };
            AnyPlay::House(py.detach(|| Lockstep::new(config, threads)).map_err(value_error)?)
        };
        Ok(Play { inner })
    }

    /// Number of episodes.
    fn __len__(&self) -> usize {
        on_play!(&self.inner, p => p.len())
    }

    /// Whether every episode has ended.
    fn finished(&self) -> bool {
        on_play!(&self.inner, p => p.finished())
    }

    /// The episodes' steps taken (0: just reset) and whether each has ended.
    fn state<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<bool>>) {
        let state = on_play!(&self.inner, p => p.state());
        let steps: Vec<i64> = state.iter().map(|s| s.0 as i64).collect();
        let done: Vec<bool> = state.iter().map(|s| s.1).collect();
        (PyArray1::from_vec(py, steps), PyArray1::from_vec(py, done))
    }

    /// Writes every episode's latest observation into `obs`.
    fn observations(&self, mut obs: PyReadwriteArray4<'_, u8>) -> PyResult<()> {
        let out = obs.as_slice_mut().map_err(value_error)?;
        on_play!(&self.inner, p => p.observations(out)).map_err(value_error)
    }

    /// Every episode's goal index (a house's category), or `None` for a task without goals.
    fn goals<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<i64>>> {
        let goals = on_play!(&self.inner, p => p.goals())?;
        let index = |g: &[f32]| g.iter().position(|&v| v == 1.0).map_or(-1, |i| i as i64);
        Some(PyArray1::from_vec(py, goals.iter().map(|g| index(g)).collect()))
    }

    /// One round: `actions` (int64, one per episode; ended episodes' are ignored), with the
    /// policy's action probabilities (float32, N × actions) and values (float32, N) when it has
    /// them.
    #[pyo3(signature = (actions, probs=None, values=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, i64>,
        probs: Option<PyReadonlyArray2<'_, f32>>,
        values: Option<PyReadonlyArray1<'_, f32>>,
    ) -> PyResult<()> {
        let n = on_play!(&self.inner, p => p.len());
        let actions = actions.as_slice().map_err(value_error)?;
        let probs = probs.map(|p| p.as_array().to_owned());
        if let Some(p) = &probs
            && (p.nrows() != n || p.ncols() > vsn::agent::MAX_ACTIONS)
        {
            return Err(value_error(format!("probs has shape {:?} (accepted: ({n}, the task's actions))", p.shape())));
        }
        let values = values.map(|v| v.as_array().to_vec());
        if let Some(v) = &values
            && v.len() != n
        {
            return Err(value_error(format!("values has {} entries (accepted: {n})", v.len())));
        }
        let choices: Vec<PolicyAnswer> = (0..actions.len())
            .map(|i| {
                let p = probs.as_ref().and_then(|p| ActionProbs::new(&p.row(i).to_vec()));
                // A policy that gives probabilities without values records NaN values.
                let v = values.as_ref().map(|v| v[i]).or(p.map(|_| f32::NAN));
                PolicyAnswer { action: actions[i], probs: p, value: v }
            })
            .collect();
        let inner = &mut self.inner;
        py.detach(|| on_play!(inner, p => p.step(&choices))).map_err(value_error)
    }

    /// The evaluation of what was played (the whole test set, every episode ended) as JSON:
    /// the table row `vsn eval --json --per-episode` prints.
    #[pyo3(signature = (per_episode=false))]
    fn evaluate(&self, py: Python<'_>, per_episode: bool) -> PyResult<String> {
        let inner = &self.inner;
        py.detach(|| on_play!(inner, p => p.evaluate().map(|r| r.table_row(per_episode).to_string())))
            .map_err(value_error)
    }

    /// Records what was played as a run in `out` (the layout `vsn record` writes), the agent
    /// external under its name and version; returns the manifest as JSON.
    fn record(&self, py: Python<'_>, out: PathBuf) -> PyResult<String> {
        check_new_run(&out)?;
        let inner = &self.inner;
        let manifest = py.detach(|| {
            on_play!(inner, p => p.record(&out).and_then(|m| serde_json::to_string(&m).map_err(|e| RecordError::Input(e.to_string()))))
        });
        manifest.map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }
}

/// An ONNX policy (`vsn eval --policy MODEL --mode MODE`) on a test set of either task: without
/// `out` the evaluation's table row as JSON (with every episode), with `out` the run recorded
/// there (its manifest as JSON), its first `episodes` episodes (of the stream, with `stream`).
#[pyfunction]
#[pyo3(signature = (task, model, mode, seed, threads, out=None, episodes=None, stream=false, images=false, per_episode=false))]
#[allow(clippy::too_many_arguments)]
fn play_onnx(
    py: Python<'_>,
    task: &Bound<'_, PyAny>,
    model: PathBuf,
    mode: &str,
    seed: u64,
    threads: i64,
    out: Option<PathBuf>,
    episodes: Option<usize>,
    stream: bool,
    images: bool,
    per_episode: bool,
) -> PyResult<String> {
    let selection = vsn::agent::Selection::parse(mode).map_err(|e| value_error(format!("mode: {e}")))?;
    let pool = vsn::limits::thread_pool("threads", threads).map_err(value_error)?;
    let sessions = pool.current_num_threads();
    if out.is_none() && (stream || episodes.is_some() || images) {
        return Err(value_error("episodes, stream and images are for recording (give out=PATH)"));
    }
    if let Some(dir) = &out {
        check_new_run(dir)?;
    }
    let run = PlayRun {
        external: ExternalRef { name: String::new(), version: String::new() },
        seed,
        episodes,
        stream,
        images,
    };
    let load = |for_task: PolicyFor, observe| -> PyResult<AgentKind> {
        let policy =
            vsn::agent::OnnxPolicy::load(&model, for_task.onnx_task(Some(observe)), sessions).map_err(value_error)?;
        Ok(AgentKind::Onnx(Arc::new(policy), selection))
    };
    let json = |v: Result<String, RecordError>| v.map_err(value_error);
    if let Ok(task) = task.cast::<Task>() {
        let task = task.get();
        let observe = task.config.observation.map_or([0, 0], |r| [r.width, r.height]);
        let agent = load(PolicyFor::Maze, observe)?;
        let config = maze_run(task, &agent, &run).map_err(value_error)?;
        json(py.detach(|| pool.install(|| run_onnx::<Maze>(config, agent, (out.as_deref(), per_episode)))))
    } else {
        let task = task.cast::<HouseTask>()?;
        let task = task.get();
        let observe = task.config.observation.unwrap_or([224, 224]);
        let agent = load(PolicyFor::House(task.config.stop), observe)?;
        let mut config = house_run(task, "policy", &run);
        if let AgentKind::Onnx(p, s) = &agent {
            let checkpoint = p.path.canonicalize().map_err(value_error)?.display().to_string();
            config.policy =
                Some(vsn::task::PolicyRef { checkpoint, params_sha256: p.sha256.clone(), selection: s.name() });
        }
        let agent = vsn::task::house::HouseAgent::Agent(agent);
        json(py.detach(|| pool.install(|| run_onnx::<ObjectNav>(config, agent, (out.as_deref(), per_episode)))))
    }
}

/// Evaluates (`out` none) or records `config` with `agent`: the table row or the manifest, as
/// JSON.
fn run_onnx<T: vsn::task::Task>(
    config: T::Config,
    agent: T::Agent,
    (out, per_episode): (Option<&std::path::Path>, bool),
) -> Result<String, RecordError> {
    let text = |e: serde_json::Error| RecordError::Input(e.to_string());
    match out {
        None => Ok(vsn::eval::evaluate::<T>(&config, Some(agent), &|| {})?.table_row(per_episode).to_string()),
        Some(dir) => serde_json::to_string(&vsn::record::record::<T>(dir, config, Some(agent), &|| {})?).map_err(text),
    }
}

/// Refuses an output folder that already holds a run, the Python way.
fn check_new_run(dir: &std::path::Path) -> PyResult<()> {
    if dir.join("manifest.json").exists() {
        return Err(value_error(format!("{}: already holds a run (accepted: a new folder as out=)", dir.display())));
    }
    Ok(())
}

/// Whether `name` names a house test set (`house-...`) rather than a maze one.
#[pyfunction]
fn is_house_testset(name: &str) -> bool {
    HouseSetName::is_house_name(name)
}

/// A test set's fingerprint (as `vsn testset NAME` prints it), a maze's or a house's.
#[pyfunction]
fn testset_fingerprint(py: Python<'_>, name: &str) -> PyResult<String> {
    if HouseSetName::is_house_name(name) {
        let set = HouseSetName::parse(name).map_err(value_error)?;
        return py.detach(|| HouseSource::new(set, false, 0).fingerprint()).map_err(value_error);
    }
    let name = TestSetName::parse(name).map_err(value_error)?;
    Ok(vsn::world::TestSet::generate(name).fingerprint())
}

/// The interquartile mean of the scores of `strata` (each the runs of one task or test set)
/// with its stratified bootstrap percentile interval: (value, low, high), as `vsn::stats` and
/// rliable compute them.
#[pyfunction]
#[pyo3(signature = (strata, resamples, confidence, seed))]
fn iqm_interval(strata: Vec<Vec<f64>>, resamples: usize, confidence: f64, seed: u64) -> PyResult<(f64, f64, f64)> {
    check_stats(resamples, confidence)?;
    let e = vsn::stats::stratified_bootstrap(
        &strata,
        vsn::stats::iqm,
        resamples,
        confidence,
        &vsn::seed::SeedTree::new(seed),
    );
    Ok((e.value, e.low, e.high))
}

/// The probability that a run of `x` scores higher than one of `y`, with its bootstrap
/// percentile interval: (value, low, high).
#[pyfunction]
#[pyo3(signature = (x, y, resamples, confidence, seed))]
fn probability_of_improvement(
    x: Vec<f64>,
    y: Vec<f64>,
    resamples: usize,
    confidence: f64,
    seed: u64,
) -> PyResult<(f64, f64, f64)> {
    check_stats(resamples, confidence)?;
    let seeds = vsn::seed::SeedTree::new(seed);
    let e = vsn::stats::probability_of_improvement_interval(&x, &y, resamples, confidence, &seeds);
    Ok((e.value, e.low, e.high))
}

/// The exact McNemar test's two-sided p-value for `only_a` and `only_b` discordant pairs.
#[pyfunction]
fn mcnemar_exact(only_a: u64, only_b: u64) -> f64 {
    vsn::stats::mcnemar_exact(only_a, only_b)
}

fn check_stats(resamples: usize, confidence: f64) -> PyResult<()> {
    if !(1..=1_000_000).contains(&resamples) {
        return Err(value_error(format!("resamples: {resamples} is out of range (accepted: 1 to 1000000)")));
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(value_error(format!(
            "confidence: {confidence} is out of range (accepted: more than 0, less than 1)"
        )));
    }
    Ok(())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Task>()?;
    m.add_class::<HouseTask>()?;
    m.add_class::<Env>()?;
    m.add_class::<HouseEnv>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<HouseVecEnv>()?;
    m.add_class::<Play>()?;
    m.add_function(wrap_pyfunction!(testset_fingerprint, m)?)?;
    m.add_function(wrap_pyfunction!(is_house_testset, m)?)?;
    m.add_function(wrap_pyfunction!(play_onnx, m)?)?;
    m.add_function(wrap_pyfunction!(iqm_interval, m)?)?;
    m.add_function(wrap_pyfunction!(probability_of_improvement, m)?)?;
    m.add_function(wrap_pyfunction!(mcnemar_exact, m)?)?;
    let categories: Vec<&str> = vsn::house::GOAL_CATEGORIES.iter().map(|c| c.name()).collect();
    m.add("GOAL_CATEGORIES", categories)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
