"""Evaluation and recording from Python: the same numbers and hashes as the CLI for the same
actions, runs that `vsn verify`, `vsn replay` and `vsn replay --diff` check, damage named."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import vsn
from conftest import run_cli


def _recorded_actions(run):
    """Every episode's actions (step 1 on) of a run, from its Parquet steps tables."""
    table = pq.read_table(run / "steps")
    episodes = {}
    for ep, action in zip(table.column("episode_index").to_pylist(), table.column("action").to_pylist()):
        if action is not None:
            episodes.setdefault(ep, []).append(action)
    return episodes


class Replayer:
    """A policy that plays given actions per episode (row i is episode i)."""

    def __init__(self, actions):
        self.actions = actions
        self.t = None

    def __call__(self, obs, first):
        if self.t is None:
            self.t = np.zeros(len(obs), dtype=np.int64)
        self.t[first] = 0
        out = np.array([self.actions[i][min(self.t[i], len(self.actions[i]) - 1)] for i in range(len(obs))])
        self.t += 1
        return out


@pytest.fixture(scope="module")
def cli_random_run(vsn_bin, tmp_path_factory):
    run = tmp_path_factory.mktemp("cli") / "random"
    out = run_cli(vsn_bin, "eval", "--testset", "paper-s3", "--agent", "random", "--seed", "5",
                  "--observe", "80x60", "--json", "--per-episode", "--out", run)
    return run, json.loads(out.stdout)


def test_evaluate_with_the_cli_agents_actions_gives_the_cli_row_and_hashes(cli_random_run):
    run, cli = cli_random_run
    row = vsn.evaluate(Replayer(_recorded_actions(run)), "paper-s3", seed=5, name="replayer", version="1",
                       per_episode=True)
    for key in ("success", "spe", "reward", "spl", "dtg", "fingerprint", "episodes", "max_steps"):
        assert row[key] == cli[key], key
    assert [e["episode_hash"] for e in row["per_episode"]] == [e["episode_hash"] for e in cli["per_episode"]]
    assert row["agent"] == "external replayer 1"
    assert row["fingerprint"] == vsn.testset_fingerprint("paper-s3")


def test_a_one_argument_policy_and_its_errors():
    row = vsn.evaluate(lambda obs: np.full(len(obs), 2), "paper-s3", max_steps=3)
    assert row["episodes"] == 100 and row["spe"]["mean"] == 3.0
    cases = [
        (lambda obs: np.full(len(obs), 2.0), "dtype float64"),
        (lambda obs: np.full(3, 2), r"shape \(3,\)"),
        (lambda obs: np.full(len(obs), 7), "action 7 is out of range"),
        (lambda obs: (np.full(len(obs), 1), np.ones((len(obs), 2))), r"probs of shape \(100, 2\)"),
        (lambda obs: {"act": 1}, "keys"),
    ]
    for policy, message in cases:
        with pytest.raises(ValueError, match=message) as e:
            vsn.evaluate(policy, "paper-s3", max_steps=3)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="unknown test set"):
        vsn.evaluate(lambda obs: np.zeros(len(obs), dtype=int), "paper-sX")


def _policy(obs, first):
    """A deterministic 'policy' with probabilities and values, from the pixels."""
    logits = np.stack([obs[:, :, :, c].mean(axis=(1, 2)) for c in range(3)], axis=1).astype(np.float32) / 50
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    actions = np.where(obs[:, 30, 40, 0] > 150, 2, np.argmax(probs, axis=1))
    return actions, probs, probs[:, 2] - 0.5


@pytest.fixture(scope="module")
def python_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("py") / "run"
    manifest = vsn.record(_policy, run, "paper-s3", name="pixels", version="0.1", episodes=6, images=True,
                          max_steps=40, seed=2)
    return run, manifest


def test_a_python_run_verifies_and_replays_from_its_actions(vsn_bin, python_run):
    run, manifest = python_run
    assert manifest["config"]["agent"] == "external"
    assert manifest["config"]["external"] == {"name": "pixels", "version": "0.1"}
    assert manifest["completed_episodes"] == 6 and manifest["content_hash"]
    run_cli(vsn_bin, "verify", run)
    out = run_cli(vsn_bin, "replay", run)
    assert "actions from the record" in out.stdout and "all match" in out.stdout
    assert "replayed 6 episodes" in out.stdout
    same = run_cli(vsn_bin, "replay", run, "--diff", run)
    assert "6 same, 0 differ" in same.stdout


def test_a_python_run_is_reported_and_exported(vsn_bin, python_run, tmp_path):
    run, _ = python_run
    run_cli(vsn_bin, "report", run, "--out", tmp_path / "report")
    assert "external pixels 0.1" in (tmp_path / "report" / "index.html").read_text()
    out = run_cli(vsn_bin, "export", "lerobot", run, tmp_path / "lerobot").stdout
    assert "6 episodes" in out


def test_policy_outputs_land_in_the_policy_columns(python_run):
    run, _ = python_run
    table = pq.read_table(run / "steps")
    probs = [p for p in table.column("policy.probs").to_pylist() if p is not None]
    values = [v for v in table.column("policy.value").to_pylist() if v is not None]
    assert len(probs) == len(values) == table.num_rows - 6  # every step but each episode's step 0
    assert all(abs(sum(p) - 1) < 1e-5 for p in probs)


def test_recording_twice_gives_the_same_content_hash(tmp_path, python_run):
    _, manifest = python_run
    again = vsn.record(_policy, tmp_path / "again", "paper-s3", name="pixels", version="0.1", episodes=6,
                       images=True, max_steps=40, seed=2, threads=1)
    assert again["content_hash"] == manifest["content_hash"]


def test_verify_names_damage_in_a_python_run(vsn_bin, tmp_path, python_run):
    import shutil

    run, _ = python_run
    damaged = tmp_path / "damaged"
    shutil.copytree(run, damaged)
    victim = sorted(p for p in damaged.rglob("*.parquet"))[0]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0x40
    victim.write_bytes(bytes(data))
    out = run_cli(vsn_bin, "verify", damaged, check=False)
    assert out.returncode == 1
    assert victim.name in out.stdout + out.stderr
    replay = run_cli(vsn_bin, "replay", damaged, check=False)
    assert replay.returncode == 1


def test_a_stream_run_from_python(vsn_bin, tmp_path):
    run = tmp_path / "stream"
    vsn.record(lambda obs: np.full(len(obs), 2), run, "vsn-s3", stream=True, episodes=3, name="fwd",
               version="1", max_steps=10)
    run_cli(vsn_bin, "verify", run)
    assert "all match" in run_cli(vsn_bin, "replay", run).stdout
    with pytest.raises(ValueError, match="give the number of episodes"):
        vsn.record(lambda obs: np.full(len(obs), 2), tmp_path / "x", "vsn-s3", stream=True, name="a", version="1")
    with pytest.raises(ValueError, match="cannot be a maze stream"):
        vsn.record(lambda obs: np.full(len(obs), 2), tmp_path / "y", "paper-s3", stream=True, episodes=2,
                   name="a", version="1")
