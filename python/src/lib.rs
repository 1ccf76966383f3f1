//! `vsn._core`: the Python binding of the `vsn` library. It converts between Python and the
//! library's types and releases the GIL while Rust steps; every rule (resets, hashes,
//! autoreset, evaluation, recording) is the library's.

use std::path::PathBuf;

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray1, PyArray3, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray4};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vsn::env::{Autoreset, EnvError, GymEnv, GymStep, GymVecEnv, MazeConfig, RewardKind, default_max_steps};
use vsn::eval::{Lockstep, PolicyAnswer};
use vsn::hash::hex;
use vsn::render::{Image, RenderSettings};
use vsn::task::Maze;
use vsn::world::{MazeSource, TestSetName};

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

/// A checked task: the test set (or stream) name and the configuration with observations of
/// `width` × `height` (every entry point takes one).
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
        max_steps: Option<usize>,
    ) -> PyResult<Self> {
        let name = TestSetName::parse(testset).map_err(|e| value_error(format!("testset: {e}")))?;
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
}

impl Task {
    /// The observation size `[width, height]`.
    fn observe(&self) -> [usize; 2] {
        self.config.observation.map_or([0, 0], |r| [r.width, r.height])
    }
}

fn image<'py>(py: Python<'py>, img: &Image) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let array = Array3::from_shape_vec((img.height, img.width, 3), img.rgb.clone()).map_err(value_error)?;
    Ok(array.into_pyarray(py))
}

/// The info dict of one step, with the names `vsn rollout` prints; the episode's metrics on
/// the step that ends it.
fn info<'py>(py: Python<'py>, s: &GymStep) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let o = &s.outcome;
    d.set_item("step", o.step)?;
    d.set_item("x", o.pose.x)?;
    d.set_item("z", o.pose.z)?;
    d.set_item("dir", o.pose.dir)?;
    d.set_item("distance", s.distance)?;
    d.set_item("success", o.success)?;
    d.set_item("reached", o.reached)?;
    d.set_item("state_hash", hex(&s.state_hash))?;
    d.set_item("maze", s.maze.map_or(-1, |m| m as i64))?;
    if let Some(r) = &s.result {
        d.set_item("episode_reward", r.reward)?;
        d.set_item("spl", r.spl)?;
        d.set_item("dtg", r.dtg)?;
        d.set_item("path_length", r.path_length)?;
        d.set_item("shortest_path", r.shortest_path)?;
    }
    Ok(d)
}

