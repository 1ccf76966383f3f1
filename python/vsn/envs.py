"""Gymnasium environments over the Rust worlds: the maze task (``MazeEnv``) and the house
ObjectNav task (``ObjectNavEnv``), each also as a vector of envs stepped in Rust in parallel
(``MazeVectorEnv``, ``ObjectNavVectorEnv``). Every rule (worlds, dynamics, rewards, hashes,
autoreset) is the Rust library's; this module only converts and checks what the user gives."""

from __future__ import annotations

import numbers

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core

_RENDER_VIEWS = ("ego", "top")

#: The goal categories of the house task, by index (``obs["objectgoal"]``).
GOAL_CATEGORIES = tuple(_core.GOAL_CATEGORIES)


def _size(size) -> tuple[int, int]:
    """(width, height) from a pair of positive integers."""
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size {size!r} is not a (width, height) pair of integers, e.g. (80, 60)") from None
    if width <= 0 or height <= 0 or width > 4096 or height > 4096:
        raise ValueError(f"size {size!r} is out of range (accepted: 1 to 4096 pixels each)")
    return width, height


#: Each task's settings beyond the test set and the observation size, with their defaults.
_MAZE_OPTIONS = {"reward": "distance", "forward_step": 0.7, "turn_step": 45.0, "max_steps": None}
_HOUSE_OPTIONS = {"stop": "oracle", "success_distance": 0.2, "max_steps": None}


class TaskSpec:
    """A checked task of either kind: the core task, its observation size and what its
    observations and actions are."""

    def __init__(self, testset: str, size=None, expect: str | None = None, **options):
        self.testset = str(testset)
        self.house = _core.is_house_testset(self.testset)
        if expect is not None and expect != ("house" if self.house else "maze"):
            kind, player = ("house", "ObjectNav") if self.house else ("maze", "Maze")
            raise ValueError(f"testset {testset!r} is a {kind} test set (vsn.{player}Env plays it)")
        accepted = _HOUSE_OPTIONS if self.house else _MAZE_OPTIONS
        unknown = sorted(k for k, v in options.items() if k not in accepted and v is not None)
        if unknown:
            kind = "house" if self.house else "maze"
            names = ", ".join(["size", *accepted])
            raise ValueError(f"{unknown[0]!r} is not a setting of the {kind} task (accepted: {names})")
        values = {k: options.get(k, d) if options.get(k) is not None else d for k, d in accepted.items()}
        if values["max_steps"] is not None:
            values["max_steps"] = _int("max_steps", values["max_steps"])
        self.width, self.height = _size(size if size is not None else ((224, 224) if self.house else (80, 60)))
        if self.house:
            self.core = _core.HouseTask(
                self.testset, self.width, self.height, values["stop"], float(values["success_distance"]),
                values["max_steps"],
            )
        else:
            self.core = _core.Task(
                self.testset, self.width, self.height, values["reward"], float(values["forward_step"]),
                float(values["turn_step"]), values["max_steps"],
            )
        self.actions = self.core.actions
        self.max_steps = self.core.max_steps

    def observation_space(self) -> spaces.Space:
        """One env's observation space: RGB, and for a house the goal category's index."""
        rgb = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        if not self.house:
            return rgb
        return spaces.Dict({"rgb": rgb, "objectgoal": spaces.Discrete(len(GOAL_CATEGORIES))})


def _check_render_mode(render_mode):
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode {render_mode!r} is not supported (accepted: None, 'rgb_array')")


def _either(max_steps, max_episode_steps):
    """The step limit given as ``max_steps`` or as Gymnasium's ``max_episode_steps`` (0 is a
    value, refused by the core, not a request for the default)."""
    return max_steps if max_steps is not None else max_episode_steps


