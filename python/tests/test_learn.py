"""The learner: its updates, its snapshot record, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

import tutelage

FEEDBACK = [
    ("instruct", (0, 0), "right"),
    ("score", (1, 1), tutelage.Action.UP, 1.5),
    ("instruct", (2, 4), tutelage.Action.DOWN),
    ("score", (3, 0), "left", -2.0),
    ("instruct", (4, 9), "up"),
]


def teach(learner: tutelage.Learner, feedback: list[tuple]) -> None:  # type: ignore[type-arg]
    for kind, *args in feedback:
        getattr(learner, kind)(*args)


def test_same_seed_same_bits_other_seed_other_bits() -> None:
    a, b, c = (tutelage.Learner("builtin:1", seed=s, batch=2) for s in (7, 7, 8))
    for learner in (a, b, c):
        teach(learner, FEEDBACK)
    assert a.weights.tobytes() == b.weights.tobytes()
    # Batches of 2 from 3 buffered instructions: the seed picks them.
    assert a.weights.tobytes() != c.weights.tobytes()
    assert a.buffered == 3 and a.weights.dtype == np.float32


def test_an_instruction_makes_its_action_likelier() -> None:
    learner = tutelage.Learner("builtin:1", alpha=0.01)
    before = learner.policy().pi[0, 0, tutelage.Action.DOWN.index]
    learner.instruct((0, 0), "down")
    after = learner.policy().pi[0, 0, tutelage.Action.DOWN.index]
    assert after > before
    assert learner.instruction_nll > 0


def test_state_restores_to_the_same_bits_and_continues_alike() -> None:
    learner = tutelage.Learner("builtin:2", seed=5, batch=2, buffer=3, gamma=0.8)
    learner.set_teachers(2)
    teach(learner, FEEDBACK[:3])
    learner.instruct((1, 2), "stay", teacher=1)
    record = learner.state()
    assert isinstance(record, bytes)
    back = tutelage.Learner.restore(record)
    assert back.weights.tobytes() == learner.weights.tobytes()
    assert back.buffered == learner.buffered == 3  # the limit dropped the oldest
    assert back.buffer == 3 and back.teachers == 2
    assert [f.tobytes() for f in back.fits()] == [f.tobytes() for f in learner.fits()]
    assert back.world == learner.world
    assert back.state() == record
    # The random stream is restored too: the next batches are the same.
    for one in (learner, back):
        teach(one, FEEDBACK[2:])
    assert back.weights.tobytes() == learner.weights.tobytes()
    assert np.array_equal(back.policy().pi, learner.policy().pi)


def test_damaged_records_are_learn_errors() -> None:
    learner = tutelage.Learner("builtin:1")
    learner.instruct((0, 0), "right")
    record = bytearray(learner.state())
    record[len(record) // 2] ^= 0x40
    for bad in (bytes(record), b"", b"tutelage", bytes(200)):
        with pytest.raises(tutelage.LearnError):
            tutelage.Learner.restore(bad)


def test_weights_can_be_set_and_are_copies() -> None:
    learner = tutelage.Learner("builtin:1")
    learner.weights = [0.0, -1.0, -1.0, -1.0, 1.0]
    w = learner.weights
    w[0] = 42.0
    assert learner.weights[0] == 0.0
    assert np.array_equal(learner.policy().pi, tutelage.solve("builtin:1", learner.weights).pi)
    assert learner.act((0, 0)).name in ("up", "right", "down", "left", "stay")
    with pytest.raises(tutelage.PlanError):
        learner.weights = [float("nan")] * 5


def test_what_the_learner_refuses() -> None:
    learner = tutelage.Learner("builtin:1")
    with pytest.raises(tutelage.WorldError, match="off the"):
        learner.instruct((5, 0), "up")
    with pytest.raises(tutelage.WorldError, match="unknown action"):
        learner.score((0, 0), "north", 1.0)
    with pytest.raises(tutelage.LearnError):
        learner.score((0, 0), "up", float("nan"))
    with pytest.raises(tutelage.LearnError, match="teacher 1"):
        learner.instruct((0, 0), "up", teacher=1)
    with pytest.raises(tutelage.LearnError):
        learner.set_teachers(0)
    with pytest.raises(tutelage.LearnError, match="batch"):
        tutelage.Learner("builtin:1", batch=0)
    with pytest.raises(tutelage.LearnError, match="alpha"):
        tutelage.Learner("builtin:1", alpha=-1.0)
    with pytest.raises(tutelage.LearnError):
        tutelage.Learner("builtin:1", buffer=0)
    with pytest.raises(tutelage.PlanError, match="gamma"):
        tutelage.Learner("builtin:1", gamma=1.5)
    assert learner.buffered == 0
