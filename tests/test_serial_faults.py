"""Faults of the serial line that the driver and ``KheperaSerial-v0`` must survive: late replies,
SIGTERM, firmware checks, copies, dead lines. Against the virtual robot, or a scripted fake robot,
through a real pseudo-terminal."""

import copy
import os
import pickle
import re
import select
import signal
import threading
import time
import tty

import gymnasium as gym
import numpy as np
import pytest
import serial

import psl_gym  # noqa: F401  (registers the ids)
from psl_gym.data.episodes import DeferredInterrupts
from psl_gym.envs.hardware import (
    KheperaDriver,
    ProtocolError,
    RobotDisconnected,
    RobotTimeout,
    UnsupportedFirmware,
    driver,
)
from psl_gym.envs.hardware.protocol import parse_reply, version_tuple
from psl_gym.envs.hardware.serial_env import KheperaSerialEnv
from psl_gym.envs.hardware.stub_world import StubWorld
from psl_gym.envs.hardware.virtual_robot import VirtualRobot
from psl_gym.envs.registration import make_env
from psl_gym.errors import InputError, Terminated

pytestmark = pytest.mark.timeout(30)

TIMEOUT_S = 0.1
STAGE_S = 0.02
SLACK_S = 2.0  # scheduling slack on a shared 2-core machine: catches a hang, not slowness
PROXIMITY_REPLY = b"n,1,2,3,4,5,6,7,8\r\n"


class ScriptedRobot:
    """A fake robot on a pty: ``respond(request_line) -> bytes`` decides what each request gets
    (or a list of byte strings to write and seconds to wait between them).

    For faults the virtual robot cannot make deterministic, such as a late reply that arrives
    only once the next request has gone out.
    """

    def __init__(self, respond):
        self.respond = respond
        self.requests: list[bytes] = []
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        buffer = b""
        while not self._stopping.is_set():
            if not select.select([self._master], [], [], 0.02)[0]:
                continue
            buffer += os.read(self._master, 1024)
            while b"\r" in buffer:
                line, buffer = buffer.split(b"\r", 1)
                self.requests.append(line)
                reply = self.respond(line)
                for part in [reply] if isinstance(reply, bytes) else reply:
                    if isinstance(part, bytes):
                        os.write(self._master, part)
                    else:
                        time.sleep(part)

    def close(self):
        self._stopping.set()
        self._thread.join(timeout=5)
        os.close(self._master)
        os.close(self._slave)


@pytest.fixture
def scripted():
    robots = []

    def make(respond):
        robots.append(ScriptedRobot(respond))
        return robots[-1]

    yield make
    for robot in robots:
        robot.close()


def test_a_late_reply_does_not_shift_the_next_commands_reply(scripted):
    """Fault 13: the first N's reply comes only after the retried N, and the retry's reply only
    after the next D went out: it must be dropped, not read as D's answer."""
    held, n_requests = [], []

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        if line == b"N":
            n_requests.append(line)
            if len(n_requests) == 1:  # the first N's reply is late: it comes after the retry
                held.append(PROXIMITY_REPLY)
                return b""
            if len(n_requests) == 2:  # and the retry's reply only after the next request
                held.append(PROXIMITY_REPLY)
                return held.pop(0)
            return PROXIMITY_REPLY
        if line.startswith(b"D"):
            late, held[:] = b"".join(held), []
            return late + b"d\r\n"
        return b"Command not found\r\n"

    robot = scripted(respond)
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera:
        assert khepera.read_proximity() == (1, 2, 3, 4, 5, 6, 7, 8)
        khepera.set_speeds(3, 3)  # was: ProtocolError: received b'n,1,...'
        assert khepera.read_proximity() == (1, 2, 3, 4, 5, 6, 7, 8)
    assert robot.requests[1:] == [b"N", b"N", b"D,3,3", b"N", b"D,0,0"]


def test_a_reply_to_no_outstanding_request_is_still_a_protocol_error(scripted):
    robot = scripted(lambda line: b"b,5.02,5.01\r\n" if line == b"B" else b"e,1,2\r\n")
    with (
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera,
        pytest.raises(ProtocolError, match="'d'"),
    ):
        khepera.set_speeds(1, 1)  # no E was ever sent: e,1,2 is not a late reply


