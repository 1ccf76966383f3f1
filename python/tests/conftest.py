"""Shared helpers: the `vsn` CLI built by `cargo test --release` (VSN_BIN, set by
scripts/test-python.sh) and small runs made with it."""

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def vsn_bin() -> Path:
    path = Path(os.environ.get("VSN_BIN", REPO / "target" / "release" / "vsn"))
    if not path.is_file():
        pytest.fail(f"the vsn CLI is not at {path}: build it (cargo build --release) or set VSN_BIN")
    return path


def run_cli(vsn_bin, *args, input=None, check=True):
    """Runs `vsn ARGS...`; returns the completed process (stdout, stderr as text)."""
    out = subprocess.run([str(vsn_bin), *map(str, args)], input=input, capture_output=True, text=True)
    if check and out.returncode != 0:
        raise AssertionError(f"vsn {' '.join(map(str, args))} exited {out.returncode}: {out.stderr}")
    return out


def rollout(vsn_bin, maze, actions, *extra):
    """`vsn rollout`'s JSON lines for `actions` on test maze `maze`."""
    out = run_cli(vsn_bin, "rollout", "--maze", maze, "--actions", "-", *extra, input=" ".join(map(str, actions)))
    return [json.loads(line) for line in out.stdout.splitlines()]
