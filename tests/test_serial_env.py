"""``KheperaSerial-v0`` against the virtual robot through a real pseudo-terminal."""

import fcntl
import json
import math
import os
import select
import signal
import struct
import subprocess
import sys
import termios
import textwrap
import threading
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest

import psl_gym  # noqa: F401  (registers the ids)
from psl_gym.envs import spaces
from psl_gym.envs.hardware import KheperaDriver, ProtocolError, RobotDisconnected, RobotTimeout
from psl_gym.envs.hardware.serial_env import MAX_AGENT_SHARE, KheperaSerialEnv, StageClock
from psl_gym.envs.hardware.stub_world import StubWorld
from psl_gym.envs.hardware.virtual_robot import VirtualRobot

pytestmark = pytest.mark.timeout(30)

STAGE_S = 0.02  # a fast stage keeps the tests short; the pacing logic is the same
TIMEOUT_S = 0.1
SLACK_S = 2.0  # scheduling slack on a shared 2-core machine: catches a hang, not slowness
PROXIMITY = (100, 200, 300, 400, 500, 600, 700, 800)


@pytest.fixture
def robot():
    with VirtualRobot(StubWorld(proximity=PROXIMITY)) as robot:
        yield robot


@pytest.fixture
def env(robot):
    env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
    yield env
    env.close()


def _stopped(robot):
    return robot.last_speed_command == (0, 0)


def test_spaces_are_the_simulated_envs(env):
    assert env.observation_space == spaces.observation_space()
    assert env.action_space == spaces.action_space()
    sim = gym.make("KheperaLoad-v0")
    assert env.observation_space == sim.observation_space
    assert env.action_space == sim.action_space
    sim.close()


def test_reset_step_close(robot, env):
    observation, info = env.reset(seed=3)
    assert observation.dtype == np.float32 and tuple(observation) == PROXIMITY
    assert env.observation_space.contains(observation)
    assert robot.last_speed_command == (0, 0)
    for action, command in [([1.0, -0.5], (20, -10)), ([-1.0, 0.25], (-20, 5))]:
        observation, reward, terminated, truncated, info = env.step(np.array(action))
        assert (reward, terminated, truncated) == (0.0, False, False)
        assert info["command"] == command == robot.last_speed_command
        assert tuple(observation) == PROXIMITY
    env.close()
    assert robot.requests[-1] == b"D,0,0"
    env.close()  # twice is fine


def test_info_has_the_simulated_envs_keys_from_reset_on(env):
    _, reset_info = env.reset(seed=0)
    *_, step_info = env.step(np.array([0.5, 0.3], dtype=np.float32))
    assert set(reset_info) == set(step_info)
    sim_keys = {"is_success", "phase", "pose", "carrying", "collision", "command", "reward_terms"}
    assert sim_keys <= set(step_info)
    assert {"stage_overrun_s", "serial_s"} <= set(step_info)
    assert np.isnan(step_info["pose"]).all()  # no odometry asked for
    sim = gym.make("KheperaLoad-v0")
    _, sim_info = sim.reset(seed=0)
    sim.close()
    assert set(step_info) - set(sim_info) == {"stage_overrun_s", "serial_s"}
    for key, value in sim_info.items():  # the same types: Minari and vector envs stack them
        assert type(step_info[key]) is type(value), key


def test_registered_with_gym_make(robot):
    spec = gym.spec("KheperaSerial-v0")
    assert spec.nondeterministic and spec.max_episode_steps == 3000
    env = gym.make("KheperaSerial-v0", port=robot.port, stage_duration_s=STAGE_S)
    env.reset(seed=0)
    env.step(np.array([0.5, 0.5], dtype=np.float32))
    env.close()
    assert robot.requests[-1] == b"D,0,0"


def test_bad_arguments_are_clear_errors(robot):
    with pytest.raises(TypeError, match="port="):
        KheperaSerialEnv()
    with pytest.raises(ValueError, match="render_mode"):
        KheperaSerialEnv(port=robot.port, render_mode="human")
    with pytest.raises(ValueError, match="max_speed"):
        KheperaSerialEnv(port=robot.port, max_speed=500)


