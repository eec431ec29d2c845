"""Worlds: every way to build one gives the CLI's world, and bad input is a WorldError."""

from __future__ import annotations

import pathlib
import subprocess

import numpy as np
import pytest

import tutelage


def test_builtin_worlds_are_the_cli_world_files(host_sim: str) -> None:
    for k in (1, 2, 3):
        cli = subprocess.run(
            [str(host_sim), "world", f"builtin:{k}"], check=True, capture_output=True, text=True
        ).stdout
        world = tutelage.World.builtin(k)
        assert str(world) == cli
        assert tutelage.World.parse(cli) == world
        assert tutelage.World.load(f"builtin:{k}") == world


def test_random_worlds_are_the_cli_ones(host_sim: str) -> None:
    for rows, cols, seed in ((8, 8, 1), (16, 12, 7)):
        cli = subprocess.run(
            [str(host_sim), "world", f"random:{rows}x{cols}:{seed}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        world = tutelage.World.random(rows, cols, seed)
        assert str(world) == cli
        assert (world.rows, world.cols) == (rows, cols)


def test_arrays_round_trip_and_cells_match_the_text() -> None:
    world = tutelage.World.builtin(1)
    colours = world.colours
    assert colours.shape == (world.rows, world.cols)
    assert colours.dtype == np.int64
    lines = str(world).splitlines()
    for r, line in enumerate(lines):
        assert [int(ch) for ch in line] == list(colours[r])
    assert tutelage.World.from_array(colours) == world
    assert tutelage.World.from_array(colours.astype(np.uint8)) == world
    goal = world.goal
    assert colours[goal] == 4
    assert world.colour(goal) == 4
    assert world.goals[0] == goal


def test_moves_follow_the_grid() -> None:
    world = tutelage.World.builtin(1)
    assert world.next((0, 0), tutelage.Action.UP) == (0, 0)
    assert world.next((0, 0), "right") == (0, 1)
    assert world.next((0, 0), tutelage.Action.DOWN) == (1, 0)
    assert world.next((2, 3), "stay") == (2, 3)
    whites = world.cells_of(0)
    assert all(world.colour(c) == 0 for c in whites)
    assert len(whites) == int((world.colours == 0).sum())


@pytest.mark.parametrize(
    "text, where",
    [("0011\n0092\n", "line 2"), ("", "no rows"), ("0000\n0000\n", "goal")],
)
def test_bad_world_text_is_a_world_error(text: str, where: str) -> None:
    with pytest.raises(tutelage.WorldError, match=where):
        tutelage.World.parse(text)


@pytest.mark.parametrize(
    "array, message",
    [
        (np.zeros((2, 2, 2), dtype=np.int64), "2 dimensions"),
        (np.zeros((2, 2)), "integer"),
        (np.array([[0, 5]]), "colour code 5"),
        (np.array([[0, -1, 4]]), "colour code -1"),
        (np.zeros((2, 2), dtype=np.int64), "goal"),
    ],
)
def test_bad_arrays_are_world_errors(array: np.ndarray, message: str) -> None:
    with pytest.raises(tutelage.WorldError, match=message):
        tutelage.World.from_array(array)


def test_bad_specs_and_states_are_world_errors() -> None:
    with pytest.raises(tutelage.WorldError, match="builtin"):
        tutelage.World.builtin(9)
    with pytest.raises(tutelage.WorldError):
        tutelage.World.load("random:1x9:1")
    with pytest.raises(tutelage.WorldError, match="cannot read"):
        tutelage.World.load("/no/such/world.txt")
    world = tutelage.World.builtin(1)
    with pytest.raises(tutelage.WorldError, match="off the 5x10 grid"):
        world.colour((5, 0))
    with pytest.raises(tutelage.WorldError, match="off the"):
        world.next((0, -1), "up")
    with pytest.raises(tutelage.WorldError, match="unknown action"):
        world.next((0, 0), "jump")
    with pytest.raises(tutelage.WorldError, match="tutelage.Action"):
        world.next((0, 0), 3)
    assert issubclass(tutelage.WorldError, ValueError)
