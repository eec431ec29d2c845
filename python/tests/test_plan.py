"""solve, metrics and epic give the CLI's numbers bit for bit; bad input is an exception."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import pytest

import tutelage

W_STAR = list(tutelage.TRUE_WEIGHTS)

CASES = [
    ("builtin:1", [0.0, -1.0, -1.0, -1.0, 1.0], 0.9, 10.0, 50),
    ("builtin:2", [0.3, -0.2, 0.7, -1.5, 2.0], 0.5, 3.0, 20),
    ("builtin:3", [-0.25, 0.5, -0.125, 1.0, 0.75], 0.99, 25.0, 80),
    ("random:9x7:4", [0.1, -0.4, -0.9, 0.2, 1.1], 0.8, 10.0, 50),
]


def weights_arg(w: list[float]) -> str:
    return ",".join(repr(x) for x in w)


@pytest.mark.parametrize("world, w, gamma, beta, horizon", CASES)
def test_solve_is_the_clis_solve(
    cli_json: Callable[..., Any], world: str, w: list[float], gamma: float, beta: float, horizon: int
) -> None:
    cli = cli_json(
        "solve", "--world", world, "--weights", weights_arg(w), "--gamma", repr(gamma),
        "--beta", repr(beta), "--horizon", str(horizon), "--json",
    )
    s = tutelage.solve(world, w, gamma=gamma, beta=beta, horizon=horizon, gradients=True)
    rows, cols = cli["rows"], cli["cols"]
    assert s.pi.shape == (rows, cols, 5) and s.pi.dtype == np.float32
    assert s.grad_log_pi is not None and s.grad_log_pi.shape == (rows, cols, 5, 5)
    # float32 bit patterns, not approximate equality.
    for name, got in (("pi", s.pi), ("q", s.q), ("v", s.v), ("grad_log_pi", s.grad_log_pi)):
        want = np.array(cli[name], dtype=np.float32).reshape(got.shape)
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), name
    plain = tutelage.solve(tutelage.World.load(world), w, gamma=gamma, beta=beta, horizon=horizon)
    assert plain.grad_log_pi is None
    assert np.array_equal(plain.pi, s.pi) and np.array_equal(plain.q, s.q)


@pytest.mark.parametrize("world, w, gamma, beta, horizon", CASES)
def test_metrics_are_the_clis_metrics(
    cli_json: Callable[..., Any], world: str, w: list[float], gamma: float, beta: float, horizon: int
) -> None:
    cli = cli_json(
        "metrics", "--world", world, "--weights", weights_arg(w), "--gamma", repr(gamma),
        "--beta", repr(beta), "--horizon", str(horizon), "--json",
    )
    got = tutelage.metrics(world, np.array(w), gamma=gamma, beta=beta, horizon=horizon)
    assert got == (np.float32(cli["goal_success"]), np.float32(cli["violations"]))


def test_epic_is_the_distance_train_reports(cli_json: Callable[..., Any]) -> None:
    run = cli_json("train", "--teacher", "path-cost", "--episodes", "5", "--seed", "3", "--json")
    world = tutelage.World.builtin(1)
    for episode in run["episodes"]:
        # The same f64, from the same float32 weights.
        assert tutelage.epic(world, episode["weights"], W_STAR) == episode["epic"]
    assert tutelage.epic(world, W_STAR, W_STAR) == pytest.approx(0.0, abs=1e-12)
    assert tutelage.epic(world, W_STAR, [-x for x in W_STAR]) == pytest.approx(1.0)


def test_bad_weights_and_settings_are_plan_errors() -> None:
    world = tutelage.World.builtin(1)
    for bad in ([0.0, 1.0], [float("nan")] * 5, [0.0, 0.0, 0.0, float("inf"), 0.0], "abcde",
                [1e39, 0, 0, 0, 0]):
        with pytest.raises(tutelage.PlanError):
            tutelage.solve(world, bad)
    with pytest.raises(tutelage.PlanError, match="gamma"):
        tutelage.solve(world, W_STAR, gamma=1.5)
    with pytest.raises(tutelage.PlanError, match="beta"):
        tutelage.metrics(world, W_STAR, beta=0.0)
    with pytest.raises(OverflowError):
        tutelage.solve(world, W_STAR, horizon=-1)
    with pytest.raises(tutelage.PlanError):
        tutelage.solve(world, W_STAR, horizon=0)
    with pytest.raises(tutelage.WorldError):
        tutelage.solve("builtin:7", W_STAR)
    assert issubclass(tutelage.PlanError, ValueError)