@pytest.mark.parametrize("value", [math.inf, 1e300, math.nan, 0.0, -1.0])
@pytest.mark.parametrize(
    ("argument", "make"),
    [
        ("timeout_s", lambda port, value: KheperaDriver(port, timeout_s=value)),
        ("timeout_s", lambda port, value: KheperaSerialEnv(port=port, timeout_s=value)),
        ("stage_duration_s", lambda port, v: KheperaSerialEnv(port=port, stage_duration_s=v)),
    ],
    ids=["driver-timeout", "env-timeout", "env-stage"],
)
def test_an_infinite_or_absurd_duration_is_refused_before_the_line_is_used(
    robot, argument, make, value
):
    """An infinite or absurd timeout or stage crashed later with OverflowError (the OS's timers
    take no such time), after the motors had been driven."""
    with pytest.raises(ValueError, match=f"{argument} must be positive and at most"):
        make(robot.port, value)
    assert robot.requests == []  # the port was never written to


def test_the_longest_timeout_and_stage_are_accepted(robot):
    env = KheperaSerialEnv(port=robot.port, timeout_s=60.0, stage_duration_s=10.0)
    assert env.driver.timeout_s == 60.0 and env.clock.stage_s == 10.0
    env.close()


def test_a_reading_outside_the_sensors_range_is_a_protocol_error_and_stops(robot, env):
    """The IR readings are 10-bit: a reply carrying others (line noise in the digits) must not
    pass as an observation outside the observation space."""
    robot.world.proximity = np.array([-5, 99999, 7, 7, 7, 7, 7, 7])
    with pytest.raises(ProtocolError, match="0..1023") as caught:
        env.reset(seed=0)
    assert caught.value.received == b"n,-5,99999,7,7,7,7,7,7\r\n"
    robot.world.proximity = np.array(PROXIMITY)
    env.reset(seed=0)
    env.step(np.array([1.0, 1.0]))
    robot.world.proximity = np.array([*PROXIMITY[:7], 1024])
    with pytest.raises(ProtocolError, match="0..1023"):
        env.step(np.array([1.0, 1.0]))
    assert robot.wait_for(_stopped, timeout_s=5.0)


class FakeClock:
    """Time that passes only when the stage clock sleeps or the test says so: the held times
    measured on it are exact, however slow the machine."""

    def __init__(self) -> None:
        self.now_s = 1000.0

    def now(self) -> float:
        return self.now_s

    def sleep(self, duration_s: float) -> None:
        self.now_s += duration_s


def test_one_slow_step_does_not_cut_the_next_actions_short(robot, env):
    """A 2 s pause (a GC, a slow hand-back) made the next ~6 steps read the sensors at once,
    the action held for 0 ms: the overrun's agent time had poisoned the estimate."""
    clock, stage_s = FakeClock(), 1.0
    env.clock = StageClock(stage_s, now=clock.now, sleep=clock.sleep)
    sent_at = []
    command = env.driver.command

    def timed_command(letter, *args, **kwargs):
        sent_at.append((letter, clock.now()))
        return command(letter, *args, **kwargs)

    env.driver.command = timed_command
    env.reset(seed=0)
    for step in range(16):
        clock.sleep(20 * stage_s if step == 4 else 0.05 * stage_s)  # the agent decides
        env.step(np.array([0.5, 0.5]))
    d_at = [at for letter, at in sent_at if letter == "D"][1:]  # reset's stop is no step's
    n_at = [at for letter, at in sent_at if letter == "N"][1:]
    held_s = [n - d for d, n in zip(d_at, n_at, strict=True)]
    # The read starts early by at most the capped agent share plus its own (bounded) time.
    shortest_s = (1 - MAX_AGENT_SHARE) * stage_s - env.driver.command_budget_s
    assert len(held_s) == 16 and all(shortest_s <= held <= stage_s for held in held_s), held_s


