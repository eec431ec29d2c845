"""tutelage.gym: the GridWorld environment passes Gymnasium's checker, its rewards are the
weights of the cells entered, and it is registered as tutelage/GridWorld-v0."""

import math
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import tutelage  # noqa: E402
from tutelage.gym import ACTIONS, ENV_ID, TRUE_WEIGHTS, GridWorldEnv  # noqa: E402


def test_the_checker_accepts_it():
    from gymnasium.utils.env_checker import check_env

    for world in ["builtin:1", "builtin:3", "random:6x7:2"]:
        with warnings.catch_warnings():
            # Every warning of the checker is a failure.
            warnings.simplefilter("error")
            # Through make, so that the env has a spec (the checker then tries other render
            # modes too).
            check_env(gymnasium.make(ENV_ID, world=world, render_mode="ansi").unwrapped)
            check_env(gymnasium.make(ENV_ID, world=world).unwrapped)


def test_make_finds_it_after_import_tutelage():
    env = gymnasium.make("tutelage/GridWorld-v0", world="builtin:1", max_steps=7)
    assert isinstance(env.unwrapped, GridWorldEnv)
    obs, info = env.reset(seed=3)
    world = tutelage.World.builtin(1)
    assert env.observation_space == gymnasium.spaces.Discrete(world.rows * world.cols)
    assert env.action_space == gymnasium.spaces.Discrete(5)
    row, col = info["state"]
    assert obs == row * world.cols + col
    assert world.colour((row, col)) == 0
    # Calling register again (the entry point after import) changes nothing.
    tutelage.gym.register()
    assert gymnasium.spec(ENV_ID).entry_point == "tutelage.gym:GridWorldEnv"


def test_the_actions_are_tutelages_in_order():
    assert [a.index for a in ACTIONS] == [0, 1, 2, 3, 4]
    assert [a.name for a in ACTIONS] == ["up", "right", "down", "left", "stay"]


def test_true_weights_are_the_documented_w_star():
    assert [round(w, 4) for w in TRUE_WEIGHTS] == [-0.0049, -0.5110, -0.5086, -0.6423, 0.2599]
    assert math.isclose(sum(w * w for w in TRUE_WEIGHTS), 1.0, rel_tol=1e-12)


@pytest.mark.parametrize("weights", [None, [1.0, -2.0, 3.0, -4.0, 5.0]])
def test_rewards_are_the_weights_of_the_cells_entered(weights):
    world = tutelage.World.builtin(1)
    env = GridWorldEnv(world=world, weights=weights, max_steps=1000)
    want = TRUE_WEIGHTS if weights is None else weights
    rng = np.random.default_rng(5)
    seen = set()
    for episode in range(20):
        obs, info = env.reset(seed=episode)
        state = info["state"]
        terminated = truncated = False
        while not (terminated or truncated):
            a = int(rng.integers(5))
            obs, reward, terminated, truncated, info = env.step(a)
            entered = world.next(state, ACTIONS[a])
            assert info["state"] == entered
            assert obs == entered[0] * world.cols + entered[1]
            colour = world.colour(entered)
            seen.add(colour)
            assert reward == want[colour]
            assert terminated == (colour == 4)
            state = entered
    # Every colour was entered at least once, so every weight was checked.
    assert seen == {0, 1, 2, 3, 4}


def test_episodes_are_truncated_at_max_steps_and_starts_follow_the_seed():
    env = GridWorldEnv(world="builtin:1", max_steps=3)
    starts = [env.reset(seed=s)[1]["state"] for s in range(30)]
    assert starts == [env.reset(seed=s)[1]["state"] for s in range(30)]
    assert len(set(starts)) > 5
    white = set(tutelage.World.builtin(1).cells_of(0))
    assert set(starts) <= white
    # Staying on a white cell: truncated at step 3, never terminated.
    env.reset(options={"start": starts[0]})
    out = [env.step(4)[2:4] for _ in range(3)]
    assert out == [(False, False), (False, False), (False, True)]


def test_render_shows_the_map_and_the_agent():
    world = tutelage.World.builtin(1)
    env = GridWorldEnv(world=world, render_mode="ansi")
    env.reset(options={"start": (2, 3)})
    text = env.render()
    lines = text.splitlines()
    want = str(world).splitlines()
    assert len(lines) == world.rows
    assert lines[2][3] == "@"
    assert lines[2][:3] + lines[2][4:] == want[2][:3] + want[2][4:]
    assert [l for i, l in enumerate(lines) if i != 2] == [l for i, l in enumerate(want) if i != 2]
    assert GridWorldEnv(world=world).render() is None


def test_bad_arguments_are_exceptions():
    with pytest.raises(tutelage.WorldError):
        GridWorldEnv(world="builtin:9")
    with pytest.raises(tutelage.WorldError, match="no white cell"):
        GridWorldEnv(world=tutelage.World.parse("44\n"))
    with pytest.raises(tutelage.PlanError, match="5 weights"):
        GridWorldEnv(weights=[1.0, 2.0])
    with pytest.raises(tutelage.PlanError, match="not finite"):
        GridWorldEnv(weights=[0.0, 0.0, float("nan"), 0.0, 1.0])
    with pytest.raises(ValueError, match="max_steps"):
        GridWorldEnv(max_steps=0)
    with pytest.raises(ValueError, match="render_mode"):
        GridWorldEnv(render_mode="human")
    env = GridWorldEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(5)
    with pytest.raises(tutelage.WorldError, match="off the"):
        env.reset(options={"start": (99, 0)})
