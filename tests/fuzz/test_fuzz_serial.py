"""Fuzz the serial path: the virtual robot on a real pseudo-terminal injects faults (late, lost and
garbled replies, a hang-up) at random points of an episode of ``KheperaSerial-v0``.

Every generated case must end in the documented result: each step returns or raises a named
``KheperaError``; the episode never hangs (each call stays within its command budget plus slack);
and whenever the line is still alive at the end, the robot's last speed command is ``D,0,0``.
"""

import time

import numpy as np
import pytest
from fuzzing import LONG, fuzz_settings, outcome
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.envs.hardware import KheperaError, RobotDisconnected
from psl_gym.envs.hardware.serial_env import KheperaSerialEnv
from psl_gym.envs.hardware.stub_world import StubWorld
from psl_gym.envs.hardware.virtual_robot import VirtualRobot

# A hang is caught per step (each within its budget); the whole test only needs a backstop. The
# long run's 600 episodes take about 130 s at 0.2 s each, past the default run's 120.
pytestmark = pytest.mark.timeout(1200 if LONG else 120)

TIMEOUT_S = 0.05
STAGE_S = 0.01
STEPS = 8
SLACK_S = 2.0  # scheduling slack on a shared machine: catches a hang, not slowness

FAULTS = st.one_of(
    st.tuples(st.just("reply_delay_s"), st.sampled_from([0.0, 0.03, 0.07, 0.12])),
    st.tuples(st.just("drop_replies"), st.integers(1, 3)),
    st.tuples(st.just("garble_replies"), st.integers(1, 2)),
    st.tuples(st.just("hang_up"), st.just(True)),
)
# (step at which the fault is injected, the fault)
SCHEDULES = st.lists(st.tuples(st.integers(0, STEPS), FAULTS), max_size=4)
ACTIONS = st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=STEPS, max_size=STEPS)


@fuzz_settings(examples=12)
@given(schedule=SCHEDULES, actions=ACTIONS)
def test_fuzz_serial_faults_end_in_a_named_error_or_a_stopped_robot(schedule, actions):
    with VirtualRobot(StubWorld()) as robot:
        env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
        budget_s = env.driver.command_budget_s * 4 + STAGE_S + SLACK_S  # a step: D, N and a stop
        kinds = []
        dead = False
        try:
            env.reset(seed=0)
            for index, action in enumerate(actions):
                for at, (name, value) in schedule:
                    if at == index:
                        robot.inject(**{name: value})
                        dead = dead or name == "hang_up"
                started = time.monotonic()
                try:
                    env.step(np.array(action, dtype=np.float32))
                    kinds.append("ok")
                except KheperaError as exc:
                    kinds.append(type(exc).__name__)
                    dead = dead or isinstance(exc, RobotDisconnected)
                assert time.monotonic() - started < budget_s
        finally:
            robot.inject(reply_delay_s=0.0, drop_replies=0, garble_replies=0)
            started = time.monotonic()
            env.close()
            assert time.monotonic() - started < budget_s
        if not dead:  # the line is alive: close() stopped the motors
            assert robot.wait_for(lambda r: r.last_speed_command == (0, 0), timeout_s=2.0)
        for kind in kinds:
            outcome("serial-steps", kind)
        outcome("serial-episodes", "hung up" if dead else "stopped (D,0,0)")
