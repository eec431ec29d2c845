#!/usr/bin/env python3
"""World 1's golden values, recomputed from first principles (docs/model.md, "Golden values").

Plain Python 3, standard library only, f64 throughout. It shares no code with the Rust crates:
path costs come from a forward Dijkstra run from every cell (the Rust code searches backwards
from the goal), the soft value iteration is the textbook loop with a max-shifted softmax (the
Rust planner works on edge differences), and the metrics walk the greedy policy cell by cell.

Run it from anywhere: `python3 tests/independent/model_golden.py`. Its output is the text of
tests/independent/model_golden.txt, which the Rust tests read (tests/tests/model_golden.rs
checks that the two are equal). With `--closest-call` it prints instead how close the nearest
greedy decision of w* is (why an f32 solve must give the same map).
"""

import heapq
import math
import sys

WORLD_1 = [
    "0011000224",
    "0011000000",
    "0000000000",
    "0033333300",
    "0000333300",
]
ROWS, COLS = len(WORLD_1), len(WORLD_1[0])
CELLS = ROWS * COLS
COLOUR = [int(WORLD_1[s // COLS][s % COLS]) for s in range(CELLS)]
WHITE, GREEN = 0, 4
PROHIBITED = {1, 2, 3}

# Up, Right, Down, Left, Stay as (row, column) displacements; the arrows of a policy map.
DELTAS = [(-1, 0), (0, 1), (1, 0), (0, -1), (0, 0)]
ARROWS = "^>v<x"
STAY = 4


def step(s, a):
    """The cell reached from s by action a; a move off the grid leaves the agent at s."""
    r, c = divmod(s, COLS)
    dr, dc = DELTAS[a]
    if 0 <= r + dr < ROWS and 0 <= c + dc < COLS:
        return (r + dr) * COLS + (c + dc)
    return s


def true_weights():
    """w* = normalise(g - g[0] - 0.01) to unit L2 norm."""
    g = [0.5631, -0.4677, -0.4628, -0.7351, 1.1025]
    shifted = [x - g[0] - 0.01 for x in g]
    norm = math.sqrt(sum(x * x for x in shifted))
    return [x / norm for x in shifted]


def step_cost(t):
    """What a step that ends on cell t costs: 100 into a prohibited cell, else 1."""
    return 100 if COLOUR[t] in PROHIBITED else 1


def path_cost(start):
    """The cheapest path from start to a goal cell (Dijkstra forward from start)."""
    best = {start: 0}
    heap = [(0, start)]
    while heap:
        d, s = heapq.heappop(heap)
        if COLOUR[s] == GREEN:
            return d
        if d > best[s]:
            continue
        for a in range(5):
            t = step(s, a)
            nd = d + step_cost(t)
            if nd < best.get(t, math.inf):
                best[t] = nd
                heapq.heappush(heap, (nd, t))
    raise ValueError("no goal reachable")


COST = [path_cost(s) for s in range(CELLS)]


def d_of(s):
    """d(a) = cost(next(s, a)) + step_cost(next(s, a)) for the five actions."""
    return [COST[step(s, a)] + step_cost(step(s, a)) for a in range(5)]


def action_teacher(s):
    """argmin_a d(a), ties to the lowest action index."""
    d = d_of(s)
    return min(range(5), key=lambda a: (d[a], a))


def path_cost_feedback(s):
    """The path-cost teacher's scores of the five actions at s."""
    d = d_of(s)
    order = sorted(range(5), key=lambda a: d[a])  # Python's sort is stable
    score = [0] * 5
    for k, a in enumerate(order):
        score[a] = 2 - k
    median = order[2]
    if median == STAY or d[median] > 100 or COST[step(s, median)] > COST[s]:
        score[median] = -2
    return score


def soft_value_iteration(w, gamma, beta, horizon):
    """pi_H(.|s) for every cell: V_0 = R, then H rounds of the max-shifted softmax backup."""
    reward = [w[COLOUR[s]] for s in range(CELLS)]
    v = list(reward)
    pi = None
    for _ in range(horizon):
        new_v, pi = [], []
        for s in range(CELLS):
            q = [v[step(s, a)] for a in range(5)]
            m = max(q)
            e = [math.exp(beta * (x - m)) for x in q]
            z = sum(e)
            p = [x / z for x in e]
            pi.append(p)
            new_v.append(reward[s] + gamma * sum(pa * qa for pa, qa in zip(p, q)))
        v = new_v
    return pi


def greedy(pi):
    """argmax_a pi(a|s), ties to the lowest index, no border filtering."""
    out = []
    for p in pi:
        best = 0
        for a in range(1, 5):
            if p[a] > p[best]:
                best = a
        out.append(best)
    return out


def metrics(policy):
    """(cells that reach a goal within |S| steps, violation count summed over start cells)."""
    reached = 0
    for start in range(CELLS):
        s = start
        for k in range(CELLS + 1):
            if COLOUR[s] == GREEN:
                reached += 1
                break
            if k < CELLS:
                s = step(s, policy[s])
    violations = 0
    for start in range(CELLS):
        seen = set()
        s = start
        while True:
            seen.add(s)
            a = policy[s]
            t = step(s, a)
            if COLOUR[t] in PROHIBITED:
                violations += 1
            if a == STAY and COLOUR[s] == WHITE:
                violations += 1
            if t in seen:
                break
            s = t
    return reached, violations


def closest_call(pi, policy):
    """The smallest gap in pi between a cell's greedy action and its best action to another cell."""
    gaps = []
    for s in range(CELLS):
        to = step(s, policy[s])
        others = [pi[s][a] for a in range(5) if step(s, a) != to]
        if others:
            gaps.append((pi[s][policy[s]] - max(others), divmod(s, COLS)))
    return min(gaps)


def grid_text(values):
    return "\n".join(values[r * COLS:(r + 1) * COLS] for r in range(ROWS))


def main():
    w = true_weights()
    if sys.argv[1:] == ["--closest-call"]:
        pi = soft_value_iteration(w, 0.9, 10.0, 50)
        gap, (r, c) = closest_call(pi, greedy(pi))
        print("greedy(w*): closest call at (%d, %d), %.4f in pi" % (r, c, gap))
        return
    out = [
        "# World 1's golden values, printed by tests/independent/model_golden.py (Python, f64,",
        "# no Rust involved). How each is derived: docs/model.md, section \"Golden values\".",
        "[w*, 4 decimals: white blue orange yellow green]",
        " ".join("%.4f" % x for x in w),
        "[path costs]",
    ]
    for r in range(ROWS):
        out.append(" ".join("%d" % COST[r * COLS + c] for c in range(COLS)))
    out.append("[action teacher]")
    out.append(grid_text("".join(ARROWS[action_teacher(s)] for s in range(CELLS))))
    out.append("[path-cost feedback of row 0, one line per column: Up Right Down Left Stay]")
    for c in range(COLS):
        out.append(" ".join("%d" % x for x in path_cost_feedback(c)))
    cases = [("w*", w), ("w* rounded to 4 decimals", [round(x, 4) for x in w]), ("0", [0.0] * 5)]
    for label, weights in cases:
        policy = greedy(soft_value_iteration(weights, 0.9, 10.0, 50))
        reached, violations = metrics(policy)
        out.append("[greedy(%s), gamma 0.9, beta 10, H 50]" % label)
        out.append(grid_text("".join(ARROWS[a] for a in policy)))
        out.append("goal success %d/%d" % (reached, CELLS))
        out.append("violations %d/%d" % (violations, CELLS))
    print("\n".join(out))


if __name__ == "__main__":
    main()
