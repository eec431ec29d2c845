"""Fixtures shared by the tests: the host-sim binary the bindings are compared with."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
from typing import Any, Callable

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def host_sim() -> pathlib.Path:
    """The host-sim binary of this checkout, built (dev profile) if it is not yet.

    ``TUTELAGE_HOST_SIM`` names another binary (e.g. a release build).
    """
    given = os.environ.get("TUTELAGE_HOST_SIM")
    if given:
        return pathlib.Path(given)
    subprocess.run(
        ["cargo", "build", "-q", "-p", "host-sim", "--bin", "host-sim"],
        cwd=ROOT,
        check=True,
    )
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "debug" / "host-sim"


@pytest.fixture(scope="session")
def cli_json(host_sim: pathlib.Path) -> Callable[..., Any]:
    """Runs ``host-sim ARGS...`` and returns its standard output parsed as JSON."""

    def run(*args: str) -> Any:
        out = subprocess.run(
            [str(host_sim), *args], check=True, capture_output=True, text=True
        )
        return json.loads(out.stdout)

    return run
