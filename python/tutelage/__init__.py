"""tutelage: a robot learns what its teacher wants from action instructions and scores.

The learner, the planner, the simulated teachers, the runs and the robot link of the Rust
project tutelage, for Python and numpy. All the work is done by the same Rust code as the
``host-sim`` command line, so the same arguments give the same numbers, bit for bit.

Worlds are :class:`World`; states are ``(row, col)`` tuples counted from 0; actions are
:class:`Action` members or their lower-case names (``"up"``). Errors are exceptions of the
classes below (``WorldError``, ``PlanError``, ``LearnError``, ``TeacherError``,
``OptionsError`` are ``ValueError``\\ s; ``RunError`` and ``LinkError`` are
``RuntimeError``\\ s), never a crash.

``TRUE_WEIGHTS`` is the true reward the simulated teachers and the metrics use (white, blue,
orange, yellow, green; docs/model.md of the repository).

A robot across a link is taught with :class:`Robot` (its bad arguments are
``LinkArgumentError``\\ s, a ``ValueError``); :mod:`tutelage.gym` is a Gymnasium
environment of the worlds (``tutelage/GridWorld-v0``).
"""

from typing import Union

from ._tutelage import (
    Action,
    Experiment,
    Instruct,
    LearnError,
    Learner,
    LinkError,
    Observation,
    OptionsError,
    PlanError,
    Policy,
    Random,
    Run,
    RunError,
    Score,
    Solution,
    TRUE_WEIGHTS,
    Teacher,
    TeacherError,
    World,
    WorldError,
    epic,
    experiment,
    metrics,
    solve,
    teacher,
    train,
)

from ._tutelage import EpisodeEnd, LinkArgumentError, Proposal, Robot, RobotHello

#: What a teacher's ``feedback(obs)`` returns: an instruction, a score, or nothing.
Feedback = Union[Instruct, Score, None]

__all__ = [
    "Action",
    "Experiment",
    "Feedback",
    "Instruct",
    "LearnError",
    "Learner",
    "LinkError",
    "Observation",
    "OptionsError",
    "PlanError",
    "Policy",
    "Random",
    "Run",
    "RunError",
    "Score",
    "Solution",
    "TRUE_WEIGHTS",
    "Teacher",
    "TeacherError",
    "World",
    "WorldError",
    "epic",
    "experiment",
    "metrics",
    "solve",
    "teacher",
    "train",
    "EpisodeEnd",
    "LinkArgumentError",
    "Proposal",
    "Robot",
    "RobotHello",
]

# The Gymnasium environment `tutelage/GridWorld-v0` (tutelage.gym), registered when Gymnasium
# is installed: Gymnasium 1.x loads no entry points, so `gymnasium.make` finds it only once
# `import tutelage` has registered it.
import importlib.util as _util

if _util.find_spec("gymnasium") is not None:
    try:
        from . import gym as _gym
    except ImportError:  # a Gymnasium that cannot be imported: tutelage works without it
        pass
    else:
        _gym.register()
del _util
