"""Every script in python/examples/ runs to the end (those that need a robot: test_robot.py),
and so does the README's example."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

#: Examples that need a robot to talk to: test_robot.py runs them against one it starts.
NEEDS_A_ROBOT = {"robot.py"}
EXAMPLES = sorted(
    p
    for p in (pathlib.Path(__file__).resolve().parents[1] / "examples").glob("*.py")
    if p.name not in NEEDS_A_ROBOT
)


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(script: pathlib.Path) -> None:
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip(), "an example prints what it shows"


def test_the_readmes_python_example_runs(tmp_path: pathlib.Path) -> None:
    """The README's "From Python" example, as printed there, runs and prints its result."""
    readme = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("### From Python", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert "tutelage.train(" in code, "the README's example trains a learner"
    assert len(code.strip().splitlines()) <= 25, "the README promises a short example"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("goal success after 30 episodes: "), out.stdout


def test_the_benchmark_runs() -> None:
    """`python python/bench.py` (the command docs/performance.md gives) runs from the
    repository's root, where python/ would shadow the installed package, and prints its
    table."""
    root = pathlib.Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "python/bench.py"], capture_output=True, text=True, timeout=600, cwd=root
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].split() == ["call", "python", "us", "rust", "us", "overhead", "us"]
    assert [line.split()[0] for line in lines[1:5]] == [
        "solve", "solve(gradients=True)", "Learner.score", "Learner.instruct"
    ]
