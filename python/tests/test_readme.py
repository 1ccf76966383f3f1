"""The README's Python agent: the policy it shows is the one docs/python.md shows, it plays the
paper's test set, and it gets the score the README quotes (and more than the random agent)."""

import json

import numpy as np

import vsn

from conftest import REPO, run_cli


def policy_source(path):
    """The example policy's lines in a Markdown file: from the generator to its return."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("rng = np.random.default_rng(0)"))
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("    return "))
    return "\n".join(lines[start : end + 1])


def test_the_readme_and_the_python_docs_show_one_policy():
    assert policy_source(REPO / "README.md") == policy_source(REPO / "docs" / "python.md")


def test_the_readme_policy_scores_what_the_readme_says(vsn_bin):
    scope = {"np": np}
    exec(policy_source(REPO / "README.md"), scope)
    row = vsn.evaluate(scope["policy"], "paper-s3")
    assert row["episodes"] == 100
    assert round(row["success"]["mean"], 2) == 0.36
    assert round(row["spe"]["mean"], 2) == 236.74
    assert round(row["spl"]["mean"], 2) == 0.17
    readme = (REPO / "README.md").read_text()
    assert "success 0.36" in readme and "236.74 steps per episode" in readme and "SPL 0.17" in readme
    random = run_cli(vsn_bin, "eval", "--testset", "paper-s3", "--agent", "random", "--json").stdout
    assert row["success"]["mean"] > json.loads(random)["success"]["mean"]