/// Infos of several envs as Gymnasium's vector envs batch them: each key an array over the
/// envs with a `_key` mask of the envs that have it (missing entries 0, False or None, as
/// `VectorEnv._add_info` fills them).
fn batched_infos<'py>(py: Python<'py>, steps: &[Option<&GymStep>]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let has: Vec<bool> = steps.iter().map(Option::is_some).collect();
    let ended: Vec<bool> = steps.iter().map(|s| s.is_some_and(|s| s.result.is_some())).collect();
    let put_f64 = |key: &str, mask: &[bool], f: &dyn Fn(&GymStep) -> f64| -> PyResult<()> {
        let values: Vec<f64> = steps.iter().map(|s| s.map_or(0.0, f)).collect();
        let values: Vec<f64> = values.into_iter().zip(mask).map(|(v, &m)| if m { v } else { 0.0 }).collect();
        if mask.iter().any(|&m| m) {
            d.set_item(key, PyArray1::from_vec(py, values))?;
            d.set_item(format!("_{key}"), PyArray1::from_slice(py, mask))?;
        }
        Ok(())
    };
    let put_i64 = |key: &str, f: &dyn Fn(&GymStep) -> i64| -> PyResult<()> {
        if has.iter().any(|&m| m) {
            let values: Vec<i64> = steps.iter().map(|s| s.map_or(0, f)).collect();
            d.set_item(key, PyArray1::from_vec(py, values))?;
            d.set_item(format!("_{key}"), PyArray1::from_slice(py, &has))?;
        }
        Ok(())
    };
    let put_bool = |key: &str, f: &dyn Fn(&GymStep) -> bool| -> PyResult<()> {
        if has.iter().any(|&m| m) {
            let values: Vec<bool> = steps.iter().map(|s| s.is_some_and(f)).collect();
            d.set_item(key, PyArray1::from_vec(py, values))?;
            d.set_item(format!("_{key}"), PyArray1::from_slice(py, &has))?;
        }
        Ok(())
    };
    put_i64("step", &|s| s.outcome.step as i64)?;
    put_f64("x", &has, &|s| s.outcome.pose.x)?;
    put_f64("z", &has, &|s| s.outcome.pose.z)?;
    put_f64("dir", &has, &|s| s.outcome.pose.dir)?;
    put_f64("distance", &has, &|s| s.distance)?;
    put_bool("success", &|s| s.outcome.success)?;
    put_bool("reached", &|s| s.outcome.reached)?;
    if has.iter().any(|&m| m) {
        let hashes: Vec<Option<String>> = steps.iter().map(|s| s.map(|s| hex(&s.state_hash))).collect();
        let numpy = py.import("numpy")?;
        let object = numpy.getattr("object_")?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("dtype", object)?;
        let array = numpy.call_method("array", (PyList::new(py, hashes)?,), Some(&kwargs))?;
        d.set_item("state_hash", array)?;
        d.set_item("_state_hash", PyArray1::from_slice(py, &has))?;
    }
    put_i64("maze", &|s| s.maze.map_or(-1, |m| m as i64))?;
    let metric = |f: fn(&vsn::env::EpisodeResult) -> f64| move |s: &GymStep| s.result.as_ref().map_or(0.0, f);
    put_f64("episode_reward", &ended, &metric(|r| r.reward))?;
    put_f64("spl", &ended, &metric(|r| r.spl))?;
    put_f64("dtg", &ended, &metric(|r| r.dtg))?;
    put_f64("path_length", &ended, &metric(|r| r.path_length))?;
    put_f64("shortest_path", &ended, &metric(|r| r.shortest_path))?;
    Ok(d)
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
        maze: Option<usize>,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, Bound<'py, PyDict>)> {
        let inner = &mut self.inner;
        py.detach(|| inner.reset(seed, maze).map(drop)).map_err(env_error)?;
        self.answer(py).map(|(obs, _, _, _, info)| (obs, info))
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
        self.answer(py)
    }

    /// The latest observation (a copy).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let img = self.inner.observation().ok_or_else(|| env_error(EnvError::NotStarted))?;
        image(py, img)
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

impl Env {
    #[allow(clippy::type_complexity)]
    fn answer<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let s = self.inner.last().ok_or_else(|| env_error(EnvError::NotStarted))?;
        let obs = self.observation(py)?;
        Ok((obs, s.outcome.reward, s.terminated, s.truncated, info(py, s)?))
    }
}

