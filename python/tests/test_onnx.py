"""ONNX policies: a model run by onnxruntime in Python through `vsn.evaluate` plays the same
episodes as `vsn eval --policy` (Rust, through ort); the model path run from Python; contract
errors as one-line exceptions; a Python-recorded ONNX run replays by re-executing the model."""

import json

import numpy as np
import onnxruntime as ort
import pytest

import vsn
from conftest import REPO, run_cli

GRU = REPO / "fixtures" / "policies" / "gru-80x60.onnx"
BAD = REPO / "fixtures" / "policies" / "bad-obs.onnx"


class OrtArgmax:
    """The fixture GRU policy in onnxruntime, batched over the episodes, acting by argmax (what
    `--mode argmax` does with its probabilities; softmax keeps the order of the logits)."""

    def __init__(self, path):
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options)
        self.h = None

    def __call__(self, obs, first):
        n = len(obs)
        if self.h is None:
            self.h = np.zeros((1, n, 16), np.float32)
        logits, value, self.h = self.session.run(
            None, {"obs": obs, "first": first.astype(np.float32), "h_in": self.h})
        z = logits.astype(np.float64) - logits.max(axis=1, keepdims=True)
        probs = (np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)).astype(np.float32)
        return np.argmax(logits, axis=1), probs, value.reshape(-1)


def test_the_model_in_python_plays_the_episodes_the_cli_plays(vsn_bin):
    cli = json.loads(run_cli(vsn_bin, "eval", "--policy", GRU, "--mode", "argmax", "--max-steps", "80",
                             "--json", "--per-episode").stdout)
    row = vsn.evaluate(OrtArgmax(GRU), "paper-s3", max_steps=80, name="gru", version="fixture", per_episode=True)
    assert [e["episode_hash"] for e in row["per_episode"]] == [e["episode_hash"] for e in cli["per_episode"]]
    for key in ("success", "spe", "reward", "spl", "dtg"):
        assert row[key] == cli[key], key
    # The same model path evaluated from Python runs the Rust path: the CLI's numbers exactly.
    same = vsn.evaluate(str(GRU), "paper-s3", mode="argmax", max_steps=80, per_episode=True)
    assert same["per_episode"] == cli["per_episode"] and same["agent"] == cli["agent"]


def test_an_onnx_run_recorded_from_python_replays_by_re_executing_the_model(vsn_bin, tmp_path):
    run = tmp_path / "onnx"
    manifest = vsn.record(GRU, run, "paper-s3", mode="sample", episodes=3, max_steps=30, seed=4)
    assert manifest["config"]["agent"] == "policy" and manifest["config"]["policy"]["selection"] == "sample"
    out = run_cli(vsn_bin, "replay", run).stdout
    assert "replayed 3 episodes" in out and "all match" in out and "actions from the record" not in out


def test_contract_and_mode_errors_are_one_line_value_errors():
    cases = [
        (lambda: vsn.evaluate(str(BAD)), "input 'obs' is Float32"),
        (lambda: vsn.evaluate(str(GRU), size=(40, 30)), "does not take 40x30 observations"),
        (lambda: vsn.evaluate(str(GRU), mode="greedy"), "unknown action selection 'greedy'"),
        (lambda: vsn.evaluate(lambda obs: np.zeros(len(obs), int), mode="argmax"), "a Python policy picks its own"),
        (lambda: vsn.evaluate("missing.onnx"), "missing.onnx"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as e:
            call()
        assert "\n" not in str(e.value)


class OrtStackedArgmax:
    """`vsn export onnx`'s model in onnxruntime: the frame stack is its state pair."""

    def __init__(self, path):
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options)
        self.stack = None

    def __call__(self, obs, first):
        if self.stack is None:
            shape = self.session.get_inputs()[2].shape
            self.stack = np.zeros((len(obs), shape[1], shape[2]), np.float32)
        probs, value, self.stack = self.session.run(None, {"obs": obs, "first": first, "stack_in": self.stack})
        return np.argmax(probs, axis=1), probs, value


def test_an_exported_checkpoint_run_in_onnxruntime_plays_the_checkpoints_episodes(vsn_bin, tmp_path):
    model = tmp_path / "actor.onnx"
    golden = REPO / "goldens" / "s3-cpu"
    run_cli(vsn_bin, "export", "onnx", golden, "--out", model)
    cli = json.loads(run_cli(vsn_bin, "eval", "--checkpoint", golden, "--mode", "argmax", "--json",
                             "--per-episode").stdout)
    row = vsn.evaluate(OrtStackedArgmax(model), "paper-s3", name="s3-cpu", version="onnxruntime", per_episode=True)
    assert [e["episode_hash"] for e in row["per_episode"]] == [e["episode_hash"] for e in cli["per_episode"]]
    assert row["success"] == cli["success"] and row["success"]["mean"] > 0.5


class OrtHouseArgmax(OrtStackedArgmax):
    """An exported house checkpoint in onnxruntime: the goal one-hot from ``objectgoal``."""

    def __call__(self, obs, first):
        rgb, goal = obs["rgb"], obs["objectgoal"]
        if self.stack is None:
            shape = self.session.get_inputs()[3].shape
            self.stack = np.zeros((len(rgb), shape[1], shape[2]), np.float32)
        one_hot = np.eye(len(vsn.GOAL_CATEGORIES), dtype=np.float32)[goal]
        probs, value, self.stack = self.session.run(
            None, {"obs": rgb, "goal": one_hot, "first": first, "stack_in": self.stack})
        return np.argmax(probs, axis=1), probs, value


def test_an_exported_house_checkpoint_plays_its_episodes_in_onnxruntime_and_from_python(vsn_bin, tmp_path):
    model = tmp_path / "house.onnx"
    golden = REPO / "goldens" / "house-chair-stable"
    run_cli(vsn_bin, "export", "onnx", golden, "--out", model)
    short = ("--testset", "house-chair", "--mode", "argmax", "--max-steps", "40", "--json", "--per-episode")
    cli = json.loads(run_cli(vsn_bin, "eval", "--checkpoint", golden, *short).stdout)
    row = vsn.evaluate(OrtHouseArgmax(model), "house-chair", size=(64, 64), max_steps=40, name="h", version="ort",
                       per_episode=True)
    assert [e["episode_hash"] for e in row["per_episode"]] == [e["episode_hash"] for e in cli["per_episode"]]
    same = vsn.evaluate(str(model), "house-chair", mode="argmax", size=(64, 64), max_steps=40, per_episode=True)
    assert same["per_episode"] == cli["per_episode"]
    with pytest.raises(ValueError, match="does not take 32x32 observations") as e:
        vsn.evaluate(str(model), "house-chair", size=(32, 32))
    assert "\n" not in str(e.value)
