"""The driver against the virtual robot through a real pseudo-terminal: every command, every
fault, and the ``psl-gym virtual-robot`` command line."""

import contextlib
import math
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.envs.hardware import (
    KheperaDriver,
    ProtocolError,
    RobotDisconnected,
    RobotTimeout,
    UnsupportedFirmware,
)
from psl_gym.envs.hardware import virtual_robot as vr
from psl_gym.envs.hardware.stub_world import StubWorld
from psl_gym.envs.hardware.virtual_robot import DEFAULT_BANNER, VirtualRobot

pytestmark = pytest.mark.timeout(20)

TIMEOUT_S = 0.1  # short replies' timeout for tests; the robot answers in well under 1 ms
# Scheduling slack on a loaded, shared 2-core machine for "within the timeout" checks: they
# catch a read that hangs, not a slow one (a delayed reply is caught by the RobotTimeout itself).
SLACK_S = 2.0
PROXIMITY = (10, 20, 30, 40, 50, 60, 70, 1023)


def _stopped(robot):
    return robot.last_speed_command == (0, 0)


@pytest.fixture
def robot():
    with VirtualRobot(StubWorld(proximity=PROXIMITY, ambient=480)) as robot:
        yield robot


@pytest.fixture
def khepera(robot):
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera:
        yield khepera


def test_every_command_round_trips(robot, khepera):
    assert khepera.versions == ("5.02", "5.01")
    assert khepera.read_versions() == ("5.02", "5.01")
    khepera.set_speeds(12, -7)
    assert robot.world.wheel_speeds == (12, -7)
    assert khepera.read_speeds() == (12, -7)
    khepera.set_position_counters(1000, -2000)
    left, right = khepera.read_position_counters()
    assert 1000 <= left < 1000 + 12 * 100 and -2000 >= right > -2000 - 7 * 100  # driven < 1 s
    assert khepera.read_proximity() == PROXIMITY
    assert khepera.read_ambient() == (480,) * 8
    khepera.set_led(1, 1)
    khepera.set_led(0, 2)
    assert robot.leds == [1, 1]
    assert robot.requests == [
        b"B",
        b"B",
        b"D,12,-7",
        b"E",
        b"G,1000,-2000",
        b"H",
        b"N",
        b"O",
        b"L,1,1",
        b"L,0,2",
    ]


# Hundreds of exchanges: on a loaded machine one reply can stall past TIMEOUT_S, which the
# fault tests below measure; this test checks values, so it waits as long as a slow line needs.
ROUND_TRIP_TIMEOUT_S = 2.0


def test_speeds_and_counters_round_trip_over_their_whole_range(robot):
    khepera = KheperaDriver(robot.port, timeout_s=ROUND_TRIP_TIMEOUT_S)

    @given(st.integers(-127, 127), st.integers(-127, 127))
    def speeds_round_trip(left, right):
        khepera.set_speeds(left, right)
        assert khepera.read_speeds() == (left, right)

    @given(st.integers(-(2**31), 2**31 - 1 - 10**6), st.integers(-(2**31) + 10**6, 2**31 - 1))
    def counters_round_trip(left, right):
        robot.world.set_wheel_speeds(0, 0)  # counters stay put
        khepera.set_position_counters(left, right)
        assert khepera.read_position_counters() == (left, right)

    with khepera:
        speeds_round_trip()
        counters_round_trip()


def _relay(listener, pty_path, stop):
    """A TCP-to-pty bridge, as ser2net would be: one client, bytes both ways."""
    connection, _ = listener.accept()
    with connection, open(pty_path, "r+b", buffering=0) as line:
        while not stop.is_set():
            readable, _, _ = select.select([connection, line], [], [], 0.02)
            for source in readable:
                data = source.recv(1024) if source is connection else os.read(line.fileno(), 1024)
                if not data:
                    return
                if source is connection:
                    line.write(data)
                else:
                    connection.sendall(data)


def test_pyserial_urls_work_as_ports(robot):
    with socket.create_server(("127.0.0.1", 0)) as listener:
        stop = threading.Event()
        relay = threading.Thread(target=_relay, args=(listener, robot.port, stop), daemon=True)
        relay.start()
        port = f"socket://127.0.0.1:{listener.getsockname()[1]}"
        with KheperaDriver(port, timeout_s=1.0) as khepera:
            khepera.set_speeds(4, 5)
            assert khepera.read_proximity() == PROXIMITY
        assert robot.wait_for(_stopped, timeout_s=2.0)
        stop.set()
        relay.join(timeout=5)


def test_the_world_advances_in_real_time(robot, khepera):
    khepera.set_speeds(10, 10)  # 1000 pulses/s
    time.sleep(0.2)
    left, right = khepera.read_position_counters()
    assert left == right and left >= 200