@pytest.mark.parametrize(
    ("read", "reply"),
    [
        (KheperaDriver.read_proximity, b"n,-5,99999,7,7,7,7,7,7\r\n"),
        (KheperaDriver.read_proximity, b"n,1,2,3,4,5,6,7,1024\r\n"),
        (KheperaDriver.read_ambient, b"o,500,500,500,500,500,500,500,-1\r\n"),
        (KheperaDriver.read_speeds, b"e,128,0\r\n"),
        (KheperaDriver.read_position_counters, b"h,0,2147483648\r\n"),
        (lambda khepera: khepera.read_analog(0), b"i,1024\r\n"),
    ],
    ids=["proximity-negative-and-huge", "proximity-1024", "ambient", "speed", "counter", "analog"],
)
def test_a_value_outside_the_firmwares_range_is_a_protocol_error(scripted, read, reply):
    """Readings are 10-bit (0..1023), speeds +-127, counters 32-bit signed
    (docs/serial-protocol.md): a well-formed reply carrying others is not the firmware's."""
    letter = reply[:1].upper()

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        return reply if line[:1] == letter else b"d\r\n"

    robot = scripted(respond)
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera:
        with pytest.raises(ProtocolError) as caught:
            read(khepera)
        assert caught.value.received == reply
    # Not retried (a wrong reply is not a lost one), and the motors stopped at close.
    assert [request[:1] for request in robot.requests[1:-1]] == [letter]
    assert robot.requests[-1] == b"D,0,0"


def test_the_firmwares_extreme_values_are_accepted(scripted):
    replies = {
        b"B": b"b,5.02,5.01\r\n",
        b"N": b"n,0,1023,0,1023,0,1023,0,1023\r\n",
        b"E": b"e,-127,127\r\n",
        b"H": b"h,-2147483648,2147483647\r\n",
    }
    robot = scripted(lambda line: replies.get(line, b"d\r\n"))
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera:
        assert khepera.read_proximity() == (0, 1023) * 4
        assert khepera.read_speeds() == (-127, 127)
        assert khepera.read_position_counters() == (-(2**31), 2**31 - 1)


def test_a_reply_straddling_the_timeout_is_read_and_not_retried(scripted):
    """A reply begun before the timeout gets the time the longest reply takes on the line to
    end (at 1200 baud, 0.41 s): it was refused as an incomplete, garbled reply."""

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        if line == b"N":  # half of it at once, the rest 0.1 s after the 0.2 s timeout
            return [b"n,1,2,3,", 0.3, b"4,5,6,7,8\r\n"]
        return b"d\r\n"

    robot = scripted(respond)
    with KheperaDriver(robot.port, baudrate=1200, timeout_s=0.2) as khepera:
        assert khepera.read_proximity() == (1, 2, 3, 4, 5, 6, 7, 8)
    assert robot.requests[1:] == [b"N", b"D,0,0"]


def test_a_version_reply_straddling_the_timeout_is_read_at_connect(scripted):
    robot = scripted(lambda line: [b"b,5.0", 0.3, b"2,5.01\r\n"] if line == b"B" else b"d\r\n")
    with KheperaDriver(robot.port, baudrate=1200, timeout_s=0.2, retries=0) as khepera:
        assert khepera.versions == ("5.02", "5.01") and not khepera.banner


def test_late_replies_trickling_in_keep_the_commands_budget(scripted):
    """Four earlier requests' late replies trickling in, then this one's: each partial line got
    a line's time of its own, 1.7 s against a 0.61 s budget. Now one line gets it, and a line
    that begins after the deadline is no reply in time (a timeout, which a retry could mend)."""
    late = [b"e,0,", b"0\r\nh,0,", b"0\r\nk,0,0,0,", b"0,0,0\r\no,1,2,3,4,", b"5,6,7,8\r\n"]

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        if line == b"N":  # the late E's, H's, K's and O's replies first, each line straddling
            return [0.19, *(part for chunk in late for part in (chunk, 0.3))]
        return b"" if line in (b"E", b"H", b"K", b"O") else b"d\r\n"

    robot = scripted(respond)
    with KheperaDriver(robot.port, baudrate=1200, timeout_s=0.2, retries=0) as khepera:
        for unanswered in (
            "read_speeds",
            "read_position_counters",
            "motion_status",
            "read_ambient",
        ):
            with pytest.raises(RobotTimeout):
                getattr(khepera, unanswered)()
        started = time.monotonic()
        with pytest.raises(RobotTimeout):
            khepera.read_proximity()
        assert time.monotonic() - started <= khepera.command_budget_s + 0.5