def _int(keyword: str, value) -> int:
    """An integer keyword's value (its range is checked by the Rust core, which names it)."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise ValueError(f"{keyword}: {value!r} is not an integer")
    # Out of int64's range is out of every range: the core says which values it accepts.
    return max(min(int(value), 2**63 - 1), -(2**63))


def _seed(seed) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed {seed!r} is not an integer from 0 to 2**64 - 1")
    return int(seed)


def _options(options, index_key: str, vector: bool) -> dict:
    """The checked reset options: the episode to play (``index_key``) and, for a vector env,
    ``reset_mask``."""
    if options is None:
        return {}
    accepted = (index_key, "reset_mask") if vector else (index_key,)
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r} (accepted: {', '.join(accepted)})")
    index = options.get(index_key)
    if index is not None:
        # The core checks the range and names the test set's episodes.
        options = {**options, index_key: _int(f"options[{index_key!r}]", index)}
    return options


#: The Rust library's names of Gymnasium's autoreset modes.
_AUTORESET_NAMES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def _autoreset_mode(mode) -> AutoresetMode:
    """An AutoresetMode from itself, its value ("NextStep") or its snake-case name ("next_step")."""
    for member, name in _AUTORESET_NAMES.items():
        if mode in (member, member.value, name):
            return member
    accepted = ", ".join(f"{m.value} ({n})" for m, n in _AUTORESET_NAMES.items())
    raise ValueError(f"autoreset_mode {mode!r} is not known (accepted: {accepted})")


def _action(action, actions: int) -> int:
    """An action id from an int, a numpy integer or a 0-d integer array."""
    if isinstance(action, np.ndarray):
        if action.shape != ():
            raise ValueError(f"action has shape {action.shape} (accepted: a scalar 0 to {actions - 1})")
        action = action[()]
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (numbers.Integral, np.integer)):
        raise ValueError(
            f"action {action!r} of type {type(action).__name__} is not an integer (accepted: 0 to {actions - 1})"
        )
    return int(action)


class _SingleEnv(gymnasium.Env):
    """What both tasks' single envs share: seeds, options, actions, rendering."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    #: The reset option that picks a test episode.
    _index_key = ""

    def _setup(self, spec: TaskSpec, env, render_mode):
        _check_render_mode(render_mode)
        self._env = env
        self.testset = spec.testset
        self.max_steps = spec.max_steps
        self.observation_space = spec.observation_space()
        self.action_space = spaces.Discrete(spec.actions)
        self.render_mode = render_mode

    def _observation(self, rgb):
        return rgb

    def reset(self, *, seed=None, options=None):
        seed = _seed(seed)
        options = _options(options, self._index_key, vector=False)
        super().reset(seed=seed)
        rgb, info = self._env.reset(seed, options.get(self._index_key))
        return self._observation(rgb), info

    def step(self, action):
        rgb, reward, terminated, truncated, info = self._env.step(_action(action, int(self.action_space.n)))
        return self._observation(rgb), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._env.observation()


class MazeEnv(_SingleEnv):
    """A maze of a test set, observed as ``uint8`` RGB of shape (height, width, 3).

    ``reset(options={"maze": K})`` plays test maze K (as ``vsn rollout --maze K``). Without it a
    reset takes the next maze of a seeded stream: with the ``paper`` profile the reference's own
    (``reset(seed=K)`` plays test maze K for K < 100, and later resets continue that stream), with
    the ``vsn`` profile the run's maze stream of that seed (``vsn record --mazes vsn-sN --seed N``).
    Before any seed the stream is seed 0.

    ``terminated`` is True when the episode reaches the box, ``truncated`` when it hits the step
    limit without; ``info`` holds the pose (``x``, ``z``, ``dir``), ``step``, ``success`` (the
    reference's flag: ended before the limit), ``reached``, ``distance`` to the box, the chained
    ``state_hash`` (hex), ``maze`` (-1 for a stream's maze) and, on the last step, the episode's
    ``episode_reward``, ``spl``, ``dtg``, ``path_length`` and ``shortest_path``.
    """

    _index_key = "maze"

    def __init__(
        self,
        testset: str = "paper-s3",
        size=(80, 60),
        reward: str = "distance",
        forward_step: float = 0.7,
        turn_step: float = 45.0,
        max_steps: int | None = None,
        render_mode: str | None = None,
        render_view: str = "ego",
        max_episode_steps: int | None = None,
    ):
        spec = TaskSpec(testset, size, "maze", reward=reward, forward_step=forward_step, turn_step=turn_step,
                        max_steps=_either(max_steps, max_episode_steps))
        if render_view not in _RENDER_VIEWS:
            raise ValueError(f"render_view {render_view!r} is not known (accepted: {', '.join(_RENDER_VIEWS)})")
        self._setup(spec, _core.Env(spec.core), render_mode)
        self.render_view = render_view

    def render(self):
        if self.render_mode == "rgb_array" and self.render_view == "top":
            return self._env.top_down()
        return super().render()

    def top_down(self, pixels_per_metre: float = 20.0) -> np.ndarray:
        """The top-down map of the maze with the episode's path so far."""
        return self._env.top_down(float(pixels_per_metre))


