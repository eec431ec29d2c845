"""The per-call cost of tutelage's Python layer: `solve`, `Learner.score` and
`Learner.instruct` from Python against the same calls in Rust (`host-sim bench --json`), and
the parallelism and speed of `train`.

    python python/bench.py [--host-sim target/release/host-sim] [--threads] [--train]

Prints, per call, the median of 7 batches of the Python call's mean time (after one untimed
batch), the Rust figure for the same work from `host-sim bench` (world 1, gamma 0.9, beta 10,
H 50, the same weights and learner; each update on a fresh copy of it) and their difference.
Two processes' timings differ by more than that difference on a noisy machine, so it also
prints the fixed cost of each call through Python apart from its work (argument conversion,
the result's numpy arrays, releasing and taking back the GIL): the same calls with horizon 1
and one gradient step, where the Rust work is next to nothing.

With `--threads`, also the time of one `train` of 20 episodes against two of them in two
threads (the GIL is released while they run: the ratio is near 1 on two free cores). With
`--train` (needs `--host-sim`), a 100-episode `tutelage.train` against `host-sim train --json`
with the same arguments, interleaved, 5 pairs: the medians and the median of the pairs'
ratios.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

# Run as `python python/bench.py`, this file's folder (python/, which holds the package's
# source but not its compiled extension) comes first on sys.path and would shadow the
# installed package.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import tutelage  # noqa: E402

# `host-sim bench`'s weights: the true reward to 4 decimals.
WEIGHTS = [-0.0049, -0.5110, -0.5086, -0.6423, 0.2599]


def per_call_ns(call: Callable[[], Any], calls: int, batches: int = 7) -> float:
    """The median over `batches` of the mean time of `calls` calls, in nanoseconds, after one
    batch untimed (the first calls of a process are slower: caches, the CPU's clock)."""
    samples = []
    for _ in range(calls):
        call()
    for _ in range(batches):
        start = time.perf_counter_ns()
        for _ in range(calls):
            call()
        samples.append((time.perf_counter_ns() - start) / calls)
    return statistics.median(samples)


def per_fresh_call_ns(record: bytes, call: Callable[[tutelage.Learner], Any], calls: int,
                      batches: int = 7) -> float:
    """As `per_call_ns`, each call on a fresh copy of the learner `record` holds (restored
    before the batch is timed), as `host-sim bench` clones its learner for every call."""
    samples = []
    for learner in [tutelage.Learner.restore(record) for _ in range(calls)]:
        call(learner)  # untimed, as in per_call_ns
    for _ in range(batches):
        copies = [tutelage.Learner.restore(record) for _ in range(calls)]
        start = time.perf_counter_ns()
        for learner in copies:
            call(learner)
        samples.append((time.perf_counter_ns() - start) / calls)
    return statistics.median(samples)


def learner() -> tutelage.Learner:
    """`host-sim bench`'s learner: world 1, the paper's hyper-parameters, seed 0 and 100
    instructions in its buffer."""
    world = tutelage.World.builtin(1)
    learner = tutelage.Learner(world)
    actions = ["up", "right", "down", "left", "stay"]
    n = world.rows * world.cols
    for i in range(100):
        s = (i * 37) % n
        learner.instruct((s // world.cols, s % world.cols), actions[i % 5])
    return learner


def train_seconds(threads: int, episodes: int = 20) -> float:
    """Wall time of `threads` trains of `episodes` episodes, each in its own thread."""
    def work() -> None:
        tutelage.train("builtin:1", "mix:action=0.7,path-cost=0.3", episodes=episodes)

    pool = [threading.Thread(target=work) for _ in range(threads)]
    start = time.perf_counter()
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    return time.perf_counter() - start


#: The run `--train` times (host-sim bench's full run, about 3 s): the CLI's flags
#: (`train_pairs` passes `tutelage.train` the same).
TRAIN_FLAGS = ["--teacher", "mix:action=0.7,path-cost=0.3", "--episodes", "100", "--seed", "1"]


def train_pairs(host_sim: str, pairs: int = 5) -> None:
    """Times `host-sim train` and `tutelage.train` on the same run, alternating, and checks
    that they give the same episodes."""
    cli_s: List[float] = []
    py_s: List[float] = []
    for _ in range(pairs):
        start = time.perf_counter()
        out = subprocess.run(
            [host_sim, "train", *TRAIN_FLAGS, "--json"], check=True, capture_output=True, text=True
        ).stdout
        cli_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        run = tutelage.train("builtin:1", "mix:action=0.7,path-cost=0.3", episodes=100, seed=1)
        py_s.append(time.perf_counter() - start)
        if run.episodes != json.loads(out)["episodes"]:
            raise SystemExit("tutelage.train and host-sim train differ: not the same run")
    ratios = [p / c for p, c in zip(py_s, cli_s)]
    print(
        f"train 100 episodes: host-sim {statistics.median(cli_s):.3f} s, tutelage "
        f"{statistics.median(py_s):.3f} s, median ratio {statistics.median(ratios):.3f} "
        f"({pairs} interleaved pairs; host-sim's time includes its process start)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description="tutelage's Python per-call overhead")
    parser.add_argument("--host-sim", help="the host-sim binary, for the Rust figures")
    parser.add_argument("--threads", action="store_true", help="also time train in 2 threads")
    parser.add_argument(
        "--train", action="store_true", help="also time train against host-sim train"
    )
    args = parser.parse_args()
    if args.train and not args.host_sim:
        parser.error("--train compares with host-sim: give --host-sim PATH")

    rust: Optional[Dict[str, Any]] = None
    if args.host_sim:
        out = subprocess.run(
            [args.host_sim, "bench", "--json"], check=True, capture_output=True, text=True
        ).stdout
        rust = json.loads(out)

    world = tutelage.World.builtin(1)
    solve = per_call_ns(lambda: tutelage.solve(world, WEIGHTS), 500)
    grad = per_call_ns(lambda: tutelage.solve(world, WEIGHTS, gradients=True), 500)
    record = learner().state()
    score = per_fresh_call_ns(record, lambda l: l.score((1, 7), "right", 1.0), 50)
    instruct = per_fresh_call_ns(record, lambda l: l.instruct((1, 7), "right"), 10)
    rows: List[Tuple[str, float, Optional[float]]] = [
        ("solve", solve, None),
        ("solve(gradients=True)", grad, float(rust["solve_grad_ns"]) if rust else None),
        ("Learner.score", score, float(rust["evaluative_update_ns"]) if rust else None),
        ("Learner.instruct", instruct, float(rust["instruction_update_ns"]) if rust else None),
    ]
    print(f"{'call':<24} {'python us':>10} {'rust us':>10} {'overhead us':>12}")
    for name, py_ns, rust_ns in rows:
        r = f"{rust_ns / 1e3:10.2f}" if rust_ns is not None else f"{'-':>10}"
        o = f"{(py_ns - rust_ns) / 1e3:12.2f}" if rust_ns is not None else f"{'-':>12}"
        print(f"{name:<24} {py_ns / 1e3:10.2f} {r} {o}")
    if rust:
        print(f"(rust: host-sim bench, kernel {rust['kernel']})")

    # The fixed cost of a call through Python (arguments, GIL, result arrays), apart from the
    # work: the same calls with a horizon of 1 and one gradient step, where the Rust work is
    # next to nothing. Two processes' timings differ by more than this on a noisy machine.
    tiny = tutelage.Learner(world, horizon=1, gradient_steps=1, batch=1)
    tiny.instruct((0, 0), "right")
    tiny_record = tiny.state()
    fixed = [
        ("solve", per_call_ns(lambda: tutelage.solve(world, WEIGHTS, horizon=1), 2000)),
        (
            "solve(gradients=True)",
            per_call_ns(lambda: tutelage.solve(world, WEIGHTS, horizon=1, gradients=True), 2000),
        ),
        ("Learner.score", per_fresh_call_ns(tiny_record, lambda l: l.score((1, 7), "up", 1.0), 500)),
        ("Learner.instruct", per_fresh_call_ns(tiny_record, lambda l: l.instruct((1, 7), "up"), 500)),
    ]
    print(f"{'fixed cost (H 1)':<24} {'python us':>10}")
    for name, ns in fixed:
        print(f"{name:<24} {ns / 1e3:10.2f}")

    if args.threads:
        one: List[float] = []
        two: List[float] = []
        for _ in range(3):
            one.append(train_seconds(1))
            two.append(train_seconds(2))
        a, b = statistics.median(one), statistics.median(two)
        print(f"train x1: {a:.3f} s, train x2 in 2 threads: {b:.3f} s, ratio {b / a:.2f}")
    if args.train:
        train_pairs(args.host_sim)


if __name__ == "__main__":
    main()
