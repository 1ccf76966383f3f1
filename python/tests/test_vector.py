"""The Rust-stepped vector env: make_vec, Gymnasium's three autoreset modes against a
SyncVectorEnv of the single env, thread-count independence, and its errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import vsn

N = 5


def _actions(steps, n=N, seed=0):
    return np.random.default_rng(seed).integers(0, 3, size=(steps, n))


def _same(a, b, path="info"):
    """Asserts that two (nested) info dicts are equal, arrays by value and dtype."""
    assert set(a) == set(b), (path, sorted(set(a) ^ set(b)))
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            _same(x, y, f"{path}.{key}")
        elif key == "final_obs":
            assert [v is None for v in x] == [v is None for v in y], path
            for u, v in zip(x, y):
                assert v is None or np.array_equal(u, v), path
        else:
            assert x.dtype == y.dtype, (path, key, x.dtype, y.dtype)
            assert np.array_equal(x, y), (path, key, x, y)


def _play(env, actions, seed=3, **reset):
    obs, info = env.reset(seed=seed, **reset)
    out = [(obs, info)]
    for a in actions:
        out.append(env.step(a))
    return out


def _compare(mine, theirs):
    for k, (m, t) in enumerate(zip(mine, theirs)):
        assert len(m) == len(t)
        for i, (x, y) in enumerate(zip(m[:-1], t[:-1])):
            assert np.array_equal(x, y), (k, i)
            assert x.dtype == y.dtype, (k, i, x.dtype, y.dtype)
        _same(m[-1], t[-1], f"step {k}")


def test_make_vec_returns_the_rust_vector_env():
    env = gym.make_vec("vsn/Maze-S3-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(env, vsn.MazeVectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (3, 60, 80, 3)
    assert env.action_space == gym.spaces.MultiDiscrete([3, 3, 3])


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_equals_a_sync_vector_env_of_the_single_env(mode):
    # A short step limit makes every env end (and autoreset) several times in 40 steps.
    kwargs = dict(testset="vsn-s3", size=(16, 12), max_steps=7)
    mine = vsn.MazeVectorEnv(N, autoreset_mode=mode, **kwargs)
    theirs = SyncVectorEnv([lambda: vsn.MazeEnv(**kwargs) for _ in range(N)], autoreset_mode=mode)
    actions = _actions(40)
    if mode == AutoresetMode.DISABLED:
        # Reset the ended envs by mask, as the caller must.
        for env in (mine, theirs):
            env.reset(seed=3)
        for a in actions:
            m, t = mine.step(a), theirs.step(a)
            _compare([m], [t])
            ended = m[2] | m[3]
            if ended.any():
                _compare([mine.reset(options={"reset_mask": ended.copy()})],
                         [theirs.reset(options={"reset_mask": ended.copy()})])
    else:
        _compare(_play(mine, actions), _play(theirs, actions))


def test_test_mazes_by_option_and_paper_streams_equal_too():
    kwargs = dict(testset="paper-s3", max_steps=9)
    mine = vsn.MazeVectorEnv(3, **kwargs)
    theirs = SyncVectorEnv([lambda: vsn.MazeEnv(**kwargs) for _ in range(3)])
    actions = _actions(30, 3, seed=1)
    _compare(_play(mine, actions, options={"maze": 5}), _play(theirs, actions, options={"maze": 5}))
    _compare(_play(mine, actions, seed=[4, 9, 2]), _play(theirs, actions, seed=[4, 9, 2]))


@pytest.mark.parametrize("mode", list(AutoresetMode)[:2])
def test_results_do_not_depend_on_the_thread_count(mode):
    runs = []
    for threads in (1, 2):
        env = vsn.MazeVectorEnv(16, testset="vsn-s3", max_steps=20, autoreset_mode=mode, threads=threads)
        runs.append(_play(env, _actions(50, 16)))
    _compare(runs[0], runs[1])


def test_copy_false_reuses_one_buffer():
    env = vsn.MazeVectorEnv(2, copy=False)
    obs, _ = env.reset(seed=0)
    again = env.step(np.array([2, 2]))[0]
    assert again is obs


def test_disabled_mode_refuses_an_ended_env_until_it_is_reset():
    env = vsn.MazeVectorEnv(2, max_steps=2, autoreset_mode="disabled")
    env.reset(seed=0)
    env.step([0, 0])
    env.step([0, 0])
    with pytest.raises(RuntimeError, match="env 0 of the vector ended at step 2 and autoreset is disabled") as e:
        env.step([0, 0])
    assert "\n" not in str(e.value)
    env.reset(options={"reset_mask": np.array([True, True])})
    env.step([0, 0])


def test_bad_input_is_a_one_line_error():
    env = vsn.MazeVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0, 0])
    env.reset(seed=0)
    cases = [
        (lambda: env.step([0, 0, 0]), ValueError, "shape"),
        (lambda: env.step(np.array([0.0, 1.0])), ValueError, "dtype float64"),
        (lambda: env.step([0, 5]), ValueError, "action 5 is out of range"),
        (lambda: env.reset(options={"reset_mask": np.array([False, False])}), ValueError, "selects no env"),
        (lambda: env.reset(seed=[1]), ValueError, "1 seeds for 2 envs"),
        (lambda: vsn.MazeVectorEnv(2, autoreset_mode="sometimes"), ValueError, "autoreset_mode 'sometimes'"),
        (lambda: vsn.MazeVectorEnv(0), ValueError, "num_envs 0"),
        (lambda: vsn.MazeVectorEnv(2, testset="nope"), ValueError, "unknown test set 'nope'"),
    ]
    for call, kind, message in cases:
        with pytest.raises(kind, match=message) as e:
            call()
        assert "\n" not in str(e.value)
