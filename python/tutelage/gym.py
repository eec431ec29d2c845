"""A Gymnasium environment of tutelage's grid worlds: ``tutelage/GridWorld-v0``.

``import tutelage`` registers it when Gymnasium is installed (Gymnasium 1.x loads no plugins
by itself); with Gymnasium 0.29 the entry point ``gymnasium.envs: tutelage =
tutelage.gym:register`` registers it as well. Then::

    import gymnasium, tutelage
    env = gymnasium.make("tutelage/GridWorld-v0", world="builtin:1")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(tutelage.gym.ACTIONS.index(tutelage.Action.UP))

The dynamics are the learner's (docs/model.md): a move to a neighbouring cell, or staying
where the agent is for a move off the grid and for ``STAY``. The reward of a step is the weight
of the colour of the cell it enters, by default the true reward ``w*`` of docs/model.md ("The
true reward"), which the simulated teachers know. This module is pure Python over
:class:`tutelage.World`; it needs ``gymnasium`` (``pip install tutelage[gym]``).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

#: The id the environment is registered under.
ENV_ID = "tutelage/GridWorld-v0"


def register() -> None:
    """Registers :class:`GridWorldEnv` with Gymnasium as ``tutelage/GridWorld-v0`` (once:
    calling it again does nothing). ``import tutelage`` calls it when Gymnasium is installed;
    it is also the package's ``gymnasium.envs`` entry point."""
    from gymnasium.envs.registration import register as gym_register
    from gymnasium.envs.registration import registry

    if ENV_ID in registry:
        return
    # By name: registering needs nothing of this module that is not yet defined.
    gym_register(id=ENV_ID, entry_point="tutelage.gym:GridWorldEnv")


# Gymnasium is imported only below `register`: Gymnasium 0.29 runs the entry point while it
# is itself being imported, and if that import began here (`import tutelage` first), this
# module is half executed when the entry point looks `register` up.
import numpy as np
from gymnasium import spaces
from gymnasium.core import Env

from ._tutelage import Action, PlanError, World, WorldError

__all__ = ["ACTIONS", "ENV_ID", "GridWorldEnv", "TRUE_WEIGHTS", "register"]

#: The five actions in the order of the action space: ``ACTIONS[i].index == i`` (up, right,
#: down, left, stay; the order of :class:`tutelage.Action` and of a policy's last axis).
ACTIONS: Tuple[Action, ...] = (Action.UP, Action.RIGHT, Action.DOWN, Action.LEFT, Action.STAY)


def _true_weights() -> Tuple[float, ...]:
    # docs/model.md, "The true reward": w* = u / |u|, u_k = g_k - g_0 - 0.01, in f64, summed
    # left to right as host-sim does (the same operations give the same bits).
    g = (0.5631, -0.4677, -0.4628, -0.7351, 1.1025)
    u = [x - g[0] - 0.01 for x in g]
    norm = math.sqrt(sum(x * x for x in u))
    return tuple(x / norm for x in u)


#: The true reward ``w*`` (white, blue, orange, yellow, green) of docs/model.md, in float64:
#: about ``(-0.0049, -0.5110, -0.5086, -0.6423, 0.2599)``.
TRUE_WEIGHTS: Tuple[float, ...] = _true_weights()

#: The colour code of the goal (green) cells.
_GREEN = 4
#: The colour code of the white floor cells, where episodes start.
_WHITE = 0