@pytest.mark.parametrize(
    ("head", "tail"),
    [(b"n,1,2,", b"3,4,5,6,7,8\r\n"), (b"n,1,2,3,4,5,6,7,8\r", b"\n")],
    ids=["mid-line", "between-cr-and-lf"],
)
def test_the_tail_of_a_line_given_up_is_not_taken_for_the_retrys_reply(scripted, head, tail):
    """E's late reply straddles N's deadline, and N's own reply follows it: N gives the line up
    as no reply in time, discards the input and retries; the line's tail, arriving after the
    discard, has no reply's letter and is dropped, not refused as N's reply."""
    asked = {b"E": 0, b"N": 0}

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        if line in asked:
            asked[line] += 1
        if line == b"E":  # the first reply late (the retry reads it), the retry's later still
            if asked[line] == 1:
                return [0.25, b"e,0,0\r\n"]
            return [0.15, b"e,0,", 0.1, b"0\r\n" + head, 0.1, tail]
        if line == b"N":
            return b"" if asked[line] == 1 else b"n,1,2,3,4,5,6,7,8\r\n"
        return b"d\r\n"

    robot = scripted(respond)
    with KheperaDriver(robot.port, baudrate=1200, timeout_s=0.2, retries=1) as khepera:
        assert khepera.read_speeds() == (0, 0)
        assert khepera.read_proximity() == (1, 2, 3, 4, 5, 6, 7, 8)
    assert robot.requests[1:] == [b"E", b"E", b"N", b"N", b"D,0,0"]


def test_a_line_longer_than_any_reply_is_refused_as_such(scripted):
    long_reply = b"n," + b"9" * 300 + b",2,3,4,5,6,7,8\r\n"

    def respond(line):
        if line == b"B":
            return b"b,5.02,5.01\r\n"
        return [long_reply[:250], 0.05, long_reply[250:]] if line == b"N" else b"d\r\n"

    robot = scripted(respond)
    with (
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera,
        pytest.raises(ProtocolError, match="longer than any reply"),
    ):
        khepera.read_proximity()
    assert robot.requests[-1] == b"D,0,0"


@pytest.mark.parametrize(
    ("letter", "reply"),
    [
        ("N", b"n," + b"9" * 5000 + b",2,3,4,5,6,7,8\r\n"),
        ("H", b"h,00000000001,0\r\n"),
        ("B", b"b," + b"5" * 5000 + b".02,5.01\r\n"),
    ],
    ids=["5000-digit-reading", "11-digit-counter", "5000-digit-version"],
)
def test_a_number_longer_than_the_firmware_prints_is_a_protocol_error(letter, reply):
    """Python refuses int() of over 4300 digits with a ValueError, which escaped as a raw
    traceback; no reply carries a number over 10 digits (a 32-bit counter)."""
    with pytest.raises(ProtocolError):
        parsed = parse_reply(letter, reply)
        if letter == "B":
            version_tuple(parsed.bios)  # what the handshake does with it


def test_the_banner_kept_is_bounded(scripted):
    """A line flooding lines before the reply to B (noise, a wrong device) filled memory."""
    robot = scripted(
        lambda line: b"x\r\n" * 2000 + b"b,5.02,5.01\r\n" if line == b"B" else b"d\r\n"
    )
    with KheperaDriver(robot.port, timeout_s=1.0) as khepera:
        assert len(khepera.banner) == driver.MAX_BANNER_LINES and khepera.banner[-1] == b"x\r\n"


@pytest.mark.parametrize(
    ("respond", "says"),
    [
        (lambda line: line + b"\r", "the port echoes"),  # a loopback plug: the request back
        (lambda line: line + b"\r\n", "the port echoes"),
        (lambda line: b"\xf8\x80\x1e\r\n", "is the baud right?"),  # a wrong baud garbles
    ],
    ids=["echo", "echo-crlf", "garbled"],
)
def test_a_port_that_answers_but_not_as_sercom_is_told_apart(scripted, respond, says):
    """An echoing port was told "is the baud right?", which sends a user to the wrong fix."""
    robot = scripted(respond)
    with pytest.raises(ProtocolError, match=re.escape(says)):
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S, retries=1)


