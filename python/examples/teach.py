"""A teacher written in Python teaches a learner; the learning curve is printed (and plotted
with matplotlib when it is installed).

The teacher watches where the robot is about to go: when its announced move enters a
prohibited room (blue, orange or yellow), it instructs the move the built-in `action`
teacher would; when the move reaches the goal it praises it; otherwise it says nothing.

    python python/examples/teach.py --episodes 30 --plot curve.png
"""

import argparse
import importlib
from typing import Any, List

import tutelage

ROOMS = (1, 2, 3)  # blue, orange, yellow
GOAL = 4


class RoomGuard:
    """Instructs away from the rooms, praises reaching the goal, is silent otherwise."""

    def __init__(self, world: tutelage.World) -> None:
        self.best = tutelage.teacher("action", world)

    def feedback(self, obs: tutelage.Observation) -> tutelage.Feedback:
        there = obs.world.next(obs.state, obs.announced)
        colour = obs.world.colour(there)
        if colour in ROOMS:
            return self.best.feedback(obs)
        if colour == GOAL:
            return tutelage.Score(1.0)
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description="A Python teacher teaches a learner.")
    parser.add_argument("--world", default="builtin:1")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", help="write the curve to this image (needs matplotlib)")
    args = parser.parse_args()

    world = tutelage.World.load(args.world)
    run = tutelage.train(world, RoomGuard(world), episodes=args.episodes, seed=args.seed)
    success: List[float] = []
    for e in run.episodes:
        success.append(e["goal_success"])
        print(
            f"episode {e['episode']}: goal success {e['goal_success']:.2f}, "
            f"violations {e['violations']:.2f}, {e['instructions']} instructions, "
            f"{e['scores']} scores, EPIC {e['epic']:.3f}"
        )
    if args.plot:
        try:
            matplotlib: Any = importlib.import_module("matplotlib")
            matplotlib.use("Agg")
            plt: Any = importlib.import_module("matplotlib.pyplot")
        except ImportError:
            print("matplotlib is not installed: no plot")
            return
        plt.plot(range(1, len(success) + 1), success)
        plt.xlabel("episode")
        plt.ylabel("goal success")
        plt.title(f"A Python teacher on {args.world}")
        plt.savefig(args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