@pytest.mark.parametrize(("action", "says"), [([math.nan, 0.0], "nan"), ([2.0, 0.25], "within")])
def test_a_bad_action_raises_and_stops_the_motors(robot, env, action, says):
    env.reset(seed=0)
    env.step(np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match=says):
        env.step(np.array(action))
    assert robot.last_speed_command == (0, 0)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"start": 1})


def test_the_stage_is_paced_in_real_time(env):
    env.reset(seed=0)
    stage_s = 0.05
    env.clock.stage_s = stage_s
    started = time.monotonic()
    for _ in range(6):
        *_, info = env.step(np.zeros(2))
    assert time.monotonic() - started >= 5 * stage_s  # the first stage starts at once
    assert info["serial_s"] > 0 and info["stage_overrun_s"] >= 0


def test_overruns_are_reported(env):
    env.reset(seed=0)
    env.step(np.zeros(2))
    time.sleep(3 * STAGE_S)  # an agent that thinks too long
    *_, info = env.step(np.zeros(2))
    assert info["stage_overrun_s"] >= 2 * STAGE_S


def test_the_task_predicate_ends_the_episode(robot):
    env = KheperaSerialEnv(
        port=robot.port,
        stage_duration_s=STAGE_S,
        task=lambda observation, info: info["command"] == (0, 0) and observation[7] > 700,
    )
    env.reset(seed=0)
    assert env.step(np.array([0.5, 0.5]))[1:3] == (0.0, False)
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert (reward, terminated, info["is_success"]) == (1.0, True, True)
    env.close()


def test_odometry_follows_the_robot(robot):
    env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, odometry=True)
    _, info = env.reset(seed=0)
    assert tuple(info["pose"]) == (0.0, 0.0, 0.0)
    robot.world.robot_pose = (0.0, 0.0, 0.0)
    for _ in range(5):
        env.step(np.array([1.0, 0.5]))
    *_, info = env.step(np.zeros(2))
    env.close()
    x_mm, y_mm, heading = robot.world.robot_pose
    # The counters are whole pulses (0.08 mm): odometry agrees to well under a millimetre.
    np.testing.assert_allclose(info["pose"][:2], (x_mm, y_mm), atol=0.5)
    assert info["pose"][2] == pytest.approx(heading, abs=0.02)
    assert x_mm > 5 and heading < 0  # it did drive, the left wheel faster: turning right


@pytest.mark.parametrize(
    ("fault", "error"),
    [
        ({"drop_replies": 10}, RobotTimeout),
        ({"reply_delay_s": 5 * TIMEOUT_S}, RobotTimeout),
        ({"garble_replies": 1}, ProtocolError),
        ({"hang_up": True}, RobotDisconnected),
    ],
    ids=["dropped", "delayed", "garbled", "disconnected"],
)
def test_each_fault_raises_its_error_in_time_with_the_motors_stopped(robot, env, fault, error):
    env.reset(seed=0)
    env.step(np.array([1.0, 1.0]))
    robot.inject(**fault)
    started = time.monotonic()
    with pytest.raises(error):
        env.step(np.array([1.0, 1.0]))
    # D's attempts, then the stop's attempts: each at most (1 + retries) * timeout.
    assert time.monotonic() - started <= 2 * env.driver.command_budget_s + STAGE_S + SLACK_S
    if fault.get("hang_up"):
        assert not robot.connected  # the port is gone
    else:
        assert robot.wait_for(_stopped, timeout_s=5.0)
    env.close()


def test_ctrl_c_during_a_step_stops_the_motors(robot, env):
    env.reset(seed=0)
    env.step(np.array([1.0, 1.0]))
    env.clock.stage_s = 2.0  # a long stage: the interrupt lands while the env waits
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            env.step(np.array([1.0, 1.0]))
    finally:
        timer.cancel()
    assert robot.last_speed_command == (0, 0)