@pytest.mark.parametrize("line_ending", ["\r", "\n", "\r\n"])
def test_every_line_ending_is_understood(robot, line_ending):
    with KheperaDriver(robot.port, timeout_s=TIMEOUT_S, line_ending=line_ending) as khepera:
        assert khepera.read_proximity() == PROXIMITY
        khepera.set_speeds(3, 4)
    assert robot.requests[-3:] == [b"N", b"D,3,4", b"D,0,0"]  # the last one from close()


def test_unknown_and_malformed_commands_get_the_firmware_replies_and_the_robot_goes_on(robot):
    with serial.serial_for_url(robot.port, timeout=1.0) as line:
        line.write(b"X\r")
        assert line.read_until(b"\n") == b"Command not found\r\n"
        line.write(b"D,1,500\r")
        assert line.read_until(b"\n") == b"z,Protocol error\r\n"
        line.write(b"N\r")
        assert line.read_until(b"\n") == b"n,10,20,30,40,50,60,70,1023\r\n"
    assert robot.world.wheel_speeds == (0, 0)


def test_a_banner_is_flushed_at_connect(robot):
    robot.close()
    with (
        VirtualRobot(StubWorld(), banner=DEFAULT_BANNER) as robot,
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera,
    ):
        assert khepera.versions.bios == "5.02"
        assert khepera.banner == DEFAULT_BANNER.splitlines(keepends=True)
        assert khepera.banner[-1] == b"Serial Communication Protocol\r\n"
        assert khepera.read_proximity() == (50,) * 8


def test_a_banner_of_any_line_ending_is_flushed_too(robot):
    robot.close()
    banner = b"Khepera II\nBIOS 5.02\nno line end: "  # the last line runs into the reply
    with (
        VirtualRobot(StubWorld(), banner=banner) as robot,
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S) as khepera,
    ):
        assert khepera.versions == ("5.02", "5.01")
        assert khepera.banner == [b"Khepera II\n", b"BIOS 5.02\n", b"no line end: b,5.02,5.01\r\n"]
        assert robot.requests == [b"B", b"B"]  # the first reply was lost in the banner


def test_an_unsupported_bios_is_refused(robot):
    robot.close()
    with VirtualRobot(StubWorld(), versions=("4.06", "4.06")) as robot:
        with pytest.raises(UnsupportedFirmware, match="4.06") as caught:
            KheperaDriver(robot.port, timeout_s=TIMEOUT_S)
        assert caught.value.received == b"b,4.06,4.06"
        with KheperaDriver(robot.port, timeout_s=TIMEOUT_S, check_version=False) as khepera:
            assert khepera.versions == ("4.06", "4.06")


def test_one_lost_reply_is_retried(robot, khepera):
    robot.inject(drop_replies=1)
    assert khepera.read_proximity() == PROXIMITY
    assert robot.requests[-2:] == [b"N", b"N"]


def test_an_led_toggle_is_never_sent_twice(robot, khepera):
    robot.inject(drop_replies=1)
    with pytest.raises(RobotTimeout):
        khepera.set_led(0, 2)
    assert robot.requests.count(b"L,0,2") == 1 and robot.leds[0] == 1


def _assert_within_budget(khepera, started):
    assert time.monotonic() - started <= khepera.command_budget_s + SLACK_S


@pytest.mark.parametrize(
    "faults", [{"drop_replies": 5}, {"reply_delay_s": 5 * TIMEOUT_S}], ids=["dropped", "delayed"]
)
def test_lost_replies_time_out_within_the_budget_and_stop_stops(robot, khepera, faults):
    khepera.set_speeds(5, 5)
    robot.inject(**faults)
    started = time.monotonic()
    with pytest.raises(RobotTimeout, match="N"):
        khepera.read_proximity()
    _assert_within_budget(khepera, started)
    started = time.monotonic()
    assert khepera.stop() is False  # not confirmed, but sent
    _assert_within_budget(khepera, started)
    assert robot.wait_for(_stopped, timeout_s=5.0)
    assert robot.requests[1:5] == [b"D,5,5", b"N", b"N", b"D,0,0"]  # N was retried once


def test_a_garbled_reply_is_a_protocol_error_carrying_the_bytes(robot, khepera):
    robot.inject(garble_replies=1)
    with pytest.raises(ProtocolError) as caught:
        khepera.read_proximity()
    assert caught.value.received == vr.garble(b"n,10,20,30,40,50,60,70,1023\r\n")
    assert robot.requests.count(b"N") == 1  # not retried
    assert khepera.read_proximity() == PROXIMITY  # the next exchange is fine


def test_a_hang_up_is_a_disconnect_within_the_timeout(robot, khepera):
    robot.inject(hang_up=True)
    started = time.monotonic()
    with pytest.raises(RobotDisconnected):
        khepera.read_proximity()
    _assert_within_budget(khepera, started)
    assert not robot.connected
    assert khepera.stop() is False
    khepera.close()
    assert not khepera.is_open