@pytest.mark.parametrize(
    "setting",
    [
        {"baudrate": 0},  # 0 baud hangs a tty up
        {"baudrate": 10**12},  # an OverflowError from pyserial's ioctl
        {"baudrate": 9600.5},
        {"baudrate": "9600"},
        {"timeout_s": "0.1"},  # a TypeError from the comparison
        {"retries": True},
    ],
    ids=repr,
)
def test_bad_serial_settings_are_value_errors_before_the_port_opens(setting):
    with pytest.raises(ValueError, match=next(iter(setting))):
        KheperaDriver("/dev/no-such-khepera", **setting)
    with pytest.raises(InputError, match=next(iter(setting))):  # and a message on the CLI
        make_env("KheperaSerial-v0", port="/dev/no-such-khepera", **setting)


@pytest.fixture
def robot():
    with VirtualRobot(StubWorld()) as robot:
        yield robot


def _all_requests(robot):
    """Every request the robot got from clients now closed: a sentinel request marks the end."""
    with serial.serial_for_url(robot.port) as line:
        line.write(b"X\r")
    assert robot.wait_for(lambda r: r.requests[-1:] == [b"X"], timeout_s=5.0)
    return robot.requests[:-1]


# --- 14: SIGTERM stops the motors like Ctrl-C ----------------------------------------------
# (a program that never closes the env: test_serial_env.py's signal test, for both signals)


def test_sigterm_during_a_step_raises_keyboard_interrupt_and_stops(robot):
    env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
    env.reset(seed=0)
    env.step(np.array([1.0, 1.0]))
    env.clock.stage_s = 2.0  # a long stage: the signal lands while the env waits
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
            env.step(np.array([1.0, 1.0]))
    finally:
        timer.cancel()
        env.close()
    assert robot.last_speed_command == (0, 0)


def test_sigterm_under_deferred_interrupts_lets_the_step_finish(robot):
    """Recording and coaching defer interrupts to keep the running episode: the env's hook,
    chained to their handler, must not raise mid-step; the interrupt comes after, and the
    motors are stopped when the env closes."""
    returned = []
    with pytest.raises(Terminated), DeferredInterrupts() as interrupts:
        env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
        try:
            env.reset(seed=0)
            read_proximity = env.driver.read_proximity

            def read_after_sigterm():
                signal.raise_signal(signal.SIGTERM)  # its handlers run before this returns
                return read_proximity()

            env.driver.read_proximity = read_after_sigterm
            returned.append(env.step(np.array([1.0, 1.0])))
            assert interrupts.interrupted and interrupts.signum == signal.SIGTERM
            assert robot.last_speed_command == (20, 20)  # not stopped mid-episode
        finally:
            env.close()
    assert len(returned) == 1  # the step finished: the episode keeps it
    assert robot.last_speed_command == (0, 0)


def test_the_sigterm_handler_chains_to_the_programs_and_is_restored_at_close(robot):
    calls = []

    def programs_handler(signum, frame):
        calls.append(signum)

    original = signal.signal(signal.SIGTERM, programs_handler)
    try:
        first = KheperaSerialEnv(port=robot.port, timeout_s=TIMEOUT_S)
        second = gym.make("KheperaSerial-v0", port=robot.port, timeout_s=TIMEOUT_S)
        assert signal.getsignal(signal.SIGTERM) is not programs_handler
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGTERM)
        assert calls == [signal.SIGTERM]  # the program's handler ran first
        first.close()
        assert signal.getsignal(signal.SIGTERM) is not programs_handler  # one env still open
        second.close()
        assert signal.getsignal(signal.SIGTERM) is programs_handler
    finally:
        signal.signal(signal.SIGTERM, original)


def test_an_ignored_sigterm_stays_ignored(robot):
    original = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        env = KheperaSerialEnv(port=robot.port, timeout_s=TIMEOUT_S)
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
        env.close()
    finally:
        signal.signal(signal.SIGTERM, original)


# --- 15: the firmware check through the env ------------------------------------------------