# Each child starts with SIGHUP as a shell leaves it (``nohup pytest`` would hand down SIG_IGN);
# set there, not by preexec_fn, which is unsafe in a process with threads (the virtual robot's).
DEFAULT_SIGHUP = "import signal; signal.signal(signal.SIGHUP, signal.SIG_DFL)\n"
NEVER_CLOSES_SCRIPT = DEFAULT_SIGHUP + textwrap.dedent(
    """
    import sys
    import numpy as np
    from psl_gym.envs.hardware.serial_env import KheperaSerialEnv

    env = KheperaSerialEnv(port=sys.argv[1], stage_duration_s=0.02)
    env.reset(seed=0)
    print("driving", flush=True)
    while True:
        env.step(np.array([0.5, 0.5]))  # never closed: the signal must stop it
    """
)


# Ctrl-C, SIGTERM as kill, timeouts and supervisors send, SIGHUP as a lost terminal sends.
SIGNALS = pytest.mark.parametrize(
    "signal_number",
    [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
    ids=["ctrl-c", "sigterm", "sighup"],
)


@SIGNALS
def test_a_signal_to_a_program_that_never_closes_stops_the_motors(robot, signal_number):
    with subprocess.Popen(
        [sys.executable, "-c", NEVER_CLOSES_SCRIPT, robot.port],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    ) as process:
        try:
            assert process.stdout.readline().strip() == "driving"
            assert robot.wait_for(lambda r: r.last_speed_command == (10, 10), timeout_s=5.0)
            process.send_signal(signal_number)
            assert process.wait(timeout=10) != 0
        finally:
            process.kill()
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"D,0,0"], timeout_s=5.0)
    assert _stopped(robot) and robot.world.wheel_speeds == (0, 0)


CONNECTS_SCRIPT = DEFAULT_SIGHUP + textwrap.dedent(
    """
    import sys
    from psl_gym.envs.hardware.serial_env import KheperaSerialEnv

    KheperaSerialEnv(port=sys.argv[1], timeout_s=5.0)  # the robot never answers B
    """
)


@SIGNALS
def test_a_signal_while_connecting_still_tries_to_stop_the_robot(robot, signal_number):
    """The robot may be driving from an earlier session: a signal during the handshake (which
    may last (1 + retries) timeouts) must not end the process without a D,0,0."""
    robot.inject(drop_replies=100)
    with subprocess.Popen(
        [sys.executable, "-c", CONNECTS_SCRIPT, robot.port],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    ) as process:
        try:
            assert robot.wait_for(lambda r: r.requests[-1:] == [b"B"], timeout_s=10.0)
            process.send_signal(signal_number)
            assert process.wait(timeout=10) != 0
        finally:
            process.kill()
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"D,0,0"], timeout_s=5.0)


def test_a_program_that_exits_without_closing_stops_the_motors(robot):
    script = (
        "import sys, numpy as np\n"
        "from psl_gym.envs.hardware.serial_env import KheperaSerialEnv\n"
        "env = KheperaSerialEnv(port=sys.argv[1], stage_duration_s=0.02)\n"
        "env.reset(seed=0)\n"
        "env.step(np.array([0.5, 0.5]))\n"
    )
    subprocess.run([sys.executable, "-c", script, robot.port], check=True, timeout=20)
    # The robot's thread may still be reading the last request when the process has exited.
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"D,0,0"], timeout_s=5.0)
    assert robot.requests[-2:] == [b"N", b"D,0,0"]


def _demonstration(sim, steps=40):
    """A short scripted rollout in simulation: forward until something is close ahead, stop."""
    observation, _ = sim.reset(seed=0)
    observations, actions = [observation], []
    for _ in range(steps):
        ahead = max(observation[2], observation[3])
        action = np.array([0.5, 0.5] if ahead < 300 else [0.0, 0.0], dtype=np.float32)
        observation, *_ = sim.step(action)
        observations.append(observation)
        actions.append(action)
    return np.array(observations), np.array(actions)


