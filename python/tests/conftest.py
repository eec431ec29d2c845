"""Fixtures shared by the Python tests: the host-sim binary, and host-sim robots."""

import json
import os
import signal
import subprocess
import threading
from pathlib import Path
from typing import Any, Callable, Iterator, List

import pytest

#: The repository's root (python/tests/ is two levels below it).
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def ctrl_c_raises() -> Iterator[None]:
    """Ctrl-C (SIGINT) raises KeyboardInterrupt in every test, as in an interactive Python. A
    shell without job control starts background jobs (`./run-tests &`) with SIGINT ignored,
    and Python then installs no handler of its own: the Ctrl-C tests would run on instead."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.fixture(scope="session")
def host_sim() -> str:
    """The path of the host-sim binary, built once per test session (`cargo build -p
    host-sim`, the dev profile); `TUTELAGE_HOST_SIM` names a binary built already (./run-tests
    gives the one the workspace's tests built)."""
    given = os.environ.get("TUTELAGE_HOST_SIM")
    if given:
        return given
    out = subprocess.run(
        ["cargo", "build", "-p", "host-sim", "--bin", "host-sim", "--message-format=json"],
        cwd=ROOT,
        check=True,
        stdout=subprocess.PIPE,
    ).stdout
    for line in out.decode().splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable"):
            if msg["target"]["name"] == "host-sim":
                return str(msg["executable"])
    raise RuntimeError("cargo built no host-sim executable")


@pytest.fixture(scope="session")
def cli_json(host_sim: str) -> Callable[..., Any]:
    """Runs `host-sim ARGS...` and returns its standard output parsed as JSON."""

    def run(*args: str) -> Any:
        out = subprocess.run([host_sim, *args], check=True, capture_output=True, text=True)
        return json.loads(out.stdout)

    return run


class RobotProcess:
    """A `host-sim robot --link listen:127.0.0.1:0` process: its port, and what it said on
    standard error before it listened."""

    def __init__(self, binary: str, extra: List[str]) -> None:
        self.process = subprocess.Popen(
            [binary, "robot", "--link", "listen:127.0.0.1:0", *extra],
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.process.stderr is not None
        self.said: List[str] = []
        for line in self.process.stderr:
            line = line.rstrip("\n")
            if line.startswith("listening on "):
                self.port = int(line.rsplit(":", 1)[1])
                break
            self.said.append(line)
        else:
            raise RuntimeError(f"the robot did not listen: {self.said}")
        # Keep reading its standard error, so that it never blocks on it.
        self.later: List[str] = []
        stderr = self.process.stderr
        self._drain = threading.Thread(target=lambda: self.later.extend(stderr), daemon=True)
        self._drain.start()

    @property
    def link(self) -> str:
        """The link to give tutelage.Robot."""
        return f"tcp:127.0.0.1:{self.port}"

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()


@pytest.fixture
def robot_process(host_sim: str) -> Iterator:
    """A function that starts a `host-sim robot` listening on a free loopback port, with
    extra arguments; every robot it started is killed after the test."""
    started: List[RobotProcess] = []

    def start(*extra: str) -> RobotProcess:
        robot = RobotProcess(host_sim, list(extra))
        started.append(robot)
        return robot

    yield start
    for robot in started:
        robot.stop()