/// Many envs stepped in Rust in parallel into caller-owned arrays (`vsn.MazeVectorEnv` wraps it).
#[pyclass(module = "vsn._core")]
struct VecEnv {
    inner: GymVecEnv,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, autoreset="next_step", threads=0))]
    fn new(task: &Task, num_envs: usize, autoreset: &str, threads: usize) -> PyResult<Self> {
        let mode = Autoreset::parse(autoreset).map_err(env_error)?;
        let inner = GymVecEnv::new(task.testset, task.config.clone(), num_envs, mode, threads).map_err(env_error)?;
        Ok(VecEnv { inner })
    }

    /// Resets the envs `mask` selects (all without one), env i with `seeds[i]`; writes their
    /// observations into `obs` and returns their batched infos.
    #[pyo3(signature = (obs, seeds, maze=None, mask=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        mut obs: PyReadwriteArray4<'py, u8>,
        seeds: Vec<Option<u64>>,
        maze: Option<usize>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mask: Option<Vec<bool>> = mask.map(|m| m.as_array().to_vec());
        let inner = &mut self.inner;
        let chosen = py.detach(|| inner.reset(&seeds, maze, mask.as_deref())).map_err(env_error)?;
        let out = obs.as_slice_mut().map_err(value_error)?;
        let frame = self.inner.frame_len();
        if out.len() != frame * self.inner.len() {
            return Err(value_error(format!(
                "obs buffer of {} bytes (accepted: {})",
                out.len(),
                frame * self.inner.len()
            )));
        }
        let mut steps = vec![None; self.inner.len()];
        for &i in &chosen {
            let env = self.inner.env(i).ok_or_else(|| env_error(EnvError::NotStarted))?;
            if let Some(img) = env.observation() {
                out[i * frame..(i + 1) * frame].copy_from_slice(&img.rgb);
            }
            steps[i] = env.last();
        }
        batched_infos(py, &steps)
    }

    /// Steps every env with `actions` (int64, one per env) and writes observations, rewards and
    /// flags into the given arrays; returns the batched infos (same-step mode: with
    /// `final_obs` and `final_info` for the envs that ended).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        mut obs: PyReadwriteArray4<'py, u8>,
        mut reward: numpy::PyReadwriteArray1<'py, f64>,
        mut terminated: numpy::PyReadwriteArray1<'py, bool>,
        mut truncated: numpy::PyReadwriteArray1<'py, bool>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let actions = actions.as_slice().map_err(value_error)?;
        let out = obs.as_slice_mut().map_err(value_error)?;
        let inner = &mut self.inner;
        let steps = py.detach(|| inner.step(actions, out)).map_err(env_error)?;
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
        let current: Vec<Option<&GymStep>> = steps.iter().map(|s| Some(&s.step)).collect();
        let infos = batched_infos(py, &current)?;
        if steps.iter().any(|s| s.last.is_some()) {
            let finals: Vec<Option<&GymStep>> = steps.iter().map(|s| s.last.as_ref().map(|(f, _)| f)).collect();
            let ended: Vec<bool> = finals.iter().map(Option::is_some).collect();
            let final_obs = PyList::empty(py);
            for s in &steps {
                match &s.last {
                    Some((_, img)) => final_obs.append(image(py, img)?)?,
                    None => final_obs.append(py.None())?,
                }
            }
            let numpy = py.import("numpy")?;
            let objects = numpy.call_method1("empty", (steps.len(), numpy.getattr("object_")?))?;
            for (i, item) in final_obs.iter().enumerate() {
                objects.set_item(i, item)?;
            }
            infos.set_item("final_obs", objects)?;
            infos.set_item("_final_obs", PyArray1::from_slice(py, &ended))?;
            infos.set_item("final_info", batched_infos(py, &finals)?)?;
            infos.set_item("_final_info", PyArray1::from_slice(py, &ended))?;
        }
        Ok(infos)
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

/// An external policy's episodes on a test set or maze stream, stepped in lockstep, then
/// evaluated or recorded through the library's episode loop (`vsn.evaluate`, `vsn.record`).
#[pyclass(module = "vsn._core")]
struct Play {
    inner: Lockstep,
    testset: TestSetName,
}

#[pymethods]
impl Play {
    #[new]
    #[pyo3(signature = (task, episodes=None, stream=false, seed=0, threads=0))]
    fn new(task: &Task, episodes: Option<usize>, stream: bool, seed: u64, threads: usize) -> PyResult<Self> {
        let source =
            MazeSource::new(&task.testset.name(), stream, seed).map_err(|e| value_error(format!("testset: {e}")))?;
        let episodes = episodes.unwrap_or(if stream { 0 } else { vsn::world::TESTSET_MAZES });
        let inner = Lockstep::new(source, task.config.clone(), episodes, threads).map_err(env_error)?;
        Ok(Play { inner, testset: task.testset })
    }