@pytest.fixture(scope="module")
def psl_agent():
    """A PSL agent trained on a short demonstration in the simulated KheperaLoad-v0."""
    from psl_gym.agents import PSLAgent

    sim = gym.make("KheperaLoad-v0")
    agent = PSLAgent(
        env_ids=["KheperaLoad-v0"],
        observation_space=sim.observation_space,
        action_space=sim.action_space,
    )
    observations, actions = _demonstration(sim)
    sim.close()
    agent.fit([agent.encoder.episode_events(observations, actions, max_speed=20)])
    return agent


@pytest.fixture
def agent_file(psl_agent, tmp_path):
    """``psl_agent`` saved, for the commands that load it."""
    path = tmp_path / "agent.json"
    psl_agent.save(path)
    return path


@pytest.fixture
def simulated_robot():
    """A virtual robot backed by KheperaLoad-v0's world, as ``psl-gym virtual-robot`` runs."""
    from psl_gym.envs.hardware.virtual_robot import make_world

    world, backing_env = make_world("KheperaLoad-v0", seed=0)
    with VirtualRobot(world) as robot:
        yield robot
    backing_env.close()


def test_a_psl_agent_trained_in_simulation_drives_the_virtual_robot(psl_agent, simulated_robot):
    robot, start_pose = simulated_robot, simulated_robot.world.robot_pose
    env = gym.make("KheperaSerial-v0", port=robot.port, max_episode_steps=15)
    observation, _ = env.reset(seed=0)
    state, commands, done = None, [], False
    while not done:
        action, state = psl_agent.predict(
            observation, state, episode_start=np.array([not commands])
        )
        observation, _, terminated, truncated, info = env.step(action)
        commands.append(info["command"])
        done = terminated or truncated
    env.close()
    assert robot.requests[-1] == b"D,0,0"
    assert len(commands) == 15
    assert commands[0] == (10, 10)  # the demonstrated start: forward at half speed
    assert robot.world.robot_pose[:2] != start_pose[:2]  # the simulated robot moved


