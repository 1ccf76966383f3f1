"""Gymnasium environments over the Rust maze world: one env, and a vector of them stepped in
Rust in parallel. Every rule (mazes, dynamics, rewards, hashes, autoreset) is the Rust
library's; this module only converts and checks what the user gives."""

from __future__ import annotations

import numbers

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core

_RESET_OPTIONS = ("maze",)
_VECTOR_RESET_OPTIONS = ("maze", "reset_mask")
_RENDER_VIEWS = ("ego", "top")


def _size(size) -> tuple[int, int]:
    """(width, height) from a pair of positive integers."""
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size {size!r} is not a (width, height) pair of integers, e.g. (80, 60)") from None
    if width <= 0 or height <= 0 or width > 4096 or height > 4096:
        raise ValueError(f"size {size!r} is out of range (accepted: 1 to 4096 pixels each)")
    return width, height


def task_of(testset, size, reward, forward_step, turn_step, max_steps) -> _core.Task:
    """The checked task every entry point takes (a one-line ValueError names what is wrong)."""
    width, height = _size(size)
    return _core.Task(testset, width, height, reward, float(forward_step), float(turn_step), max_steps)


def _check_render_mode(render_mode):
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode {render_mode!r} is not supported (accepted: None, 'rgb_array')")


def _seed(seed) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed {seed!r} is not an integer from 0 to 2**64 - 1")
    return int(seed)


def _options(options, accepted) -> dict:
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r} (accepted: {', '.join(accepted)})")
    maze = options.get("maze")
    if maze is not None and (isinstance(maze, bool) or not isinstance(maze, numbers.Integral) or maze < 0):
        raise ValueError(f"options['maze'] {maze!r} is not a test maze index (accepted: 0 to 99)")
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


def _action(action) -> int:
    """An action id from an int, a numpy integer or a 0-d integer array."""
    if isinstance(action, np.ndarray):
        if action.shape != ():
            raise ValueError(f"action has shape {action.shape} (accepted: a scalar 0, 1 or 2)")
        action = action[()]
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (numbers.Integral, np.integer)):
        raise ValueError(f"action {action!r} of type {type(action).__name__} is not an integer (accepted: 0, 1, 2)")
    return int(action)


class MazeEnv(gymnasium.Env):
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

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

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
        task = task_of(testset, size, reward, forward_step, turn_step, max_steps or max_episode_steps)
        _check_render_mode(render_mode)
        if render_view not in _RENDER_VIEWS:
            raise ValueError(f"render_view {render_view!r} is not known (accepted: {', '.join(_RENDER_VIEWS)})")
        self._env = _core.Env(task)
        width, height = _size(size)
        self.testset = testset
        self.max_steps = task.max_steps
        self.observation_space = spaces.Box(0, 255, (height, width, 3), np.uint8)
        self.action_space = spaces.Discrete(3)
        self.render_mode = render_mode
        self.render_view = render_view

    def reset(self, *, seed=None, options=None):
        seed = _seed(seed)
        options = _options(options, _RESET_OPTIONS)
        super().reset(seed=seed)
        return self._env.reset(seed, options.get("maze"))

    def step(self, action):
        return self._env.step(_action(action))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._env.observation() if self.render_view == "ego" else self._env.top_down()

    def top_down(self, pixels_per_metre: float = 20.0) -> np.ndarray:
        """The top-down map of the maze with the episode's path so far."""
        return self._env.top_down(float(pixels_per_metre))


class MazeVectorEnv(VectorEnv):
    """``num_envs`` maze envs stepped in Rust in parallel on ``threads`` threads (0: all cores)
    into preallocated arrays, with Gymnasium's autoreset modes. Results equal a ``SyncVectorEnv``
    of ``MazeEnv`` and do not depend on the thread count. ``copy=False`` returns the same
    observation buffer every step (overwritten by the next one), as ``SyncVectorEnv(copy=False)``.
    """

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
        task = task_of(testset, size, reward, forward_step, turn_step, max_steps or max_episode_steps)
        mode = _autoreset_mode(autoreset_mode)
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
            raise ValueError(f"num_envs {num_envs!r} is not a positive integer")
        _check_render_mode(render_mode)
        self._env = _core.VecEnv(task, int(num_envs), _AUTORESET_NAMES[mode], int(threads))
        width, height = _size(size)
        self.num_envs = int(num_envs)
        self.testset = testset
        self.max_steps = task.max_steps
        self.copy = copy
        self.render_mode = render_mode
        self.single_observation_space = spaces.Box(0, 255, (height, width, 3), np.uint8)
        self.single_action_space = spaces.Discrete(3)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"], "render_fps": 10}
        self._obs = np.zeros((self.num_envs, height, width, 3), dtype=np.uint8)
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminated = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncated = np.zeros(self.num_envs, dtype=np.bool_)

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
        options = _options(options, _VECTOR_RESET_OPTIONS)
        mask = options.get("reset_mask")
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not mask.any():
                raise ValueError("options['reset_mask'] selects no env (accepted: at least one True)")
            mask = np.ascontiguousarray(mask)
        info = self._env.reset(self._obs, seeds, options.get("maze"), mask)
        return (self._obs.copy() if self.copy else self._obs), info

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions have shape {actions.shape} (accepted: ({self.num_envs},))")
        if not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions have dtype {actions.dtype} (accepted: integers 0, 1, 2)")
        info = self._env.step(
            np.ascontiguousarray(actions, dtype=np.int64), self._obs, self._rewards, self._terminated, self._truncated
        )
        obs = self._obs.copy() if self.copy else self._obs
        return obs, self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._obs.copy())

    def top_down(self, index: int, pixels_per_metre: float = 20.0) -> np.ndarray:
        """The top-down map of env ``index``'s maze with its episode's path so far."""
        return self._env.top_down(int(index), float(pixels_per_metre))