    /// Number of episodes.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Whether every episode has ended.
    fn finished(&self) -> bool {
        self.inner.finished()
    }

    /// The episodes' latest step indices (0: just reset) and whether each has ended.
    fn state<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<bool>>) {
        let last = self.inner.last();
        let steps: Vec<i64> = last.iter().map(|s| s.step as i64).collect();
        let done: Vec<bool> = last.iter().map(|s| s.done).collect();
        (PyArray1::from_vec(py, steps), PyArray1::from_vec(py, done))
    }

    /// Writes every episode's latest observation into `obs`.
    fn observations(&self, mut obs: PyReadwriteArray4<'_, u8>) -> PyResult<()> {
        let out = obs.as_slice_mut().map_err(value_error)?;
        self.inner.observations(out).map_err(env_error)
    }

    /// One round: `actions` (int64, one per episode; ended episodes' are ignored), with the
    /// policy's action probabilities (float32, N × 3) and values (float32, N) when it has them.
    #[pyo3(signature = (actions, probs=None, values=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, i64>,
        probs: Option<PyReadonlyArray2<'_, f32>>,
        values: Option<PyReadonlyArray1<'_, f32>>,
    ) -> PyResult<()> {
        let n = self.inner.len();
        let actions = actions.as_slice().map_err(value_error)?;
        let probs = probs.map(|p| p.as_array().to_owned());
        if let Some(p) = &probs
            && p.shape() != [n, 3]
        {
            return Err(value_error(format!("probs has shape {:?} (accepted: ({n}, 3))", p.shape())));
        }
        let values = values.map(|v| v.as_array().to_vec());
        if let Some(v) = &values
            && v.len() != n
        {
            return Err(value_error(format!("values has {} entries (accepted: {n})", v.len())));
        }
        let choices: Vec<PolicyAnswer> = (0..actions.len())
            .map(|i| {
                let p = probs.as_ref().map(|p| vsn::agent::ActionProbs::from([p[[i, 0]], p[[i, 1]], p[[i, 2]]]));
                // A policy that gives probabilities without values records NaN values.
                let v = values.as_ref().map(|v| v[i]).or(p.map(|_| f32::NAN));
                PolicyAnswer { action: actions[i], probs: p, value: v }
            })
            .collect();
        let inner = &mut self.inner;
        py.detach(|| inner.step(&choices)).map_err(env_error)
    }

    /// The evaluation of what was played (the whole test set, every episode ended) as JSON:
    /// the table row `vsn eval --json` prints, with every episode.
    fn evaluate(&self, py: Python<'_>, seed: u64, name: &str, version: &str) -> PyResult<String> {
        let inner = &self.inner;
        let report = py.detach(|| inner.evaluate(seed, name, version)).map_err(value_error)?;
        Ok(report.table_row(true).to_string())
    }

    /// Records what was played as a run in `out` (the layout `vsn record` writes), the agent
    /// external and named `name` `version`; returns the manifest as JSON.
    #[pyo3(signature = (out, seed, name, version, images=false))]
    fn record(
        &self,
        py: Python<'_>,
        out: PathBuf,
        seed: u64,
        name: &str,
        version: &str,
        images: bool,
    ) -> PyResult<String> {
        if !self.inner.finished() {
            return Err(value_error("some episodes have not ended: play them to the end before recording"));
        }
        let choices = self.inner.choices(name, version);
        let stream = matches!(self.inner.source(), MazeSource::Stream { .. });
        let agent = vsn::agent::AgentKind::External(std::sync::Arc::new(choices.clone()));
        let run = vsn::record::RunConfig {
            images,
            episodes: self.inner.len(),
            maze_stream: stream,
            episodes_per_file: if stream { 100 } else { 1 },
            ..vsn::record::RunConfig::of(&agent, seed, self.testset, self.inner.config()).map_err(value_error)?
        };
        let expected = vsn::record::content_hash(&self.inner.hashes().iter().map(|h| hex(h)).collect::<Vec<_>>());
        check_new_run(&out)?;
        let manifest =
            py.detach(|| vsn::record::record::<Maze>(&out, run, Some(agent), &|| {})).map_err(value_error)?;
        if manifest.content_hash.as_deref() != Some(expected.as_str()) {
            return Err(PyRuntimeError::new_err(format!(
                "{}: the recorded content hash {} differs from the play's {expected}",
                out.display(),
                manifest.content_hash.unwrap_or_default()
            )));
        }
        serde_json::to_string(&manifest).map_err(value_error)
    }
}