def test_psl_gym_evaluate_drives_the_serial_env_unchanged(agent_file, simulated_robot, capsys):
    from psl_gym.cli import main

    kwargs = [f"port={simulated_robot.port}", "max_episode_steps=8", f"stage_duration_s={STAGE_S}"]
    argv = ["evaluate", "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "1"]
    argv += ["--json", "--no-progress", *(f"--env-kwarg={kwarg}" for kwarg in kwargs)]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["env_id"] == "KheperaSerial-v0" and report["per_episode"][0]["steps"] == 8
    assert simulated_robot.requests[-1] == b"D,0,0"


# The command in a session of its own (start_new_session) whose controlling terminal is its
# stdin, in the foreground: as a command a person starts in a terminal.
IN_A_TERMINAL = DEFAULT_SIGHUP + textwrap.dedent(
    """
    import fcntl, runpy, sys, termios
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)
    sys.argv = ["psl-gym", *sys.argv[1:]]
    runpy.run_module("psl_gym", run_name="__main__")
    """
)
# The same under a shell: the hang-up's SIGHUP goes to the session's leader, which passes it on
# to its job 0.2 s later; the job's exit status goes to the file $STATUS_FILE.
UNDER_A_SHELL = DEFAULT_SIGHUP + textwrap.dedent(
    """
    import fcntl, os, signal, subprocess, sys, termios, time
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)
    job = subprocess.Popen([sys.executable, "-m", "psl_gym", *sys.argv[1:]])

    def pass_it_on(signum, frame):
        time.sleep(0.2)
        job.send_signal(signal.SIGHUP)

    signal.signal(signal.SIGHUP, pass_it_on)
    status = job.wait()
    with open(os.environ["STATUS_FILE"], "w") as file:
        file.write(str(status))
    """
)


class Terminal:
    """A command run in a pseudo-terminal of its own (stdin), as a person at a terminal runs it."""

    def __init__(self, argv, env=None, output_to_the_terminal=False, under_a_shell=False):
        self.master, slave = os.openpty()
        # 24 rows of 80 columns: at 0 x 0, a new pty's size, tqdm draws an empty bar
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
        output = slave if output_to_the_terminal else subprocess.PIPE
        self.process = subprocess.Popen(
            [sys.executable, "-c", UNDER_A_SHELL if under_a_shell else IN_A_TERMINAL, *argv],
            stdin=slave,
            stdout=output,
            stderr=output,
            env={**os.environ, **(env or {})},
            start_new_session=True,
        )
        os.close(slave)
        self.err = b""

    def wait_for(self, text, timeout_s=20.0):
        """Read stderr and the terminal (where a prompt goes when stderr is not one) until
        ``text`` has come; False if time ran out."""
        deadline = time.monotonic() + timeout_s
        sources = [self.master, *([self.process.stderr.fileno()] if self.process.stderr else [])]
        while text.encode() not in self.err and time.monotonic() < deadline and sources:
            for source in select.select(sources, [], [], 0.1)[0]:
                try:
                    chunk = os.read(source, 4096)
                except OSError:  # the terminal's other end is closed: the process has ended
                    chunk = b""
                if not chunk:
                    sources.remove(source)
                self.err += chunk
        return text.encode() in self.err

    def close(self):
        self.process.kill()
        self.process.wait()
        for pipe in (self.process.stdout, self.process.stderr):
            if pipe is not None:
                pipe.close()
        if self.master is not None:
            os.close(self.master)

    def hang_up(self):
        """Close the terminal, as a closed window or a dropped ssh session does."""
        os.close(self.master)
        self.master = None


def test_evaluate_on_the_real_robot_waits_for_enter_before_each_episode(
    agent_file, simulated_robot, tmp_path
):
    """Nothing on the robot can put it back at the start: a person does, between episodes,
    with the robot stopped (an episode's end leaves the wheels turning)."""
    robot = simulated_robot
    kwargs = [f"port={robot.port}", "max_episode_steps=3", f"stage_duration_s={STAGE_S}"]
    argv = ["evaluate", "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "2"]
    terminal = Terminal([*argv, "--no-progress", *(f"--env-kwarg={kwarg}" for kwarg in kwargs)])
    try:
        assert terminal.wait_for("episode 1 of 2: place the robot at the start")
        assert b"N" not in robot.requests  # not reset yet: it waits
        os.write(terminal.master, b"\n")
        assert terminal.wait_for("episode 2 of 2: place the robot at the start")
        assert robot.requests.count(b"N") == 4  # the first episode's reset and 3 steps
        assert b"D,10,10" in robot.requests and robot.requests[-1] == b"D,0,0"
        os.write(terminal.master, b"\n")
        out, _ = terminal.process.communicate(timeout=20)
    finally:
        terminal.close()
    assert terminal.process.returncode == 0
    assert robot.requests.count(b"N") == 8 and b"2 episodes\n" in out  # no seed for the robot


def test_ctrl_c_at_the_placement_prompt_stops_a_recording_at_once(agent_file, robot, tmp_path):
    """Recording defers Ctrl-C to a safe point: the prompt must not wait for Enter first."""
    argv = ["record", "KheperaSerial-v0", "--agent", str(agent_file), "--dataset", "robot-v0"]
    argv += ["--episodes", "2", "--no-progress", f"--env-kwarg=port={robot.port}"]
    terminal = Terminal(argv, env={"MINARI_DATASETS_PATH": str(tmp_path)})
    try:
        assert terminal.wait_for("episode 1 of 2: place the robot at the start")
        terminal.process.send_signal(signal.SIGINT)
        assert terminal.process.wait(timeout=10) == 130
    finally:
        terminal.close()
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"D,0,0"], timeout_s=5.0)


