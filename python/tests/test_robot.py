"""tutelage.Robot: a pendant in Python teaching a `host-sim robot` started by the test.

The robot runs the same learner as tutelage.Learner (and a robot taught as `train` teaches
has `train`'s bits: the last test), and Reset seeds its learner stream
exactly as Learner(seed=...) seeds its own (docs/protocol.md, "Seeds"); the world stream
(starts, the teacher's coin) is the pendant's, here Python's own. So a local learner given
the same feedback in the same order must announce the robot's actions, hold the robot's
weights bit for bit after every feedback, and have its metrics and instruction NLL at every
episode's end."""

import _thread
import random
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np
import pytest

import tutelage
from tutelage import Action, LinkArgumentError, LinkError, Robot

KEY = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class Teacher:
    """A scripted teacher: on 40% of the steps it instructs the path-cost best action, on
    40% it scores the announced action (+1 if it is the best one, -2 if not), on the rest it
    says nothing; which, from its own seeded stream."""

    def __init__(self, world: tutelage.World, seed: int) -> None:
        self.world = world
        self.expert = tutelage.teacher("action", world)
        self.rng = random.Random(seed)

    def best(self, s: Tuple[int, int]) -> Action:
        """The built-in `action` teacher's instruction at `s`: a cheapest way to the goal."""
        answer = self.expert.feedback(tutelage.Observation(self.world, s, Action.STAY))
        assert isinstance(answer, tutelage.Instruct)
        return answer.action

    def feedback(self, s: Tuple[int, int], announced: Action) -> Tuple[str, object]:
        u = self.rng.random()
        if u < 0.4:
            return ("instruct", self.best(s))
        if u < 0.8:
            return ("score", 1.0 if announced == self.best(s) else -2.0)
        return ("skip", None)


def bits(a) -> List[int]:
    return np.asarray(a, dtype=np.float32).view(np.uint32).tolist()


def teach_and_compare(
    robot: Robot,
    world: tutelage.World,
    seed: int,
    episodes: int,
    max_steps: int,
    batch: int = 8,
    local_seed: Optional[int] = None,
) -> tutelage.Learner:
    """Resets the robot with `seed`, loads `world`, teaches `episodes` episodes and checks
    every answer against a local learner given the same feedback (seeded with `local_seed`,
    by default `seed`); returns that learner. With a `batch` below the number of instructions
    given, the instruction updates draw their batches from the learner's stream, so that
    the seeds matter."""
    if robot.proposal is not None:
        robot.end_episode()
    robot.reset(seed)
    robot.load_world(world)
    assert robot.world == world
    settings = robot.set_settings(max_steps=max_steps, batch=batch, gradient_steps=30)
    assert settings == robot.settings()
    assert (settings["max_steps"], settings["batch"]) == (max_steps, batch)
    local = tutelage.Learner(
        world,
        gamma=settings["gamma"],
        beta=settings["beta"],
        horizon=settings["horizon"],
        alpha=settings["alpha"],
        gradient_steps=settings["gradient_steps"],
        batch=settings["batch"],
        buffer=settings["buffer_limit"],
        seed=seed if local_seed is None else local_seed,
    )
    assert bits(robot.weights()) == bits(local.weights) == [0] * 5
    teacher = Teacher(world, seed)
    starts = random.Random(seed + 1)
    whites = world.cells_of(0)
    said = {"instruct": 0, "score": 0, "skip": 0}
    for episode in range(1, episodes + 1):
        start = starts.choice(whites)
        local.begin_episode()
        proposal: Optional[tutelage.Proposal] = robot.start_episode(start)
        state, steps = start, 0
        while proposal is not None:
            assert robot.proposal == proposal
            assert proposal.state == state
            announced = proposal.action
            assert announced == local.act(state), (episode, steps)
            kind, value = teacher.feedback(state, announced)
            said[kind] += 1
            if kind == "instruct":
                local.instruct(state, value)
                proposal = robot.instruct(value)
            elif kind == "score":
                local.score(state, announced, value)
                proposal = robot.score(value)
            else:
                proposal = robot.skip()
            assert bits(robot.last_weights) == bits(local.weights), (episode, steps)
            # The robot takes the action it announced.
            state = world.next(state, announced)
            steps += 1
            ended = world.colour(state) == 4 or steps == max_steps
            assert (proposal is None) == ended, (episode, steps)
        assert robot.proposal is None
        end = robot.end_episode()
        assert end.steps == steps
        assert end.reached_goal == (world.colour(state) == 4)
        assert (end.goal_success, end.violations) == tutelage.metrics(world, local.weights)
        assert bits([end.instruction_nll]) == bits([local.instruction_nll])
        hello = robot.hello()
        assert (hello.episodes, hello.buffered) == (episode, local.buffered)
        assert bits([hello.instruction_nll]) == bits([local.instruction_nll])
    assert min(said.values()) > 0, said
    assert local.buffered > batch, "the learner's stream was drawn from"
    return local


