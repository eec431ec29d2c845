"""The teacher objects, what they see, and the feedback they return."""

import math
from typing import Any, List

import pytest

import tutelage

SPECS = [
    "action",
    "path-cost",
    "advantage",
    "ranked-advantage",
    "policy-advantage",
    "policy-ranked-advantage",
    "mix:action=0.7,path-cost=0.3",
    "correct-mistakes",
    "instruct-first:2",
    "evaluate-then-instruct",
    "disagree:orange/blue+yellow:path-cost",
]


@pytest.mark.parametrize("spec", SPECS)
def test_every_cli_spec_makes_a_teacher(spec: str) -> None:
    t = tutelage.teacher(spec, "builtin:1")
    assert isinstance(t, tutelage.Teacher)
    assert t.spec == spec
    assert t.world == tutelage.World.builtin(1)
    assert t.needs_policy == spec.startswith("policy-")
    assert t.teachers == (2 if spec.startswith("disagree:") else 1)
    assert t.last_teacher == 0
    assert spec in repr(t)


def test_feedback_types_and_policy() -> None:
    world = tutelage.World.builtin(1)
    obs = tutelage.Observation(world, (0, 1), "down", episode=0, step=0)
    assert obs.state == (0, 1) and obs.announced == tutelage.Action.DOWN
    assert obs.policy is None and isinstance(obs.rng, tutelage.Random)
    answer = tutelage.teacher("action", world).feedback(obs)
    assert isinstance(answer, tutelage.Instruct)
    assert isinstance(answer.action, tutelage.Action)
    score = tutelage.teacher("path-cost", world).feedback(obs)
    assert isinstance(score, tutelage.Score) and score.value in (-2, -1, 0, 1, 2)
    # A policy-dependent teacher needs obs.policy.
    with pytest.raises(tutelage.TeacherError, match="needs_policy"):
        tutelage.teacher("policy-advantage", world).feedback(obs)
    # Another world's observation.
    other = tutelage.Observation("builtin:2", (0, 0), "up")
    with pytest.raises(tutelage.TeacherError, match="another world"):
        tutelage.teacher("action", world).feedback(other)
    with pytest.raises(tutelage.WorldError):
        tutelage.Observation(world, (9, 9), "up")


def test_policy_reaches_a_policy_teacher_in_a_run() -> None:
    seen: List[Any] = []

    class Peek:
        needs_policy = True

        def feedback(self, obs: tutelage.Observation) -> Any:
            assert obs.policy is not None
            pi = obs.policy.pi
            assert pi.shape == (obs.world.rows, obs.world.cols, 5)
            seen.append(float(pi.sum()))
            return None

    tutelage.train("builtin:1", Peek(), episodes=1, max_steps=3)
    assert len(seen) == 3
    assert all(abs(s - 50.0) < 1e-3 for s in seen)


def test_noise_and_mixtures_draw_from_obs_rng_and_plain_teachers_do_not() -> None:
    world = tutelage.World.builtin(1)
    rng = tutelage.Random(5)
    before = rng.copy()
    obs = tutelage.Observation(world, (0, 1), "down", rng=rng)
    tutelage.teacher("path-cost", world).feedback(obs)
    assert rng == before
    tutelage.teacher("path-cost", world, noise=0.5).feedback(obs)
    assert rng != before
    # Exactly the draws the docs list: a noise coin's next_u64 (and below(5) if noisy).
    mixed = tutelage.Random(5)
    obs = tutelage.Observation(world, (0, 1), "down", rng=mixed)
    tutelage.teacher("mix:action=0.5,path-cost=0.5", world).feedback(obs)
    one = tutelage.Random(5)
    one.next_u64()
    assert mixed == one


def test_random_draws() -> None:
    a, b = tutelage.Random(3), tutelage.Random(3)
    assert a == b and a != tutelage.Random(3, "learner")
    assert a.next_u64() == b.next_u64()
    u = a.unit()
    assert 0.0 <= u < 1.0
    assert u == (b.next_u64() >> 11) * 2.0**-53
    assert 0 <= a.below(5) < 5
    assert 0 <= a.next_u32() < 2**32
    with pytest.raises(tutelage.TeacherError):
        tutelage.Random(0, "moon")


def test_feedback_values() -> None:
    assert tutelage.Instruct("up") == tutelage.Instruct(tutelage.Action.UP)
    assert tutelage.Instruct("up") != tutelage.Instruct("down")
    assert repr(tutelage.Instruct("left")) == "Instruct(Action.LEFT)"
    assert tutelage.Score(1.5) == tutelage.Score(1.5)
    assert tutelage.Score(1.5).value == 1.5
    assert repr(tutelage.Score(-2.0)) == "Score(-2)"
    assert len({tutelage.Score(1.0), tutelage.Score(1.0), tutelage.Instruct("up")}) == 2
    for bad in [math.nan, math.inf, 1e300]:
        with pytest.raises(tutelage.TeacherError):
            tutelage.Score(bad)
    with pytest.raises(tutelage.WorldError):
        tutelage.Instruct("north")


def test_disagreeing_teachers_take_turns() -> None:
    world = tutelage.World.builtin(1)
    t = tutelage.teacher("disagree:orange/blue+yellow:path-cost", world)
    turns = []
    for step in range(4):
        t.feedback(tutelage.Observation(world, (0, 0), "right", step=step))
        turns.append(t.last_teacher)
    assert turns == [0, 1, 0, 1]


def test_a_python_teacher_with_several_teachers() -> None:
    """A Python teacher that says it is two, and which of them spoke, gets per-teacher fits."""

    class Two:
        teachers = 2

        def __init__(self) -> None:
            self.last_teacher = 0
            self.inner = tutelage.teacher("action", "builtin:1")

        def feedback(self, obs: tutelage.Observation) -> Any:
            self.last_teacher = obs.step % 2
            return self.inner.feedback(obs)

    run = tutelage.train("builtin:1", Two(), episodes=2)
    assert len(run.episodes[0]["fits"]) == 2
    assert "fits_apart" in run.episodes[0]

    class Liar(Two):
        def feedback(self, obs: tutelage.Observation) -> Any:
            self.last_teacher = 5
            return None

    with pytest.raises(tutelage.TeacherError, match="last_teacher"):
        tutelage.train("builtin:1", Liar(), episodes=1)


def test_bad_teacher_specs() -> None:
    with pytest.raises(tutelage.TeacherError, match="unknown teacher strategy"):
        tutelage.teacher("walk", "builtin:1")
    with pytest.raises(tutelage.TeacherError, match="person"):
        tutelage.teacher("human", "builtin:1")
    with pytest.raises(tutelage.TeacherError, match="noise"):
        tutelage.teacher("action", "builtin:1", noise=-0.1)
    with pytest.raises(tutelage.WorldError):
        tutelage.teacher("action", "builtin:7")