def test_no_robot_on_the_port_times_out_at_connect(robot):
    robot.inject(drop_replies=10)
    started = time.monotonic()
    with pytest.raises(RobotTimeout, match="baud"):
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S)
    assert time.monotonic() - started <= 3 * TIMEOUT_S + SLACK_S  # B twice, then D,0,0 once


def test_a_robot_at_the_wrong_baud_is_a_protocol_error_at_connect(robot):
    robot.inject(garble_replies=10)
    with pytest.raises(ProtocolError, match="baud") as caught:
        KheperaDriver(robot.port, timeout_s=TIMEOUT_S)
    assert caught.value.received.endswith(vr.garble(b"b,5.02,5.01\r\n"))


def test_a_missing_port_is_a_clear_error():
    with pytest.raises(RobotDisconnected, match="/dev/no-such-khepera"):
        KheperaDriver("/dev/no-such-khepera")


def test_bad_driver_arguments_are_refused(robot):
    with pytest.raises(ValueError, match="timeout_s"):
        KheperaDriver(robot.port, timeout_s=0)
    with pytest.raises(ValueError, match="line_ending"):
        KheperaDriver(robot.port, line_ending="\t")
    with pytest.raises(ValueError, match="unknown faults"):
        robot.inject(explode=True)


def test_the_line_rate_is_emulated():
    # N\r + n,1023 x8\r\n = 45 bytes of 11 bits at 9600 baud: 51.6 ms.
    with (
        VirtualRobot(StubWorld(proximity=(1023,) * 8), baud=9600) as robot,
        KheperaDriver(robot.port, timeout_s=0.5) as khepera,
    ):
        started = time.monotonic()
        khepera.read_proximity()
        assert time.monotonic() - started >= 45 * 11 / 9600


@contextlib.contextmanager
def _command_line_robot(*options):
    """``psl-gym virtual-robot KheperaLoad-v0 OPTIONS`` in a subprocess: the port it prints."""
    process = subprocess.Popen(
        [sys.executable, "-m", "psl_gym", "virtual-robot", "KheperaLoad-v0", *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = process.stdout.readline().strip()  # "" if the process died
        assert port.startswith("/dev/")
        yield port
    finally:
        process.terminate()
        process.wait(timeout=10)


def test_the_command_line_prints_the_port_first():
    with _command_line_robot("--stub-world") as port, KheperaDriver(port, timeout_s=1.0) as khepera:
        assert khepera.read_proximity() == (50,) * 8


def test_the_simulated_world_backs_the_robot():
    world, env = vr.make_world("KheperaLoad-v0", seed=0)
    start_x, start_y, _ = world.robot_pose
    with VirtualRobot(world) as robot, KheperaDriver(robot.port, timeout_s=1.0) as khepera:
        readings = khepera.read_proximity()
        assert len(readings) == 8 and all(0 <= r <= 1023 for r in readings)
        assert len(khepera.read_ambient()) == 8
        khepera.set_speeds(10, 10)
        time.sleep(0.3)
        assert khepera.read_speeds() == (10, 10)  # the drive's ramp is done by now
        assert max(khepera.read_position_counters()) > 0
    env.close()
    x, y, _ = world.robot_pose
    assert math.hypot(x - start_x, y - start_y) > 10  # 80 mm/s for 0.3 s, after the ramp


def test_the_command_line_serves_the_simulated_world():
    with _command_line_robot("--instant") as port, KheperaDriver(port, timeout_s=1.0) as khepera:
        assert len(khepera.read_proximity()) == 8


def test_sigterm_ends_the_command_line_robot_with_exit_status_143():
    """errors.Terminated's exit status, as every psl-gym command exits on SIGTERM (was 0)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "psl_gym", "virtual-robot", "KheperaLoad-v0", "--stub-world"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = process.stdout.readline().strip()
        with KheperaDriver(port, timeout_s=1.0) as khepera:
            khepera.read_proximity()  # it serves: the signal lands in serve_forever
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 143
        assert "terminated (SIGTERM)" in process.stderr.read()
    finally:
        process.kill()
        process.wait(timeout=10)


def test_the_command_line_refuses_a_bad_env_id():
    result = subprocess.run(
        [sys.executable, "-m", "psl_gym", "virtual-robot", "NoSuchEnv-v0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "NoSuchEnv-v0" in result.stderr
    assert result.stdout == ""


@pytest.mark.parametrize("option", [["--seed", "-1"], ["--baud", "0"]])
def test_the_command_line_refuses_a_bad_seed_or_baud(option, capsys):
    from psl_gym.cli import main

    assert main(["virtual-robot", "KheperaLoad-v0", *option]) == 2
    assert f"{option[0]} must be" in capsys.readouterr().err
