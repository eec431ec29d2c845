"""Solve the paper's world 1 for the true reward (docs/model.md) and print the greedy policy and metrics.

Run: python python/examples/solve.py
"""

from __future__ import annotations

import numpy as np

import tutelage

ARROWS = "^>v<x"  # up right down left stay, tutelage.Action order


def main() -> None:
    world = tutelage.World.builtin(1)
    w_star = tutelage.TRUE_WEIGHTS  # white, blue, orange, yellow, green
    solution = tutelage.solve(world, w_star, gradients=True)
    greedy = np.argmax(solution.pi, axis=-1)
    for row in greedy:
        print("".join(ARROWS[int(a)] for a in row))
    success, violations = tutelage.metrics(world, w_star)
    print(f"goal success {success:.3f}, violations {violations:.3f}")
    assert solution.grad_log_pi is not None
    print("d log pi(up | (0, 0)) / dw =", solution.grad_log_pi[0, 0, tutelage.Action.UP.index])


if __name__ == "__main__":
    main()