class ObjectNavEnv(_SingleEnv):
    """An episode of a house test set (``house-chair``: find a chair; ``house-multi``: one of
    ``vsn.GOAL_CATEGORIES``; ``house-one``: a chair from random starts in one house), observed as a dict: ``rgb`` (``uint8``, height × width × 3) and
    ``objectgoal`` (the goal category's index), as Habitat's ObjectNav gives them.

    Actions (``Discrete(5)``): move forward 0.25 m, turn left 30°, turn right 30°, look up, look
    down; with ``stop="action"`` (``Discrete(6)``) STOP is action 0 and the others follow.
    ``reset(options={"episode": K})`` plays test episode K; without it a reset takes the next
    episode of the seed's stream (fresh houses; for ``house-one`` random starts in its house;
    ``reset(seed=N)`` restarts it; episode e is
    episode e of ``vsn record --mazes NAME --seed N``). Before any seed the stream is
    seed 0.

    ``terminated`` is True when the episode ends before the step limit (the goal reached, or STOP
    called), ``truncated`` when the limit ends it; ``info`` holds ``step``, the position (``x``,
    ``z``), ``yaw``, ``pitch``, ``distance_to_goal`` (geodesic), ``collided``, ``success``, the
    chained ``state_hash`` (hex), ``episode`` (-1 for a stream's), ``category`` and, on the last
    step, Habitat's measures: ``episode_reward``, ``spl``, ``spl_oracle``, ``soft_spl``,
    ``oracle_success``, ``path_length`` and ``geodesic``.
    """

    _index_key = "episode"

    def __init__(
        self,
        testset: str = "house-chair",
        size=(224, 224),
        stop: str = "oracle",
        success_distance: float = 0.2,
        max_steps: int | None = None,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
    ):
        spec = TaskSpec(testset, size, "house", stop=stop, success_distance=success_distance,
                        max_steps=_either(max_steps, max_episode_steps))
        self._setup(spec, _core.HouseEnv(spec.core), render_mode)

    def _observation(self, rgb):
        return {"rgb": rgb, "objectgoal": np.int64(self._env.goal())}