def test_an_enter_typed_during_an_episode_does_not_place_the_next(agent_file, robot, tmp_path):
    kwargs = [f"port={robot.port}", "max_episode_steps=100", f"stage_duration_s={STAGE_S}"]
    argv = ["evaluate", "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "2"]
    terminal = Terminal([*argv, "--no-progress", *(f"--env-kwarg={kwarg}" for kwarg in kwargs)])
    try:
        assert terminal.wait_for("episode 1 of 2: place the robot at the start")
        os.write(terminal.master, b"\n")
        assert robot.wait_for(lambda r: r.requests.count(b"N") > 1, timeout_s=20.0)
        os.write(terminal.master, b"\n")  # typed ahead while the first episode runs
        assert terminal.wait_for("episode 2 of 2: place the robot at the start")
        time.sleep(1.0)
        assert robot.requests.count(b"N") == 101  # the reset and 100 steps: still waiting
        os.write(terminal.master, b"\n")
        assert terminal.process.wait(timeout=20) == 0
    finally:
        terminal.close()


def test_ctrl_c_at_the_prompt_after_text_and_ctrl_d_still_stops(agent_file, robot, tmp_path):
    """ "abc" then Ctrl-D hands a read "abc" and no line end: a read that waited for the line
    end would not return, and a deferred Ctrl-C would never be acted on."""
    argv = ["record", "KheperaSerial-v0", "--agent", str(agent_file), "--dataset", "robot-v0"]
    argv += ["--episodes", "1", "--no-progress", f"--env-kwarg=port={robot.port}"]
    terminal = Terminal(argv, env={"MINARI_DATASETS_PATH": str(tmp_path)})
    try:
        assert terminal.wait_for("episode 1 of 1: place the robot at the start")
        os.write(terminal.master, b"abc\x04")
        time.sleep(0.5)
        terminal.process.send_signal(signal.SIGINT)
        assert terminal.process.wait(timeout=10) == 130
    finally:
        terminal.close()


def test_a_terminal_gone_in_the_middle_of_a_recording_exits_129_and_keeps_it(tmp_path):
    """The hang-up's SIGHUP is deferred; then every write to the dead terminal fails (EIO), the
    last message included, which made the exit status 1."""
    argv = ["record", "KheperaLoad-v0", "--episodes", "3000", "--dataset", "long-v0"]
    datasets = {"MINARI_DATASETS_PATH": str(tmp_path)}
    terminal = Terminal(argv, env=datasets, output_to_the_terminal=True)
    try:
        assert terminal.wait_for("episode/s")  # the progress bar, on the terminal
        time.sleep(1.0)  # a few episodes saved
        terminal.hang_up()
        assert terminal.process.wait(timeout=20) == 129
    finally:
        terminal.close()
    from psl_gym.data.datasets import load_dataset

    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path)
    try:
        assert load_dataset("long-v0").total_episodes >= 1
    finally:
        del os.environ["MINARI_DATASETS_PATH"]


def test_a_terminal_gone_at_the_placement_prompt_is_sighups_end(agent_file, robot, tmp_path):
    """Under a shell the prompt's read sees the end of input before the SIGHUP arrives: still
    129, and no traceback from a last message written to the dead terminal (which made it 1)."""
    argv = ["evaluate", "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "1"]
    argv += ["--no-progress", f"--env-kwarg=port={robot.port}"]
    status = tmp_path / "status"
    env = {"STATUS_FILE": str(status)}
    terminal = Terminal(argv, env=env, output_to_the_terminal=True, under_a_shell=True)
    try:
        assert terminal.wait_for("episode 1 of 1: place the robot at the start")
        terminal.hang_up()
        terminal.process.wait(timeout=20)
    finally:
        terminal.close()
    assert status.read_text() == "129"
    assert b"N" not in robot.requests and robot.requests[-1] == b"D,0,0"


def test_the_end_of_input_at_the_placement_prompt_stops_the_command(agent_file, robot, tmp_path):
    """Ctrl-D (or a terminal gone): no one is there to place the robot, so no episode starts."""
    argv = ["evaluate", "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "1"]
    terminal = Terminal([*argv, "--no-progress", f"--env-kwarg=port={robot.port}"])
    try:
        assert terminal.wait_for("episode 1 of 1: place the robot at the start")
        os.write(terminal.master, b"\x04")  # Ctrl-D: the terminal's end of input
        assert terminal.process.wait(timeout=10) == 130
    finally:
        terminal.close()
    assert b"N" not in robot.requests and robot.requests[-1] == b"D,0,0"


@pytest.mark.parametrize("command", ["evaluate", "record"])
def test_sighup_to_a_command_driving_the_robot_stops_it_and_exits_129(
    agent_file, robot, tmp_path, command
):
    """The terminal (or the ssh session) that ran the command is gone; recording defers SIGHUP
    as it does SIGTERM: the step ends, then the command."""
    argv = [command, "KheperaSerial-v0", "--agent", str(agent_file), "--episodes", "1"]
    argv += [*(["--dataset", "robot-v0"] if command == "record" else []), "--no-progress"]
    argv += [f"--env-kwarg=port={robot.port}", f"--env-kwarg=stage_duration_s={STAGE_S}"]
    terminal = Terminal(argv, env={"MINARI_DATASETS_PATH": str(tmp_path)})
    try:
        assert terminal.wait_for("episode 1 of 1: place the robot at the start")
        os.write(terminal.master, b"\n")
        assert robot.wait_for(lambda r: r.requests.count(b"N") > 3, timeout_s=20.0)
        terminal.process.send_signal(signal.SIGHUP)
        assert terminal.process.wait(timeout=10) == 129
        assert terminal.wait_for(f"psl-gym {command}: terminated (SIGHUP)")
    finally:
        terminal.close()
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"D,0,0"], timeout_s=5.0)


