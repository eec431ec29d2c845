"""`tutelage.train` and `tutelage.experiment` against `host-sim train --json` and
`host-sim experiment`: the same arguments give the same bits."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Tuple

import pytest

import tutelage

ROOT = Path(__file__).resolve().parents[2]

# (world, teacher, seed, episodes, keyword arguments of train); the CLI gets the same as flags.
CASES: List[Tuple[str, str, int, int, Dict[str, Any]]] = [
    ("builtin:1", "action", 0, 6, {}),
    ("builtin:1", "path-cost", 3, 6, {}),
    ("builtin:2", "path-cost", 1, 4, {"gamma": 0.5}),
    ("builtin:3", "mix:action=0.3,path-cost=0.7", 7, 5, {"teacher_noise": 0.2}),
    ("random:6x8:3", "mix:action=0.5,ranked-advantage=0.5", 2, 5, {"teacher_noise": 0.1}),
    ("builtin:1", "disagree:orange/blue+yellow:path-cost", 4, 4, {}),
    ("builtin:1", "policy-ranked-advantage", 5, 3, {}),
    ("builtin:2", "policy-advantage", 0, 3, {"compat_state_index": True}),
    ("builtin:1", "evaluate-then-instruct", 9, 4, {}),
    (
        "builtin:1",
        "action",
        11,
        4,
        {"request_feedback": True, "prepopulate": True, "buffer": 50, "batch": 20},
    ),
    (
        "builtin:1",
        "path-cost",
        12,
        4,
        {"trace_lambda": 0.5, "trace_len": 4, "follow_instructions": True, "max_steps": 30},
    ),
]


def cli_train(
    host_sim: str, world: str, spec: str, seed: int, episodes: int, kw: Dict[str, Any]
) -> str:
    args = [
        str(host_sim),
        "train",
        "--json",
        "--world",
        world,
        "--teacher",
        spec,
        "--seed",
        str(seed),
        "--episodes",
        str(episodes),
    ]
    for key, value in kw.items():
        flag = "--" + key.replace("_", "-")
        if value is True:
            args.append(flag)
        else:
            args += [flag, str(value)]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return out.strip()


@pytest.mark.parametrize("world,spec,seed,episodes,kw", CASES)
def test_train_has_the_clis_bits(
    host_sim: str, world: str, spec: str, seed: int, episodes: int, kw: Dict[str, Any]
) -> None:
    want = cli_train(host_sim, world, spec, seed, episodes, kw)
    run = tutelage.train(world, spec, episodes=episodes, seed=seed, **kw)
    assert run.json == want
    parsed = json.loads(want)
    assert run.episodes == parsed["episodes"]
    assert run.prepopulated == parsed["prepopulated"]
    assert run.quit == parsed["quit"]
    assert len(run) == episodes
    assert set(run.episodes[0]) >= {"episode", "steps", "goal_success", "weights", "epic"}


class Forward:
    """A Python teacher that forwards to a built-in one, exposing what it exposes."""

    def __init__(self, inner: tutelage.Teacher) -> None:
        self.inner = inner
        self.needs_policy = inner.needs_policy
        self.teachers = inner.teachers
        self.calls = 0

    @property
    def last_teacher(self) -> int:
        return self.inner.last_teacher

    def feedback(self, obs: tutelage.Observation) -> Any:
        self.calls += 1
        return self.inner.feedback(obs)


@pytest.mark.parametrize("world,spec,seed,episodes,kw", CASES)
def test_a_forwarding_python_teacher_is_the_builtin_one(
    world: str, spec: str, seed: int, episodes: int, kw: Dict[str, Any]
) -> None:
    kw = dict(kw)
    noise = kw.pop("teacher_noise", 0.0)
    compat = kw.pop("compat_state_index", False)
    want = tutelage.train(
        world,
        spec,
        episodes=episodes,
        seed=seed,
        teacher_noise=noise,
        compat_state_index=compat,
        **kw,
    )
    builtin = tutelage.teacher(spec, world, noise=noise, compat_state_index=compat)
    forward = Forward(tutelage.teacher(spec, world, noise=noise, compat_state_index=compat))
    assert tutelage.train(world, forward, episodes=episodes, seed=seed, **kw).json == want.json
    assert forward.calls == sum(e["asked"] for e in want.episodes)
    # The built-in object itself, passed as the teacher.
    assert tutelage.train(world, builtin, episodes=episodes, seed=seed, **kw).json == want.json


def test_what_a_python_teacher_draws_is_the_runs() -> None:
    """A teacher that draws once per step from obs.rng moves the run's stream: the next
    episodes start elsewhere than the plain teacher's."""
    inner = tutelage.teacher("action", "builtin:1")

    class Drawing:
        def feedback(self, obs: tutelage.Observation) -> Any:
            obs.rng.next_u64()
            return inner.feedback(obs)

    plain = tutelage.train("builtin:1", "action", episodes=8, seed=1)
    drawn = tutelage.train("builtin:1", Drawing(), episodes=8, seed=1)
    assert plain.json != drawn.json