def test_a_robot_learns_what_a_local_learner_learns(robot_process):
    robot_proc = robot_process()
    world = tutelage.World.builtin(1)
    with Robot(robot_proc.link, timeout=20) as robot:
        hello = robot.greeting
        assert hello.version == 4
        assert hello.max_cells == 256
        assert hello.session is None
        assert robot.world is None
        local = teach_and_compare(robot, world, seed=7, episodes=4, max_steps=25)
        assert bits(robot.weights()) == bits(local.weights)
        teachers, fit = robot.fit(0)
        assert teachers == 1 and bits(fit) == bits(local.weights)
        assert robot.retransmissions == 0
        # The comparison can fail: a local learner of another seed draws other batches.
        with pytest.raises(AssertionError):
            teach_and_compare(robot, world, seed=7, episodes=4, max_steps=25, local_seed=8)
        local = teach_and_compare(robot, world, seed=7, episodes=4, max_steps=25)
    assert robot.closed
    with pytest.raises(LinkError, match="closed"):
        robot.hello()
    # The robot kept what it learnt for the next pendant.
    with Robot(robot_proc.link, timeout=20, world=world) as again:
        assert again.greeting.episodes == 4
        assert bits(again.weights()) == bits(local.weights)
        again.shutdown()
        assert again.closed
    assert robot_proc.process.wait(timeout=10) == 0


def test_another_world_seed_and_episode_length(robot_process):
    robot_proc = robot_process("--world", "builtin:2", "--seed", "5")
    with Robot(robot_proc.link, timeout=20, world="builtin:2") as robot:
        teach_and_compare(
            robot, tutelage.World.random(6, 7, 3), seed=12, episodes=10, max_steps=40, batch=4
        )


def test_end_episode_plays_the_rest_out_without_feedback(robot_process):
    robot_proc = robot_process()
    world = tutelage.World.builtin(1)
    with Robot(robot_proc.link, timeout=20, world=world) as robot:
        robot.reset(3)
        robot.set_settings(max_steps=10)
        start = world.cells_of(0)[0]
        first = robot.start_episode(start)
        robot.instruct("up")
        w = robot.last_weights
        end = robot.end_episode()
        # Nothing more was learnt.
        assert bits(robot.weights()) == bits(w)
        assert end.steps >= 1 and robot.proposal is None
        with pytest.raises(LinkError, match="no episode to end"):
            robot.end_episode()
        with pytest.raises(LinkError, match="no proposal"):
            robot.skip()
        # Sequence numbers go on across episodes.
        second = robot.start_episode(start)
        assert second.seq > first.seq + end.steps - 1
        with pytest.raises(LinkError, match="an episode is running"):
            robot.start_episode(start)


def test_an_episode_left_running_by_another_pendant_is_played_out(robot_process):
    robot_proc = robot_process()
    world = tutelage.World.builtin(1)
    start = world.cells_of(0)[3]
    with Robot(robot_proc.link, timeout=20, world=world) as first:
        first.reset(1)
        first.start_episode(start)
        first.instruct("down")
    with Robot(robot_proc.link, timeout=20, world=world) as second:
        proposal = second.start_episode(world.cells_of(0)[5])
        assert proposal.state == world.cells_of(0)[5]
        assert second.greeting.episodes == 0
        assert second.hello().episodes == 1


def test_refusals_carry_the_robots_error_code(robot_process):
    robot_proc = robot_process()
    world = tutelage.World.builtin(1)
    with Robot(robot_proc.link, timeout=20, world=world) as robot:
        robot.start_episode(world.cells_of(0)[0])
        with pytest.raises(LinkError) as e:
            robot.score(float("nan"))
        assert (e.value.code, e.value.code_name) == (9, "NonFiniteScore")
        assert "NonFiniteScore" in str(e.value) and "infinite or NaN" in str(e.value)
        with pytest.raises(LinkError) as e:
            robot.reset(0)
        assert (e.value.code, e.value.code_name, e.value.seq) == (12, "EpisodeRunning", 0)
        with pytest.raises(LinkError) as e:
            robot.instruct("up", teacher=3)
        assert e.value.code_name == "BadTeacher"
        robot.end_episode()
        with pytest.raises(LinkError) as e:
            robot.set_settings(batch=0)
        assert (e.value.code, e.value.code_name) == (13, "BadHyper")
        with pytest.raises(LinkError) as e:
            robot.set_settings(buffer_limit=0)
        assert e.value.code_name == "BufferLimit"
        with pytest.raises(LinkError) as e:
            robot.fit(2)
        assert e.value.code_name == "BadTeacher"
        # Refused messages changed nothing.
        assert robot.settings()["batch"] == 100
        # What the pendant checks itself: not LinkErrors with a code.
        with pytest.raises(tutelage.WorldError, match="off the"):
            robot.start_episode((40, 0))
        with pytest.raises(tutelage.WorldError, match="unknown action"):
            robot.start_episode(world.cells_of(0)[0])
            robot.instruct("north")
        with pytest.raises(tutelage.WorldError, match="too large for the wire"):
            robot.load_world(tutelage.World.random(17, 17, 1))
    assert LinkError.code is None