class GridWorldEnv(Env[np.int64, np.int64]):
    """A tutelage grid world as a Gymnasium environment.

    ``GridWorldEnv(world="builtin:1", weights=None, max_steps=100, render_mode=None)``:

    - ``world``: a :class:`tutelage.World` or a spec as :meth:`tutelage.World.load` takes
      (``"builtin:1"``, ``"random:8x8:3"``, a world file's path). A bad spec raises
      :class:`tutelage.WorldError`, as does a world without a white cell to start on.
    - Observation: the agent's cell as ``Discrete(rows * cols)``, row-major: the cell
      ``(row, col)`` is ``row * cols + col`` (an ``np.int64``). ``info["state"]`` gives the
      ``(row, col)`` tuple and ``info["colour"]`` its colour code.
    - Actions: ``Discrete(5)``, action ``i`` being ``ACTIONS[i]`` (up, right, down, left, stay,
      the order of :class:`tutelage.Action`).
    - Reward: ``weights[colour of the cell entered]``, a float; ``weights`` are five finite
      numbers (white, blue, orange, yellow, green), by default :data:`TRUE_WEIGHTS` (``w*``).
      Anything else raises :class:`tutelage.PlanError`.
    - An episode starts on a white cell drawn uniformly from the env's ``np_random`` (seeded by
      ``reset(seed=...)``), or at ``options={"start": (row, col)}``; it is *terminated* when
      the agent enters a green (goal) cell and *truncated* after ``max_steps`` steps (at least
      1, else ``ValueError``).
    - ``render_mode="ansi"``: :meth:`render` returns the map, one line per row of colour digits
      0-4 as in a world file, with ``@`` on the agent's cell.
    """

    metadata: Dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        world: Union[World, str] = "builtin:1",
        weights: Optional[Sequence[float]] = None,
        max_steps: int = 100,
        render_mode: Optional[str] = None,
    ) -> None:
        if isinstance(world, str):
            world = World.load(world)
        elif not isinstance(world, World):
            raise WorldError(
                "a world is a tutelage.World or a spec such as \"builtin:1\", "
                f"not {type(world).__name__}"
            )
        self.world: World = world
        self.weights: Tuple[float, ...] = _weights(TRUE_WEIGHTS if weights is None else weights)
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
            raise ValueError(f"max_steps is a whole number of steps, not {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps is at least 1, not {max_steps}")
        self.max_steps: int = int(max_steps)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: use None or \"ansi\"")
        self.render_mode: Optional[str] = render_mode
        self._starts: List[Tuple[int, int]] = world.cells_of(_WHITE)
        if not self._starts:
            raise WorldError("the world has no white cell to start an episode on")
        self.observation_space = spaces.Discrete(world.rows * world.cols)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._state: Tuple[int, int] = self._starts[0]
        self._steps = 0

    @property
    def state(self) -> Tuple[int, int]:
        """The agent's cell, ``(row, col)``."""
        return self._state

    def _obs(self) -> np.int64:
        row, col = self._state
        return np.int64(row * self.world.cols + col)

    def _info(self) -> Dict[str, Any]:
        return {"state": self._state, "colour": self.world.colour(self._state), "steps": self._steps}

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.int64, Dict[str, Any]]:
        """Starts an episode: on ``options["start"]`` (a ``(row, col)`` tuple on the grid,
        else :class:`tutelage.WorldError`) if given, else on a white cell drawn from
        ``np_random`` (re-seeded with ``seed`` if given). Returns the observation and info."""
        super().reset(seed=seed)
        start = None if options is None else options.get("start")
        if start is not None:
            row, col = start
            self.world.colour((row, col))  # WorldError if off the grid
            self._state = (int(row), int(col))
        else:
            self._state = self._starts[int(self.np_random.integers(len(self._starts)))]
        self._steps = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> Tuple[np.int64, float, bool, bool, Dict[str, Any]]:
        """Takes action ``action`` (an index 0-4 of :data:`ACTIONS`); returns the observation,
        the reward of the cell entered, whether it is a goal (terminated), whether the episode
        reached ``max_steps`` (truncated), and info. An action outside the action space raises
        ``ValueError``."""
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._state = self.world.next(self._state, ACTIONS[int(action)])
        self._steps += 1
        colour = self.world.colour(self._state)
        reward = self.weights[colour]
        terminated = colour == _GREEN
        truncated = not terminated and self._steps >= self.max_steps
        return self._obs(), reward, terminated, truncated, self._info()

    def render(self) -> Optional[str]:
        """With ``render_mode="ansi"``: the map, a line per row of colour digits with ``@`` on
        the agent's cell (and a final newline). Otherwise ``None``."""
        if self.render_mode != "ansi":
            return None
        lines = str(self.world).splitlines()
        row, col = self._state
        lines[row] = lines[row][:col] + "@" + lines[row][col + 1 :]
        return "\n".join(lines) + "\n"


def _weights(values: Sequence[float]) -> Tuple[float, ...]:
    """Five finite floats, or :class:`tutelage.PlanError`."""
    try:
        w = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise PlanError(
            "weights are a sequence of 5 numbers (white, blue, orange, yellow, green)"
        ) from None
    if len(w) != len(ACTIONS):
        raise PlanError(f"expected 5 weights (white, blue, orange, yellow, green), got {len(w)}")
    for i, v in enumerate(w):
        if not math.isfinite(v):
            raise PlanError(f"weight {i} ({v}) is not finite")
    return w
