"""Teach a robot across a link from Python: a teacher that instructs the cheapest way to the
goal on every other step and scores the robot's own choice on the others.

Start a robot, e.g. ``host-sim robot --link listen:127.0.0.1:7878`` (or the QEMU firmware),
then::

    python examples/robot.py tcp:127.0.0.1:7878 --episodes 5

The robot is reset with ``--seed`` and given world 1; each episode starts on a random white
cell. Prints the robot's greeting, each episode's end, and the weights it learnt.
"""

from __future__ import annotations

import argparse
import random
from pathlib import Path
from typing import Optional, Tuple

import tutelage
from tutelage import Action

State = Tuple[int, int]


def best_action(expert: tutelage.Teacher, world: tutelage.World, s: State) -> Action:
    """The move that starts a cheapest path to the goal: what the built-in `action` teacher
    instructs at `s`, whatever was announced."""
    answer = expert.feedback(tutelage.Observation(world, s, Action.STAY))
    assert isinstance(answer, tutelage.Instruct)
    return answer.action


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("link", help="tcp:HOST:PORT or a serial device path")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=50)
    parser.add_argument("--key-file", type=Path, help="the robot's pairing key file")
    args = parser.parse_args()

    world = tutelage.World.builtin(1)
    expert = tutelage.teacher("action", world)
    starts = random.Random(args.seed)
    with tutelage.Robot(args.link, key=args.key_file, timeout=30.0) as robot:
        hello = robot.greeting
        print(
            f"robot: protocol {hello.version}, at most {hello.max_cells} cells, "
            f"{hello.episodes} episodes and {hello.buffered} instructions held"
        )
        robot.reset(args.seed)
        robot.load_world(world)
        robot.set_settings(max_steps=args.max_steps)
        for episode in range(1, args.episodes + 1):
            proposal: Optional[tutelage.Proposal] = robot.start_episode(
                starts.choice(world.cells_of(0))
            )
            step = 0
            while proposal is not None:
                best = best_action(expert, world, proposal.state)
                if step % 2 == 0:
                    proposal = robot.instruct(best)
                else:
                    proposal = robot.score(1.0 if proposal.action == best else -1.0)
                step += 1
            end = robot.end_episode()
            print(
                f"episode {episode}: {end.steps} steps, "
                f"{'reached the goal' if end.reached_goal else 'no goal'}, "
                f"goal success {end.goal_success:.2f}, violations {end.violations:.2f}, "
                f"instruction NLL {end.instruction_nll:.3f}"
            )
        weights = robot.weights()
        print("weights " + " ".join(f"{w:+.4f}" for w in weights.tolist()))


if __name__ == "__main__":
    main()