def test_a_raising_teacher_is_a_teacher_error_with_its_cause() -> None:
    class Raising:
        def feedback(self, obs: tutelage.Observation) -> Any:
            if obs.step == 2:
                raise ZeroDivisionError("no")
            return None

    with pytest.raises(tutelage.TeacherError) as info:
        tutelage.train("builtin:1", Raising(), episodes=2)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    assert "episode 1, step 3" in str(info.value)
    assert "ZeroDivisionError" in str(info.value)


@pytest.mark.parametrize("garbage", [3, "up", (1, 2), tutelage.Action.UP])
def test_a_teacher_returning_garbage_is_a_teacher_error(garbage: Any) -> None:
    class Garbage:
        def feedback(self, obs: tutelage.Observation) -> Any:
            return garbage

    with pytest.raises(tutelage.TeacherError, match=type(garbage).__name__):
        tutelage.train("builtin:1", Garbage(), episodes=1)


@pytest.mark.parametrize(
    "teacher",
    ["walk", "mix:action=0.5", "human", "web", "disagree:red:action", object(), 17],
)
def test_unknown_teachers_are_teacher_errors(teacher: Any) -> None:
    with pytest.raises(tutelage.TeacherError):
        tutelage.train("builtin:1", teacher, episodes=1)
    if isinstance(teacher, str):
        with pytest.raises(tutelage.TeacherError):
            tutelage.teacher(teacher, "builtin:1")


def test_bad_options_are_exceptions_of_their_class() -> None:
    with pytest.raises(tutelage.OptionsError):
        tutelage.train("builtin:1", "action", episodes=0)
    with pytest.raises(tutelage.OptionsError):
        tutelage.train("builtin:1", "action", max_steps=0)
    with pytest.raises(tutelage.LearnError):
        tutelage.train("builtin:1", "action", buffer=0)
    with pytest.raises(tutelage.LearnError):
        tutelage.train("builtin:1", "action", trace_lambda=2.0, trace_len=3)
    with pytest.raises(tutelage.PlanError):
        tutelage.train("builtin:1", "action", gamma=1.5)
    with pytest.raises(tutelage.TeacherError):
        tutelage.train("builtin:1", "action", teacher_noise=1.5)
    with pytest.raises(tutelage.TeacherError):
        tutelage.train("builtin:1", tutelage.teacher("action", "builtin:1"), teacher_noise=0.1)
    with pytest.raises(tutelage.TeacherError):
        tutelage.train("builtin:2", tutelage.teacher("action", "builtin:1"), episodes=1)
    with pytest.raises(tutelage.WorldError):
        tutelage.train("builtin:9", "action")


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT by os.kill")
def test_ctrl_c_interrupts_a_run_within_a_second() -> None:
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    start = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        tutelage.train("builtin:1", "path-cost", episodes=100_000)
    assert time.monotonic() - start < 0.3 + 1.0


def test_ctrl_c_in_a_python_teacher_is_a_keyboard_interrupt() -> None:
    class Interrupting:
        def feedback(self, obs: tutelage.Observation) -> Any:
            if obs.episode == 1:
                signal.raise_signal(signal.SIGINT)
            return tutelage.Score(0.0)

    with pytest.raises(KeyboardInterrupt):
        tutelage.train("builtin:1", Interrupting(), episodes=100)


def test_to_pandas() -> None:
    pandas = pytest.importorskip("pandas")
    run = tutelage.train("builtin:1", "action", episodes=3)
    frame = run.to_pandas()
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame["episode"]) == [1, 2, 3]
    assert list(frame["goal_success"]) == [e["goal_success"] for e in run.episodes]