class _VectorEnv(VectorEnv):
    """What both tasks' vector envs share: seeds, masks, buffers and checks."""

    _index_key = ""

    def _setup(self, spec: TaskSpec, make, num_envs, autoreset_mode, threads, copy, render_mode):
        mode = _autoreset_mode(autoreset_mode)
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
            raise ValueError(f"num_envs {num_envs!r} is not a positive integer")
        _check_render_mode(render_mode)
        self._env = make(spec.core, int(num_envs), _AUTORESET_NAMES[mode], _int("threads", threads))
        self.num_envs = int(num_envs)
        self.testset = spec.testset
        self.max_steps = spec.max_steps
        self.copy = copy
        self.render_mode = render_mode
        self.single_observation_space = spec.observation_space()
        self.single_action_space = spaces.Discrete(spec.actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"], "render_fps": 10}
        self._obs = np.zeros((self.num_envs, spec.height, spec.width, 3), dtype=np.uint8)
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminated = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncated = np.zeros(self.num_envs, dtype=np.bool_)
        #: The buffers besides the frames that the core writes (a house's goals).
        self._extra = ()

    def _observation(self):
        return self._obs.copy() if self.copy else self._obs

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"{len(seed)} seeds for {self.num_envs} envs (accepted: one per env, or an int)")
            seeds = [_seed(s) for s in seed]
            super().reset(seed=seeds[0])
        else:
            first = _seed(seed)
            super().reset(seed=first)
            seeds = [None if first is None else first + i for i in range(self.num_envs)]
        options = _options(options, self._index_key, vector=True)
        mask = options.get("reset_mask")
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] selects no env (accepted: at least one True)")
            mask = np.ascontiguousarray(mask)
        info = self._env.reset(self._obs, *self._extra, seeds, options.get(self._index_key), mask)
        return self._observation(), info

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions have shape {actions.shape} (accepted: ({self.num_envs},))")
        if not np.issubdtype(actions.dtype, np.integer):
            n = self.single_action_space.n
            raise ValueError(f"actions have dtype {actions.dtype} (accepted: integers 0 to {n - 1})")
        actions = np.ascontiguousarray(actions, dtype=np.int64)
        info = self._env.step(actions, self._obs, *self._extra, self._rewards, self._terminated, self._truncated)
        return self._observation(), self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._obs.copy())


class MazeVectorEnv(_VectorEnv):
    """``num_envs`` maze envs stepped in Rust in parallel on ``threads`` threads (0: all cores)
    into preallocated arrays, with Gymnasium's autoreset modes. Results equal a ``SyncVectorEnv``
    of ``MazeEnv`` and do not depend on the thread count. ``copy=False`` returns the same
    observation buffer every step (overwritten by the next one), as ``SyncVectorEnv(copy=False)``.
    """

    _index_key = "maze"

    def __init__(
        self,
        num_envs: int = 1,
        testset: str = "paper-s3",
        size=(80, 60),
        reward: str = "distance",
        forward_step: float = 0.7,
        turn_step: float = 45.0,
        max_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        threads: int = 0,
        copy: bool = True,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
    ):
        spec = TaskSpec(testset, size, "maze", reward=reward, forward_step=forward_step, turn_step=turn_step,
                        max_steps=_either(max_steps, max_episode_steps))
        self._setup(spec, _core.VecEnv, num_envs, autoreset_mode, threads, copy, render_mode)

    def top_down(self, index: int, pixels_per_metre: float = 20.0) -> np.ndarray:
        """The top-down map of env ``index``'s maze with its episode's path so far."""
        return self._env.top_down(int(index), float(pixels_per_metre))


class ObjectNavVectorEnv(_VectorEnv):
    """``num_envs`` house envs (``ObjectNavEnv``) stepped in Rust in parallel on ``threads``
    threads (0: all cores) into preallocated arrays, with Gymnasium's autoreset modes: the
    observation is a dict of ``rgb`` (num_envs × height × width × 3) and ``objectgoal``
    (num_envs). Results equal a ``SyncVectorEnv`` of ``ObjectNavEnv`` and do not depend on the
    thread count."""

    _index_key = "episode"

    def __init__(
        self,
        num_envs: int = 1,
        testset: str = "house-chair",
        size=(224, 224),
        stop: str = "oracle",
        success_distance: float = 0.2,
        max_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        threads: int = 0,
        copy: bool = True,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
    ):
        spec = TaskSpec(testset, size, "house", stop=stop, success_distance=success_distance,
                        max_steps=_either(max_steps, max_episode_steps))
        self._setup(spec, _core.HouseVecEnv, num_envs, autoreset_mode, threads, copy, render_mode)
        self._goals = np.zeros(self.num_envs, dtype=np.int64)
        self._extra = (self._goals,)

    def _observation(self):
        goals = self._goals.copy() if self.copy else self._goals
        return {"rgb": super()._observation(), "objectgoal": goals}