def test_teleop_over_the_serial_env_records_a_minari_dataset(robot, tmp_path, monkeypatch):
    pygame = pytest.importorskip("pygame", reason="pygame is not installed")
    from psl_gym.data.datasets import DatasetWriter, load_dataset
    from psl_gym.data.teleop import TeleopSession
    from psl_gym.envs.commands import COMMANDS

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = gym.make(
        "KheperaSerial-v0", port=robot.port, render_mode="rgb_array", stage_duration_s=STAGE_S
    )
    session = TeleopSession(env, DatasetWriter("robot-v0", env), fps=0, max_episodes=1)
    # pygame 2.6 can corrupt a posted event whose Python object is gone: keep them alive.
    keys = [pygame.event.Event(pygame.KEYDOWN, key=key) for key in (pygame.K_UP, pygame.K_RETURN)]
    pygame.event.clear()
    assert session.step() and robot.requests.count(b"N") == 2  # waits for a key, reading
    moved = (900, 800, 700, 600, 500, 400, 300, 200)
    robot.world.proximity[:] = moved  # the person carries the robot to the start
    assert session.step()
    bars = (env.render() != 255).any(axis=2).sum(axis=0).reshape(8, -1).max(axis=1)
    assert list(bars) == sorted(bars, reverse=True)  # the window shows where it is now
    robot.world.proximity[:] = PROXIMITY
    pygame.event.post(keys[0])  # the start is read again here, where the person put the robot
    for _ in range(3):
        assert session.step()
    pygame.event.post(keys[1])
    assert not session.step()  # kept the episode, and that was the last
    env.close()
    pygame.display.quit()
    episode = load_dataset("robot-v0")[0]
    np.testing.assert_allclose(episode.actions, [COMMANDS["forward"]] * 3)
    assert tuple(episode.observations[0]) == PROXIMITY
    assert robot.requests.count(b"N") == 3 + 1 + 3  # the waiting stages, the first key's, 3 steps
    assert robot.requests[-1] == b"D,0,0"


def test_rgb_array_shows_the_readings_as_bars(robot):
    env = KheperaSerialEnv(port=robot.port, render_mode="rgb_array", stage_duration_s=STAGE_S)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    column_heights = (frame != 255).any(axis=2).sum(axis=0)
    bar_heights = column_heights.reshape(8, -1).max(axis=1)
    assert list(bar_heights) == sorted(bar_heights) and bar_heights[0] < bar_heights[-1]
    assert bar_heights[-1] == pytest.approx(frame.shape[0] * PROXIMITY[-1] / 1023, abs=1)


def test_gymnasium_check_env_passes_without_warnings(robot):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("KheperaSerial-v0", port=robot.port, stage_duration_s=STAGE_S)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)  # nondeterministic: no replay check
    env.close()