def test_a_robot_that_is_not_there_is_a_link_error_within_the_timeout():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    started = time.monotonic()
    with pytest.raises(LinkError, match="cannot reach the robot: cannot connect to 127.0.0.1") as e:
        Robot(f"tcp:127.0.0.1:{port}", timeout=1.0)
    assert e.value.code is None
    assert 0.9 < time.monotonic() - started < 2.0
    with pytest.raises(LinkError, match="cannot open serial device /nonexistent/tty"):
        Robot("/nonexistent/tty", timeout=1.0)


@pytest.fixture
def silent_server() -> Iterator[int]:
    """A TCP server that accepts connections and never answers: its port."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    accepted = []

    def accept() -> None:
        try:
            while True:
                accepted.append(server.accept()[0])
        except OSError:
            pass

    threading.Thread(target=accept, daemon=True).start()
    yield server.getsockname()[1]
    server.close()
    for c in accepted:
        c.close()


def test_a_robot_that_does_not_answer_is_a_link_error_within_the_timeout(silent_server):
    started = time.monotonic()
    with pytest.raises(LinkError, match=r"no answer from the robot to the handshake .* within 1\.5 s"):
        Robot(f"tcp:127.0.0.1:{silent_server}", timeout=1.5, max_wait=0.2)
    assert 1.4 < time.monotonic() - started < 2.5


def test_ctrl_c_interrupts_a_wait_within_a_second(silent_server):
    timer = threading.Timer(0.5, _thread.interrupt_main)
    started = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        Robot(f"tcp:127.0.0.1:{silent_server}", timeout=30)
    waited = time.monotonic() - started
    assert 0.4 < waited < 1.5, waited


def test_a_wait_releases_the_gil(silent_server):
    done = threading.Event()

    def wait() -> None:
        with pytest.raises(LinkError):
            Robot(f"tcp:127.0.0.1:{silent_server}", timeout=1.0)
        done.set()

    thread = threading.Thread(target=wait)
    thread.start()
    # This thread keeps running while the other waits on the link.
    spins = 0
    started = time.monotonic()
    while not done.is_set() and time.monotonic() - started < 5:
        spins += 1
    thread.join()
    assert done.is_set()
    assert spins > 100_000, spins


def test_bad_arguments_are_link_argument_errors():
    for spec in ["udp:1.2.3.4:5", "stdio", "listen:127.0.0.1:0", ""]:
        with pytest.raises(LinkArgumentError):
            Robot(spec)
    for timeout in [0.0, -1.0, float("nan"), float("inf")]:
        with pytest.raises(LinkArgumentError, match="timeout"):
            Robot("tcp:127.0.0.1:1", timeout=timeout)
    for key in ["abcd", "zz" * 32, b"short"]:
        with pytest.raises(LinkArgumentError, match="not a pairing key"):
            Robot("tcp:127.0.0.1:1", key=key)
    with pytest.raises(LinkArgumentError, match="cannot read the key file"):
        Robot("tcp:127.0.0.1:1", key=Path("/nonexistent/key"))
    with pytest.raises(TypeError):
        Robot("tcp:127.0.0.1:1", key=3)
    assert issubclass(LinkArgumentError, ValueError)
    assert issubclass(LinkError, RuntimeError)


def test_a_robot_whose_world_is_unknown_says_so(robot_process):
    robot_proc = robot_process()
    with Robot(robot_proc.link, timeout=20) as robot:
        with pytest.raises(LinkArgumentError, match="world is not known"):
            robot.start_episode((0, 0))


def test_an_authenticated_robot_with_the_right_and_the_wrong_key(robot_process, tmp_path):
    key_file = tmp_path / "pairing.key"
    key_file.write_text(KEY + "\n")
    flash = tmp_path / "flash"
    robot_proc = robot_process("--flash", str(flash), "--key-file", str(key_file))
    world = tutelage.World.builtin(1)
    # Every form of the key: its file, its hex digits, its bytes. Each handshake opens the
    # next session.
    sessions = 0
    for n, key in enumerate([key_file, KEY, bytes.fromhex(KEY)]):
        with Robot(robot_proc.link, key=key, timeout=20) as robot:
            sessions += 1
            assert robot.greeting.session == sessions
            if n == 0:
                # teach_and_compare greets the robot again after each episode.
                teach_and_compare(robot, world, seed=9, episodes=2, max_steps=20)
                sessions += 2
            assert robot.hello().session == sessions + 1
            sessions += 1
            assert robot.rejected == 0
    # Another key: refused at the handshake, quickly, and nothing changes.
    started = time.monotonic()
    with pytest.raises(LinkError, match="unauthenticated: does it have this pairing key"):
        Robot(robot_proc.link, key="5a" * 32, timeout=20)
    with pytest.raises(LinkError, match="authenticates its frames and this pendant has no pairing key"):
        Robot(robot_proc.link, timeout=20)
    assert time.monotonic() - started < 10
    with Robot(robot_proc.link, key=KEY, timeout=20, world=world) as robot:
        assert robot.greeting.session == sessions + 1
        assert robot.greeting.episodes == 2
    # A keyed pendant and a plain robot.
    plain = robot_process()
    with pytest.raises(LinkError, match="does not authenticate its frames"):
        Robot(plain.link, key=KEY, timeout=20)


def test_the_example_teaches_a_robot(robot_process):
    robot_proc = robot_process()
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "robot.py"), robot_proc.link, "--episodes", "3"],
        check=True,
        stdout=subprocess.PIPE,
        text=True,
        timeout=120,
    ).stdout
    lines = out.splitlines()
    assert lines[0].startswith("robot: protocol 4")
    assert sum(line.startswith("episode ") for line in lines) == 3
    assert lines[-1].startswith("weights ")


def teach_as_train_does(
    robot: Robot, world: tutelage.World, spec: str, noise: float, seed: int, episodes: int,
    max_steps: int,
) -> List[Dict[str, object]]:
    """Plays world and teacher as `tutelage.train` does (docs/model.md, "Episodes and runs"):
    the world-and-teacher stream `Random(seed)` picks each start among the white cells in
    state order, then the teacher draws from it on every step; the robot learns."""
    robot.reset(seed)
    robot.load_world(world)
    robot.set_settings(max_steps=max_steps)
    teacher = tutelage.teacher(spec, world, noise=noise)
    rng = tutelage.Random(seed)
    whites = world.cells_of(0)
    rows: List[Dict[str, object]] = []
    for episode in range(episodes):
        state = whites[rng.below(len(whites))]
        proposal: Optional[tutelage.Proposal] = robot.start_episode(state)
        step = instructions = scores = 0
        while proposal is not None:
            announced = proposal.action
            obs = tutelage.Observation(world, state, announced, episode, step, rng=rng)
            answer = teacher.feedback(obs)
            if isinstance(answer, tutelage.Instruct):
                instructions += 1
                proposal = robot.instruct(answer.action)
            elif isinstance(answer, tutelage.Score):
                scores += answer.value != 0.0
                proposal = robot.score(answer.value)
            else:
                proposal = robot.skip()
            state = world.next(state, announced)
            step += 1
        end = robot.end_episode()
        rows.append(
            {
                "episode": episode + 1,
                "steps": end.steps,
                "reached_goal": end.reached_goal,
                "goal_success": bits([end.goal_success]),
                "violations": bits([end.violations]),
                "instructions": instructions,
                "scores": scores,
                "weights": bits(robot.weights()),
                "nll": bits([end.instruction_nll]),
            }
        )
    return rows


@pytest.mark.parametrize(
    "world, spec, noise, seed",
    [
        ("builtin:1", "path-cost", 0.0, 3),
        ("builtin:2", "mix:action=0.5,path-cost=0.5", 0.2, 8),
        ("builtin:1", "action", 0.0, 1),
    ],
)
def test_a_robot_taught_as_train_teaches_has_trains_bits(
    robot_process, world: str, spec: str, noise: float, seed: int
) -> None:
    robot_proc = robot_process()
    w = tutelage.World.load(world)
    with Robot(robot_proc.link, timeout=20) as robot:
        got = teach_as_train_does(robot, w, spec, noise, seed, episodes=4, max_steps=40)
    run = tutelage.train(w, spec, episodes=4, seed=seed, max_steps=40, teacher_noise=noise)
    want = [
        {
            **{k: e[k] for k in ("episode", "steps", "reached_goal", "instructions", "scores")},
            "goal_success": bits([e["goal_success"]]),
            "violations": bits([e["violations"]]),
            "weights": bits(e["weights"]),
            "nll": bits([e["nll"]]),
        }
        for e in run.episodes
    ]
    assert got == want
    assert sum(int(e["instructions"]) + int(e["scores"]) for e in got) > 0, "it was taught"
