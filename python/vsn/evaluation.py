"""A policy on a test set: ``evaluate`` returns the paper's table row, ``record`` writes the
episodes as a run (the layout ``vsn record`` writes) that ``vsn verify``, ``vsn replay`` and
the rest of the CLI read unchanged.

The policy is any callable, batched over the episodes: ``policy(obs)`` or
``policy(obs, first)`` with ``obs`` a ``uint8`` array (episodes, height, width, 3) and ``first``
a bool array, True where an episode is at its first step (a recurrent policy resets its state
there). Row i is always episode i; rows of episodes that have ended are ignored. It returns the
actions (integers 0, 1, 2), or ``(actions, probs)`` / ``(actions, probs, values)``, or a dict
with keys ``action``, ``probs``, ``value``: probabilities (episodes × 3) and values are then
recorded in the run's policy columns.

A path to an ONNX model (``str`` or ``os.PathLike``) is a policy too: it runs in Rust through
ONNX Runtime exactly as ``vsn eval --policy MODEL --mode MODE`` (the contract is in the README,
"Your own agent"), and a run recorded with it replays by re-executing the model.

The episodes of a callable are played in lockstep, then played again through the Rust episode loop that
``vsn eval`` and ``vsn record`` use, with the policy's actions: the numbers and episode hashes
are exactly the CLI's for the same actions, and the two plays' hashes are checked equal.
"""

from __future__ import annotations

import inspect
import json
import os

import numpy as np

from . import _core
from .envs import _seed, _size, task_of


def _arity(policy) -> int:
    """How many positional arguments the policy takes (1: obs; 2: obs and first)."""
    try:
        params = inspect.signature(policy).parameters.values()
    except (TypeError, ValueError):
        return 2
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if any(p.kind == p.VAR_POSITIONAL for p in params) or len(positional) >= 2:
        return 2
    return 1


def _outputs(out, n: int):
    """(actions int64 (n,), probs float32 (n, 3) or None, values float32 (n,) or None)."""
    probs = values = None
    if isinstance(out, dict):
        unknown = sorted(set(out) - {"action", "probs", "value"})
        if unknown or "action" not in out:
            raise ValueError(f"the policy returned a dict with keys {sorted(out)} (accepted: action, probs, value)")
        actions, probs, values = out["action"], out.get("probs"), out.get("value")
    elif isinstance(out, tuple):
        if not 1 <= len(out) <= 3:
            raise ValueError(f"the policy returned a tuple of {len(out)} (accepted: actions[, probs[, values]])")
        actions, probs, values = (tuple(out) + (None, None))[:3]
    else:
        actions = out
    actions = np.asarray(actions)
    if actions.shape != (n,):
        raise ValueError(f"the policy returned actions of shape {actions.shape} (accepted: ({n},))")
    if not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"the policy returned actions of dtype {actions.dtype} (accepted: integers 0, 1, 2)")
    if probs is not None:
        probs = np.ascontiguousarray(probs, dtype=np.float32)
        if probs.shape != (n, 3):
            raise ValueError(f"the policy returned probs of shape {probs.shape} (accepted: ({n}, 3))")
    if values is not None:
        values = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        if values.shape != (n,):
            raise ValueError(f"the policy returned values of shape {values.shape} (accepted: ({n},))")
    return np.ascontiguousarray(actions, dtype=np.int64), probs, values


def _play(policy, play, width: int, height: int):
    """Plays every episode of ``play`` to its end with ``policy``."""
    if not callable(policy):
        raise ValueError(f"policy {policy!r} is not callable")
    arity = _arity(policy)
    n = len(play)
    obs = np.zeros((n, height, width, 3), dtype=np.uint8)
    while not play.finished():
        steps, _done = play.state()
        play.observations(obs)
        out = policy(obs, steps == 0) if arity == 2 else policy(obs)
        play.step(*_outputs(out, n))


def _onnx(policy) -> bool:
    return isinstance(policy, (str, os.PathLike))


def _mode(policy, mode):
    if _onnx(policy):
        return "egreedy:0.2" if mode is None else str(mode)
    if mode is not None:
        raise ValueError("mode selects an ONNX policy's actions; a Python policy picks its own")
    return None


def evaluate(
    policy,
    testset: str = "paper-s3",
    *,
    mode: str | None = None,
    seed: int = 0,
    size=(80, 60),
    reward: str = "distance",
    forward_step: float = 0.7,
    turn_step: float = 45.0,
    max_steps: int | None = None,
    threads: int = 0,
    name: str = "python",
    version: str = "0",
) -> dict:
    """Plays ``policy`` once on every maze of ``testset`` and returns the table row that
    ``vsn eval --json --per-episode`` prints: success, steps per episode (``spe``), reward, SPL
    and DTG as mean and std, the test set's fingerprint, and ``per_episode`` with every
    episode's metrics and hash. ``mode`` is an ONNX policy's action selection (default
    ``egreedy:0.2``, the paper's evaluator)."""
    task = task_of(testset, size, reward, forward_step, turn_step, max_steps)
    seed = _seed(seed)
    mode = _mode(policy, mode)
    if mode is not None:
        return json.loads(_core.play_onnx(task, os.fspath(policy), mode, seed, int(threads)))
    play = _core.Play(task, episodes=None, stream=False, seed=seed, threads=int(threads))
    _play(policy, play, *_size(size))
    return json.loads(play.evaluate(seed, str(name), str(version)))


def record(
    policy,
    out: str | os.PathLike,
    testset: str = "paper-s3",
    *,
    name: str | None = None,
    version: str | None = None,
    mode: str | None = None,
    episodes: int | None = None,
    stream: bool = False,
    images: bool = False,
    seed: int = 0,
    size=(80, 60),
    reward: str = "distance",
    forward_step: float = 0.7,
    turn_step: float = 45.0,
    max_steps: int | None = None,
    threads: int = 0,
) -> dict:
    """Plays ``policy`` and records the episodes as a run in ``out``: the test set's first
    ``episodes`` mazes (all 100 by default), or with ``stream=True`` the first ``episodes`` of the
    run's own maze stream of ``testset``'s size (``vsn-sN`` names only), ``images`` storing every
    observation as PNG. The manifest names a Python policy's agent ``external`` with ``name`` and
    ``version``, and ``vsn replay`` of the run re-executes the world from the recorded actions; an
    ONNX policy's run names the model and ``mode`` and replays by re-executing it. Returns the
    manifest."""
    if stream and episodes is None:
        raise ValueError("a maze stream has no end: give the number of episodes (episodes=N)")
    task = task_of(testset, size, reward, forward_step, turn_step, max_steps)
    seed = _seed(seed)
    mode = _mode(policy, mode)
    if mode is not None:
        manifest = _core.play_onnx(task, os.fspath(policy), mode, seed, int(threads), out=os.fspath(out),
                                   episodes=episodes, stream=bool(stream), images=bool(images))
        return json.loads(manifest)
    if not name or not version:
        raise ValueError("recording a Python policy needs the agent's name and version (name=..., version=...)")
    play = _core.Play(task, episodes=episodes, stream=bool(stream), seed=seed, threads=int(threads))
    _play(policy, play, *_size(size))
    return json.loads(play.record(os.fspath(out), seed, str(name), str(version), bool(images)))