def test_check_version_false_through_gym_make_drives_another_bios():
    with VirtualRobot(StubWorld(), versions=("4.06", "4.06")) as robot:
        env = gym.make("KheperaSerial-v0", port=robot.port, check_version=False)
        assert env.unwrapped.driver.versions == ("4.06", "4.06")
        env.reset(seed=0)
        env.close()
        assert robot.requests[-1] == b"D,0,0"


def test_an_unsupported_bios_is_refused_and_still_stopped():
    with VirtualRobot(StubWorld(), versions=("4.06", "4.06")) as robot:
        robot.world.set_wheel_speeds(5, 5)  # driving from an earlier session
        with pytest.raises(UnsupportedFirmware, match="check_version=False"):
            gym.make("KheperaSerial-v0", port=robot.port, timeout_s=TIMEOUT_S)
        assert _all_requests(robot) == [b"B", b"D,0,0"]
        assert robot.world.wheel_speeds == (0, 0)


# --- 16: no copies of the open port --------------------------------------------------------


@pytest.mark.parametrize("duplicate", [copy.copy, copy.deepcopy, pickle.dumps])
def test_the_driver_and_the_env_refuse_to_be_copied_or_pickled(robot, duplicate):
    env = gym.make("KheperaSerial-v0", port=robot.port, stage_duration_s=STAGE_S)
    env.reset(seed=0)
    originals = [env.unwrapped, env.unwrapped.driver]
    if duplicate is not copy.copy:  # a shallow copy of a wrapper shares the one env: harmless
        originals.append(env)
    for original in originals:
        with pytest.raises(TypeError, match="cannot be copied or pickled"):
            duplicate(original)
    env.step(np.array([0.5, 0.5]))  # the original is untouched
    env.close()
    assert robot.requests[-1] == b"D,0,0"


# --- 17: stopping after failures, and a dead line -------------------------------------------


def test_a_wrong_reply_at_connect_still_tries_to_stop_once(robot):
    robot.inject(garble_replies=10)  # the wrong baud rate: every reply garbled
    with pytest.raises(ProtocolError, match="baud"):
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S)
    assert _all_requests(robot) == [b"B", b"B", b"D,0,0"]


def test_no_reply_at_connect_tries_to_stop_once_within_one_timeout(robot):
    robot.inject(drop_replies=10)
    started = time.monotonic()
    with pytest.raises(RobotTimeout):
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S)
    assert time.monotonic() - started <= 3 * TIMEOUT_S + SLACK_S
    assert _all_requests(robot) == [b"B", b"B", b"D,0,0"]


def test_a_dead_line_costs_no_retries_after_the_first_failure(robot):
    env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
    env.reset(seed=0)
    robot.inject(drop_replies=100)  # the robot stops answering
    started = time.monotonic()
    for _ in range(3):
        with pytest.raises(RobotTimeout):
            env.step(np.array([0.5, 0.5]))
    env.close()
    assert time.monotonic() - started <= 8 * TIMEOUT_S + 3 * STAGE_S + SLACK_S
    assert _all_requests(robot)[3:] == [
        *(b"D,10,10", b"D,10,10", b"D,0,0"),  # the first failure: D retried, the stop once
        *(b"D,10,10", b"D,0,0") * 2,  # then one attempt each
        b"D,0,0",  # close: once
    ]


def test_the_line_coming_back_gets_its_retries_again(robot):
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera:
        robot.inject(drop_replies=3)
        with pytest.raises(RobotTimeout):
            khepera.read_proximity()  # N, N: dead
        with pytest.raises(RobotTimeout):
            khepera.read_proximity()  # one attempt
        assert khepera.read_proximity() == (50,) * 8  # answered: alive
        robot.inject(drop_replies=1)
        assert khepera.read_proximity() == (50,) * 8  # retried again
    assert _all_requests(robot)[1:] == [b"N"] * 6 + [b"D,0,0"]


def test_a_disconnected_line_is_not_written_to_again(robot):
    env = KheperaSerialEnv(port=robot.port, stage_duration_s=STAGE_S, timeout_s=TIMEOUT_S)
    env.reset(seed=0)
    robot.inject(hang_up=True)
    started = time.monotonic()
    with pytest.raises(RobotDisconnected):
        env.step(np.array([0.5, 0.5]))
    assert env.driver.stop() is False
    env.close()
    assert time.monotonic() - started <= TIMEOUT_S + STAGE_S + SLACK_S
