"""tutelage: a robot learns what its teacher wants from action instructions and scores.

The learner, the planner, the simulated teachers, the runs and the robot link of the Rust
project tutelage, for Python and numpy. All the work is done by the same Rust code as the
``host-sim`` command line, so the same arguments give the same numbers, bit for bit.

Worlds are :class:`World`; states are ``(row, col)`` tuples counted from 0; actions are
:class:`Action` members or their lower-case names (``"up"``). Errors are exceptions of the
classes below (``WorldError``, ``PlanError``, ``LearnError``, ``TeacherError`` are
``ValueError``\\ s; ``RunError`` and ``LinkError`` are ``RuntimeError``\\ s), never a crash.

``TRUE_WEIGHTS`` is the true reward the simulated teachers and the metrics use (white, blue,
orange, yellow, green; docs/model.md of the repository).
"""

from ._tutelage import (
    Action,
    LearnError,
    Learner,
    LinkError,
    PlanError,
    RunError,
    Solution,
    TRUE_WEIGHTS,
    TeacherError,
    World,
    WorldError,
    epic,
    metrics,
    solve,
)

__all__ = [
    "Action",
    "LearnError",
    "Learner",
    "LinkError",
    "PlanError",
    "RunError",
    "Solution",
    "TRUE_WEIGHTS",
    "TeacherError",
    "World",
    "WorldError",
    "epic",
    "metrics",
    "solve",
]