/// An ONNX policy (`vsn eval --policy MODEL --mode MODE`) on a test set: without `out` the
/// evaluation's table row as JSON (with every episode), with `out` the run recorded there (its
/// manifest as JSON), its first `episodes` episodes (of the maze stream, with `stream`).
#[pyfunction]
#[pyo3(signature = (task, model, mode, seed, threads, out=None, episodes=None, stream=false, images=false))]
#[allow(clippy::too_many_arguments)]
fn play_onnx(
    py: Python<'_>,
    task: &Task,
    model: PathBuf,
    mode: &str,
    seed: u64,
    threads: usize,
    out: Option<PathBuf>,
    episodes: Option<usize>,
    stream: bool,
    images: bool,
) -> PyResult<String> {
    let (name, config) = (task.testset, task.config.clone());
    let selection = vsn::agent::Selection::parse(mode).map_err(|e| value_error(format!("mode: {e}")))?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(value_error)?;
    let sessions = pool.current_num_threads();
    let onnx = vsn::task::PolicyFor::Maze.onnx_task(Some(task.observe()));
    let policy = vsn::agent::OnnxPolicy::load(&model, onnx, sessions).map_err(value_error)?;
    let agent = vsn::agent::AgentKind::Onnx(std::sync::Arc::new(policy), selection);
    match out {
        None => {
            if stream || episodes.is_some() || images {
                return Err(value_error("episodes, stream and images are for recording (give out=PATH)"));
            }
            let run = vsn::record::RunConfig::of(&agent, seed, name, &config).map_err(value_error)?;
            let report = py
                .detach(|| pool.install(|| vsn::eval::evaluate::<Maze>(&run, Some(agent), &|| {})))
                .map_err(value_error)?;
            Ok(report.table_row(true).to_string())
        }
        Some(dir) => {
            let run = vsn::record::RunConfig {
                images,
                episodes: episodes.unwrap_or(vsn::world::TESTSET_MAZES),
                maze_stream: stream,
                episodes_per_file: if stream { 100 } else { 1 },
                ..vsn::record::RunConfig::of(&agent, seed, name, &config).map_err(value_error)?
            };
            check_new_run(&dir)?;
            let manifest = py
                .detach(|| pool.install(|| vsn::record::record::<Maze>(&dir, run, Some(agent), &|| {})))
                .map_err(value_error)?;
            serde_json::to_string(&manifest).map_err(value_error)
        }
    }
}

/// Refuses an output folder that already holds a run, the Python way.
fn check_new_run(dir: &std::path::Path) -> PyResult<()> {
    if dir.join("manifest.json").exists() {
        return Err(value_error(format!(
            "{}: already holds a run (accepted: a new folder as out=; `vsn record --resume {}` continues an interrupted one)",
            dir.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// A test set's fingerprint (as `vsn testset NAME` prints it).
#[pyfunction]
fn testset_fingerprint(name: &str) -> PyResult<String> {
    let name = TestSetName::parse(name).map_err(value_error)?;
    Ok(vsn::world::TestSet::generate(name).fingerprint())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Task>()?;
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<Play>()?;
    m.add_function(wrap_pyfunction!(testset_fingerprint, m)?)?;
    m.add_function(wrap_pyfunction!(play_onnx, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
