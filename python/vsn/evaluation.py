"""A policy on a test set of either task: ``evaluate`` returns the paper's table row,
``record`` writes the episodes as a run (the layout ``vsn record`` writes) that ``vsn verify``,
``vsn replay`` and the rest of the CLI read unchanged.

The policy is any callable, batched over the episodes: ``policy(obs)`` or ``policy(obs,
first)`` with ``obs`` what the task's vector env observes (a maze: a ``uint8`` array (episodes,
height, width, 3); a house: a dict of that array as ``rgb`` and the goal indices as
``objectgoal``) and ``first`` a bool array, True where an episode is at its first step (a
recurrent policy resets its state there). Row i is always episode i; rows of episodes that have
ended are ignored. It returns the actions (integers from 0 to the task's actions - 1), or
``(actions, probs)`` / ``(actions, probs, values)``, or a dict with keys ``action``, ``probs``,
``value``: probabilities (episodes × actions) and values are then recorded in the run's policy
columns.

A path to an ONNX model (``str`` or ``os.PathLike``) is a policy too: it runs in Rust through
ONNX Runtime exactly as ``vsn eval --policy MODEL --mode MODE`` (the contract is in
docs/python.md), and a run recorded with it replays by re-executing the model.

The episodes of a callable are played in lockstep, then played again through the Rust episode
loop that ``vsn eval`` and ``vsn record`` use, with the policy's actions: the numbers and
episode hashes are exactly the CLI's for the same actions, and the two plays' hashes are checked
equal.

The task's settings are keywords: a maze's ``reward``, ``forward_step``, ``turn_step``,
``max_steps``; a house's ``stop``, ``success_distance``, ``max_steps``; both take ``size``
(width, height).
"""

from __future__ import annotations

import inspect
import json
import os

import numpy as np

from . import _core
from .envs import TaskSpec, _int, _seed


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


def _outputs(out, n: int, actions_count: int):
    """(actions int64 (n,), probs float32 (n, actions) or None, values float32 (n,) or None)."""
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
        raise ValueError(
            f"the policy returned actions of dtype {actions.dtype} (accepted: integers 0 to {actions_count - 1})"
        )
    if probs is not None:
        probs = np.ascontiguousarray(probs, dtype=np.float32)
        if probs.shape != (n, actions_count):
            raise ValueError(f"the policy returned probs of shape {probs.shape} (accepted: ({n}, {actions_count}))")
    if values is not None:
        values = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        if values.shape != (n,):
            raise ValueError(f"the policy returned values of shape {values.shape} (accepted: ({n},))")
    return np.ascontiguousarray(actions, dtype=np.int64), probs, values


def _play(policy, play, spec: TaskSpec):
    """Plays every episode of ``play`` to its end with ``policy``."""
    if not callable(policy):
        raise ValueError(f"policy {policy!r} is not callable")
    arity = _arity(policy)
    n = len(play)
    rgb = np.zeros((n, spec.height, spec.width, 3), dtype=np.uint8)
    goals = play.goals()
    while not play.finished():
        steps, _done = play.state()
        play.observations(rgb)
        obs = rgb if goals is None else {"rgb": rgb, "objectgoal": goals}
        out = policy(obs, steps == 0) if arity == 2 else policy(obs)
        play.step(*_outputs(out, n, spec.actions))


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
    size=None,
    threads: int = 0,
    name: str = "python",
    version: str = "0",
    per_episode: bool = False,
    **settings,
) -> dict:
    """Plays ``policy`` once on every episode of ``testset`` (a maze test set such as
    ``paper-s3``, or a house one such as ``house-chair``) and returns the table row that ``vsn
    eval --json --per-episode`` prints: the task's measures as mean and std (a maze: success,
    steps per episode ``spe``, reward, ``spl``, ``dtg``; a house also Habitat's ``soft_spl``,
    ``spl_oracle``, ``oracle_success`` and ``collisions``), ``spl_shown`` (the SPL measure the
    CLI's table shows: ``spl_oracle`` under a house's oracle stop, where Habitat's STOP-based
    ``spl`` is 0), and the test set's fingerprint; with ``per_episode=True`` also every episode's
    measures and hash (``vsn eval --json --per-episode``). ``mode`` is an ONNX policy's action
    selection (default ``egreedy:0.2``, the paper's evaluator)."""
    spec = TaskSpec(testset, size, **settings)
    seed = _seed(seed)
    mode = _mode(policy, mode)
    if mode is not None:
        return json.loads(_core.play_onnx(spec.core, os.fspath(policy), mode, seed, _int("threads", threads),
                                          per_episode=bool(per_episode)))
    play = _core.Play(spec.core, str(name), str(version), seed=seed, threads=_int("threads", threads))
    _play(policy, play, spec)
    return json.loads(play.evaluate(bool(per_episode)))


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
    size=None,
    threads: int = 0,
    **settings,
) -> dict:
    """Plays ``policy`` and records the episodes as a run in ``out``: the test set's first
    ``episodes`` episodes (all of them by default), or with ``stream=True`` the first
    ``episodes`` of the run's own stream of ``testset`` (fresh mazes of a ``vsn-sN`` size, fresh
    houses of a house set), ``images`` storing every observation as PNG. The manifest names a
    Python policy's agent ``external`` with ``name`` and ``version``, and ``vsn replay`` of the
    run re-executes the world from the recorded actions; an ONNX policy's run names the model and
    ``mode`` and replays by re-executing it. Returns the manifest, sealed."""
    if stream and episodes is None:
        raise ValueError("a stream has no end: give the number of episodes (episodes=N)")
    spec = TaskSpec(testset, size, **settings)
    seed = _seed(seed)
    mode = _mode(policy, mode)
    if mode is not None:
        manifest = _core.play_onnx(spec.core, os.fspath(policy), mode, seed, _int("threads", threads), out=os.fspath(out),
                                   episodes=episodes, stream=bool(stream), images=bool(images))
        return json.loads(manifest)
    if not name or not version:
        raise ValueError("recording a Python policy needs the agent's name and version (name=..., version=...)")
    play = _core.Play(spec.core, str(name), str(version), episodes=episodes, stream=bool(stream), seed=seed,
                      threads=_int("threads", threads), images=bool(images))
    _play(policy, play, spec)
    return json.loads(play.record(os.fspath(out)))