def test_experiment_writes_the_clis_files(host_sim: str, tmp_path: Path) -> None:
    cli, py = tmp_path / "cli", tmp_path / "py"
    args = ["--panel", "b", "--seeds", "2", "--episodes", "3", "--quiet"]
    subprocess.run(
        [str(host_sim), "experiment", *args, "--out", str(cli)],
        check=True,
        capture_output=True,
    )
    got = tutelage.experiment(panel="b", seeds=2, episodes=3, out=py)
    assert got.out == str(py)
    for name in ["runs.csv", "summary.json"]:
        assert (py / name).read_text() == (cli / name).read_text(), name
    manifest = [json.loads((d / "manifest.json").read_text()) for d in (cli, py)]
    assert manifest[0]["sweep"] == manifest[1]["sweep"]
    assert got.summary == json.loads((cli / "summary.json").read_text())
    import csv

    with open(cli / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(got.runs) == len(rows) == len(got.curves) * 2 * 3
    for mine, theirs in zip(got.runs, rows):
        assert {k: ("" if v is None else v) for k, v in mine.items()} == {
            k: (type(mine[k])(v) if v != "" else "") for k, v in theirs.items()
        }
    # Without out: the same summary and rows, no files.
    again = tutelage.experiment(panel="b", seeds=2, episodes=3)
    assert again.out is None
    assert again.summary == got.summary and again.runs == got.runs
    assert again.text == got.text


def test_experiment_options() -> None:
    with pytest.raises(tutelage.OptionsError):
        tutelage.experiment(panel="z", seeds=1, episodes=1)
    with pytest.raises(tutelage.OptionsError):
        tutelage.experiment(panel="a", seeds=0, episodes=1)


def test_ctrl_c_interrupts_an_experiment_within_a_second() -> None:
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    start = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        tutelage.experiment(panel="all", seeds=50, episodes=100)
    assert time.monotonic() - start < 0.3 + 1.0


def test_the_example_runs(tmp_path: Path) -> None:
    example = ROOT / "python" / "examples" / "teach.py"
    out = subprocess.run(
        [sys.executable, str(example), "--episodes", "5", "--plot", str(tmp_path / "c.png")],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert "episode 5" in out


def test_mypy_strict_accepts_the_examples() -> None:
    pytest.importorskip("mypy")
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", str(ROOT / "python" / "examples")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def spins_while(work: Any) -> Tuple[int, float]:
    """How often this thread goes round a Python loop while `work()` runs in another thread,
    and how long `work` took: a call that holds the GIL leaves this thread almost no turns."""
    done = threading.Event()

    def run() -> None:
        try:
            work()
        finally:
            done.set()

    thread = threading.Thread(target=run)
    spins = 0
    started = time.monotonic()
    thread.start()
    while not done.is_set():
        spins += 1
    thread.join()
    return spins, time.monotonic() - started


@pytest.mark.parametrize(
    "what",
    ["train", "experiment", "instruct"],
)
def test_long_calls_release_the_gil(what: str) -> None:
    world = tutelage.World.random(16, 16, 1)
    learner = tutelage.Learner(world, gradient_steps=2000)
    learner.instruct((0, 0), "right")
    work = {
        "train": lambda: tutelage.train(world, "action", episodes=3),
        "experiment": lambda: tutelage.experiment(panel="a", seeds=1, episodes=10, threads=1),
        "instruct": lambda: learner.instruct((1, 1), "down"),
    }[what]
    spins, seconds = spins_while(work)
    assert seconds > 0.05, "the work is long enough to measure"
    # The rate of a thread that has the GIL to itself, beside a thread that waits.
    free, free_seconds = spins_while(lambda: time.sleep(seconds))
    # Holding the GIL, the call would leave the spinning thread next to no turns; released,
    # it spins all along, slowed only by the cores it shares (a tenth is a wide margin on a
    # loaded two-core machine).
    assert spins / seconds > 0.1 * free / free_seconds, (spins, seconds, free, free_seconds)


def test_an_interrupted_experiment_goes_on_to_the_same_bytes(tmp_path: Path) -> None:
    """As `host-sim experiment --out`: each run is written as it ends, so Ctrl-C loses only
    the runs under way; the same call again goes on from the others and ends with the files of
    an uninterrupted experiment."""
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    kw: Dict[str, Any] = {"panel": "b", "seeds": 6, "episodes": 30, "threads": 1}
    tutelage.experiment(out=whole, **kw)
    start = time.monotonic()
    tutelage.experiment(out=tmp_path / "timing", **kw)
    took = time.monotonic() - start
    timer = threading.Timer(took / 2, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        tutelage.experiment(out=cut, **kw)
    partial = (cut / "runs.partial.csv").read_text().splitlines()
    assert len(partial) > 1, "some runs were written before the interrupt"
    assert not (cut / "runs.csv").exists()
    tutelage.experiment(out=cut, **kw)
    for name in ["runs.csv", "summary.json", "manifest.json"]:
        assert (cut / name).read_bytes() == (whole / name).read_bytes(), name
    assert not (cut / "runs.partial.csv").exists()


def test_an_out_holding_other_results_is_refused_unless_replaced(tmp_path: Path) -> None:
    tutelage.experiment(panel="b", seeds=2, episodes=3, out=tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(tutelage.OptionsError, match="pass replace=True"):
        tutelage.experiment(panel="a", seeds=2, episodes=3, out=tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before, "nothing changed"
    got = tutelage.experiment(panel="a", seeds=2, episodes=3, out=tmp_path, replace=True)
    assert [c["panel"] for c in got.summary] == ["a"] * len(got.summary)
